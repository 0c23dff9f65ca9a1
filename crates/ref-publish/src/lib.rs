//! Publishing a rendered dataset so that anyone can verify and reuse it.
//!
//! The dataset is opened and checked against its manifest by `ref_dataset_format::Dataset`.
//!
//! - [`archive`]: a deterministic `.tar.zst` with the files, `SHA256SUMS` and a generated
//!   `DATASET_CARD.md` ([`card`]); [`archive::verify_archive`] names any missing, extra or
//!   altered file.
//! - [`mcap`]: an MCAP file readable by Foxglove (images, calibrations, transforms, poses,
//!   depth; manifest, trajectories and ground truth attached; the card as metadata).
//! - [`export`]: COLMAP text model of the ground-truth poses and hloc-style pair lists.
//! - [`database`]: a COLMAP `database.db` for that model: keypoints, descriptors, matches and
//!   verified two-view geometries, for triangulating on the ground-truth poses.

pub mod archive;
pub mod card;
pub mod database;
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
    /// A dataset file could not be read.
    #[error(transparent)]
    Format(#[from] ref_dataset_format::FormatError),
}

impl PublishError {
    pub(crate) fn io(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> PublishError {
        PublishError::Io { path: path.into(), problem: e.to_string() }
    }
}
