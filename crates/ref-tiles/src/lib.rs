//! OGC 3D Tiles 1.0 and 1.1 read into a [`ref_scene::Scene`]: a `tileset.json` with its tile
//! tree, the tiles selected for a camera at a distance, their contents decoded and placed in
//! one frame, and a [`TilesReport`] of what was taken.
//!
//! ```no_run
//! let options = ref_tiles::TilesOptions { distance_m: 120.0, ..Default::default() };
//! let (scene, report) = ref_tiles::load_tileset(std::path::Path::new("city/tileset.json"), &options)?;
//! println!("{} tiles, {} triangles, origin {:?}", report.tiles.len(), scene.triangle_count(), report.origin);
//! # Ok::<(), ref_tiles::TilesError>(())
//! ```
//!
//! # Stages
//! `files` (URIs inside the tileset's folder, bounded reads) -> `tileset` (JSON, version) ->
//! `select` (screen-space error over explicit tiles, external tilesets and implicit
//! `subtree`s; the tile cap) -> `content` (b3dm, i3dm, cmpt, glb/glTF through `ref_import`;
//! pnts and unknown formats skipped with a warning) -> placement in the output frame (here).
//!
//! # What is read
//! - Tiles: `boundingVolume` (`box`, `region`, `sphere`), `geometricError`, `refine`
//!   (`REPLACE`/`ADD`, inherited), `transform` (column-major, `world_from_tile = parent *
//!   transform`), `content` and 1.1's `contents`, `children`, 1.1's `implicitTiling`
//!   (quadtree and octree, `.subtree` files binary or JSON, availability bitstreams or
//!   constants, templates `{level}`, `{x}`, `{y}`, `{z}`). A content URI ending in `.json` is
//!   an external tileset, entered as the tile's child. `viewerRequestVolume` is ignored (there
//!   is no viewer), as are metadata, batch tables and styling.
//! - glTF content is Y-up and tiles are Z-up: a model is placed by
//!   `world_from_tile * T(RTC_CENTER) * Z_UP_FROM_Y_UP` (b3dm; glTF's `CESIUM_RTC` likewise),
//!   `world_from_tile * T(RTC + position) * R * S * Z_UP_FROM_Y_UP` per i3dm instance (see
//!   `content::i3dm`), `world_from_tile * Z_UP_FROM_Y_UP` for glb/glTF content.
//!
//! # The output frame (the one stated for the product in `ref_scene`: right-handed, +Y up,
//! metres)
//! Positions go `p_out = output_from_tileset * world_from_tile * tile_from_gltf * p_gltf`, all
//! in f64, and become f32 at the end. `output_from_tileset` ([`TilesReport::output_from_tileset`])
//! is `Y_UP_FROM_Z_UP * local_from_tileset`:
//! - `Y_UP_FROM_Z_UP` is `(x, y, z) -> (x, z, -y)`, exactly what `ref_import`'s OBJ loader does
//!   with `UpAxis::Z`; so a glb tile with no transform comes out exactly as `ref_import::load`
//!   reads the same glb (the two rotations cancel).
//! - `local_from_tileset` is the identity for a local tileset; for a georeferenced (ECEF)
//!   one ([`FrameMode`]) it subtracts the root volume's centre and rotates into east-north-up
//!   there (for a `region` root: the middle of its footprint at its minimum height). Then
//!   x = east, y = up, z = south, and [`TilesReport::origin`] gives that point in ECEF and
//!   WGS84 so poses can be turned back: `p_ecef = output_from_tileset^-1 * p_out`.
//!
//! f32 vertex precision: models whose own coordinates are large (glTF node translations in
//! ECEF, no RTC centre) lose precision in the importer's f32 before they reach this crate; a
//! warning says so when a model's coordinates exceed 100 km.
//!
//! # Safety
//! Every file is read through one gate: regular files only, at most
//! [`TilesOptions::max_json_bytes`] / [`TilesOptions::max_content_bytes`], URIs relative and
//! inside the top tileset's folder (no absolute paths, no `..` above it, no links out of it,
//! `http(s)` refused with "remote content not supported"), external tileset cycles detected
//! and reported with the chain, every header length and binary reference bounds-checked.

mod content;
mod error;
mod files;
mod geo;
mod options;
mod select;
mod subtree;
mod tileset;
mod volume;

pub use content::ContentKind;
pub use error::TilesError;
pub use geo::{ecef_from_enu, ecef_from_geodetic, geodetic_from_ecef};
pub use options::{FrameMode, TilesOptions};
pub use tileset::Refine;
pub use volume::Aabb;

use glam::{DMat3, DMat4, DVec3, Vec3};
use ref_scene::{Scene, Warning, WarningKind};
use std::path::{Path, PathBuf};

/// 3D Tiles' Z-up frame to the product's Y-up frame: `(x, y, z) -> (x, z, -y)`.
pub const Y_UP_FROM_Z_UP: DMat4 = DMat4::from_cols_array(&[
    1.0, 0.0, 0.0, 0.0, //
    0.0, 0.0, -1.0, 0.0, //
    0.0, 1.0, 0.0, 0.0, //
    0.0, 0.0, 0.0, 1.0,
]);

/// Coordinates of an implicit tile within its implicit tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ImplicitCoord {
    /// Level below the implicit root.
    pub level: u32,
    /// Column.
    pub x: u64,
    /// Row.
    pub y: u64,
    /// Layer (octrees; 0 for quadtrees).
    pub z: u64,
}

/// Which frame the scene is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputFrame {
    /// The tileset's own frame turned Y-up.
    Tileset,
    /// Local east-north-up at [`TilesReport::origin`], turned Y-up (x east, y up, z south).
    Enu,
}

/// Where the local frame's origin is on the Earth.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GeoOrigin {
    /// ECEF position in metres.
    pub ecef_m: [f64; 3],
    /// WGS84 longitude in degrees.
    pub lon_deg: f64,
    /// WGS84 latitude in degrees.
    pub lat_deg: f64,
    /// Height above the WGS84 ellipsoid in metres.
    pub height_m: f64,
}

/// One selected tile content.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TileReport {
    /// The content file, relative to the top tileset's folder (`/` separators).
    pub uri: String,
    /// Depth in the whole tile tree (the root is 0; external tilesets and implicit levels
    /// count).
    pub level: u32,
    /// The tile's geometric error in metres.
    pub geometric_error_m: f64,
    /// The screen-space error it has at [`TilesOptions::distance_m`], pixels.
    pub sse_px: f64,
    /// `box`, `region` or `sphere`.
    pub volume: &'static str,
    /// The bounding volume's axis-aligned bounds in the output frame.
    pub bounds: Aabb,
    /// What the content was.
    pub content: ContentKind,
    /// Placed model copies (i3dm instances; 1 for b3dm and glTF; 0 when skipped).
    pub instances: usize,
    /// Triangles this content added (instances included).
    pub triangles: usize,
    /// Its meshes are `scene.meshes[first_mesh .. first_mesh + meshes]`.
    pub first_mesh: u32,
    /// How many meshes it added.
    pub meshes: u32,
    /// Implicit tile coordinates, for implicit tiles.
    pub implicit: Option<ImplicitCoord>,
    /// What was noticed while loading it (also in [`TilesReport::warnings`] and the scene).
    pub warnings: Vec<String>,
}

/// What [`load_tileset`] selected and loaded.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TilesReport {
    /// The top tileset (canonical path).
    pub tileset: PathBuf,
    /// Its `asset.version`.
    pub version: String,
    /// The options it was loaded with (selection and limits), for manifests.
    pub options: TilesOptions,
    /// The output frame.
    pub frame: OutputFrame,
    /// The local frame's origin, for [`OutputFrame::Enu`].
    pub origin: Option<GeoOrigin>,
    /// `output_from_tileset`, column-major: `p_out = M * p_tileset` (see the crate docs).
    pub output_from_tileset: [f64; 16],
    /// The root bounding volume's bounds in the output frame.
    pub root_bounds: Aabb,
    /// Selected contents, in traversal order.
    pub tiles: Vec<TileReport>,
    /// Tiles visited while selecting.
    pub tiles_visited: usize,
    /// External tilesets read.
    pub external_tilesets: usize,
    /// Subtree files read.
    pub subtrees: usize,
    /// Triangles in the scene.
    pub triangles: usize,
    /// Everything noticed (skipped point clouds, ignored shaders, importer warnings, ...).
    pub warnings: Vec<String>,
}

/// A folder stands for the `tileset.json` in it.
fn tileset_file(path: &Path) -> PathBuf {
    if path.is_dir() { path.join("tileset.json") } else { path.to_owned() }
}

/// Whether `path` is a 3D Tiles tileset: a `.json` file (of at most 64 MiB) whose JSON has
/// `asset` and `root`, or a folder with such a `tileset.json`.
pub fn is_tileset(path: &Path) -> bool {
    let path = &tileset_file(path);
    let is_json = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if !is_json {
        return false;
    }
    let Ok(bytes) = files::read_bounded(path, TilesOptions::default().max_json_bytes, "tileset JSON") else {
        return false;
    };
    serde_json::from_slice::<serde_json::Value>(&bytes)
        .is_ok_and(|v| v.get("asset").is_some_and(|a| a.is_object()) && v.get("root").is_some_and(|r| r.is_object()))
}

/// Reads the tileset at `path` (a tileset JSON file, or a folder with a `tileset.json`),
/// selects tiles as `options` say, and returns the scene in the output frame (see the crate
/// docs) with a report.
pub fn load_tileset(path: &Path, options: &TilesOptions) -> Result<(Scene, TilesReport), TilesError> {
    options.validate()?;
    let (files, top) = files::Files::new(&tileset_file(path))?;
    let selection = select::select(&files, &top, options)?;
    if selection.selected.is_empty() {
        return Err(TilesError::NothingSelected { path: top, visited: selection.visited });
    }

    let root_center = selection.root_volume.center_in_world(&selection.root_world_from_tile);
    let georeferenced = match options.frame {
        FrameMode::Auto => {
            matches!(selection.root_volume, volume::Volume::Region { .. }) || geo::looks_like_ecef(root_center)
        }
        FrameMode::Enu => true,
        FrameMode::Tileset => false,
    };
    let (frame, origin, local_from_tileset) = if georeferenced {
        let (lon, lat, h) = geo::geodetic_from_ecef(root_center);
        let origin = GeoOrigin {
            ecef_m: root_center.to_array(),
            lon_deg: lon.to_degrees(),
            lat_deg: lat.to_degrees(),
            height_m: h,
        };
        (OutputFrame::Enu, Some(origin), geo::ecef_from_enu(root_center).inverse())
    } else {
        (OutputFrame::Tileset, None, DMat4::IDENTITY)
    };
    let output_from_tileset = Y_UP_FROM_Z_UP * local_from_tileset;

    let mut scene = Scene::default();
    let mut report = TilesReport {
        tileset: top.clone(),
        version: selection.version.clone(),
        options: options.clone(),
        frame,
        origin,
        output_from_tileset: output_from_tileset.to_cols_array(),
        root_bounds: selection.root_volume.aabb(&output_from_tileset, &selection.root_world_from_tile),
        tiles: Vec::with_capacity(selection.selected.len()),
        tiles_visited: selection.visited,
        external_tilesets: selection.external_tilesets,
        subtrees: selection.subtrees,
        triangles: 0,
        warnings: selection.warnings.clone(),
    };
    for w in &selection.warnings {
        scene.warnings.push(Warning { kind: WarningKind::IgnoredFeature, message: w.clone() });
    }
    for sel in &selection.selected {
        let loaded = content::load(&files, sel, options)?;
        let uri = files.relative(&sel.file);
        let first_mesh = scene.meshes.len();
        let triangles_before = scene.triangle_count();
        let mut warnings = loaded.warnings.clone();
        let out_from_tile = output_from_tileset * sel.world_from_tile;
        for part in loaded.parts {
            place(&mut scene, part, &out_from_tile, &uri, options, &sel.file, &mut warnings)?;
        }
        for w in &warnings {
            let kind = if loaded.skipped_points && w.contains("point cloud") {
                WarningKind::SkippedPrimitive
            } else {
                WarningKind::IgnoredFeature
            };
            scene.warnings.push(Warning { kind, message: w.clone() });
        }
        report.warnings.extend(warnings.iter().cloned());
        report.tiles.push(TileReport {
            uri,
            level: sel.level,
            geometric_error_m: sel.geometric_error,
            sse_px: options.sse_px(sel.geometric_error),
            volume: sel.volume.kind(),
            bounds: sel.volume.aabb(&output_from_tileset, &sel.world_from_tile),
            content: loaded.kind,
            instances: loaded.instances,
            triangles: scene.triangle_count() - triangles_before,
            first_mesh: u32::try_from(first_mesh).unwrap_or(u32::MAX),
            meshes: u32::try_from(scene.meshes.len() - first_mesh).unwrap_or(u32::MAX),
            implicit: sel.implicit,
            warnings,
        });
    }
    report.triangles = scene.triangle_count();
    scene.validate_import().map_err(|source| TilesError::Scene { path: top.clone(), source })?;
    Ok((scene, report))
}

/// Moves one model into `scene`, one copy per placement, transformed to the output frame.
fn place(
    scene: &mut Scene,
    part: content::Part,
    out_from_tile: &DMat4,
    uri: &str,
    options: &TilesOptions,
    file: &Path,
    warnings: &mut Vec<String>,
) -> Result<(), TilesError> {
    let content::Part { scene: mut model, tile_from_gltf } = part;
    let copies = tile_from_gltf.len();
    let added = model.triangle_count().saturating_mul(copies);
    if scene.triangle_count().saturating_add(added) > options.max_triangles {
        return Err(TilesError::TooManyTriangles { path: file.to_owned(), cap: options.max_triangles });
    }
    if let Some(b) = model.bounds() {
        let reach = b.min.abs().max(b.max.abs()).max_element();
        if reach > 1.0e5 {
            let ulp = f64::from(reach) * f64::from(f32::EPSILON);
            warnings.push(format!(
                "{uri}: the glTF's own coordinates reach {reach:.0} m, where f32 positions are precise to about {ulp:.2} m (an RTC centre or tile transform would keep them small)"
            ));
        }
    }
    for w in &model.warnings {
        warnings.push(format!("{uri}: {}", w.message));
    }
    // The model's meshes are replaced by their placed copies; Scene::append then renumbers
    // materials, textures and images once for all copies. Its warnings went to `warnings`.
    model.warnings.clear();
    let meshes = std::mem::take(&mut model.meshes);
    for (copy, tile_from_gltf) in tile_from_gltf.iter().enumerate() {
        let m = *out_from_tile * *tile_from_gltf;
        let linear = DMat3::from_mat4(m);
        let normal_matrix = linear.inverse().transpose();
        let mirrored = linear.determinant() < 0.0;
        for mesh in &meshes {
            let mut out = mesh.clone();
            out.name =
                if copies > 1 { format!("{uri}#{copy}: {}", mesh.name) } else { format!("{uri}: {}", mesh.name) };
            for p in &mut out.positions {
                *p = m.transform_point3(p.as_dvec3()).as_vec3();
            }
            if let Some(normals) = &mut out.normals {
                for n in normals {
                    let t = (normal_matrix * n.as_dvec3()).normalize_or_zero();
                    *n = if t == DVec3::ZERO { Vec3::Y } else { t.as_vec3() };
                }
            }
            if mirrored {
                for t in &mut out.triangles {
                    t.swap(1, 2);
                }
            }
            model.meshes.push(out);
        }
    }
    scene.append(model);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_axis_conventions_cancel() {
        let m = Y_UP_FROM_Z_UP * content::Z_UP_FROM_Y_UP;
        assert!(m.abs_diff_eq(DMat4::IDENTITY, 0.0));
        // Z-up (x, y, z) -> Y-up (x, z, -y), as ref_import's UpAxis::Z.
        assert_eq!(Y_UP_FROM_Z_UP.transform_point3(DVec3::new(1.0, 2.0, 3.0)), DVec3::new(1.0, 3.0, -2.0));
    }
}
