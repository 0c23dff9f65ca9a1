//! Scenes for capture: a scene argument parsed, loaded (or generated), hashed and prepared for
//! the rasteriser, with its height map.
//!
//! A scene argument is a `.gltf`, `.glb` or `.obj` path; many tiles (a folder, a glob, a
//! comma-separated list or `@list.txt`, or a ContextCapture/Metashape export folder with its
//! `metadata.xml`: `ref_import::tiled`); or `city` / `city:SEED` for the procedural city
//! generated in memory (deterministic; `city` is seed 0, the default scene).

use ref_dataset_format::manifest::{FrameRecord, SceneRecord, TileRecord};
use ref_import::ImportOptions;
use ref_raster::RasterScene;
use ref_scene::{Bounds, Scene};
use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::stream::{OpenedScene, Scenery, TileMemory, TileStream};
use crate::surface::SurfaceMap;

/// The name of the embedded default scene.
pub const DEFAULT_SCENE: &str = "city";

/// What a tiled scene adds to its record: its frame and its tiles.
pub type TiledParts = (FrameRecord, Vec<TileRecord>);

/// A parsed scene argument.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneSpec {
    /// The procedural city with this seed.
    City {
        /// Its seed.
        seed: u64,
    },
    /// A file.
    File(PathBuf),
    /// Many tiles: a folder, a glob or a list, as given.
    Tiles(String),
    /// An OGC 3D Tiles tileset (`tileset.json`, or a folder holding one).
    Tileset(PathBuf),
}

impl SceneSpec {
    /// Parses `city`, `city:SEED` or a path.
    pub fn parse(arg: &str) -> Result<SceneSpec, CaptureError> {
        if arg == DEFAULT_SCENE {
            return Ok(SceneSpec::City { seed: ref_synth::CityConfig::default().seed });
        }
        if let Some(seed) = arg.strip_prefix("city:") {
            let seed = seed.parse().map_err(|_| {
                CaptureError::invalid(format!("'{arg}'"), "the seed after 'city:' must be an unsigned integer")
            })?;
            return Ok(SceneSpec::City { seed });
        }
        if ref_tiles::is_tileset(Path::new(arg)) {
            return Ok(SceneSpec::Tileset(arg.into()));
        }
        if ref_import::tiled::is_tiled(arg) {
            return Ok(SceneSpec::Tiles(arg.to_owned()));
        }
        Ok(SceneSpec::File(arg.into()))
    }

    /// Whether this is the embedded default scene (whose trajectories are committed).
    pub fn is_default(&self) -> bool {
        *self == SceneSpec::City { seed: ref_synth::CityConfig::default().seed }
    }

    /// Loads (or generates) the scene.
    pub fn load(&self, options: &ImportOptions) -> Result<Scene, CaptureError> {
        Ok(self.load_with_tiles(options)?.0)
    }

    /// Loads (or generates) the scene, with the frame and tiles of a tiled scene.
    pub fn load_with_tiles(&self, options: &ImportOptions) -> Result<(Scene, Option<TiledParts>), CaptureError> {
        match self {
            SceneSpec::City { seed } => {
                let config = ref_synth::CityConfig { seed: *seed, ..ref_synth::CityConfig::default() };
                let scene =
                    ref_synth::generate(&config).map_err(|source| CaptureError::Synth { seed: *seed, source })?;
                Ok((scene, None))
            }
            SceneSpec::File(path) => Ok((ref_import::load(Path::new(path), options)?, None)),
            SceneSpec::Tiles(arg) => {
                let list = ref_import::tiled::discover_with(arg, options.lod, options.up)?;
                let tiled = ref_import::tiled::load_tiles(&list, options)?;
                Ok((tiled.scene, Some((frame_record(tiled.frame), tile_records(&tiled.tiles)))))
            }
            SceneSpec::Tileset(path) => {
                let sel = options.tileset;
                let opts = ref_tiles::TilesOptions {
                    distance_m: sel.distance_m,
                    max_sse_px: sel.max_sse_px,
                    finest: sel.finest,
                    ..ref_tiles::TilesOptions::default()
                };
                let (mut scene, report) = ref_tiles::load_tileset(path, &opts)
                    .map_err(|e| CaptureError::invalid(path.display().to_string(), e.to_string()))?;
                for w in &report.warnings {
                    if !scene.warnings.iter().any(|x| &x.message == w) {
                        let kind = ref_scene::WarningKind::IgnoredFeature;
                        scene.warnings.push(ref_scene::Warning { kind, message: w.clone() });
                    }
                }
                let frame = match &report.origin {
                    Some(o) => FrameRecord {
                        srs: Some("EPSG:4978".into()),
                        srs_origin: o.ecef_m,
                        source_up: "z".into(),
                        srs_from_scene: format!(
                            "ecef = srs_origin + R * (x, -z, y), R the east-north-up axes at lon {:.7}, lat {:.7} \
                             (WGS84, height {:.3} m): scene x east, y up, z south",
                            o.lon_deg, o.lat_deg, o.height_m
                        ),
                    },
                    None => FrameRecord {
                        srs: None,
                        srs_origin: [0.0; 3],
                        source_up: "z".into(),
                        srs_from_scene: "tileset = (x, -z, y): the tileset's own Z-up frame".into(),
                    },
                };
                let tiles = report
                    .tiles
                    .iter()
                    .map(|t| TileRecord {
                        name: t.uri.clone(),
                        files: vec![t.uri.clone()],
                        lod: Some(t.level),
                        triangles: t.triangles as u64,
                    })
                    .collect();
                Ok((scene, Some((frame, tiles))))
            }
        }
    }

    /// How to show it in messages.
    pub fn label(&self) -> String {
        match self {
            SceneSpec::City { seed } => format!("procedural city (seed {seed})"),
            SceneSpec::File(p) => p.display().to_string(),
            SceneSpec::Tiles(arg) => format!("tiles {arg}"),
            SceneSpec::Tileset(p) => format!("3D Tiles {}", p.display()),
        }
    }
}

fn frame_record(f: ref_import::tiled::SceneFrame) -> FrameRecord {
    FrameRecord {
        srs: f.srs,
        srs_origin: f.srs_origin,
        source_up: match f.source_up {
            ref_import::UpAxis::Y => "y".into(),
            ref_import::UpAxis::Z => "z".into(),
        },
        srs_from_scene: f.srs_from_scene,
    }
}

fn tile_records(tiles: &[ref_import::tiled::TileSummary]) -> Vec<TileRecord> {
    tiles
        .iter()
        .map(|t| TileRecord {
            name: t.name.clone(),
            files: t.files.iter().map(|p| p.to_string_lossy().into_owned()).collect(),
            lod: t.lod,
            triangles: t.triangles as u64,
        })
        .collect()
}

/// A scene ready for capture.
#[derive(Debug)]
pub struct PreparedScene {
    /// What was asked for.
    pub spec: SceneSpec,
    /// Source, hash, seed (as the manifest records them).
    pub record: SceneRecord,
    /// For the rasteriser: prepared whole, or a tiled scene streamed tile by tile.
    pub raster: Scenery,
    /// Bounds of the geometry.
    pub bounds: Bounds,
    /// Height map.
    pub surface: SurfaceMap,
    /// The loader's warnings (skipped primitives, rest poses, ...).
    pub warnings: Vec<String>,
}

impl PreparedScene {
    /// The scene a flight under `conditions` sees, when it differs from this one: the
    /// procedural city with its parked cars changed (`conditions.scene_changes`). `None` when
    /// the flight sees this scene; an error when changes are asked of a scene file.
    pub fn changed_for(&self, conditions: &ref_conditions::Conditions) -> Result<Option<Scenery>, CaptureError> {
        let Some(changes) = conditions.scene_changes.parked_cars else { return Ok(None) };
        let SceneSpec::City { seed } = self.spec else {
            return Err(CaptureError::invalid(
                format!("conditions '{}'", conditions.name),
                format!("scene_changes need the procedural city; {} is a scene file", self.spec.label()),
            ));
        };
        let config = ref_synth::CityConfig { seed, car_changes: Some(changes), ..ref_synth::CityConfig::default() };
        let scene = ref_synth::generate(&config).map_err(|source| CaptureError::Synth { seed, source })?;
        Ok(Some(Scenery::Whole(RasterScene::new(&scene)?)))
    }
}

/// The stage of [`PreparedScene::prepare`] that failed, for messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrepareStage {
    /// Loading or generating.
    Load,
    /// The scene has no geometry.
    Empty,
    /// Chunking and mip chains.
    Raster,
    /// The height map.
    Surface,
}

impl PreparedScene {
    /// Loads and prepares `scene_arg` (`city`, `city:SEED` or a path). The error says which
    /// stage failed. A tiled scene is merged (see [`PreparedScene::prepare_with`]).
    pub fn prepare(scene_arg: &str, options: &ImportOptions) -> Result<PreparedScene, (PrepareStage, CaptureError)> {
        PreparedScene::prepare_with(scene_arg, options, TileMemory::All)
    }

    /// [`PreparedScene::prepare`], with a tiled scene (a folder, glob or list of tiles) merged
    /// only when it fits `memory`, and streamed otherwise ([`crate::stream`]: the same
    /// frames, hash and height map, with only the tiles a view may see in memory).
    pub fn prepare_with(
        scene_arg: &str,
        options: &ImportOptions,
        memory: TileMemory,
    ) -> Result<PreparedScene, (PrepareStage, CaptureError)> {
        let spec = SceneSpec::parse(scene_arg).map_err(|e| (PrepareStage::Load, e))?;
        let (scene, tiled) = match &spec {
            SceneSpec::Tiles(arg) => {
                let load = |e| (PrepareStage::Load, e);
                let list =
                    ref_import::tiled::discover_with(arg, options.lod, options.up).map_err(|e| load(e.into()))?;
                let frame = frame_record(ref_import::tiled::frame_of(&list, options.up));
                let opened = TileStream::open(list, options, memory).map_err(load)?;
                let tiles = tile_records(&opened.tiles);
                match opened.scene {
                    OpenedScene::Merged(scene) => (scene, Some((frame, tiles))),
                    OpenedScene::Streamed { stream, hash, bounds, surface, triangles, warnings } => {
                        let record = SceneRecord {
                            source: scene_arg.to_owned(),
                            hash,
                            seed: None,
                            triangles,
                            frame: Some(frame),
                            tiles,
                        };
                        let raster = Scenery::Streamed(stream);
                        return Ok(PreparedScene { spec, record, raster, bounds, surface, warnings });
                    }
                }
            }
            _ => spec.load_with_tiles(options).map_err(|e| (PrepareStage::Load, e))?,
        };
        let mut prepared = PreparedScene::from_scene(spec, scene_arg, scene)?;
        prepared.record.source = scene_arg.to_owned();
        if let Some((frame, tiles)) = tiled {
            prepared.record.frame = Some(frame);
            prepared.record.tiles = tiles;
        }
        Ok(prepared)
    }

    /// Prepares a loaded scene.
    pub fn from_scene(
        spec: SceneSpec,
        source: &str,
        scene: Scene,
    ) -> Result<PreparedScene, (PrepareStage, CaptureError)> {
        let warnings = scene.warnings.iter().map(|w| w.message.clone()).collect();
        let bounds = scene
            .bounds()
            .ok_or_else(|| (PrepareStage::Empty, CaptureError::invalid(spec.label(), "the scene has no geometry")))?;
        let record = SceneRecord {
            source: source.to_owned(),
            hash: ref_dataset_format::hash::scene_hash(&scene),
            seed: match spec {
                SceneSpec::City { seed } => Some(seed),
                SceneSpec::File(_) | SceneSpec::Tiles(_) | SceneSpec::Tileset(_) => None,
            },
            triangles: scene.meshes.iter().map(|m| m.triangles.len() as u64).sum(),
            frame: None,
            tiles: Vec::new(),
        };
        let raster = RasterScene::new(&scene).map_err(|e| (PrepareStage::Raster, e.into()))?;
        drop(scene);
        let surface = SurfaceMap::for_scene(&raster, &bounds).map_err(|e| (PrepareStage::Surface, e))?;
        Ok(PreparedScene { spec, record, raster: Scenery::Whole(raster), bounds, surface, warnings })
    }
}
