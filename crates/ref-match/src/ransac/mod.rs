//! Geometric verification by RANSAC, split as kornia-rs splits it: an `Estimator` per model
//! (`homography`, `fundamental`: minimal/least-squares fit, sample check, residual), the
//! `sampler` (seeded minimal samples) and the `consensus` loop (scoring, adaptive iteration
//! count, local optimisation, final refit).
//!
//! **Residuals.** Homography: the forward reprojection error `||H a - b||`, the test OpenCV's
//! `findHomography(..., RANSAC)` applies, so that inlier sets compare with OpenCV's masks (RoRD
//! itself ran pydegensac, whose error is its own). Fundamental matrix: the Sampson distance. A
//! correspondence is an inlier when its error is at most [`RansacConfig::threshold_px`].
//!
//! **Algorithm.** Each iteration draws a uniform minimal sample from a PCG seeded with
//! [`RansacConfig::seed`] (redrawing degenerate samples, up to 1000 times, then stopping as
//! OpenCV does), fits it (homography: in closed form, the DLT where the sample is nearly
//! degenerate), and counts inliers (over a structure of arrays laid out once per run, in
//! loops the compiler vectorises; the homography's test is division-free, with the exact test
//! for the rare points within rounding of the threshold, so the count is exactly that of the
//! residual test). A model with more inliers than the best so far is
//! locally optimised when [`RansacConfig::local_optimisation`] is on (least-squares re-fits on
//! its inliers while that gains inliers, as LO-RANSAC does) and becomes the best; the iteration
//! budget then shrinks to `log(1 - confidence) / log(1 - w^s)` for inlier ratio `w` and sample
//! size `s`, capped at [`RansacConfig::max_iterations`]. At the end the best model is re-fitted
//! on all its inliers (kept when that loses none) and its inliers are reported.
//!
//! Single-threaded and deterministic: the same input and seed give the same result, whatever
//! the thread pool. (Evaluation runs image pairs in parallel instead.)

mod consensus;
mod degensac;
mod fundamental;
mod homography;
mod linalg;
mod points;
mod sampler;
mod simd;

use crate::Error;
use serde::{Deserialize, Serialize};

/// A point in the query image and the point it corresponds to in the reference image, in
/// keypoint pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Correspondence {
    /// `[x, y]` in the query image.
    pub a: [f64; 2],
    /// `[x, y]` in the reference image.
    pub b: [f64; 2],
}

/// Which model RANSAC fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GeometricModel {
    /// A homography `b ~ H a` (4-point samples, forward reprojection error).
    #[default]
    Homography,
    /// A fundamental matrix `bᵀ F a = 0` (8-point samples, Sampson distance).
    Fundamental,
}

/// Which RANSAC runs: ours, or the verifier of pydegensac 0.3.0 that RoRD's evaluation used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verifier {
    /// This module's LO-RANSAC (forward reprojection error, as OpenCV's `findHomography`).
    #[default]
    LoRansac,
    /// pydegensac 0.3.0's `findHomography` (Sampson error, symmetric check at 3 x the
    /// threshold, MSAC score, its local optimisation and sampler; homography only). The query
    /// image is its first image. `local_optimisation` does not apply: it always optimises.
    Pydegensac,
}

impl Verifier {
    fn is_default(&self) -> bool {
        *self == Verifier::default()
    }
}

/// Settings of [`verify`]. The defaults are RoRD's evaluation settings (8 px, 0.99 confidence,
/// 10000 iterations), with a homography.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RansacConfig {
    /// Inlier threshold in pixels: reprojection error (homography) or Sampson distance
    /// (fundamental matrix) at most this.
    pub threshold_px: f64,
    /// Probability of having drawn at least one all-inlier sample when iteration stops, in
    /// `[0, 1]`.
    pub confidence: f64,
    /// Upper bound on the number of samples evaluated (at least 1).
    pub max_iterations: u32,
    /// Seed of the sampler's PCG.
    pub seed: u64,
    /// Locally optimise each new best model (LO-RANSAC).
    pub local_optimisation: bool,
    /// The model to fit.
    pub model: GeometricModel,
    /// The algorithm (left out of the serialised settings when it is the default, so that
    /// results written before it existed read the same).
    #[serde(skip_serializing_if = "Verifier::is_default")]
    pub verifier: Verifier,
}

impl Default for RansacConfig {
    fn default() -> Self {
        RansacConfig {
            threshold_px: 8.0,
            confidence: 0.99,
            max_iterations: 10_000,
            seed: 0,
            local_optimisation: true,
            model: GeometricModel::Homography,
            verifier: Verifier::LoRansac,
        }
    }
}

impl RansacConfig {
    /// Checks the ranges of the fields.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.threshold_px.is_finite() && self.threshold_px > 0.0) {
            return Err(Error::Config {
                field: "threshold_px",
                value: self.threshold_px.to_string(),
                reason: "must be finite and > 0",
            });
        }
        if !(0.0..=1.0).contains(&self.confidence) {
            return Err(Error::Config {
                field: "confidence",
                value: self.confidence.to_string(),
                reason: "must be in [0, 1]",
            });
        }
        if self.verifier == Verifier::Pydegensac && self.model != GeometricModel::Homography {
            return Err(Error::Config {
                field: "verifier",
                value: "pydegensac".into(),
                reason: "fits a homography only (model = \"homography\")",
            });
        }
        if self.max_iterations == 0 {
            return Err(Error::Config { field: "max_iterations", value: "0".into(), reason: "must be at least 1" });
        }
        Ok(())
    }
}

/// A verified model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// The model, row-major 3 x 3. A homography maps query to reference points and is scaled
    /// to `H[8] = 1` (unless that element is negligible); a fundamental matrix has rank 2 and
    /// unit Frobenius norm.
    pub model: [f64; 9],
    /// Indices into the input correspondences of the model's inliers, ascending.
    pub inliers: Vec<u32>,
    /// Samples evaluated (degenerate redraws not counted).
    pub iterations: u32,
}

/// Fits the configured model to `correspondences` by RANSAC.
///
/// `Ok(None)` when there are fewer correspondences than a minimal sample (4 for a homography, 8
/// for a fundamental matrix) or no model is found (every sample degenerate: all points
/// collinear or coincident, for instance). Errors for an invalid configuration or a non-finite
/// coordinate.
pub fn verify(correspondences: &[Correspondence], config: &RansacConfig) -> Result<Option<Verification>, Error> {
    config.validate()?;
    if let Some(index) = correspondences.iter().position(|c| !(c.a.iter().chain(&c.b).all(|v| v.is_finite()))) {
        return Err(Error::NonFinite { what: "correspondence", index });
    }
    if u32::try_from(correspondences.len()).is_err() {
        return Err(Error::Shape { what: format!("{} correspondences do not fit u32 indices", correspondences.len()) });
    }
    if config.verifier == Verifier::Pydegensac {
        // pydegensac takes the seed as a C `unsigned`.
        let seed = config.seed as u32;
        return Ok(degensac::verify(
            correspondences,
            config.threshold_px,
            config.confidence,
            config.max_iterations,
            seed,
        )
        .map(|o| Verification { model: o.h, inliers: o.inliers, iterations: o.samples }));
    }
    Ok(match config.model {
        GeometricModel::Homography => consensus::run(&homography::Homography, correspondences, config),
        GeometricModel::Fundamental => consensus::run(&fundamental::Fundamental, correspondences, config),
    })
}

/// What the consensus loop needs from a model.
pub(crate) trait Estimator {
    /// Correspondences per minimal sample (at most 8).
    const SAMPLE_SIZE: usize;
    /// Whether a minimal sample is degenerate and must be redrawn.
    fn reject_sample(&self, sample: &[Correspondence]) -> bool;
    /// Fits a model to at least `SAMPLE_SIZE` correspondences (least squares beyond that).
    fn fit(&self, points: &[Correspondence]) -> Option<[f64; 9]>;
    /// Fits a model to a minimal sample that [`Estimator::reject_sample`] accepted: [`fit`]
    /// unless the model has a cheaper exact minimal solver.
    ///
    /// [`fit`]: Estimator::fit
    fn fit_minimal(&self, sample: &[Correspondence]) -> Option<[f64; 9]> {
        self.fit(sample)
    }
    /// Squared residual of one correspondence, in pixels².
    fn residual_sq(&self, model: &[f64; 9], c: &Correspondence) -> f64;
    /// Number of correspondences with `residual_sq(model, c) <= thr_sq`: exactly that count,
    /// whatever faster arithmetic an estimator uses to get it.
    fn count_inliers(&self, model: &[f64; 9], points: &points::Points, thr_sq: f64) -> usize {
        (0..points.len()).filter(|&i| self.residual_sq(model, &points.get(i)) <= thr_sq).count()
    }
}
