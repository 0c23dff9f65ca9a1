//! The benchmark: every query against every reference candidate, per yaw angle.
//!
//! Data flow: [`protocol::Benchmark::open`] reads a dataset written by `ref-dataset render`
//! (manifest, `poses.csv`, the query trajectory's `ground_truth.json`) and resolves the query
//! images and, per yaw angle, the reference images. [`cache::FeatureCache`] extracts features
//! once per image and extractor (keyed by the image's sha256 and the extractor's fingerprint).
//! [`score`] matches a pair (mutual nearest neighbours, or the ensemble of several extractors'
//! matches) and counts RANSAC inliers; [`run::evaluate`] scores every pair and ranks the
//! references; [`metrics`] turns rankings into recall with 95 % intervals ([`interval`]);
//! [`report`], [`plot`] and [`viz`] write
//! the tables, the recall-versus-angle plot and the match pictures; [`mma`] is the
//! rotated-pair matching-accuracy study; [`prior`] the rotation-prior matching of unpooled
//! equivariant descriptors. [`shard`] scores one shard of the queries and merges
//! the shards into the result of a whole run. [`source`] evaluates stored features (hloc's
//! `features.h5`, a folder of our feature files) and stored matches (hloc's `matches.h5`)
//! through the same scoring and results.
//!
//! This crate reads features through `ref_features::FeatureExtractor` and never depends on
//! network code.

pub mod cache;
pub mod compare;
pub mod config;
pub mod interval;
pub mod metrics;
pub mod mma;
pub mod plot;
pub mod prior;
pub mod protocol;
pub mod report;
pub mod run;
pub mod score;
pub mod shard;
pub mod source;
pub mod spread;
pub mod viz;

pub use config::{EvalConfig, Protocol};
pub use prior::RotationPrior;
/// The verifier choice of [`EvalConfig::ransac`], for the command line.
pub use ref_match::Verifier;
pub use run::{EvalResult, MethodSpec, evaluate};

use std::path::PathBuf;

/// Errors of the evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The dataset lacks something the benchmark needs.
    #[error("{path}: {problem}")]
    Dataset { path: PathBuf, problem: String },
    #[error(transparent)]
    Format(#[from] ref_dataset_format::FormatError),
    #[error(transparent)]
    Features(#[from] ref_features::Error),
    #[error(transparent)]
    Match(#[from] ref_match::Error),
    /// An hloc features or matches file that cannot be read.
    #[error(transparent)]
    Hloc(#[from] ref_hloc::Error),
    #[error("{path}: {problem}")]
    Io { path: PathBuf, problem: String },
    /// Settings that cannot be used.
    #[error("invalid setting: {0}")]
    Config(String),
}

impl EvalError {
    pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        EvalError::Io { path: path.to_path_buf(), problem: e.to_string() }
    }
}

/// Progress reporting for long stages.
pub trait Progress: Sync {
    fn start(&self, stage: &str, total: u64);
    fn inc(&self, n: u64);
    fn finish(&self);
}

/// A [`Progress`] that reports nothing.
#[derive(Debug, Default)]
pub struct Quiet;

impl Progress for Quiet {
    fn start(&self, _: &str, _: u64) {}
    fn inc(&self, _: u64) {}
    fn finish(&self) {}
}
