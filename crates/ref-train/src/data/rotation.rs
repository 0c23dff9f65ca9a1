//! Rotation augmentation, the RoRD-style recipe: image `b` of a pair is rotated about its
//! centre by an angle uniform in `[0, 360)` degrees, with a small shear and perspective, and
//! the flow follows it. ReF is trained without it.
//!
//! RoRD fine-tunes a pretrained D2-Net; a network trained from scratch on full-range rotations
//! from the first step matches so badly that R2D2's reliability term drives its reliability
//! to 0, and with it the term's gradient to the descriptors (measured: mean reliability 0.003
//! on a benchmark image after 275 steps). `ramp_pairs` is the from-scratch stand-in for the
//! pretraining: the range widens linearly from 0 to the full circle over the first pairs of
//! the stream.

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
}

impl Default for RotationConfig {
    fn default() -> Self {
        RotationConfig { enabled: false, max_shear: 0.1, max_perspective: 0.05, ramp_pairs: 0 }
    }
}

impl RotationConfig {
    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        for (field, v) in [("max_shear", self.max_shear), ("max_perspective", self.max_perspective)] {
            if !(v.is_finite() && (0.0..=0.5).contains(&v)) {
                return Err(TrainError::config(format!("rotation.{field}"), format!("{v} is outside [0, 0.5]")));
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
        let full = rng.random_range(0.0..360.0);
        let range = self.max_angle_deg(index);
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
}
