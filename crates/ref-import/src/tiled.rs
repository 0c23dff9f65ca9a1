//! Scenes made of many tiles, as real cities ship: a folder of tiles, a glob, a list of files,
//! or a ContextCapture / Metashape-style export folder.
//!
//! - **Export folder**: a folder with a `metadata.xml` (`<SRS>` and `<SRSOrigin>`: the tiles'
//!   local coordinates plus the origin are the SRS's) and its tiles in `Data/Tile_*/` (or in
//!   `Tile_*/` beside it). Geometry is Z-up: the CLI's `--up` defaults to `z` for such folders.
//! - **Levels of detail**: a tile folder holding `Tile_+000_+000_L16_0.obj`,
//!   `..._L17_00.obj`, `..._L17_01.obj` has levels 16 and 17; one level per tile is taken
//!   (every file of it): the finest by default, [`Lod::Coarsest`], or [`Lod::Level`] (the
//!   nearest level the tile has: the rig's ground sampling distance picks it). Files without a
//!   level suffix are a tile's only level.
//! - **Any folder**: every `.obj`, `.glb` and `.gltf` under it (hidden entries skipped), one
//!   tile per file's folder as above.
//! - **A glob** (`tiles/*/Tile_*.obj`) or **a list** (`a.obj,b.glb`, or `@list.txt` with one
//!   path per line).
//!
//! Tiles are loaded one by one and put in one scene ([`ref_scene::Scene::append`]); they keep
//! their own textures. The scene stays in the tiles' own frame (the export's local frame), and
//! [`TiledScene::frame`] records how to turn it back into the SRS's coordinates. Tiles of
//! different exports (different `metadata.xml` SRS or origin) are refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ref_scene::Scene;

use crate::{ImportError, ImportOptions, UpAxis};

/// Most tiles one scene takes (a clear error before anything is loaded).
pub const MAX_TILES: usize = 4096;
/// Largest `metadata.xml` read.
const MAX_METADATA_BYTES: u64 = 1 << 20;

/// Which level of detail of each tile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lod {
    /// The finest level each tile has.
    #[default]
    Finest,
    /// The coarsest level.
    Coarsest,
    /// This level, or the nearest one a tile has (ties: the finer).
    Level(u32),
    /// The level that matches a camera of this ground sampling distance, in millimetres per
    /// pixel: the coarsest level whose texels are no larger (estimated from each level's
    /// extent and its textures' sizes, read from the OBJ and the image headers without
    /// decoding), else the finest. Levels without an estimate (glTF files, untextured) are
    /// passed over.
    Gsd(u32),
}

/// A ContextCapture / Metashape `metadata.xml`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ExportMetadata {
    /// The file.
    pub path: PathBuf,
    /// `<SRS>`, e.g. `EPSG:3879+5773`.
    pub srs: Option<String>,
    /// `<SRSOrigin>`: added to the tiles' (Z-up) coordinates to give the SRS's.
    pub srs_origin: Option<[f64; 3]>,
}

/// One tile: the files of the level taken.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TileSource {
    /// Its name (the tile folder's name, or the file stem of a lone file).
    pub name: String,
    /// The files loaded.
    pub files: Vec<PathBuf>,
    /// The level of detail taken (`None`: files without a level suffix).
    pub lod: Option<u32>,
    /// Every level the tile has.
    pub levels: Vec<u32>,
}

/// The tiles a scene argument names, before loading.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TileList {
    /// The tiles, sorted by name.
    pub tiles: Vec<TileSource>,
    /// The export's metadata, when the tiles came with one.
    pub metadata: Option<ExportMetadata>,
}

/// How the scene's frame relates to the source's spatial reference.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneFrame {
    /// The SRS of the export (`metadata.xml`), when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub srs: Option<String>,
    /// The SRS coordinates of the scene frame's origin (`<SRSOrigin>`; zeros when none).
    pub srs_origin: [f64; 3],
    /// Up axis the tiles were read with (`z`: scene `(x, y, z)` is source `(x, -z, y)`).
    pub source_up: UpAxis,
    /// In words: `srs = srs_origin + (x, -z, y)` for Z-up sources.
    pub srs_from_scene: String,
}

/// Per tile, what was loaded.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TileSummary {
    /// The tile's name.
    pub name: String,
    /// Files loaded.
    pub files: Vec<PathBuf>,
    /// Level of detail taken.
    pub lod: Option<u32>,
    /// Levels the tile has.
    pub levels: Vec<u32>,
    /// Triangles, vertices and decoded texture bytes of the tile.
    pub triangles: usize,
    pub vertices: usize,
    pub texture_bytes: usize,
    /// Bounds in the scene frame (min, max), metres.
    pub bounds_m: Option<[[f32; 3]; 2]>,
}

/// A scene built from tiles.
#[derive(Debug)]
pub struct TiledScene {
    /// Every tile in one scene.
    pub scene: Scene,
    /// Per tile.
    pub tiles: Vec<TileSummary>,
    /// How to turn scene coordinates into the source's SRS.
    pub frame: SceneFrame,
}

fn bad(path: &Path, problem: impl Into<String>) -> ImportError {
    ImportError::Malformed { path: path.to_owned(), problem: problem.into() }
}

fn is_tile_file(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["obj", "glb", "gltf"].iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Whether a scene argument names many tiles (a folder, a glob or a list) rather than one file
/// or the procedural city.
pub fn is_tiled(arg: &str) -> bool {
    arg.contains(',') || arg.starts_with('@') || has_glob(arg) || Path::new(arg).is_dir()
}

fn has_glob(arg: &str) -> bool {
    arg.contains('*') || arg.contains('?') || arg.contains('[')
}

/// The export folder a path belongs to (a folder holding `metadata.xml`, looked for in the
/// folder and its ancestors, at most 4 levels up), if any.
pub fn export_root(path: &Path) -> Option<PathBuf> {
    let start = if path.is_dir() { path } else { path.parent()? };
    start.ancestors().take(5).find(|d| d.join("metadata.xml").is_file()).map(Path::to_path_buf)
}

/// Whether a scene argument is a photogrammetry export (a folder, or tiles inside one, with a
/// `metadata.xml`): its geometry is Z-up.
pub fn is_export(arg: &str) -> bool {
    first_path(arg).is_some_and(|p| export_root(&p).is_some())
}

/// A path the argument names (to look for an export around it).
fn first_path(arg: &str) -> Option<PathBuf> {
    let first = arg.split(',').next()?.trim();
    if let Some(list) = first.strip_prefix('@') {
        let text = ref_files::read_text(Path::new(list), ref_files::MAX_TEXT_FILE_BYTES).ok()?;
        return text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#')).map(PathBuf::from);
    }
    if has_glob(first) {
        let stem: PathBuf =
            Path::new(first).components().take_while(|c| !has_glob(&c.as_os_str().to_string_lossy())).collect();
        return Some(stem);
    }
    Some(PathBuf::from(first))
}

/// Reads a `metadata.xml`.
pub fn read_metadata(path: &Path) -> Result<ExportMetadata, ImportError> {
    let meta = std::fs::metadata(path).map_err(|e| ImportError::io(path, e))?;
    if !meta.is_file() {
        return Err(bad(path, "not a regular file"));
    }
    if meta.len() > MAX_METADATA_BYTES {
        return Err(bad(
            path,
            format!("{} bytes: larger than a metadata file can be ({MAX_METADATA_BYTES})", meta.len()),
        ));
    }
    let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| ImportError::io(path, e))?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| bad(path, format!("not XML: {e}")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "ModelMetadata" {
        return Err(bad(path, format!("root element <{}>, expected <ModelMetadata>", root.tag_name().name())));
    }
    let child = |name: &str| {
        root.children().find(|n| n.is_element() && n.tag_name().name() == name).and_then(|n| n.text()).map(str::trim)
    };
    let srs = child("SRS").filter(|s| !s.is_empty()).map(str::to_owned);
    let srs_origin = match child("SRSOrigin") {
        None => None,
        Some(t) => {
            let v: Vec<f64> = t
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| bad(path, format!("<SRSOrigin>{t}</SRSOrigin>: expected three numbers x,y,z")))?;
            match v.as_slice() {
                [x, y, z] if v.iter().all(|c| c.is_finite()) => Some([*x, *y, *z]),
                [x, y] if v.iter().all(|c| c.is_finite()) => Some([*x, *y, 0.0]),
                _ => return Err(bad(path, format!("<SRSOrigin>{t}</SRSOrigin>: expected three finite numbers x,y,z"))),
            }
        }
    };
    Ok(ExportMetadata { path: path.to_owned(), srs, srs_origin })
}

/// `(tile, level)` from a file stem: `Tile_+000_+001_L17_00` is tile `Tile_+000_+001` at level
/// 17; a stem without `_L<digits>_<digits>` has no level.
fn split_level(stem: &str) -> (String, Option<u32>) {
    if let Some(pos) = stem.rfind("_L") {
        let rest = &stem[pos + 2..];
        let (level, tail) = rest.split_once('_').unwrap_or((rest, ""));
        let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        if digits(level)
            && (tail.is_empty() || digits(tail))
            && let Ok(l) = level.parse()
        {
            return (stem[..pos].to_owned(), Some(l));
        }
    }
    (stem.to_owned(), None)
}

/// Every tile file under `dir` (recursive, sorted, hidden entries skipped), at most `limit`.
fn walk(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) -> Result<(), ImportError> {
    if depth > 8 {
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| ImportError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect();
    entries.sort();
    for p in entries {
        let meta = std::fs::symlink_metadata(&p).map_err(|e| ImportError::io(&p, e))?;
        if meta.is_dir() {
            walk(&p, out, depth + 1)?;
        } else if is_tile_file(&p) {
            out.push(p);
        }
        if out.len() > 4 * MAX_TILES {
            return Err(bad(dir, format!("more than {} tile files", 4 * MAX_TILES)));
        }
    }
    Ok(())
}

/// The files a scene argument names.
fn files_of(arg: &str) -> Result<Vec<PathBuf>, ImportError> {
    if let Some(list) = arg.strip_prefix('@') {
        let path = Path::new(list);
        let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| ImportError::io(path, e))?;
        let base = path.parent().unwrap_or(Path::new(""));
        return Ok(text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(|l| if Path::new(l).is_absolute() { PathBuf::from(l) } else { base.join(l) })
            .collect());
    }
    if arg.contains(',') {
        return Ok(arg.split(',').map(str::trim).filter(|s| !s.is_empty()).map(PathBuf::from).collect());
    }
    if has_glob(arg) {
        let paths = glob::glob(arg).map_err(|e| bad(Path::new(arg), format!("not a usable glob: {e}")))?;
        let mut out = Vec::new();
        for p in paths {
            let p = p.map_err(|e| bad(e.path(), format!("cannot read: {}", e.error())))?;
            if p.is_file() && is_tile_file(&p) {
                out.push(p);
            }
        }
        out.sort();
        return Ok(out);
    }
    let dir = Path::new(arg);
    let root = match dir.join("Data") {
        d if d.is_dir() && dir.join("metadata.xml").is_file() => d,
        _ => dir.to_path_buf(),
    };
    let mut out = Vec::new();
    walk(&root, &mut out, 0)?;
    Ok(out)
}

/// Resolves a tiled scene argument (see the module docs) to its tiles, one level each.
pub fn discover(arg: &str, lod: Lod) -> Result<TileList, ImportError> {
    discover_with(arg, lod, UpAxis::Y)
}

/// The level [`Lod::Gsd`] takes of a tile: `files` are its `(level, file)`s.
fn level_for_gsd(files: &[(Option<u32>, PathBuf)], levels: &[u32], gsd_mm: u32, up: UpAxis) -> Option<u32> {
    let gsd_m = f64::from(gsd_mm) / 1000.0;
    // A level's texel: the square root of its files' area over their pixels (a level split
    // in parts covers the tile together).
    let texel = |level: u32| -> Option<f64> {
        let (mut area, mut pixels) = (0.0, 0.0);
        for (_, p) in files.iter().filter(|(l, _)| *l == Some(level)) {
            let obj = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj"));
            if let Some((a, px)) = obj.then(|| crate::obj::texel_area_and_pixels(p, up)).flatten() {
                area += a;
                pixels += px;
            }
        }
        (pixels > 0.0).then(|| (area / pixels).sqrt())
    };
    let known: Vec<(u32, f64)> = levels.iter().filter_map(|&l| texel(l).map(|t| (l, t))).collect();
    // Coarsest level fine enough; else the finest known; else the finest.
    known
        .iter()
        .filter(|(_, t)| *t <= gsd_m * (1.0 + 1e-9))
        .min_by_key(|(l, _)| *l)
        .or_else(|| known.iter().max_by_key(|(l, _)| *l))
        .map(|(l, _)| *l)
        .or_else(|| levels.last().copied())
}

/// [`discover`], reading files with `up` as the vertical axis (used by [`Lod::Gsd`]'s
/// estimate of each level's texel size).
pub fn discover_with(arg: &str, lod: Lod, up: UpAxis) -> Result<TileList, ImportError> {
    let files = files_of(arg)?;
    let what = Path::new(arg.strip_prefix('@').unwrap_or(arg));
    if files.is_empty() {
        return Err(bad(what, "no tiles: no .obj, .glb or .gltf file found"));
    }
    for f in &files {
        if !f.is_file() {
            return Err(bad(f, "not a file (or cannot be read)"));
        }
        if !is_tile_file(f) {
            return Err(bad(f, "not a tile (expected .obj, .glb or .gltf)"));
        }
    }
    // One export at most: the same metadata for every tile.
    let mut metadata: Option<ExportMetadata> = None;
    for f in &files {
        if let Some(root) = export_root(f) {
            let m = read_metadata(&root.join("metadata.xml"))?;
            match &metadata {
                None => metadata = Some(m),
                Some(prev) if (&prev.srs, prev.srs_origin) != (&m.srs, m.srs_origin) => {
                    return Err(bad(
                        f,
                        format!(
                            "belongs to an export in another frame ({}: SRS {:?}, origin {:?}) than {} (SRS {:?}, \
                             origin {:?}); tiles of one scene must share one",
                            m.path.display(),
                            m.srs,
                            m.srs_origin,
                            prev.path.display(),
                            prev.srs,
                            prev.srs_origin
                        ),
                    ));
                }
                Some(_) => {}
            }
        }
    }
    // Group files into tiles: by tile name within their folder.
    // (folder, tile name) -> (level, file) of each file of the tile.
    type Files = Vec<(Option<u32>, PathBuf)>;
    let mut groups: BTreeMap<(PathBuf, String), Files> = BTreeMap::new();
    for f in files {
        let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let (tile, level) = split_level(&stem);
        let folder = f.parent().map(Path::to_path_buf).unwrap_or_default();
        groups.entry((folder, tile)).or_default().push((level, f));
    }
    let mut tiles = Vec::new();
    for ((_, name), mut files) in groups {
        files.sort();
        files.dedup();
        let mut levels: Vec<u32> = files.iter().filter_map(|(l, _)| *l).collect();
        levels.sort_unstable();
        levels.dedup();
        let chosen = match (lod, levels.first(), levels.last()) {
            (_, None, _) | (_, _, None) => None,
            (Lod::Finest, _, Some(&hi)) => Some(hi),
            (Lod::Coarsest, Some(&lo), _) => Some(lo),
            (Lod::Level(want), _, _) => levels.iter().copied().min_by_key(|&l| (l.abs_diff(want), u32::MAX - l)),
            (Lod::Gsd(mm), _, _) => level_for_gsd(&files, &levels, mm, up),
        };
        let taken: Vec<PathBuf> = match chosen {
            Some(l) => files.iter().filter(|(fl, _)| *fl == Some(l)).map(|(_, p)| p.clone()).collect(),
            None => files.iter().map(|(_, p)| p.clone()).collect(),
        };
        tiles.push(TileSource { name, files: taken, lod: chosen, levels });
    }
    tiles.sort_by(|a, b| a.name.cmp(&b.name).then_with(|| a.files.cmp(&b.files)));
    let names: usize = tiles.iter().map(|t| t.files.len()).sum();
    if tiles.len() > MAX_TILES || names > 4 * MAX_TILES {
        return Err(bad(
            what,
            format!("{} tiles ({names} files): more than the {MAX_TILES} one scene takes", tiles.len()),
        ));
    }
    Ok(TileList { tiles, metadata })
}

/// The frame of a tile list read with `up`.
pub fn frame_of(list: &TileList, up: UpAxis) -> SceneFrame {
    let srs = list.metadata.as_ref().and_then(|m| m.srs.clone());
    let srs_origin = list.metadata.as_ref().and_then(|m| m.srs_origin).unwrap_or([0.0; 3]);
    let srs_from_scene = match up {
        UpAxis::Z => "srs = srs_origin + (x, -z, y): scene x east, y up, z south".to_owned(),
        UpAxis::Y => "srs = srs_origin + (x, y, z): the tiles' own axes".to_owned(),
    };
    SceneFrame { srs, srs_origin, source_up: up, srs_from_scene }
}

/// Loads one tile on its own: every file of its level in one scene, material names prefixed
/// with the tile's name so that messages name the tile, checked. [`load_tiles`] appends these
/// in list order; a renderer that streams tiles loads them one by one with this.
pub fn load_tile(tile: &TileSource, options: &ImportOptions) -> Result<(Scene, TileSummary), ImportError> {
    let mut part = Scene::default();
    for f in &tile.files {
        let s = crate::load(f, options)?;
        part.append(s);
    }
    for m in &mut part.materials {
        m.name = format!("{}/{}", tile.name, m.name);
    }
    let where_ = tile.files.first().map_or_else(|| PathBuf::from(&tile.name), Clone::clone);
    part.validate().map_err(|e| bad(&where_, e.to_string()))?;
    let summary = TileSummary {
        name: tile.name.clone(),
        files: tile.files.clone(),
        lod: tile.lod,
        levels: tile.levels.clone(),
        triangles: part.triangle_count(),
        vertices: part.vertex_count(),
        texture_bytes: part.images.iter().map(|i| i.pixels.len()).sum(),
        bounds_m: part.bounds().map(|b| [b.min.to_array(), b.max.to_array()]),
    };
    Ok((part, summary))
}

/// Loads every tile of `list` into one scene ([`load_tile`] each, appended in list order).
pub fn load_tiles(list: &TileList, options: &ImportOptions) -> Result<TiledScene, ImportError> {
    let mut scene = Scene::default();
    let mut tiles = Vec::new();
    for tile in &list.tiles {
        let (part, summary) = load_tile(tile, options)?;
        tiles.push(summary);
        scene.append(part);
    }
    scene.validate().map_err(|e| bad(Path::new("tiles"), e.to_string()))?;
    Ok(TiledScene { scene, tiles, frame: frame_of(list, options.up) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_of_detail_are_read_from_contextcapture_names() {
        assert_eq!(split_level("Tile_+000_+001_L17_00"), ("Tile_+000_+001".into(), Some(17)));
        assert_eq!(split_level("Tile_+000_+001_L16"), ("Tile_+000_+001".into(), Some(16)));
        assert_eq!(split_level("Tile_+1992_+2682"), ("Tile_+1992_+2682".into(), None));
        assert_eq!(split_level("Tile_L_x"), ("Tile_L_x".into(), None));
        assert_eq!(split_level("a_Lx_1"), ("a_Lx_1".into(), None));
    }

    #[test]
    fn metadata_is_read_and_bad_metadata_named() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("metadata.xml");
        std::fs::write(
            &p,
            "<?xml version=\"1.0\"?>\n<ModelMetadata version=\"1\"><SRS>EPSG:3879</SRS>\
             <SRSOrigin>25490000,6668000,0</SRSOrigin></ModelMetadata>",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let m = read_metadata(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((m.srs.as_deref(), m.srs_origin), (Some("EPSG:3879"), Some([25_490_000.0, 6_668_000.0, 0.0])));
        for (text, wants) in [
            ("<ModelMetadata><SRSOrigin>1,x,3</SRSOrigin></ModelMetadata>", "three numbers"),
            ("<Other/>", "expected <ModelMetadata>"),
            ("<ModelMetadata>", "not XML"),
        ] {
            std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
            let e = read_metadata(&p).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("metadata.xml") && e.contains(wants), "{text}: {e}");
        }
    }
}
