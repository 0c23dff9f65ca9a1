//! The UrbanScenes3D-Air dataset format: every file of a dataset folder, written and read in
//! one place.
//!
//! Layout of a dataset folder `DIR` (all paths in the manifest are relative to it, `/`-separated):
//! ```text
//! DIR/manifest.json                      scene, rasteriser, trajectories, sha256 of every file
//! DIR/<traj>/trajectory.json, rig.json    the resolved inputs (re-render with them)
//! DIR/<traj>/intrinsics.json              K and size of every camera, depth encoding
//! DIR/<traj>/poses.csv                    world_from_camera of every image (OpenCV frame)
//! DIR/<traj>/<camera>/<image_index:05>.png           8-bit sRGB colour
//! DIR/<traj>/depth/<camera>/<image_index:05>.png     16-bit depth (or .npy float32)
//! DIR/<query>/ground_truth.json           true references and overlaps
//! ```
//!
//! - [`layout`]: the relative path of every file.
//! - [`manifest`], for `manifest.json` (and the shard manifests of sharded runs).
//! - [`poses`], for `poses.csv`: one writer and one reader.
//! - [`intrinsics`], for `intrinsics.json`.
//! - [`truth`], for `ground_truth.json` (the file; it is computed by `ref-capture`).
//! - [`depth`]: depth images (16-bit PNG or `.npy`); [`image`]: colour image codecs.
//! - [`hash`]: SHA-256 of bytes, files and scene content.
//! - [`atomic`]: the one atomic write (temporary name in the same folder, fsync, rename).
//! - [`dataset`]: a dataset folder opened for reading, checked against its manifest.
//! - [`lock`]: the lock a run holds on its output folder.
//! - [`shard`]: one of N parts of a heavy stage (`--shard I/N` or `auto` under Slurm and
//!   Kubernetes).
//!
//! Every JSON file carries a `format` field (`ref-dataset/...` with a version), and
//! `docs/schemas/` holds a JSON Schema for each.

pub mod atomic;
pub mod dataset;
pub mod depth;
pub mod hash;
pub mod image;
pub mod intrinsics;
pub mod layout;
pub mod lock;
pub mod manifest;
pub mod poses;
pub mod shard;
pub mod truth;

pub use atomic::{AtomicFile, remove_stale_temporaries, temporary_sibling, write_atomic};
pub use dataset::{Dataset, TrajectoryData, View};
pub use lock::DirLock;
pub use shard::{Shard, ShardError};

use std::path::PathBuf;

/// Errors of reading and writing dataset files.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// A file or folder could not be read or written.
    #[error("{path}: {problem}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What happened.
        problem: String,
    },
    /// An output file or folder could not be written (no space, no permission, a file in the
    /// way, a read-only file system).
    #[error("{path}: {problem}")]
    Write {
        /// The file or folder being written (its final name, not the temporary one).
        path: PathBuf,
        /// What happened.
        problem: String,
    },
    /// A file is incomplete, altered or not what it should be.
    #[error("{path}: {problem}")]
    Damaged {
        /// The dataset folder or file.
        path: PathBuf,
        /// What is missing, extra or altered (every file named).
        problem: String,
    },
    /// A dataset folder holds files made with another configuration.
    #[error("{path}: {problem}")]
    Conflict {
        /// The dataset folder or manifest.
        path: PathBuf,
        /// What differs.
        problem: String,
    },
    /// An output folder is locked by a running process (see [`DirLock`]).
    #[error("{path}: {problem}")]
    Locked {
        /// The folder.
        path: PathBuf,
        /// Who holds it.
        problem: String,
    },
    /// Data that cannot be written (for example an image whose size does not match its pixels).
    #[error("{what}: {problem}")]
    Invalid {
        /// The element.
        what: String,
        /// What is wrong.
        problem: String,
    },
}

impl FormatError {
    pub(crate) fn io(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> FormatError {
        FormatError::Io { path: path.into(), problem: e.to_string() }
    }

    pub(crate) fn write(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> FormatError {
        FormatError::Write { path: path.into(), problem: e.to_string() }
    }

    pub(crate) fn damaged(path: impl Into<PathBuf>, problem: impl Into<String>) -> FormatError {
        FormatError::Damaged { path: path.into(), problem: problem.into() }
    }

    pub(crate) fn invalid(what: impl Into<String>, problem: impl Into<String>) -> FormatError {
        FormatError::Invalid { what: what.into(), problem: problem.into() }
    }
}

/// The tool that writes datasets (recorded in manifests and results, and checked on resume:
/// another version may render differently).
pub fn tool() -> String {
    format!("ref-dataset {}", env!("CARGO_PKG_VERSION"))
}

/// Names a list of files in an error message: all of them up to 20, then a count.
pub fn name_files(files: &[String]) -> String {
    let mut s = files.iter().take(20).cloned().collect::<Vec<_>>().join(", ");
    if files.len() > 20 {
        s.push_str(&format!(" and {} more", files.len() - 20));
    }
    s
}
