//! Where every file of a dataset lives, relative to the dataset root (`/`-separated).

use crate::depth::DepthFormat;

/// `<traj>/<camera>/<image_index:05>.png`: a colour image.
pub fn image_path(traj: &str, camera: &str, image_index: u32) -> String {
    format!("{traj}/{camera}/{image_index:05}.png")
}

/// `<traj>/depth/<camera>/<image_index:05><suffix>`: a depth image (`None` without depth).
pub fn depth_path(traj: &str, camera: &str, image_index: u32, format: DepthFormat) -> Option<String> {
    format.suffix().map(|s| format!("{traj}/depth/{camera}/{image_index:05}{s}"))
}

/// `<traj>/trajectory.json`: the trajectory as resolved.
pub fn trajectory_json(traj: &str) -> String {
    format!("{traj}/trajectory.json")
}

/// `<traj>/rig.json`: the rig as resolved.
pub fn rig_json(traj: &str) -> String {
    format!("{traj}/rig.json")
}

/// `<traj>/intrinsics.json`.
pub fn intrinsics_json(traj: &str) -> String {
    format!("{traj}/intrinsics.json")
}

/// `<traj>/conditions.json`: the flight's conditions, a file `render --conditions` takes.
pub fn conditions_json(traj: &str) -> String {
    format!("{traj}/conditions.json")
}

/// `<traj>/poses.csv`.
pub fn poses_csv(traj: &str) -> String {
    format!("{traj}/poses.csv")
}

/// `<query>/ground_truth.json`.
pub fn ground_truth_json(query: &str) -> String {
    format!("{query}/ground_truth.json")
}

/// Whether a relative path is a depth file.
pub fn is_depth(rel: &str) -> bool {
    rel.contains("/depth/")
}

/// The `format` of a dataset's copy of its trajectory (`<traj>/trajectory.json`).
pub const TRAJECTORY_FORMAT: &str = "ref-dataset.trajectory/1";

/// The `format` of a flight's conditions (`<traj>/conditions.json`).
pub const CONDITIONS_FORMAT: &str = ref_conditions::FORMAT;

/// The `format` of a dataset's copy of its rig (`<traj>/rig.json`).
pub const RIG_FORMAT: &str = "ref-dataset.rig/1";
