//! Trajectory arguments: `brown`, `yellow` or a path to a trajectory file.
//!
//! For the default scene, `brown` and `yellow` are the files in the repository's
//! `trajectories/` folder (embedded in the binary, and kept equal to what `ref-dataset traj
//! plan` writes for the default scene by a test). For any other scene they are planned on
//! the fly with the default planner settings.

use anyhow::{Context as _, bail};
use ref_capture::plan::{Plan, PlanConfig, plan};
use ref_rig::Trajectory;
use std::path::{Path, PathBuf};

use crate::default_scene::SceneSpec;
use crate::prepared::Prepared;

/// `trajectories/brown.json`, embedded.
pub const BROWN_JSON: &str = include_str!("../../../trajectories/brown.json");
/// `trajectories/yellow.json`, embedded.
pub const YELLOW_JSON: &str = include_str!("../../../trajectories/yellow.json");

/// Where a trajectory came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// The repository's file for the default scene.
    Builtin,
    /// Planned for this scene now.
    Planned,
    /// A file.
    File(PathBuf),
}

fn is_name(arg: &str) -> bool {
    !arg.contains(['/', '\\']) && !arg.ends_with(".json") && !arg.ends_with(".toml")
}

/// The built-in trajectories of the default scene.
pub fn builtin() -> anyhow::Result<(Trajectory, Trajectory)> {
    let parse = |text: &str, name: &str| -> anyhow::Result<Trajectory> {
        let t: Trajectory = serde_json::from_str(text).with_context(|| format!("built-in trajectories/{name}.json"))?;
        t.validate()?;
        Ok(t)
    };
    Ok((parse(BROWN_JSON, "brown")?, parse(YELLOW_JSON, "yellow")?))
}

/// Brown and yellow for the scene: built in for the default scene, else planned.
pub fn default_pair(scene: &Prepared) -> anyhow::Result<((Trajectory, Trajectory), Source)> {
    if scene.spec == (SceneSpec::City { seed: ref_synth::CityConfig::default().seed }) {
        return Ok((builtin()?, Source::Builtin));
    }
    let Plan { reference, query, .. } = plan(&scene.surface, &PlanConfig::default())
        .with_context(|| format!("planning trajectories over {}", scene.spec.label()))?;
    Ok(((reference, query), Source::Planned))
}

/// Resolves a `--traj` argument.
pub fn resolve(arg: &str, scene: &Prepared) -> anyhow::Result<(Trajectory, Source)> {
    if is_name(arg) {
        let ((brown, yellow), source) = default_pair(scene)?;
        return match arg {
            "brown" => Ok((brown, source)),
            "yellow" => Ok((yellow, source)),
            _ => bail!("--traj '{arg}': unknown trajectory; give brown, yellow or the path of a trajectory file"),
        };
    }
    let path = Path::new(arg);
    Ok((Trajectory::load(path)?, Source::File(path.to_owned())))
}

/// The reference trajectory of a query (`index_from`): a file of that name next to the
/// query's file, else the scene's built-in or planned trajectory of that name.
pub fn resolve_reference(query: &Trajectory, source: &Source, scene: &Prepared) -> anyhow::Result<Option<Trajectory>> {
    let Some(name) = &query.index_from else { return Ok(None) };
    if let Source::File(path) = source {
        let sibling = path.parent().unwrap_or(Path::new(".")).join(format!("{name}.json"));
        if sibling.exists() {
            return Ok(Some(Trajectory::load(&sibling)?));
        }
    }
    let (t, _) = resolve(name, scene)
        .with_context(|| format!("trajectory '{}' is indexed by '{name}', which cannot be found", query.name))?;
    if &t.name != name {
        bail!("trajectory '{}' is indexed by '{name}', but that trajectory is named '{}'", query.name, t.name);
    }
    Ok(Some(t))
}
