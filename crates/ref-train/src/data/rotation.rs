//! Rotation augmentation, the RoRD-style recipe: image `b` of a pair is rotated about its
//! centre by an angle uniform in `[0, 360)` degrees, with a small shear and perspective, and
//! the flow follows it. ReF is trained without it.
//!
//! RoRD fine-tunes a pretrained D2-Net; a network trained from scratch on full-range rotations
//! from the first step matches so badly that R2D2's reliability term drives its reliability
//! to 0, and with it the term's gradient to the descriptors (measured: mean reliability 0.003
//! on a benchmark image after 275 steps). `ramp_pairs` is a from-scratch stand-in for the
//! pretraining: the range widens linearly from 0 to the full circle over the first pairs of
//! the stream. It only delays the collapse (measured: the reliability falls once the range
//! passes about 60 degrees). `adaptive` widens the range only as fast as the network learns:
//! the trainer grows it while the reliability term's mean AP is at least the loss's `base`.

use rand::Rng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::flow::{FlowCounts, transform_flow};
use crate::data::warp::{Homography, warp};
use ref_features::RgbImage;

/// The rotation augmentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotationConfig {
    /// Whether `b` is rotated. Default false (the ReF recipe); the `rord` preset turns it on.
    pub enabled: bool,
    /// Largest shear (uniform in `[-s, s]`), 0 to 0.5. Default 0.1.
    pub max_shear: f64,
    /// Largest perspective: `w` varies by up to this much across half the image, per axis,
    /// 0 to 0.5. Default 0.05.
    pub max_perspective: f64,
    /// Pairs over which the angle's range widens linearly from 0 to `[0, 360)`: pair `i` of
    /// the stream is rotated by up to `180 * i / ramp_pairs` degrees either way. Default 0
    /// (the full range from the first pair).
    pub ramp_pairs: u64,
    /// A range that the trainer widens as the network learns (then `ramp_pairs` is unused):
    /// see [`AdaptiveRange`]. Default none.
    pub adaptive: Option<AdaptiveRange>,
}

/// A rotation range that widens only while the network matches well enough at the current one:
/// it starts at `start_deg` either way and grows by `step_deg` after every training step
/// whose preceding `window` steps (all of them, if fewer) had a mean AP (the reliability
/// term's, [`crate::loss::ApStats`]) of at least `min_ap`, up to 180 (the full circle). The
/// range of a step is a function of the logged APs before it, so a resumed run recomputes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveRange {
    pub start_deg: f64,
    pub step_deg: f64,
    pub window: usize,
    pub min_ap: f64,
}

impl AdaptiveRange {
    /// The range either way, degrees, of every step `0..=aps.len()` given the mean APs of the
    /// steps done (`aps[s]` is step `s + 1`'s).
    pub fn ranges(&self, aps: &[f32]) -> Vec<f64> {
        let mut out = Vec::with_capacity(aps.len() + 1);
        let mut range = self.start_deg.clamp(0.0, 180.0);
        out.push(range);
        for s in 0..aps.len() {
            let from = (s + 1).saturating_sub(self.window.max(1));
            let w = &aps[from..=s];
            let mean = w.iter().map(|&a| f64::from(a)).sum::<f64>() / w.len() as f64;
            if mean >= self.min_ap {
                range = (range + self.step_deg).min(180.0);
            }
            out.push(range);
        }
        out
    }
}

impl Default for RotationConfig {
    fn default() -> Self {
        RotationConfig { enabled: false, max_shear: 0.1, max_perspective: 0.05, ramp_pairs: 0, adaptive: None }
    }
}

impl RotationConfig {
    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        for (field, v) in [("max_shear", self.max_shear), ("max_perspective", self.max_perspective)] {
            if !(v.is_finite() && (0.0..=0.5).contains(&v)) {
                return Err(TrainError::config(format!("rotation.{field}"), format!("{v} is outside [0, 0.5]")));
            }
        }
        if let Some(a) = &self.adaptive {
            for (field, v, hi) in
                [("start_deg", a.start_deg, 180.0), ("step_deg", a.step_deg, 180.0), ("min_ap", a.min_ap, 1.0)]
            {
                if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                    return Err(TrainError::config(
                        format!("rotation.adaptive.{field}"),
                        format!("{v} is outside [0, {hi}]"),
                    ));
                }
            }
            if a.window == 0 {
                return Err(TrainError::config("rotation.adaptive.window", "must be at least 1"));
            }
        }
        Ok(())
    }

    /// The largest rotation either way for pair `index` of the stream, degrees (180: the full
    /// circle).
    pub fn max_angle_deg(&self, index: u64) -> f64 {
        if index >= self.ramp_pairs { 180.0 } else { 180.0 * index as f64 / self.ramp_pairs as f64 }
    }

    /// Draws the warp of pair `index` of the stream.
    pub fn draw(&self, index: u64, rng: &mut Pcg64) -> RotationWarp {
        self.draw_within(self.max_angle_deg(index), rng)
    }

    /// Draws a warp whose angle is within `range` degrees either way (180: the full circle).
    pub fn draw_within(&self, range: f64, rng: &mut Pcg64) -> RotationWarp {
        let full = rng.random_range(0.0..360.0);
        let range = range.clamp(0.0, 180.0);
        // The same draw, scaled into `[-range, range)` while the ramp lasts.
        let angle_deg = if range < 180.0 { ((full - 180.0) * range / 180.0).rem_euclid(360.0) } else { full };
        let sym = |rng: &mut Pcg64, m: f64| if m > 0.0 { rng.random_range(-m..=m) } else { 0.0 };
        let shear = sym(rng, self.max_shear);
        let perspective = [sym(rng, self.max_perspective), sym(rng, self.max_perspective)];
        RotationWarp { angle_deg, shear, perspective }
    }
}

/// One drawn rotation augmentation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RotationWarp {
    /// Rotation, degrees, counter-clockwise as displayed.
    pub angle_deg: f64,
    /// Shear `x += shear * y`, applied before the rotation.
    pub shear: f64,
    /// Perspective, per axis, as a change of `w` across half the image, applied after it.
    pub perspective: [f64; 2],
}

impl RotationWarp {
    /// `new_b_from_b` for a `width x height` image `b`, about its centre; the result has the
    /// same size.
    pub fn homography(&self, width: u32, height: u32) -> Homography {
        let c = [(f64::from(width) - 1.0) / 2.0, (f64::from(height) - 1.0) / 2.0];
        let (half_w, half_h) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
        Homography::translation(c[0], c[1])
            .then_after(&Homography::perspective(self.perspective[0] / half_w, self.perspective[1] / half_h))
            .then_after(&Homography::rotation_ccw(self.angle_deg))
            .then_after(&Homography::linear(1.0, self.shear, 0.0, 1.0))
            .then_after(&Homography::translation(-c[0], -c[1]))
    }

    /// Warps `b` and moves the flow (positions that leave the image lose their correspondence).
    pub(crate) fn apply(
        &self,
        b: &RgbImage,
        flow: &mut [[f32; 2]],
        counts: &mut FlowCounts,
    ) -> Result<(RgbImage, Homography), TrainError> {
        let new_from_b = self.homography(b.width, b.height);
        let b_from_new = new_from_b
            .inverse()
            .ok_or_else(|| TrainError::config("rotation", format!("drew a singular warp {self:?}")))?;
        let rotated = warp(b, b.width, b.height, &b_from_new);
        transform_flow(flow, counts, &new_from_b, b.width, b.height);
        Ok((rotated, new_from_b))
    }
}

/// The rotation augmentation of a pair, as recorded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RotationInfo {
    /// What was drawn.
    pub warp: RotationWarp,
    /// `new_b_from_b`, pixel-index coordinates.
    pub new_b_from_b: Homography,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::streams::{Stream, stream};

    /// The angle as a signed turn in `[-180, 180)`.
    fn signed(a: f64) -> f64 {
        (a + 180.0).rem_euclid(360.0) - 180.0
    }

    #[test]
    fn the_ramp_widens_the_range_linearly_then_draws_as_without_it() {
        let full = RotationConfig { enabled: true, ..RotationConfig::default() };
        let ramped = RotationConfig { ramp_pairs: 1000, ..full.clone() };
        assert_eq!(ramped.max_angle_deg(0), 0.0);
        assert_eq!(ramped.max_angle_deg(250), 45.0);
        assert_eq!(ramped.max_angle_deg(1000), 180.0);
        assert_eq!(full.max_angle_deg(0), 180.0);
        let (mut widest_early, mut widest_late) = (0.0f64, 0.0f64);
        for index in 0..2000u64 {
            let rng = || stream(7, index, Stream::Rotation);
            let (r, f) = (ramped.draw(index, &mut rng()), full.draw(index, &mut rng()));
            assert!((0.0..360.0).contains(&r.angle_deg), "pair {index}: {}", r.angle_deg);
            let limit = ramped.max_angle_deg(index);
            assert!(signed(r.angle_deg).abs() <= limit + 1e-9, "pair {index}: {} beyond {limit}", r.angle_deg);
            // Shear and perspective are drawn as without the ramp.
            assert_eq!((r.shear, r.perspective), (f.shear, f.perspective), "pair {index}");
            if index >= 1000 {
                assert_eq!(r, f, "pair {index}: after the ramp the draws are the unramped ones");
            }
            if index < 100 {
                widest_early = widest_early.max(signed(r.angle_deg).abs());
            } else if index < 1000 {
                widest_late = widest_late.max(signed(r.angle_deg).abs() / limit);
            }
        }
        assert!(widest_early <= 18.0, "the first tenth stays within 18 degrees: {widest_early}");
        assert!(widest_late > 0.95, "the draws fill the range: {widest_late}");
    }

    #[test]
    fn the_adaptive_range_grows_only_while_the_mean_ap_reaches_the_threshold() {
        let a = AdaptiveRange { start_deg: 10.0, step_deg: 2.0, window: 3, min_ap: 0.5 };
        assert_eq!(a.ranges(&[]), vec![10.0]);
        // Window means (up to 3 steps): 0.6, 0.6, 0.467, 0.333, 0.433, 0.667.
        let ranges = a.ranges(&[0.6, 0.6, 0.2, 0.2, 0.9, 0.9]);
        assert_eq!(ranges, vec![10.0, 12.0, 14.0, 14.0, 14.0, 14.0, 16.0]);
        // Capped at the full circle.
        let fast = AdaptiveRange { start_deg: 170.0, step_deg: 7.0, window: 1, min_ap: 0.0 };
        assert_eq!(fast.ranges(&[0.1, 0.1]), vec![170.0, 177.0, 180.0]);
        // draw_within is the scaled draw.
        let cfg = RotationConfig { enabled: true, ..RotationConfig::default() };
        for index in 0..200u64 {
            let rng = || stream(3, index, Stream::Rotation);
            let (w, full) = (cfg.draw_within(30.0, &mut rng()), cfg.draw_within(180.0, &mut rng()));
            assert!(signed(w.angle_deg).abs() <= 30.0 + 1e-9);
            assert_eq!(full, cfg.draw(index, &mut rng()), "the full range is the unramped draw");
            assert_eq!((w.shear, w.perspective), (full.shear, full.perspective));
        }
        let bad = RotationConfig { adaptive: Some(AdaptiveRange { window: 0, ..a.clone() }), ..cfg.clone() };
        assert!(bad.validate().is_err());
        let bad = RotationConfig { adaptive: Some(AdaptiveRange { min_ap: 2.0, ..a }), ..cfg };
        assert!(bad.validate().is_err());
    }
}
