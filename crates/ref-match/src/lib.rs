//! Matching and geometric verification: what turns two images' [`Features`] into a set of
//! verified correspondences.
//!
//! Data flow, in the stages RoRD's evaluation runs them:
//!
//! 1. [`mnn`]: mutual nearest neighbours on cosine similarity ([`match_features`]), one
//!    [`Match`] per mutually best pair, sorted by query index.
//! 2. [`mod@ensemble`] (optional): the match lists of several extractors on the same image pair
//!    are pooled, the most similar fraction is kept and mapped back to each extractor's own
//!    keypoints ([`ensemble()`]).
//! 3. [`ransac`]: seeded RANSAC over the correspondences ([`verify`]), a homography (the
//!    evaluation's model) or a fundamental matrix, with local optimisation and a final refit.
//!    The result is the model and the indices of its inliers.
//!
//! Coordinates are keypoint coordinates as [`ref_features`] defines them: pixel-index units,
//! the centre of the top-left pixel at (0, 0) (OpenCV's convention), so models compare directly
//! with OpenCV's `findHomography` on the same points.
//!
//! Everything here is deterministic: matching is bit-identical whatever the thread count, and
//! RANSAC draws its samples from a PCG seeded by [`RansacConfig::seed`].
//!
//! ```
//! use ref_match::{Correspondence, MatchConfig, RansacConfig, mutual_nearest_neighbours, verify};
//!
//! // Two descriptors per image (dimension 2); query 0 matches reference 1 and vice versa.
//! let query = [1.0, 0.0, 0.0, 1.0];
//! let reference = [0.0, 1.0, 1.0, 0.0];
//! let matches = mutual_nearest_neighbours(&query, &reference, 2, &MatchConfig::default())?;
//! assert_eq!((matches[0].query, matches[0].reference), (0, 1));
//!
//! // A pure translation by (5, -3) seen through eight correspondences.
//! let c: Vec<Correspondence> = (0..8)
//!     .map(|i| {
//!         let a = [(i % 4) as f64 * 40.0, (i / 4) as f64 * 30.0 + (i * i) as f64];
//!         Correspondence { a, b: [a[0] + 5.0, a[1] - 3.0] }
//!     })
//!     .collect();
//! let v = verify(&c, &RansacConfig::default())?.ok_or("no model")?;
//! assert_eq!(v.inliers.len(), 8);
//! assert!((v.model[2] - 5.0).abs() < 1e-9 && (v.model[5] + 3.0).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`Features`]: ref_features::Features

pub mod ensemble;
pub mod mnn;
pub mod ransac;
mod screen;
mod similarity;

pub use ensemble::{EnsemblePart, PooledMatch, ensemble};
pub use mnn::{
    Match, MatchConfig, correspondences, match_features, mutual_nearest_neighbours, mutual_nearest_neighbours_fp32,
};
pub use ransac::{Correspondence, GeometricModel, RansacConfig, Verification, Verifier, verify};

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Descriptor arrays whose length is not a multiple of the dimension, or of different
    /// dimensions.
    #[error("descriptor shape: {what}")]
    Shape {
        /// What does not fit.
        what: String,
    },
    /// A NaN or infinite input value.
    #[error("{what} {index} is not finite")]
    NonFinite {
        /// Which input (`query descriptor`, `correspondence`, ...).
        what: &'static str,
        /// Its index.
        index: usize,
    },
    /// A match that names a keypoint its features do not have.
    #[error("match {index} names {side} keypoint {keypoint}, but there are only {count}")]
    MatchIndex {
        /// Index of the match in its list.
        index: usize,
        /// `query` or `reference`.
        side: &'static str,
        /// The keypoint index it names.
        keypoint: u32,
        /// How many keypoints that side has.
        count: usize,
    },
    /// A configuration value out of its range.
    #[error("invalid configuration: {field} = {value}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value, as written.
        value: String,
        /// The accepted range.
        reason: &'static str,
    },
}
