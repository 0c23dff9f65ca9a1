//! The crate's error type.

use std::path::PathBuf;

/// Errors from loading weights or running a network.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Weights(#[from] ref_weights::Error),
    /// The checkpoint is readable but is not a checkpoint of this network.
    #[error("{path}: not a {method} checkpoint: {reason}")]
    WrongCheckpoint { path: PathBuf, method: String, reason: String },
    /// A tensor has the wrong shape.
    #[error("{path}: tensor `{key}` has shape {found:?}, the {method} network needs {expected:?}")]
    Shape { path: PathBuf, method: String, key: String, expected: Vec<usize>, found: Vec<usize> },
    /// The input image cannot be processed.
    #[error("image of {width}x{height} pixels: {reason}")]
    Image { width: u32, height: u32, reason: String },
    /// A layer's tensors do not fit together, or an input does not fit a layer.
    #[error("network layer: {0}")]
    Layer(String),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

impl From<Error> for ref_features::Error {
    fn from(e: Error) -> Self {
        ref_features::Error::Extract(e.to_string())
    }
}
