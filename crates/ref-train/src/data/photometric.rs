//! Photometric changes: the time-of-day tint of rendered views and R2D2-style jitter
//! (brightness, contrast, colour, noise) of synthetic pairs.
//!
//! Both are per-view, drawn from the pair's random streams, and use no transcendental function
//! per pixel (noise is triangular, from two uniforms), so they cost little and give the same
//! bytes everywhere.

use rand::Rng;
use rand_pcg::Pcg64;
use ref_features::RgbImage;
use serde::{Deserialize, Serialize};

use crate::TrainError;

/// Time-of-day tint: the light's colour temperature and level, applied in linear light.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TintConfig {
    /// Whether rendered views are tinted (each view its own time of day). Default true.
    pub enabled: bool,
    /// Largest warm (low sun: red up, blue down) or cool (dusk, overcast: blue up, red down)
    /// shift, as the fractional gain of the red and blue channels, 0 to 0.5. Default 0.15.
    pub max_temperature: f32,
    /// Darkest light level as a linear gain, (0, 1]; levels are uniform in
    /// `[min_level, max_level]`. Default 0.6.
    pub min_level: f32,
    /// Brightest light level as a linear gain, `min_level` to 2. Default 1.15.
    pub max_level: f32,
}

impl Default for TintConfig {
    fn default() -> Self {
        TintConfig { enabled: true, max_temperature: 0.15, min_level: 0.6, max_level: 1.15 }
    }
}

impl TintConfig {
    pub(crate) fn validate(&self, field: &str) -> Result<(), TrainError> {
        let ok = (0.0..=0.5).contains(&self.max_temperature)
            && self.min_level > 0.0
            && self.min_level <= 1.0
            && (self.min_level..=2.0).contains(&self.max_level);
        if ok {
            Ok(())
        } else {
            Err(TrainError::config(
                field,
                format!(
                    "max_temperature {} must be in [0, 0.5], min_level {} in (0, 1], max_level {} in [min_level, 2]",
                    self.max_temperature, self.min_level, self.max_level
                ),
            ))
        }
    }

    /// Draws one view's per-channel linear gains (always three draws, enabled or not, so the
    /// streams after it do not depend on this setting).
    pub(crate) fn draw(&self, rng: &mut Pcg64) -> [f32; 3] {
        let t: f32 = rng.random_range(-1.0..=1.0);
        let level: f32 = rng.random_range(0.0..=1.0);
        let green: f32 = rng.random_range(-1.0..=1.0);
        if !self.enabled {
            return [1.0; 3];
        }
        let level = self.min_level + level * (self.max_level - self.min_level);
        let k = t * self.max_temperature;
        [level * (1.0 + k), level * (1.0 + 0.2 * green * self.max_temperature), level * (1.0 - k)]
    }
}

/// Multiplies each channel by a gain in linear light (exact sRGB decode and encode).
pub(crate) fn apply_linear_gains(img: &mut RgbImage, gains: [f32; 3]) {
    if gains == [1.0; 3] {
        return;
    }
    let table = ref_raster::color::decode_table();
    let luts: [[u8; 256]; 3] =
        std::array::from_fn(|c| std::array::from_fn(|v| ref_raster::color::encode((table[v] * gains[c]).min(1.0))));
    for px in img.data.chunks_exact_mut(3) {
        for c in 0..3 {
            px[c] = luts[c][px[c] as usize];
        }
    }
}

/// R2D2-style photometric jitter of the second image of a synthetic pair, in display (sRGB)
/// values: `v' = contrast * (gain_c * v - mean) + mean + brightness + noise`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JitterConfig {
    /// Whether the jitter is applied. Default true.
    pub enabled: bool,
    /// Largest brightness offset, in 8-bit levels (uniform in `[-b, b]`), 0 to 128. Default 25.
    pub max_brightness: f32,
    /// Largest contrast change: the factor is uniform in `[1 - c, 1 + c]`, 0 to 0.9. Default 0.3.
    pub max_contrast: f32,
    /// Largest per-channel colour gain change (uniform in `[1 - g, 1 + g]`), 0 to 0.5.
    /// Default 0.1.
    pub max_colour: f32,
    /// Standard deviation of per-pixel, per-channel noise, in 8-bit levels, 0 to 32; each image
    /// gets a level uniform in `[0, noise_std]`. Default 4.
    pub noise_std: f32,
}

impl Default for JitterConfig {
    fn default() -> Self {
        JitterConfig { enabled: true, max_brightness: 25.0, max_contrast: 0.3, max_colour: 0.1, noise_std: 4.0 }
    }
}

impl JitterConfig {
    pub(crate) fn validate(&self, field: &str) -> Result<(), TrainError> {
        let ok = (0.0..=128.0).contains(&self.max_brightness)
            && (0.0..=0.9).contains(&self.max_contrast)
            && (0.0..=0.5).contains(&self.max_colour)
            && (0.0..=32.0).contains(&self.noise_std);
        if ok {
            Ok(())
        } else {
            Err(TrainError::config(
                field,
                format!(
                    "max_brightness {} (0-128), max_contrast {} (0-0.9), max_colour {} (0-0.5), noise_std {} (0-32)",
                    self.max_brightness, self.max_contrast, self.max_colour, self.noise_std
                ),
            ))
        }
    }

    /// Applies the jitter, drawing from `rng` (nothing is drawn when disabled).
    pub(crate) fn apply(&self, img: &mut RgbImage, rng: &mut Pcg64) {
        if !self.enabled {
            return;
        }
        let brightness = self.max_brightness * rng.random_range(-1.0f32..=1.0);
        let contrast = 1.0 + self.max_contrast * rng.random_range(-1.0f32..=1.0);
        let gains: [f32; 3] = std::array::from_fn(|_| 1.0 + self.max_colour * rng.random_range(-1.0f32..=1.0));
        let sigma = self.noise_std * rng.random_range(0.0f32..=1.0);
        let n = (img.data.len() / 3).max(1) as f32;
        let mean = img.data.iter().map(|&v| f32::from(v)).sum::<f32>() / (3.0 * n);
        // A triangular variable (u1 + u2 - 1) on [-1, 1] has variance 1/6.
        let scale = sigma * 6.0f32.sqrt();
        for px in img.data.chunks_exact_mut(3) {
            for c in 0..3 {
                let noise = if scale > 0.0 {
                    scale * (rng.random_range(0.0f32..1.0) + rng.random_range(0.0f32..1.0) - 1.0)
                } else {
                    0.0
                };
                let v = contrast * (gains[c] * f32::from(px[c]) - mean) + mean + brightness + noise;
                px[c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn disabled_changes_nothing_and_enabled_changes_colours() {
        let img = RgbImage { width: 4, height: 4, data: (0..48).map(|i| (i * 5) as u8).collect() };
        let mut rng = Pcg64::seed_from_u64(1);
        let mut a = img.clone();
        JitterConfig { enabled: false, ..JitterConfig::default() }.apply(&mut a, &mut rng);
        let gains = TintConfig { enabled: false, ..TintConfig::default() }.draw(&mut rng);
        apply_linear_gains(&mut a, gains);
        assert_eq!(a, img);
        let mut b = img.clone();
        JitterConfig::default().apply(&mut b, &mut rng);
        assert_ne!(b, img);
        let mut c = img.clone();
        apply_linear_gains(&mut c, [0.5, 1.0, 1.0]);
        assert!(c.pixel(3, 3)[0] < img.pixel(3, 3)[0] && c.pixel(3, 3)[1] == img.pixel(3, 3)[1]);
    }
}
