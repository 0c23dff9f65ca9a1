//! Rotation augmentation, the RoRD-style recipe: image `b` of a pair is rotated about its
//! centre by an angle uniform in `[0, 360)` degrees, with a small shear and perspective, and
//! the flow follows it. ReF is trained without it.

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
}

impl Default for RotationConfig {
    fn default() -> Self {
        RotationConfig { enabled: false, max_shear: 0.1, max_perspective: 0.05 }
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

    /// Draws the warp of one pair.
    pub fn draw(&self, rng: &mut Pcg64) -> RotationWarp {
        let angle_deg = rng.random_range(0.0..360.0);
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
