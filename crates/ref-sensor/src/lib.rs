//! The drone camera after the rasteriser: what happens to the scene's light between the lens
//! and the image file.
//!
//! The rasteriser gives scene-referred linear RGB (an albedo-1 surface in full sun is about
//! `sun + sky`), metric depth and the pinhole intrinsics. [`develop`] turns that into the
//! 8-bit sRGB image a drone camera would store, in the order light meets each stage:
//!
//! 1. **Atmosphere** ([`Atmosphere`]): distance haze, Koschmieder's law. The transmittance
//!    over a ray of length `d` metres is `T = exp(-3.912 d / visibility_m)` (3.912 = -ln 0.02:
//!    at the meteorological visibility the contrast has fallen to 2 %), and the pixel becomes
//!    `L T + haze (1 - T)`. `d` is the distance along the pixel's ray, from the depth.
//! 2. **Motion blur** ([`blur`]): the camera translates by `velocity * exposure_time_s` while
//!    the shutter is open (centred on the pose); every pixel is the average of the image
//!    along the path its surface point traces (its length is `f * |v_xy| t / z` pixels for a
//!    translation across the optical axis), sampled every half pixel or finer. Sky (depth 0)
//!    is at infinity and does not move.
//!    Then the **lens** ([`lens`]): with distortion, the pinhole canvas is warped into the
//!    distorted image (OpenCV's radial-tangential model); later stages see the distorted grid.
//! 3. **Exposure and white balance**: multiplied by `2^exposure_ev` and the per-channel gains.
//! 4. **Vignetting**: `gain = 1 - s + s cos^4(theta)`, `theta` the angle of the pixel's ray
//!    from the optical axis, `s = vignetting_cos4` (1 = the natural cos^4 law).
//! 5. **Sensor** ([`noise`]): the linear value times `full_well_e` is the mean electron count
//!    `e`; the pixel reads `e + sqrt(e + read_noise_e^2) N(0, 1)` electrons (shot noise in the
//!    Gaussian limit of the Poisson law, plus Gaussian read noise), divided by the full well
//!    and clipped to [0, 1] (saturation). Channels are independent (no Bayer mosaic).
//! 6. **Tone curve** ([`ToneCurve`]) and 8-bit quantisation.
//! 7. **Codec** ([`Codec`]): PNG keeps the bytes; JPEG at a quality encodes and decodes them,
//!    so the stored pixels carry JPEG's artefacts (the dataset still stores them losslessly).
//!
//! With [`CameraEffects::default`] and no haze every stage is the identity and the output is
//! byte-identical to the rasteriser's own sRGB encoding ([`develop`] tests it).
//!
//! # Determinism
//! Noise draws from a PCG stream per image row seeded from `(noise_seed, row)`, so images are
//! bit-identical for any thread count.

pub mod blur;
pub mod lens;
pub mod noise;

pub use lens::RadTan;

use rayon::prelude::*;
use ref_raster::color::Encoder;
use serde::{Deserialize, Serialize};

/// Why an exposure could not be developed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SensorError {
    /// A setting is out of range; the field is named.
    #[error("{field}: {problem}")]
    Setting {
        /// The field, as in the conditions file (`camera.exposure_ev`).
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The buffers do not match the image size.
    #[error("image buffers: {0}")]
    Buffers(String),
    /// The JPEG codec failed.
    #[error("JPEG codec: {0}")]
    Codec(String),
}

/// The tone curve from linear light to the stored 8-bit values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "curve", deny_unknown_fields)]
pub enum ToneCurve {
    /// The sRGB transfer function (what the rasteriser writes).
    #[default]
    Srgb,
    /// A pure power law `out = in^(1 / gamma)`.
    Gamma {
        /// The display gamma, 1 to 3.
        gamma: f32,
    },
    /// Extended Reinhard (`x (1 + x / w^2) / (1 + x)`, `w` the linear value that maps to
    /// white), then sRGB: highlights roll off instead of clipping, as camera JPEG engines do.
    Reinhard {
        /// Linear value that maps to white, 1 to 16.
        white: f32,
    },
}

/// How images are stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "codec", deny_unknown_fields)]
pub enum Codec {
    /// Lossless.
    #[default]
    Png,
    /// JPEG (baseline, 4:2:0 as the `image` crate encodes it) at a quality.
    Jpeg {
        /// JPEG quality, 1 to 100.
        quality: u8,
    },
}

/// Sensor noise in electrons.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Electrons at saturation (linear value 1), 10 to 1e6. Small drone sensors hold about
    /// 5,000 to 20,000.
    pub full_well_e: f32,
    /// Read noise, electrons RMS, 0 to 1000.
    pub read_noise_e: f32,
}

/// The camera's photometric and sensor settings. Every default is the identity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraEffects {
    /// Exposure compensation in stops (EV), -8 to 8: the linear image times `2^exposure_ev`.
    pub exposure_ev: f32,
    /// White-balance gains on linear R, G, B, each 0.1 to 10.
    pub white_balance_gain_rgb: [f32; 3],
    /// Vignetting strength `s` in [0, 1]: `gain = 1 - s + s cos^4(theta)`.
    pub vignetting_cos4: f32,
    /// Shutter open time, seconds, 0 to 1 (0 = no motion blur).
    pub exposure_time_s: f32,
    /// Shot and read noise; `None` = noiseless.
    pub noise: Option<SensorNoise>,
    /// Lens distortion (OpenCV radial-tangential, [`lens`]); `None` = a pinhole. The
    /// coefficients are written to `intrinsics.json`.
    pub distortion: Option<RadTan>,
    /// Tone curve.
    pub tone: ToneCurve,
    /// Storage codec.
    pub codec: Codec,
}

impl Default for CameraEffects {
    fn default() -> Self {
        Self {
            exposure_ev: 0.0,
            white_balance_gain_rgb: [1.0; 3],
            vignetting_cos4: 0.0,
            exposure_time_s: 0.0,
            noise: None,
            distortion: None,
            tone: ToneCurve::Srgb,
            codec: Codec::Png,
        }
    }
}

/// Distance haze.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Atmosphere {
    /// Meteorological visibility, metres (100 m to 1000 km); `None` = clear air.
    pub visibility_m: Option<f32>,
    /// Linear radiance of the airlight (the haze's own colour), each 0 to 16.
    pub haze_rgb: [f32; 3],
}

impl Default for Atmosphere {
    fn default() -> Self {
        Self { visibility_m: None, haze_rgb: [0.55, 0.62, 0.72] }
    }
}

fn check(field: &str, value: f32, lo: f32, hi: f32) -> Result<(), SensorError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(SensorError::Setting { field: field.into(), problem: format!("{value} is outside {lo} to {hi}") })
    }
}

impl CameraEffects {
    /// Whether every stage is the identity (the rasteriser's image is stored as it is).
    pub fn is_identity(&self) -> bool {
        *self == CameraEffects::default()
    }

    /// Checks every field; the error names it (prefixed by `prefix`, e.g. `query.camera`).
    pub fn validate(&self, prefix: &str) -> Result<(), SensorError> {
        let f = |name: &str| format!("{prefix}.{name}");
        check(&f("exposure_ev"), self.exposure_ev, -8.0, 8.0)?;
        for (c, g) in ["r", "g", "b"].iter().zip(self.white_balance_gain_rgb) {
            check(&f(&format!("white_balance_gain_rgb.{c}")), g, 0.1, 10.0)?;
        }
        check(&f("vignetting_cos4"), self.vignetting_cos4, 0.0, 1.0)?;
        check(&f("exposure_time_s"), self.exposure_time_s, 0.0, 1.0)?;
        if let Some(n) = self.noise {
            check(&f("noise.full_well_e"), n.full_well_e, 10.0, 1e6)?;
            check(&f("noise.read_noise_e"), n.read_noise_e, 0.0, 1000.0)?;
        }
        if let Some(d) = &self.distortion {
            d.validate(&f("distortion"))?;
        }
        match self.tone {
            ToneCurve::Srgb => {}
            ToneCurve::Gamma { gamma } => check(&f("tone.gamma"), gamma, 1.0, 3.0)?,
            ToneCurve::Reinhard { white } => check(&f("tone.white"), white, 1.0, 16.0)?,
        }
        if let Codec::Jpeg { quality } = self.codec
            && !(1..=100).contains(&quality)
        {
            return Err(SensorError::Setting {
                field: f("codec.quality"),
                problem: format!("{quality} is outside 1 to 100"),
            });
        }
        Ok(())
    }
}

impl Atmosphere {
    /// Whether the air is clear.
    pub fn is_clear(&self) -> bool {
        self.visibility_m.is_none()
    }

    /// Checks every field; the error names it.
    pub fn validate(&self, prefix: &str) -> Result<(), SensorError> {
        if let Some(v) = self.visibility_m {
            check(&format!("{prefix}.visibility_m"), v, 100.0, 1e6)?;
        }
        for (c, g) in ["r", "g", "b"].iter().zip(self.haze_rgb) {
            check(&format!("{prefix}.haze_rgb.{c}"), g, 0.0, 16.0)?;
        }
        Ok(())
    }
}

/// Pinhole intrinsics in pixels (pixel centres at integer + 0.5, as the rasteriser's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels.
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
}

impl Pinhole {
    /// The pinhole of a rasteriser camera.
    pub fn of(camera: &ref_raster::Camera) -> Pinhole {
        Pinhole { fx_px: camera.fx_px, fy_px: camera.fy_px, cx_px: camera.cx_px, cy_px: camera.cy_px }
    }

    /// The ray direction (camera frame, z = 1) through pixel position `(u, v)`.
    #[inline]
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        [(u - self.cx_px) / self.fx_px, (v - self.cy_px) / self.fy_px, 1.0]
    }
}

/// One exposure: what the rasteriser saw, and how the camera moved.
#[derive(Clone, Copy, Debug)]
pub struct Exposure<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Scene-referred linear RGB, 3 floats per pixel, row-major, top row first.
    pub linear_rgb: &'a [f32],
    /// Depth along the optical axis, metres (0 = sky), one per pixel.
    pub depth_m: &'a [f32],
    /// The camera's intrinsics.
    pub pinhole: Pinhole,
    /// The camera's velocity in its own frame (x right, y down, z forward), m/s.
    pub velocity_in_camera_m_s: [f64; 3],
    /// Seed of this image's noise (derive it from the dataset seed and the image's name).
    pub noise_seed: u64,
    /// With lens distortion: the warp into the distorted image (the buffers above are then
    /// its pinhole canvas, [`lens::WarpMap::canvas`]).
    pub lens: Option<&'a lens::WarpMap>,
}

/// A developed image.
#[derive(Clone, Debug, PartialEq)]
pub struct Developed {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 8-bit sRGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// With lens distortion, the depth warped with the colour (else the input depth holds).
    pub depth_m: Option<Vec<f32>>,
}

/// Develops an exposure into 8-bit sRGB (3 bytes per pixel), applying the stages of the crate
/// docs in order.
pub fn develop(exposure: &Exposure<'_>, effects: &CameraEffects, air: &Atmosphere) -> Result<Developed, SensorError> {
    effects.validate("camera")?;
    air.validate("atmosphere")?;
    let (w, h) = (exposure.width as usize, exposure.height as usize);
    if exposure.linear_rgb.len() != w * h * 3 || exposure.depth_m.len() != w * h || w == 0 || h == 0 {
        return Err(SensorError::Buffers(format!(
            "{w}x{h} needs {} colour and {} depth values, has {} and {}",
            w * h * 3,
            w * h,
            exposure.linear_rgb.len(),
            exposure.depth_m.len()
        )));
    }
    let pin = exposure.pinhole;
    let mut rgb = exposure.linear_rgb.to_vec();

    // 1. Haze.
    if let Some(vis) = air.visibility_m {
        let beta = 3.912 / f64::from(vis);
        rgb.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
            for x in 0..w {
                let z = f64::from(exposure.depth_m[y * w + x]);
                if z <= 0.0 {
                    continue;
                }
                let r = pin.ray(x as f64 + 0.5, y as f64 + 0.5);
                let d = z * (r[0] * r[0] + r[1] * r[1] + 1.0).sqrt();
                let t = (-beta * d).exp() as f32;
                for c in 0..3 {
                    row[x * 3 + c] = row[x * 3 + c] * t + air.haze_rgb[c] * (1.0 - t);
                }
            }
        });
    }

    // 2. Motion blur.
    if effects.exposure_time_s > 0.0 {
        let v = exposure.velocity_in_camera_m_s;
        let t = f64::from(effects.exposure_time_s);
        rgb = blur::motion_blur(&rgb, exposure.depth_m, w, h, &pin, [v[0] * t, v[1] * t, v[2] * t]);
    }

    // The lens: the pinhole canvas warped into the distorted image.
    let (mut w, mut h, mut pin) = (w, h, pin);
    let mut warped_depth = None;
    match (&effects.distortion, exposure.lens) {
        (Some(_), Some(map)) => {
            if map.canvas != (exposure.width, exposure.height) {
                return Err(SensorError::Buffers(format!(
                    "the lens warp expects a {}x{} canvas, the exposure is {w}x{h}",
                    map.canvas.0, map.canvas.1
                )));
            }
            let (c, d) = map.warp(&rgb, exposure.depth_m);
            rgb = c;
            warped_depth = Some(d);
            (w, h, pin) = (map.width as usize, map.height as usize, map.pinhole);
        }
        (Some(_), None) => {
            return Err(SensorError::Buffers("lens distortion needs its warp map (Exposure::lens)".into()));
        }
        (None, _) => {}
    }

    // 3-4. Exposure, white balance, vignetting.
    let scale = 2f32.powf(effects.exposure_ev);
    let gains = effects.white_balance_gain_rgb.map(|g| g * scale);
    let s = effects.vignetting_cos4;
    if gains != [1.0; 3] || s > 0.0 {
        rgb.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
            for x in 0..w {
                let v = if s > 0.0 {
                    let r = pin.ray(x as f64 + 0.5, y as f64 + 0.5);
                    let cos2 = 1.0 / (r[0] * r[0] + r[1] * r[1] + 1.0);
                    (1.0 - f64::from(s) + f64::from(s) * cos2 * cos2) as f32
                } else {
                    1.0
                };
                for c in 0..3 {
                    row[x * 3 + c] *= gains[c] * v;
                }
            }
        });
    }

    // 5. Sensor noise and saturation.
    if let Some(n) = effects.noise {
        noise::add_noise(&mut rgb, w * 3, &n, exposure.noise_seed);
    }

    // 6. Tone curve and quantisation.
    let enc = Encoder::default();
    let bytes: Vec<u8> = match effects.tone {
        ToneCurve::Srgb => rgb.par_iter().map(|&l| enc.encode(l)).collect(),
        ToneCurve::Gamma { gamma } => {
            let inv = 1.0 / gamma;
            rgb.par_iter().map(|&l| quantise(l.clamp(0.0, 1.0).powf(inv))).collect()
        }
        ToneCurve::Reinhard { white } => {
            let w2 = white * white;
            rgb.par_iter()
                .map(|&l| {
                    let l = l.max(0.0);
                    enc.encode(l * (1.0 + l / w2) / (1.0 + l))
                })
                .collect()
        }
    };

    // 7. Codec.
    let rgb = match effects.codec {
        Codec::Png => bytes,
        Codec::Jpeg { quality } => jpeg_round_trip(&bytes, w as u32, h as u32, quality)?,
    };
    Ok(Developed { width: w as u32, height: h as u32, rgb, depth_m: warped_depth })
}

/// A display value in [0, 1] to a byte, rounded to nearest.
#[inline]
fn quantise(v: f32) -> u8 {
    if v.is_nan() { 0 } else { (v.clamp(0.0, 1.0) * 255.0).round() as u8 }
}

/// Encodes 8-bit RGB as JPEG at `quality` and decodes it again.
pub fn jpeg_round_trip(rgb: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>, SensorError> {
    let mut encoded = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut encoded, quality);
    enc.encode(rgb, width, height, image::ExtendedColorType::Rgb8).map_err(|e| SensorError::Codec(e.to_string()))?;
    let decoded = image::load_from_memory_with_format(&encoded, image::ImageFormat::Jpeg)
        .map_err(|e| SensorError::Codec(e.to_string()))?
        .into_rgb8();
    if decoded.width() != width || decoded.height() != height {
        return Err(SensorError::Codec(format!(
            "decoded {}x{}, encoded {width}x{height}",
            decoded.width(),
            decoded.height()
        )));
    }
    Ok(decoded.into_raw())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn pin(w: u32, h: u32) -> Pinhole {
        Pinhole { fx_px: 500.0, fy_px: 500.0, cx_px: f64::from(w) / 2.0, cy_px: f64::from(h) / 2.0 }
    }

    fn ramp(w: usize, h: usize) -> Vec<f32> {
        (0..w * h * 3).map(|i| (i % 997) as f32 / 996.0 * 1.2).collect()
    }

    #[test]
    fn identity_effects_equal_the_rasteriser_encoding() {
        let (w, h) = (37, 11);
        let lin = ramp(w, h);
        let depth = vec![10.0; w * h];
        let e = Exposure {
            width: w as u32,
            height: h as u32,
            linear_rgb: &lin,
            depth_m: &depth,
            pinhole: pin(w as u32, h as u32),
            velocity_in_camera_m_s: [5.0, 0.0, 0.0],
            noise_seed: 1,
            lens: None,
        };
        let out = develop(&e, &CameraEffects::default(), &Atmosphere::default()).unwrap().rgb;
        let want: Vec<u8> = lin.iter().map(|&l| ref_raster::color::encode(l)).collect();
        assert_eq!(out, want);
        // Negative control: half a stop changes it.
        let brighter = CameraEffects { exposure_ev: 0.5, ..CameraEffects::default() };
        assert_ne!(develop(&e, &brighter, &Atmosphere::default()).unwrap().rgb, want);
    }

    #[test]
    fn exposure_white_balance_and_vignetting_follow_their_laws() {
        let (w, h) = (64, 48);
        let lin = vec![0.1f32; w * h * 3];
        let depth = vec![10.0; w * h];
        let mut e = Exposure {
            width: w as u32,
            height: h as u32,
            linear_rgb: &lin,
            depth_m: &depth,
            pinhole: pin(w as u32, h as u32),
            velocity_in_camera_m_s: [0.0; 3],
            noise_seed: 1,
            lens: None,
        };
        e.pinhole.fx_px = 20.0;
        e.pinhole.fy_px = 20.0;
        let fx = CameraEffects {
            exposure_ev: 1.0,
            white_balance_gain_rgb: [1.0, 1.0, 2.0],
            vignetting_cos4: 1.0,
            tone: ToneCurve::Gamma { gamma: 1.0 },
            ..CameraEffects::default()
        };
        let out = develop(&e, &fx, &Atmosphere::default()).unwrap().rgb;
        // Centre pixel (32, 24) is 0.5 px off axis in each direction: cos^4 ~ 1.
        let at = |x: usize, y: usize, c: usize| f32::from(out[(y * w + x) * 3 + c]) / 255.0;
        assert!((at(32, 24, 0) - 0.2).abs() < 1.0 / 255.0);
        assert!((at(32, 24, 2) - 0.4).abs() < 1.0 / 255.0);
        // Corner pixel (0, 0): ray (-31.5, -23.5) / 20.
        let (rx, ry) = (-31.5f32 / 20.0, -23.5f32 / 20.0);
        let cos2 = 1.0 / (rx * rx + ry * ry + 1.0);
        assert!((at(0, 0, 0) - 0.2 * cos2 * cos2).abs() < 1.0 / 255.0, "{} vs {}", at(0, 0, 0), 0.2 * cos2 * cos2);
    }

    #[test]
    fn haze_follows_koschmieder() {
        let (w, h) = (4, 4);
        let lin = vec![0.0f32; w * h * 3];
        let mut depth = vec![1000.0f32; w * h];
        depth[0] = 0.0;
        let e = Exposure {
            width: 4,
            height: 4,
            linear_rgb: &lin,
            depth_m: &depth,
            pinhole: Pinhole { fx_px: 1e6, fy_px: 1e6, cx_px: 2.0, cy_px: 2.0 },
            velocity_in_camera_m_s: [0.0; 3],
            noise_seed: 0,
            lens: None,
        };
        let air = Atmosphere { visibility_m: Some(1000.0), haze_rgb: [1.0, 1.0, 1.0] };
        let fx = CameraEffects { tone: ToneCurve::Gamma { gamma: 1.0 }, ..CameraEffects::default() };
        let out = develop(&e, &fx, &air).unwrap().rgb;
        // At the visibility distance a black object has 98 % of the airlight.
        assert_eq!(out[3 * 5], (0.98f32 * 255.0).round() as u8);
        assert_eq!(out[0], 0, "sky keeps its own radiance");
    }

    #[test]
    fn bad_settings_name_the_field() {
        let bad = CameraEffects { exposure_time_s: -0.01, ..CameraEffects::default() };
        let e = bad.validate("query.camera").unwrap_err();
        assert!(e.to_string().starts_with("query.camera.exposure_time_s:"), "{e}");
        let nan = CameraEffects { exposure_ev: f32::NAN, ..CameraEffects::default() };
        assert!(nan.validate("c").unwrap_err().to_string().contains("exposure_ev"));
        let q = CameraEffects { codec: Codec::Jpeg { quality: 0 }, ..CameraEffects::default() };
        assert!(q.validate("c").unwrap_err().to_string().contains("codec.quality"));
        let air = Atmosphere { visibility_m: Some(5.0), ..Atmosphere::default() };
        assert!(air.validate("a").unwrap_err().to_string().contains("visibility_m"));
        let unknown = serde_json::from_str::<CameraEffects>(r#"{"exposure": 1}"#);
        assert!(unknown.unwrap_err().to_string().contains("unknown field"));
    }

    #[test]
    fn jpeg_changes_pixels_and_keeps_the_size() {
        let (w, h) = (32usize, 24usize);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| ((i * 37) % 251) as u8).collect();
        let out = jpeg_round_trip(&rgb, w as u32, h as u32, 50).unwrap();
        assert_eq!(out.len(), rgb.len());
        assert_ne!(out, rgb);
        let better = jpeg_round_trip(&rgb, w as u32, h as u32, 95).unwrap();
        let err = |o: &[u8]| o.iter().zip(&rgb).map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs()).sum::<f64>();
        assert!(err(&better) < err(&out), "quality 95 is closer than 50");
    }
}
