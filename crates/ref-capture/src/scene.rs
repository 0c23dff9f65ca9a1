//! Scenes for capture: a scene argument parsed, loaded (or generated), hashed and prepared for
//! the rasteriser, with its height map.
//!
//! A scene argument is a `.gltf`, `.glb` or `.obj` path, or `city` / `city:SEED` for the
//! procedural city generated in memory (deterministic; `city` is seed 0, the default scene).

use ref_dataset_format::manifest::SceneRecord;
use ref_import::ImportOptions;
use ref_raster::RasterScene;
use ref_scene::{Bounds, Scene};
use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::surface::SurfaceMap;

/// The name of the embedded default scene.
pub const DEFAULT_SCENE: &str = "city";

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
        Ok(SceneSpec::File(arg.into()))
    }

    /// Whether this is the embedded default scene (whose trajectories are committed).
    pub fn is_default(&self) -> bool {
        *self == SceneSpec::City { seed: ref_synth::CityConfig::default().seed }
    }

    /// Loads (or generates) the scene.
    pub fn load(&self, options: &ImportOptions) -> Result<Scene, CaptureError> {
        match self {
            SceneSpec::City { seed } => {
                let config = ref_synth::CityConfig { seed: *seed, ..ref_synth::CityConfig::default() };
                ref_synth::generate(&config).map_err(|source| CaptureError::Synth { seed: *seed, source })
            }
            SceneSpec::File(path) => Ok(ref_import::load(Path::new(path), options)?),
        }
    }

    /// How to show it in messages.
    pub fn label(&self) -> String {
        match self {
            SceneSpec::City { seed } => format!("procedural city (seed {seed})"),
            SceneSpec::File(p) => p.display().to_string(),
        }
    }
}

/// A scene ready for capture.
#[derive(Debug)]
pub struct PreparedScene {
    /// What was asked for.
    pub spec: SceneSpec,
    /// Source, hash, seed (as the manifest records them).
    pub record: SceneRecord,
    /// For the rasteriser.
    pub raster: RasterScene,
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
    pub fn changed_for(&self, conditions: &ref_conditions::Conditions) -> Result<Option<RasterScene>, CaptureError> {
        let Some(changes) = conditions.scene_changes.parked_cars else { return Ok(None) };
        let SceneSpec::City { seed } = self.spec else {
            return Err(CaptureError::invalid(
                format!("conditions '{}'", conditions.name),
                format!("scene_changes need the procedural city; {} is a scene file", self.spec.label()),
            ));
        };
        let config = ref_synth::CityConfig { seed, car_changes: Some(changes), ..ref_synth::CityConfig::default() };
        let scene = ref_synth::generate(&config).map_err(|source| CaptureError::Synth { seed, source })?;
        Ok(Some(RasterScene::new(&scene)?))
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
    /// stage failed.
    pub fn prepare(scene_arg: &str, options: &ImportOptions) -> Result<PreparedScene, (PrepareStage, CaptureError)> {
        let spec = SceneSpec::parse(scene_arg).map_err(|e| (PrepareStage::Load, e))?;
        let scene = spec.load(options).map_err(|e| (PrepareStage::Load, e))?;
        let mut prepared = PreparedScene::from_scene(spec, scene_arg, scene)?;
        prepared.record.source = scene_arg.to_owned();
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
                SceneSpec::File(_) => None,
            },
            triangles: scene.meshes.iter().map(|m| m.triangles.len() as u64).sum(),
        };
        let raster = RasterScene::new(&scene).map_err(|e| (PrepareStage::Raster, e.into()))?;
        drop(scene);
        let surface = SurfaceMap::for_scene(&raster, &bounds).map_err(|e| (PrepareStage::Surface, e))?;
        Ok(PreparedScene { spec, record, raster, bounds, surface, warnings })
    }
}
