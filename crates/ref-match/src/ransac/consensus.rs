//! The RANSAC loop: hypotheses from minimal samples, scored by inlier count, with an adaptive
//! iteration count, local optimisation of each new best model, and a final refit.

use super::points::Points;
use super::sampler::Sampler;
use super::{Correspondence, Estimator, RansacConfig, Verification};

/// Draws per iteration before giving up on finding a non-degenerate sample (OpenCV's
/// `getSubset` tries as often). When they all fail, the loop stops.
const MAX_DRAWS: usize = 1000;
/// Re-fits per local optimisation.
const LO_STEPS: usize = 10;

/// A model and how many correspondences it explains.
#[derive(Debug, Clone, Copy)]
struct Hypothesis {
    model: [f64; 9],
    inliers: usize,
}

/// Runs RANSAC with estimator `E`. `data.len()` fits `u32` (checked by the caller).
pub(crate) fn run<E: Estimator>(est: &E, data: &[Correspondence], config: &RansacConfig) -> Option<Verification> {
    let s = E::SAMPLE_SIZE;
    let n = data.len();
    if n < s {
        return None;
    }
    let thr_sq = config.threshold_px * config.threshold_px;
    let points = Points::new(data);
    let mut sampler = Sampler::new(config.seed, n);
    let mut indices = [0usize; 8];
    let indices = &mut indices[..s];
    let mut sample = [Correspondence { a: [0.0; 2], b: [0.0; 2] }; 8];
    let sample = &mut sample[..s];
    let mut scratch = Vec::new();

    let mut best: Option<Hypothesis> = None;
    let mut needed = config.max_iterations;
    let mut iterations = 0u32;
    while iterations < needed {
        let mut found = false;
        for _ in 0..MAX_DRAWS {
            sampler.draw(indices);
            for (dst, &i) in sample.iter_mut().zip(indices.iter()) {
                *dst = data[i];
            }
            if !est.reject_sample(sample) {
                found = true;
                break;
            }
        }
        if !found {
            break;
        }
        iterations += 1;
        let Some(model) = est.fit_minimal(sample) else { continue };
        let inliers = est.count_inliers(&model, &points, thr_sq);
        if inliers < s || best.is_some_and(|b| inliers <= b.inliers) {
            continue;
        }
        let mut h = Hypothesis { model, inliers };
        if config.local_optimisation {
            h = local_optimisation(est, data, &points, h, thr_sq, &mut scratch);
        }
        best = Some(h);
        needed = needed.min(iterations_for(config.confidence, h.inliers as f64 / n as f64, s, config.max_iterations));
    }

    let mut best = best?;
    // Final refit on all inliers, kept when it explains at least as many correspondences.
    collect_inliers(est, &best.model, data, thr_sq, &mut scratch);
    if let Some(model) = est.fit(&scratch) {
        let inliers = est.count_inliers(&model, &points, thr_sq);
        if inliers >= best.inliers {
            best = Hypothesis { model, inliers };
        }
    }
    let inliers: Vec<u32> = data
        .iter()
        .enumerate()
        .filter(|(_, c)| est.residual_sq(&best.model, c) <= thr_sq)
        .map(|(i, _)| i as u32)
        .collect();
    Some(Verification { model: best.model, inliers, iterations })
}

/// LO-RANSAC's local optimisation, in its simplest form: re-fit by least squares on the
/// inliers of the current model, as long as that gains inliers.
fn local_optimisation<E: Estimator>(
    est: &E,
    data: &[Correspondence],
    points: &Points,
    mut h: Hypothesis,
    thr_sq: f64,
    scratch: &mut Vec<Correspondence>,
) -> Hypothesis {
    for _ in 0..LO_STEPS {
        collect_inliers(est, &h.model, data, thr_sq, scratch);
        let Some(model) = est.fit(scratch) else { break };
        let inliers = est.count_inliers(&model, points, thr_sq);
        if inliers <= h.inliers {
            break;
        }
        h = Hypothesis { model, inliers };
    }
    h
}

/// The correspondences with `residual² <= threshold²` (OpenCV's `err <= t` with squared errors
/// and threshold), the set [`Estimator::count_inliers`] counts.
fn collect_inliers<E: Estimator>(
    est: &E,
    model: &[f64; 9],
    data: &[Correspondence],
    thr_sq: f64,
    out: &mut Vec<Correspondence>,
) {
    out.clear();
    out.extend(data.iter().filter(|c| est.residual_sq(model, c) <= thr_sq));
}

/// Iterations that draw at least one all-inlier sample of size `s` with probability
/// `confidence` when a fraction `w` of the data are inliers: `log(1 - conf) / log(1 - w^s)`,
/// rounded up, at most `cap`.
pub(crate) fn iterations_for(confidence: f64, w: f64, s: usize, cap: u32) -> u32 {
    let p = w.clamp(0.0, 1.0).powi(s as i32);
    let denom = (-p).ln_1p();
    if denom.is_nan() || denom >= 0.0 {
        return cap;
    }
    let k = ((1.0 - confidence).max(0.0).ln() / denom).ceil();
    if k >= f64::from(cap) {
        cap
    } else if k > 0.0 {
        // 0 < k < cap <= u32::MAX.
        k as u32
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adaptive_iteration_count() {
        // The textbook figures: 4-point samples, 99 % confidence.
        assert_eq!(iterations_for(0.99, 0.5, 4, 10000), 72);
        assert_eq!(iterations_for(0.99, 0.2, 4, 10000), 2876);
        assert_eq!(iterations_for(0.99, 0.05, 4, 10000), 10000);
        assert_eq!(iterations_for(0.99, 1.0, 4, 10000), 0);
        assert_eq!(iterations_for(0.99, 0.0, 4, 10000), 10000);
        assert_eq!(iterations_for(1.0, 0.5, 4, 10000), 10000);
    }
}
