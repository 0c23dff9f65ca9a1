//! The crate's one error type.

use std::path::{Path, PathBuf};

use crate::tensor::DType;

/// Everything that can go wrong while reading or writing a checkpoint.
///
/// Every variant that comes from a file carries that file's path. The two in-memory variants
/// ([`Error::Convert`], [`Error::TensorSize`]) concern a [`crate::Tensor`] that no longer knows which
/// file it came from.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not in a format this crate reads, or it is damaged (truncated, inconsistent).
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, in words.
        reason: String,
    },
    /// The pickle holds an opcode or a global this crate does not interpret. Nothing was executed.
    #[error("{}: unsupported pickle content: {what} at byte {offset} of {stream}", path.display())]
    UnsupportedPickle {
        /// The file.
        path: PathBuf,
        /// Which pickle stream: `"the file"` (legacy torch) or the zip member (`"archive/data.pkl"`).
        stream: String,
        /// The opcode or global, e.g. `"global os.system (forbidden)"`.
        what: String,
        /// Byte offset of the opcode in `stream`.
        offset: usize,
    },
    /// [`crate::Checkpoint::require`] did not find a tensor.
    #[error("{}: no tensor named '{key}'{}", path.display(), similar_hint(similar))]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The name that was asked for.
        key: String,
        /// A few names in the file that look alike (possibly empty).
        similar: Vec<String>,
    },
    /// A tensor has a dtype this crate cannot represent or write.
    #[error("{}: tensor '{name}': {reason}", path.display())]
    DType {
        /// The file.
        path: PathBuf,
        /// The tensor's name.
        name: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// A tensor's shape, strides or offset do not fit its data.
    #[error("{}: tensor '{name}': {reason}", path.display())]
    Shape {
        /// The file.
        path: PathBuf,
        /// The tensor's name.
        name: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// A tensor cannot be converted to the asked element type (e.g. a float tensor to `i64`).
    #[error("cannot convert a {from} tensor to {to}")]
    Convert {
        /// The tensor's dtype.
        from: DType,
        /// The asked type.
        to: DType,
    },
    /// A tensor's byte length does not match its dtype and shape.
    #[error("a {dtype} tensor of shape {shape:?} needs {expected} bytes, it holds {actual}")]
    TensorSize {
        /// The tensor's dtype.
        dtype: DType,
        /// The tensor's shape.
        shape: Vec<usize>,
        /// `numel * dtype.size_bytes()`.
        expected: usize,
        /// What it holds.
        actual: usize,
    },
}

fn similar_hint(similar: &[String]) -> String {
    if similar.is_empty() { String::new() } else { format!(" (similar names: {})", similar.join(", ")) }
}

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), source }
    }

    pub(crate) fn format(path: &Path, reason: impl Into<String>) -> Self {
        Error::Format { path: path.to_path_buf(), reason: reason.into() }
    }

    pub(crate) fn shape(path: &Path, name: &str, reason: impl Into<String>) -> Self {
        Error::Shape { path: path.to_path_buf(), name: name.to_string(), reason: reason.into() }
    }

    pub(crate) fn dtype(path: &Path, name: &str, reason: impl Into<String>) -> Self {
        Error::DType { path: path.to_path_buf(), name: name.to_string(), reason: reason.into() }
    }
}
