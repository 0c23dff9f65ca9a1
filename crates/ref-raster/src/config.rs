//! Rendering settings: one [`RasterConfig`] with documented units and defaults.

use serde::{Deserialize, Serialize};

use crate::error::RasterError;

/// How the samples of a pixel are shaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AntiAliasing {
    /// Multisampling: coverage and depth per sample, shading once per pixel and triangle
    /// (at the pixel centre, or at the first covered sample when the centre is outside the
    /// triangle: centroid-style, so texture atlases do not bleed across chart seams).
    Msaa,
    /// Supersampling: every sample is shaded on its own (texture detail anti-aliased too).
    Ssaa,
}

/// Which faces are dropped before rasterisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CullMode {
    /// Draw both sides (photogrammetry meshes are often seen from behind).
    None,
    /// Drop faces seen from behind (counter-clockwise is the front, glTF convention).
    Back,
    /// Drop back faces of single-sided materials only (the glTF `doubleSided` rule).
    Material,
}

/// Whose texture filters are used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterPolicy {
    /// Trilinear (plus anisotropy when enabled) for every texture, whatever its sampler says:
    /// the right choice for datasets, where aliasing is noise for feature matchers.
    Quality,
    /// The asset's sampler filters (nearest/linear, with or without mipmaps), as a glTF viewer.
    Asset,
}

/// Settings for [`crate::render`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RasterConfig {
    /// Samples per pixel: 1, 2, 4, 8 or 16 (standard D3D sample positions).
    pub samples: u32,
    /// Multisampling or supersampling.
    pub antialiasing: AntiAliasing,
    /// Build and use mipmaps.
    pub mipmaps: bool,
    /// Maximum anisotropy (1 disables anisotropic filtering; at most 16).
    pub max_anisotropy: u32,
    /// Texture filter policy.
    pub filter_policy: FilterPolicy,
    /// Face culling.
    pub cull: CullMode,
    /// Background colour where nothing is drawn, 8-bit sRGB.
    pub sky_srgb: [u8; 3],
    /// Direction towards the sun in the world frame (need not be unit length), for Lambert
    /// shading of untextured lit materials.
    pub sun_direction: [f32; 3],
    /// Ambient fraction of Lambert shading, in [0, 1].
    pub ambient: f32,
    /// Side of the square screen tiles that bin triangles and run in parallel, in pixels
    /// (even, 8 to 512). Does not change the output.
    pub tile_px: u32,
}

impl Default for RasterConfig {
    fn default() -> Self {
        Self {
            samples: 4,
            antialiasing: AntiAliasing::Msaa,
            mipmaps: true,
            max_anisotropy: 1,
            filter_policy: FilterPolicy::Quality,
            cull: CullMode::None,
            sky_srgb: [142, 178, 218],
            sun_direction: [0.35, 1.0, 0.25],
            ambient: 0.35,
            tile_px: 64,
        }
    }
}

impl RasterConfig {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), RasterError> {
        let bad = |field: &'static str, problem: String| Err(RasterError::Config { field, problem });
        if !matches!(self.samples, 1 | 2 | 4 | 8 | 16) {
            return bad("samples", format!("{} is not one of 1, 2, 4, 8, 16", self.samples));
        }
        if !(1..=16).contains(&self.max_anisotropy) {
            return bad("max_anisotropy", format!("{} is outside 1..=16", self.max_anisotropy));
        }
        if !(self.ambient.is_finite() && (0.0..=1.0).contains(&self.ambient)) {
            return bad("ambient", format!("{} is outside [0, 1]", self.ambient));
        }
        let sun = glam::Vec3::from(self.sun_direction);
        if !(sun.is_finite() && sun.length() > 0.0) {
            return bad("sun_direction", format!("{:?} is not a finite non-zero vector", self.sun_direction));
        }
        if !self.tile_px.is_multiple_of(2) || !(8..=512).contains(&self.tile_px) {
            return bad("tile_px", format!("{} is not an even number in 8..=512", self.tile_px));
        }
        Ok(())
    }
}

/// Sample positions within a pixel in 1/256 pixel units from the pixel's top-left corner
/// (the standard D3D 10.1 patterns, given there in 1/16 pixel from the centre).
pub(crate) fn sample_positions(samples: u32) -> &'static [[i64; 2]] {
    const fn p(x: i64, y: i64) -> [i64; 2] {
        [128 + 16 * x, 128 + 16 * y]
    }
    const S1: [[i64; 2]; 1] = [p(0, 0)];
    const S2: [[i64; 2]; 2] = [p(4, 4), p(-4, -4)];
    const S4: [[i64; 2]; 4] = [p(-2, -6), p(6, -2), p(-6, 2), p(2, 6)];
    const S8: [[i64; 2]; 8] = [p(1, -3), p(-1, 3), p(5, 1), p(-3, -5), p(-5, 5), p(-7, -1), p(3, 7), p(7, -7)];
    const S16: [[i64; 2]; 16] = [
        p(1, 1),
        p(-1, -3),
        p(-3, 2),
        p(4, -1),
        p(-5, -2),
        p(2, 5),
        p(5, 3),
        p(3, -5),
        p(-2, 6),
        p(0, -7),
        p(-4, -6),
        p(-6, 4),
        p(-8, 0),
        p(7, -4),
        p(6, 7),
        p(-7, -8),
    ];
    match samples {
        1 => &S1,
        2 => &S2,
        8 => &S8,
        16 => &S16,
        _ => &S4,
    }
}
