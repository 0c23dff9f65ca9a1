//! Trajectory arguments: `brown`, `yellow` or a path to a trajectory file, resolved for a
//! prepared scene.
//!
//! For the default scene, `brown` and `yellow` are the files in the repository's
//! `trajectories/` folder (embedded in the binary, and kept equal to what `ref-dataset traj
//! plan` writes for the default scene by a test). For any other scene they are planned with
//! the default planner settings, once per [`Flights`].

use ref_rig::Trajectory;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::CaptureError;
use crate::plan::{Plan, PlanConfig, plan};
use crate::scene::PreparedScene;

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

/// Whether a `--traj` argument is a name (not a path).
fn is_name(arg: &str) -> bool {
    !arg.contains(['/', '\\']) && !arg.ends_with(".json") && !arg.ends_with(".toml")
}

/// The built-in trajectories of the default scene.
pub fn builtin() -> Result<(Trajectory, Trajectory), CaptureError> {
    let parse = |text: &str, name: &str| -> Result<Trajectory, CaptureError> {
        let t: Trajectory = serde_json::from_str(text)
            .map_err(|e| CaptureError::invalid(format!("built-in trajectories/{name}.json"), e.to_string()))?;
        t.validate()?;
        Ok(t)
    };
    Ok((parse(BROWN_JSON, "brown")?, parse(YELLOW_JSON, "yellow")?))
}

/// Resolves trajectory arguments for one scene; the default pair is planned at most once.
#[derive(Debug)]
pub struct Flights<'a> {
    scene: &'a PreparedScene,
    default_pair: OnceLock<((Trajectory, Trajectory), Source)>,
}

impl<'a> Flights<'a> {
    /// Resolution over `scene`.
    pub fn new(scene: &'a PreparedScene) -> Flights<'a> {
        Flights { scene, default_pair: OnceLock::new() }
    }

    /// Brown and yellow for the scene: built in for the default scene, else planned.
    pub fn default_pair(&self) -> Result<&((Trajectory, Trajectory), Source), CaptureError> {
        if let Some(pair) = self.default_pair.get() {
            return Ok(pair);
        }
        let pair = if self.scene.spec.is_default() {
            (builtin()?, Source::Builtin)
        } else {
            let Plan { reference, query, .. } = plan(&self.scene.surface, &PlanConfig::default()).map_err(|e| {
                CaptureError::invalid(format!("planning trajectories over {}", self.scene.spec.label()), e.to_string())
            })?;
            ((reference, query), Source::Planned)
        };
        Ok(self.default_pair.get_or_init(|| pair))
    }

    /// Resolves a `--traj` argument.
    pub fn resolve(&self, arg: &str) -> Result<(Trajectory, Source), CaptureError> {
        if is_name(arg) {
            let ((brown, yellow), source) = self.default_pair()?;
            return match arg {
                "brown" => Ok((brown.clone(), source.clone())),
                "yellow" => Ok((yellow.clone(), source.clone())),
                _ => Err(CaptureError::invalid(
                    format!("--traj '{arg}'"),
                    "unknown trajectory; give brown, yellow or the path of a trajectory file",
                )),
            };
        }
        let path = Path::new(arg);
        Ok((Trajectory::load(path)?, Source::File(path.to_owned())))
    }

    /// The reference trajectory of a query (`index_from`): a file of that name next to the
    /// query's file, else the scene's built-in or planned trajectory of that name.
    pub fn reference_of(&self, query: &Trajectory, source: &Source) -> Result<Option<Trajectory>, CaptureError> {
        let Some(name) = &query.index_from else { return Ok(None) };
        if let Source::File(path) = source {
            let sibling = path.parent().unwrap_or(Path::new(".")).join(format!("{name}.json"));
            if sibling.exists() {
                return Ok(Some(Trajectory::load(&sibling)?));
            }
        }
        let (t, _) = self.resolve(name).map_err(|e| {
            CaptureError::invalid(
                format!("trajectory '{}' is indexed by '{name}', which cannot be found", query.name),
                e.to_string(),
            )
        })?;
        if &t.name != name {
            return Err(CaptureError::invalid(
                format!("trajectory '{}' is indexed by '{name}'", query.name),
                format!("but that trajectory is named '{}'", t.name),
            ));
        }
        Ok(Some(t))
    }
}
