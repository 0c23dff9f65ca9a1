//! A scene ready for capture: loaded, hashed, prepared for the rasteriser, with its height map.

use anyhow::Context as _;
use ref_capture::manifest::SceneRecord;
use ref_capture::surface::SurfaceMap;
use ref_import::ImportOptions;
use ref_raster::RasterScene;
use ref_scene::Bounds;

use crate::default_scene::SceneSpec;

/// Cell size of the height map, metres.
pub const SURFACE_CELL_M: f64 = 1.0;
/// Radius of the ground filter, metres (wider than the widest roof).
pub const GROUND_RADIUS_M: f64 = 30.0;

/// The prepared scene.
#[derive(Debug)]
pub struct Prepared {
    /// What was asked for.
    pub spec: SceneSpec,
    /// Source, hash, seed.
    pub record: SceneRecord,
    /// For the rasteriser.
    pub raster: RasterScene,
    /// Bounds of the geometry.
    pub bounds: Bounds,
    /// Height map.
    pub surface: SurfaceMap,
}

/// Loads and prepares `scene_arg` (`city`, `city:SEED` or a path).
pub fn prepare(scene_arg: &str, options: &ImportOptions) -> anyhow::Result<Prepared> {
    let spec = SceneSpec::parse(scene_arg)?;
    let scene = spec.load(options).with_context(|| format!("loading {}", spec.label()))?;
    for w in &scene.warnings {
        eprintln!("warning: {}: {}", spec.label(), w.message);
    }
    let bounds = scene.bounds().with_context(|| format!("{}: the scene has no geometry", spec.label()))?;
    let record = SceneRecord {
        source: scene_arg.to_owned(),
        hash: ref_capture::hash::scene_hash(&scene),
        seed: match spec {
            SceneSpec::City { seed } => Some(seed),
            SceneSpec::File(_) => None,
        },
        triangles: scene.meshes.iter().map(|m| m.triangles.len() as u64).sum(),
    };
    let raster = RasterScene::new(&scene).with_context(|| format!("preparing {}", spec.label()))?;
    drop(scene);
    let surface = SurfaceMap::new(&raster, &bounds, SURFACE_CELL_M, GROUND_RADIUS_M)
        .with_context(|| format!("height map of {}", spec.label()))?;
    Ok(Prepared { spec, record, raster, bounds, surface })
}
