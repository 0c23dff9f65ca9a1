//! The crate's one error type.

use std::path::PathBuf;

/// Why training data could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A configuration value is out of range.
    #[error("{field}: {problem}")]
    Config {
        /// The field, as written in the config (`rendered.crop_width`).
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// A city seed is the evaluation scene's: training on it would leak the benchmark.
    #[error("city seed {seed} is the evaluation scene's (the default city); training data must come from other seeds")]
    EvaluationSeed {
        /// The refused seed.
        seed: u64,
    },
    /// The procedural city could not be generated.
    #[error("generating the city with seed {seed}: {source}")]
    Synth {
        /// Its seed.
        seed: u64,
        /// What the generator said.
        source: ref_synth::SynthError,
    },
    /// The rasteriser refused a scene or camera.
    #[error(transparent)]
    Raster(#[from] ref_raster::RasterError),
    /// The height map or a file helper failed.
    #[error(transparent)]
    Capture(#[from] ref_capture::CaptureError),
    /// A file could not be written.
    #[error(transparent)]
    Format(#[from] ref_dataset_format::FormatError),
    /// No usable view was found (for example every sampled view showed only sky).
    #[error("pair {index}: {problem}")]
    Pair {
        /// The pair index.
        index: u64,
        /// What went wrong.
        problem: String,
    },
    /// A file or folder could not be read or written.
    #[error("{path}: {problem}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What happened.
        problem: String,
    },
    /// A tensor operation or the network failed.
    #[error("training: {0}")]
    Model(String),
    /// A saved training state fails its checksum.
    #[error("{path}: {problem}")]
    Damaged {
        /// The state file.
        path: PathBuf,
        /// What does not match.
        problem: String,
    },
    /// The output folder holds pairs made with another configuration or seed.
    #[error("{path}: {problem}")]
    Conflict {
        /// The folder.
        path: PathBuf,
        /// What differs.
        problem: String,
    },
}

impl TrainError {
    pub(crate) fn config(field: impl Into<String>, problem: impl Into<String>) -> TrainError {
        TrainError::Config { field: field.into(), problem: problem.into() }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, problem: impl std::fmt::Display) -> TrainError {
        TrainError::Io { path: path.into(), problem: problem.to_string() }
    }
}
