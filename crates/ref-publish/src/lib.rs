//! Publishing a rendered dataset so that anyone can verify and reuse it.
//!
//! - [`dataset`]: opens a dataset folder written by `ref-dataset render` (manifest, poses,
//!   intrinsics) and checks every file against the manifest's sha256.
//! - [`archive`]: a deterministic `.tar.zst` with the files, `SHA256SUMS` and a generated
//!   `DATASET_CARD.md` ([`card`]); [`archive::verify_archive`] names any missing, extra or
//!   altered file.
//! - [`mcap`]: an MCAP file readable by Foxglove (images, calibrations, transforms, poses,
//!   depth; manifest, trajectories and ground truth attached; the card as metadata).
//! - [`export`]: COLMAP text model of the ground-truth poses and hloc-style pair lists.

pub mod archive;
pub mod card;
pub mod dataset;
pub mod export;
pub mod mcap;

use std::path::PathBuf;

/// Errors of publishing and verifying.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// A file could not be read or written.
    #[error("{path}: {problem}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What happened.
        problem: String,
    },
    /// The dataset or archive is incomplete or damaged.
    #[error("{path}: {problem}")]
    Damaged {
        /// The dataset folder, archive or MCAP file.
        path: PathBuf,
        /// What is missing, extra or altered (every file named).
        problem: String,
    },
    /// Input that cannot be used.
    #[error("{what}: {problem}")]
    Invalid {
        /// The element.
        what: String,
        /// What is wrong.
        problem: String,
    },
    /// A capture-side error (manifest reading).
    #[error(transparent)]
    Capture(#[from] ref_capture::CaptureError),
}

impl PublishError {
    pub(crate) fn io(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> PublishError {
        PublishError::Io { path: path.into(), problem: e.to_string() }
    }
}

/// Names a list of files in an error message: all of them up to 20, then a count.
pub(crate) fn name_files(files: &[String]) -> String {
    let mut s = files.iter().take(20).cloned().collect::<Vec<_>>().join(", ");
    if files.len() > 20 {
        s.push_str(&format!(" and {} more", files.len() - 20));
    }
    s
}
