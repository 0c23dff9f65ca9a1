//! Capture: from a scene and a drone's flight plan to an indexed, verifiable image set.
//!
//! - [`scene`]: a scene argument (`city`, `city:SEED` or a file) loaded, hashed and prepared
//!   for the rasteriser, with its height map.
//! - [`flights`]: trajectory arguments (`brown`, `yellow` or files) resolved for a scene: the
//!   committed trajectories of the default scene, or planned once for any other.
//! - [`surface`]: a top-down height map of the scene (top surface and ground), rendered with
//!   the rasteriser; the planner and the trajectory checks read it.
//! - [`plan`]: plans the reference ("brown") and query ("yellow") trajectories for any scene.
//! - [`map`]: a top-down picture of the scene with the trajectories and their indices.
//! - [`conditions`]: a flight under its conditions: the poses flown and the images developed
//!   through the light, the air and the camera (`ref_conditions`, `ref_sensor`).
//! - [`dataset`]: renders a trajectory with a rig into `DIR/<traj>/<camera>/<index>.png`
//!   with depth, `poses.csv`, `intrinsics.json` and a manifest of sha256 sums (the files of
//!   `ref_dataset_format`); resumes and shards.
//! - [`truth`]: ground truth for queries: the true reference index, the +-2 positive set and
//!   the geometric overlap with every reference view from depth reprojection.
//!
//! Data flows scene → [`ref_raster::RasterScene`] → [`surface::SurfaceMap`] →
//! [`ref_rig::Trajectory`] poses → [`ref_rig::Rig`] cameras → frames → files.

pub mod conditions;
pub mod dataset;
pub mod flights;
pub mod map;
pub mod plan;
pub mod scene;
pub mod stream;
pub mod surface;
pub mod truth;

use std::path::PathBuf;

/// Errors of planning, rendering and checking image sets.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// A file or folder could not be read or written.
    #[error("{path}: {problem}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What happened.
        problem: String,
    },
    /// Input that cannot be used (a trajectory, a rig, a config, a scene).
    #[error("{what}: {problem}")]
    Invalid {
        /// The element.
        what: String,
        /// What is wrong.
        problem: String,
    },
    /// The output folder holds a dataset made with a different configuration.
    #[error("{path}: {problem}")]
    Conflict {
        /// The dataset folder.
        path: PathBuf,
        /// What differs.
        problem: String,
    },
    /// The rasteriser refused a scene or camera.
    #[error(transparent)]
    Raster(#[from] ref_raster::RasterError),
    /// A rig or trajectory file is bad.
    #[error(transparent)]
    Rig(#[from] ref_rig::RigError),
    /// A dataset file could not be read or written.
    #[error(transparent)]
    Format(#[from] ref_dataset_format::FormatError),
    /// A scene file could not be loaded.
    #[error(transparent)]
    Import(#[from] ref_import::ImportError),
    /// The procedural city could not be generated.
    #[error("generating the procedural city (seed {seed}): {source}")]
    Synth {
        /// Its seed.
        seed: u64,
        /// What went wrong.
        source: ref_synth::SynthError,
    },
}

impl CaptureError {
    pub(crate) fn io(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> CaptureError {
        CaptureError::Io { path: path.into(), problem: e.to_string() }
    }

    pub(crate) fn invalid(what: impl Into<String>, problem: impl Into<String>) -> CaptureError {
        CaptureError::Invalid { what: what.into(), problem: problem.into() }
    }
}
