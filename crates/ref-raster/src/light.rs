//! Sunlight for [`crate::render_lit`]: the public [`SunLight`] and [`Illumination`], and
//! what shading needs of them per view ([`ViewLight`]).
//!
//! Lighting is not part of [`crate::RasterConfig`]: a dataset records one render config, while
//! the sun differs per flight.
//!
//! Shading of a lit render, for every material that is not unlit (textured or not):
//! `albedo * (sky_rgb + sun_rgb * max(0, n . l) * visibility)`, where albedo is base colour
//! factor * vertex colour * texture, `n` the interpolated vertex normal (the face normal for
//! meshes without normals; turned towards the viewer on back faces, as the legacy Lambert term),
//! `l` the unit direction to the sun and `visibility` in [0, 1] from the shadow map (see
//! `crate::shadow`; 1 without shadows). The clamped cosine is computed per vertex and
//! interpolated perspective-correctly. Unlit materials are drawn as by [`crate::render`].

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::RasterError;
use crate::shadow::ShadowMap;

/// Smallest and largest [`SunLight::shadow_map_px`].
pub const SHADOW_MAP_PX_RANGE: std::ops::RangeInclusive<u32> = 64..=8192;

/// Largest [`SunLight::shadow_filter_px`].
pub const MAX_SHADOW_FILTER_PX: f32 = 8.0;

/// Sunlight for a lit render, in linear RGB and scene-referred: an albedo-1 surface facing
/// the sun, unshadowed, gets `sun_rgb + sky_rgb` (values above 1 are kept in
/// [`crate::Frame::linear_rgb`] for a downstream exposure model and clamped in the 8-bit image).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SunLight {
    /// Direction towards the sun in the world frame (Y up; need not be unit length; finite and
    /// non-zero). A sun on or below the horizon (`y <= 0`) lights nothing: every surface
    /// gets the sky term only, as if the ground around the scene shadowed it.
    pub direction_to_sun: [f32; 3],
    /// Direct sunlight factor per channel, linear, >= 0.
    pub sun_rgb: [f32; 3],
    /// Ambient (sky) factor per channel, linear, >= 0; reaches every surface unshadowed.
    pub sky_rgb: [f32; 3],
    /// Cast shadows from a shadow map (otherwise visibility is 1 wherever `n . l > 0`).
    pub shadows: bool,
    /// Side of the square shadow map in texels, 64 to 8192. The map is fitted to what each view
    /// can see, so its texel size in metres depends on the view's footprint.
    pub shadow_map_px: u32,
    /// Radius of the percentage-closer filter in shadow-map texels, 0 to 8 (0: a single
    /// bilinearly weighted 2x2 comparison).
    pub shadow_filter_px: f32,
    /// Constant depth bias in metres, 0 to 100. The default 0.1 m is 2.5 times the worst-case
    /// depth error of the shadow map (4 cm, see `crate::shadow`) and below one pixel of
    /// contact-shadow shift at drone ground sampling distances (0.1 m / tan(elevation)).
    /// A slope-scaled term is added per pixel: `texel_m * (shadow_filter_px + 1) * tan(angle
    /// between n and l)`, the depth change of a plane across the filter footprint, with the
    /// tangent capped at 10.
    pub shadow_bias_m: f32,
}

impl Default for SunLight {
    fn default() -> Self {
        Self {
            direction_to_sun: [0.35, 1.0, 0.25],
            sun_rgb: [0.8, 0.78, 0.74],
            sky_rgb: [0.2, 0.22, 0.26],
            shadows: true,
            shadow_map_px: 1024,
            shadow_filter_px: 1.5,
            shadow_bias_m: 0.1,
        }
    }
}

impl SunLight {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), RasterError> {
        let bad = |field: &'static str, problem: String| Err(RasterError::Light { field, problem });
        let dir = Vec3::from(self.direction_to_sun);
        if !(dir.is_finite() && dir.length() > 0.0) {
            return bad("direction_to_sun", format!("{:?} is not a finite non-zero vector", self.direction_to_sun));
        }
        for (field, rgb) in [("sun_rgb", self.sun_rgb), ("sky_rgb", self.sky_rgb)] {
            if !rgb.iter().all(|c| c.is_finite() && *c >= 0.0) {
                return bad(field, format!("{rgb:?} is not finite and >= 0"));
            }
        }
        if !SHADOW_MAP_PX_RANGE.contains(&self.shadow_map_px) {
            return bad("shadow_map_px", format!("{} is outside {SHADOW_MAP_PX_RANGE:?}", self.shadow_map_px));
        }
        if !(self.shadow_filter_px.is_finite() && (0.0..=MAX_SHADOW_FILTER_PX).contains(&self.shadow_filter_px)) {
            return bad(
                "shadow_filter_px",
                format!("{} is outside [0, {MAX_SHADOW_FILTER_PX}]", self.shadow_filter_px),
            );
        }
        if !(self.shadow_bias_m.is_finite() && (0.0..=100.0).contains(&self.shadow_bias_m)) {
            return bad("shadow_bias_m", format!("{} is outside [0, 100]", self.shadow_bias_m));
        }
        Ok(())
    }

    /// Unit direction to the sun when it is above the horizon.
    pub(crate) fn above_horizon(&self) -> Option<Vec3> {
        let l = Vec3::from(self.direction_to_sun).normalize_or_zero();
        (l.y > 0.0).then_some(l)
    }
}

/// How a [`crate::render_lit`] call lights and returns its frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Illumination<'a> {
    /// The sun; `None` renders exactly as [`crate::render`] (bit for bit).
    pub sun: Option<&'a SunLight>,
    /// Also return [`crate::Frame::linear_rgb`]: the linear RGB before clamping and sRGB encoding.
    pub keep_linear: bool,
}

impl Illumination<'_> {
    /// Checks the sun, when there is one.
    pub fn validate(&self) -> Result<(), RasterError> {
        self.sun.map_or(Ok(()), SunLight::validate)
    }
}

/// What shading needs of the sun for one view.
#[derive(Debug)]
pub(crate) struct ViewLight {
    /// Direct sunlight (zero when the sun is below the horizon).
    pub sun_rgb: [f32; 3],
    pub sky_rgb: [f32; 3],
    /// The view's shadow map, when shadows are on, the sun is up and something is in view.
    pub shadow: Option<ShadowMap>,
}

impl ViewLight {
    /// The lighting factor `sky + sun * n_dot_l * visibility` per channel at a point of the view
    /// given as `(x * w, y * w, w)`: pixel position times camera-frame depth, and depth.
    #[inline]
    pub fn factor(&self, xw: f32, yw: f32, w: f32, n_dot_l: f32) -> [f32; 3] {
        let direct = if n_dot_l > 0.0 {
            n_dot_l * self.shadow.as_ref().map_or(1.0, |s| s.visibility(xw, yw, w, n_dot_l))
        } else {
            0.0
        };
        [
            self.sky_rgb[0] + self.sun_rgb[0] * direct,
            self.sky_rgb[1] + self.sun_rgb[1] * direct,
            self.sky_rgb[2] + self.sun_rgb[2] * direct,
        ]
    }
}
