//! Drone camera rigs and trajectories, as files and as poses.
//!
//! A [`Rig`] is a set of cameras fixed to the drone body, each yawed, pitched and rolled
//! relative to a nadir (straight-down) camera; a [`Trajectory`] is a polyline over the scene
//! with an altitude rule, a spacing rule and a heading rule. [`Trajectory::sample`] gives the
//! drone poses along it and [`Rig::cameras`] the cameras of one pose, as
//! [`ref_raster::Camera`]s ready to render.
//!
//! # Frames and units
//! - World: the scene frame, right-handed, +Y up, metres. Trajectory waypoints are given as
//!   `[x, z]` in metres (the ground plane).
//! - Drone body: origin at the drone, +X forward (the heading), +Y up, +Z to the right; the
//!   heading is the yaw of body +X about world +Y, counter-clockwise seen from above, from
//!   world +X: heading 0 flies towards +X, 90 degrees towards -Z.
//! - Camera: OpenCV (x right, y down, z forward along the optical axis). A rig camera with
//!   yaw, pitch and roll 0 looks straight down with image "up" (-y) pointing forward (body
//!   +X), so the image's top edge faces the direction of flight. Its yaw turns it about the
//!   body's vertical axis, counter-clockwise seen from above (the paper's yaw offsets); pitch
//!   tilts the optical axis forward (positive) from nadir; roll turns the image about the
//!   optical axis. `world_from_camera = world_from_body * body_from_camera`.
//! - Angles in files are degrees (`yaw_deg`), distances metres (`altitude_m`).

mod rig;
mod trajectory;

pub use rig::{CameraModel, MAX_CAMERAS, PAPER_YAWS_DEG, Rig, RigCamera, body_from_camera};
pub use trajectory::{
    Altitude, DronePose, HeadingRule, MAX_COORDINATE_M, MAX_POSES, MAX_WAYPOINTS, Spacing, Trajectory,
};

/// Errors of rig and trajectory files.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// What happened.
        source: std::io::Error,
    },
    /// A file is not valid JSON of the expected shape.
    #[error("{path}: {problem}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// The parser's message (with line and column).
        problem: String,
    },
    /// A value is out of range.
    #[error("{what}: {problem}")]
    Invalid {
        /// The element (file, camera or field).
        what: String,
        /// What is wrong.
        problem: String,
    },
}

/// Why `name` cannot be one folder name inside a dataset, or `None` when it can: 1 to 128
/// characters of `A-Z a-z 0-9 . _ -`, not starting with a dot (so never `.`, `..` or a
/// hidden temporary name), and none of `reserved`. Trajectory and camera names become folders,
/// so this keeps every file a dataset writes inside its folder.
pub fn unsafe_name(name: &str, reserved: &[&str]) -> Option<String> {
    if name.is_empty() || name.len() > 128 {
        return Some(format!("'{name}' must be 1 to 128 characters long"));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))) {
        return Some(format!("'{name}' contains {c:?}: use only letters, digits, '.', '_' and '-'"));
    }
    if name.starts_with('.') {
        return Some(format!("'{name}' must not start with '.'"));
    }
    if reserved.contains(&name) {
        return Some(format!("'{name}' is reserved (the dataset layout uses it)"));
    }
    None
}

/// Reads a JSON file, or TOML when the name ends in `.toml`, into `T` (unknown fields
/// rejected by `T`'s serde attributes).
pub(crate) fn read_file<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, RigError> {
    let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES)
        .map_err(|source| RigError::Io { path: path.to_owned(), source })?;
    let is_toml = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let parsed = if is_toml {
        toml::from_str(&text).map_err(|e: toml::de::Error| ref_files::located(&text, e.span(), e.message()))
    } else {
        serde_json::from_str(&text).map_err(|e| e.to_string())
    };
    // A copy written into a dataset carries the dataset format's `format` tag
    // (`ref-dataset.trajectory/1`, `ref-dataset.rig/1`): read it without the tag.
    let parsed = match parsed {
        Err(e) if !is_toml && e.contains("unknown field `format`") => {
            untagged_json(&text).map_err(|inner| inner.unwrap_or(e))
        }
        other => other,
    };
    parsed.map_err(|problem| RigError::Parse { path: path.to_owned(), problem })
}

/// Reads a JSON or TOML file and validates it; validation errors are prefixed with the path.
pub(crate) fn load_validated<T: serde::de::DeserializeOwned>(
    path: &std::path::Path,
    validate: impl Fn(&T) -> Result<(), RigError>,
) -> Result<T, RigError> {
    let value: T = read_file(path)?;
    validate(&value).map_err(|e| match e {
        RigError::Invalid { what, problem } => {
            RigError::Invalid { what: format!("{}: {what}", path.display()), problem }
        }
        other => other,
    })?;
    Ok(value)
}

/// Parses JSON whose top-level object has a `format` tag of the dataset format, without it.
/// `Err(None)` when the tag is absent (the caller's error stands).
fn untagged_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, Option<String>> {
    let mut value: serde_json::Value = serde_json::from_str(text).map_err(|e| Some(e.to_string()))?;
    let format = value.as_object_mut().and_then(|o| o.remove("format")).ok_or(None)?;
    match format.as_str() {
        Some(f) if f.starts_with("ref-dataset.") => serde_json::from_value(value).map_err(|e| Some(e.to_string())),
        _ => Err(Some(format!("unknown format {format}"))),
    }
}
