//! Scene arguments: a file path, or the embedded procedural city.
//!
//! `--scene` accepts a `.gltf`, `.glb` or `.obj` path, or `city` / `city:SEED` for the
//! procedural city generated in memory (deterministic; `city` is seed 0, the default scene).

use anyhow::Context as _;
use ref_import::ImportOptions;
use ref_scene::Scene;
use std::path::Path;

/// The name of the embedded default scene.
pub const DEFAULT_SCENE: &str = "city";

/// A parsed scene argument.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneSpec {
    /// The procedural city with this seed.
    City { seed: u64 },
    /// A file.
    File(std::path::PathBuf),
}

impl SceneSpec {
    /// Parses `city`, `city:SEED` or a path.
    pub fn parse(arg: &str) -> anyhow::Result<SceneSpec> {
        if arg == DEFAULT_SCENE {
            return Ok(SceneSpec::City { seed: ref_synth::CityConfig::default().seed });
        }
        if let Some(seed) = arg.strip_prefix("city:") {
            let seed =
                seed.parse().with_context(|| format!("'{arg}': the seed after 'city:' must be an unsigned integer"))?;
            return Ok(SceneSpec::City { seed });
        }
        Ok(SceneSpec::File(arg.into()))
    }

    /// Loads (or generates) the scene.
    pub fn load(&self, options: &ImportOptions) -> anyhow::Result<Scene> {
        match self {
            SceneSpec::City { seed } => {
                let config = ref_synth::CityConfig { seed: *seed, ..ref_synth::CityConfig::default() };
                ref_synth::generate(&config).with_context(|| format!("generating the procedural city (seed {seed})"))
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
