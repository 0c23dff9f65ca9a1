//! Flight conditions drawn per training view: the sun (direction, intensity, colour) with
//! cast shadows, the camera (exposure, white balance, vignetting, tone curve, shot and read
//! noise, motion blur, JPEG) and distance haze, from the same `ref-conditions` model that
//! `ref-dataset render --conditions` renders the benchmark's flights with.
//!
//! Each view of a rendered pair draws its own conditions (a revisit under other light and
//! through another camera); a synthetic pair's source view draws one. Nothing here moves a
//! pixel: lens distortion is left out (the flow is computed for the pinhole cameras), and the
//! depth the flow comes from is the rasteriser's. Motion blur smears along the drone's
//! heading, as the benchmark's does, by at most a few pixels.
//!
//! The draws come from their own stream ([`crate::data::streams::Stream::Conditions`]), so
//! turning conditions on leaves every pose, crop and homography of a pair as it was.

use rand::Rng;
use rand_pcg::Pcg64;
use ref_conditions::{
    Atmosphere, CameraEffects, Codec, Conditions, Light, LightModel, SensorNoise, SunPosition, ToneCurve,
};
use ref_raster::{Camera, Frame, Illumination};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::city::City;
use crate::data::view::{ViewConfig, ViewPose};

/// The ranges each view's conditions are drawn from (uniform unless said otherwise). The
/// defaults span the benchmark's presets from `lit` to `hard` (a sun from 15 to 70 degrees
/// high, -1.5 to +0.7 EV, 2,500 to 20,000 e- full wells, JPEG 55 to 95, 2 to 20 km of
/// visibility) so that no preset's query lies outside what training saw.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConditionsConfig {
    /// Whether views are rendered under drawn conditions; otherwise they are the rasteriser's
    /// plain (unlit) images, as before conditions existed. Default false.
    pub enabled: bool,
    /// Sun elevation above the horizon, degrees, `[low, high]` within 1 to 90 (the azimuth is
    /// uniform over the circle). Default 15 to 70.
    pub sun_elevation_deg: [f64; 2],
    /// Sun irradiance relative to display white, within 0 to 20. Default 0.6 to 1.1.
    pub sun_intensity: [f32; 2],
    /// Sky (ambient) irradiance relative to display white, within 0 to 20. Default 0.2 to 0.45.
    pub sky_intensity: [f32; 2],
    /// How far the sun's colour goes from the midday colour towards the evening one (the
    /// presets' `[1, 0.86, 0.7]`), 0 to 1. Default 1.
    pub max_warmth: f32,
    /// Share of views whose sun casts shadows, 0 to 1. Default 1.
    pub shadows_probability: f64,
    /// Exposure compensation, stops, within -8 to 8. Default -1.5 to 0.7.
    pub exposure_ev: [f32; 2],
    /// Largest white-balance error: the red and blue gains are each `exp(u)` with `u`
    /// uniform in `[-ln(1 + m), ln(1 + m)]`, 0 to 1. Default 0.15.
    pub max_white_balance: f32,
    /// Largest vignetting strength (`cos^4` weight), 0 to 1. Default 0.7.
    pub max_vignetting: f32,
    /// Share of views developed with the Reinhard tone curve (white 2) instead of plain sRGB,
    /// 0 to 1. Default 0.5.
    pub reinhard_probability: f64,
    /// Sensor full well, electrons at display white, log-uniform, within 100 to 1e6. Default
    /// 2,500 to 20,000.
    pub full_well_e: [f32; 2],
    /// Read noise, electrons, within 0 to 100. Default 4 to 12.
    pub read_noise_e: [f32; 2],
    /// Share of views with motion blur, 0 to 1. Default 0.3.
    pub blur_probability: f64,
    /// Longest exposure of a blurred view, seconds (uniform from 0), 0 to 0.1. Default 1/30.
    pub max_exposure_time_s: f32,
    /// The drone's speed along its heading during a blurred view's exposure, m/s, 0 to 30.
    /// Default 12.
    pub speed_m_s: f64,
    /// Share of views stored as JPEG, 0 to 1. Default 0.5.
    pub jpeg_probability: f64,
    /// JPEG quality, `[low, high]` within 1 to 100. Default 55 to 95.
    pub jpeg_quality: [u8; 2],
    /// Share of views seen through haze, 0 to 1. Default 0.5.
    pub haze_probability: f64,
    /// Meteorological visibility of a hazy view, metres, log-uniform, within 100 to 1e6.
    /// Default 2,000 to 20,000.
    pub visibility_m: [f32; 2],
    /// Phase conditions in over the first this many pairs: pair `i` is rendered under drawn
    /// conditions with probability `min(1, (i + 1) / ramp_pairs)`, otherwise plainly (0: every
    /// pair from the first). R2D2's loss pushes the reliability to 0 wherever AP is below its
    /// `base`, which on hard pairs is everywhere at the start (measured: RoRD-style's mean
    /// reliability fell to 0.02 in 100 steps under full conditions).
    pub ramp_pairs: u64,
}

impl Default for ConditionsConfig {
    fn default() -> Self {
        ConditionsConfig {
            enabled: false,
            sun_elevation_deg: [15.0, 70.0],
            sun_intensity: [0.6, 1.1],
            sky_intensity: [0.2, 0.45],
            max_warmth: 1.0,
            shadows_probability: 1.0,
            exposure_ev: [-1.5, 0.7],
            max_white_balance: 0.15,
            max_vignetting: 0.7,
            reinhard_probability: 0.5,
            full_well_e: [2_500.0, 20_000.0],
            read_noise_e: [4.0, 12.0],
            blur_probability: 0.3,
            max_exposure_time_s: 1.0 / 30.0,
            speed_m_s: 12.0,
            jpeg_probability: 0.5,
            jpeg_quality: [55, 95],
            haze_probability: 0.5,
            visibility_m: [2_000.0, 20_000.0],
            ramp_pairs: 0,
        }
    }
}

/// The sun's colour at midday and in the evening (the presets' `lit` and `hard`).
const MIDDAY: [f32; 3] = [1.0, 0.97, 0.92];
const EVENING: [f32; 3] = [1.0, 0.86, 0.7];

fn lerp(range: [f32; 2], t: f32) -> f32 {
    range[0] + (range[1] - range[0]) * t
}

fn log_lerp(range: [f32; 2], t: f32) -> f32 {
    (range[0].ln() + (range[1].ln() - range[0].ln()) * t).exp()
}

impl ConditionsConfig {
    /// The default: off, with the default ranges. Left out of saved configs, so the configs
    /// (and fingerprints) of runs made before conditions existed are unchanged.
    pub fn is_default(&self) -> bool {
        *self == ConditionsConfig::default()
    }

    /// On, with the default ranges (`train --conditions random`).
    pub fn random() -> ConditionsConfig {
        ConditionsConfig { enabled: true, ..ConditionsConfig::default() }
    }

    /// Checks every field; the error names it (`conditions.exposure_ev`).
    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        let bad = |field: &str, problem: String| Err(TrainError::config(format!("conditions.{field}"), problem));
        let pair = |field: &str, r: [f64; 2], lo: f64, hi: f64| -> Result<(), TrainError> {
            if r.iter().all(|v| v.is_finite() && (lo..=hi).contains(v)) && r[0] <= r[1] {
                Ok(())
            } else {
                bad(field, format!("[{}, {}] must be within {lo} to {hi}, low first", r[0], r[1]))
            }
        };
        let f = |r: [f32; 2]| r.map(f64::from);
        pair("sun_elevation_deg", self.sun_elevation_deg, 1.0, 90.0)?;
        pair("sun_intensity", f(self.sun_intensity), 0.0, 20.0)?;
        pair("sky_intensity", f(self.sky_intensity), 0.0, 20.0)?;
        pair("exposure_ev", f(self.exposure_ev), -8.0, 8.0)?;
        pair("full_well_e", f(self.full_well_e), 100.0, 1e6)?;
        pair("read_noise_e", f(self.read_noise_e), 0.0, 100.0)?;
        pair("visibility_m", f(self.visibility_m), 100.0, 1e6)?;
        pair("jpeg_quality", self.jpeg_quality.map(f64::from), 1.0, 100.0)?;
        for (field, v, hi) in [
            ("max_warmth", f64::from(self.max_warmth), 1.0),
            ("max_white_balance", f64::from(self.max_white_balance), 1.0),
            ("max_vignetting", f64::from(self.max_vignetting), 1.0),
            ("max_exposure_time_s", f64::from(self.max_exposure_time_s), 0.1),
            ("speed_m_s", self.speed_m_s, 30.0),
            ("shadows_probability", self.shadows_probability, 1.0),
            ("reinhard_probability", self.reinhard_probability, 1.0),
            ("blur_probability", self.blur_probability, 1.0),
            ("jpeg_probability", self.jpeg_probability, 1.0),
            ("haze_probability", self.haze_probability, 1.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return bad(field, format!("{v} is outside 0 to {hi}"));
            }
        }
        // The extremes must also be valid conditions for the renderer and the camera model.
        for t in [0.0, 1.0] {
            let c = self.at(t);
            c.validate("conditions").map_err(|e| TrainError::config("conditions", e.to_string()))?;
        }
        Ok(())
    }

    /// The conditions with every drawn quantity at fraction `t` of its range and every
    /// optional stage on (for validation).
    fn at(&self, t: f32) -> Conditions {
        let u = [t; 16];
        self.build(&u, [true; 5], 0)
    }

    /// Whether pair `index` is rendered under conditions, from a uniform `u` in [0, 1) drawn
    /// for it ([`Self::ramp_pairs`]).
    pub(crate) fn applies_to(&self, index: u64, u: f64) -> bool {
        self.enabled && (self.ramp_pairs == 0 || u < ((index + 1) as f64 / self.ramp_pairs as f64).min(1.0))
    }

    /// Draws one view's conditions (always the same number of draws, enabled or not, so
    /// the streams after it do not depend on this setting).
    pub(crate) fn draw(&self, rng: &mut Pcg64) -> Option<Conditions> {
        let mut u = [0f32; 16];
        for v in &mut u {
            *v = rng.random_range(0.0..1.0);
        }
        let mut on = [false; 5];
        let p = [
            self.shadows_probability,
            self.reinhard_probability,
            self.blur_probability,
            self.jpeg_probability,
            self.haze_probability,
        ];
        for (o, p) in on.iter_mut().zip(p) {
            *o = rng.random::<f64>() < p;
        }
        let seed = rng.random::<u64>();
        self.enabled.then(|| self.build(&u, on, seed))
    }

    /// The conditions of uniform draws `u` and stage switches `on` (shadows, Reinhard, blur,
    /// JPEG, haze).
    fn build(&self, u: &[f32; 16], on: [bool; 5], seed: u64) -> Conditions {
        let [shadows, reinhard, blur, jpeg, haze] = on;
        let el = self.sun_elevation_deg;
        let warmth = u[3] * self.max_warmth;
        let sun_colour_rgb: [f32; 3] = std::array::from_fn(|c| MIDDAY[c] + (EVENING[c] - MIDDAY[c]) * warmth);
        let light = Light {
            model: LightModel::Sun,
            sun: SunPosition::angles(f64::from(u[0]) * 360.0, el[0] + (el[1] - el[0]) * f64::from(u[1])),
            sun_intensity: lerp(self.sun_intensity, u[2]),
            sun_colour_rgb,
            sky_intensity: lerp(self.sky_intensity, u[4]),
            shadows,
            ..Light::default()
        };
        let wb = (1.0 + self.max_white_balance).ln();
        let gain = |v: f32| ((2.0 * v - 1.0) * wb).exp();
        let q = self.jpeg_quality.map(f32::from);
        let camera = CameraEffects {
            exposure_ev: lerp(self.exposure_ev, u[5]),
            white_balance_gain_rgb: [gain(u[6]), 1.0, gain(u[7])],
            vignetting_cos4: u[8] * self.max_vignetting,
            exposure_time_s: if blur { u[9] * self.max_exposure_time_s } else { 0.0 },
            noise: Some(SensorNoise {
                full_well_e: log_lerp(self.full_well_e, u[10]),
                read_noise_e: lerp(self.read_noise_e, u[11]),
            }),
            distortion: None,
            tone: if reinhard { ToneCurve::Reinhard { white: 2.0 } } else { ToneCurve::default() },
            codec: if jpeg { Codec::Jpeg { quality: lerp(q, u[12]).round() as u8 } } else { Codec::default() },
        };
        let atmosphere =
            Atmosphere { visibility_m: haze.then(|| log_lerp(self.visibility_m, u[13])), ..Atmosphere::default() };
        Conditions {
            name: "training".into(),
            seed,
            light,
            camera,
            atmosphere,
            viewpoint: ref_conditions::Viewpoint { speed_m_s: self.speed_m_s, ..Default::default() },
            ..Conditions::default()
        }
    }
}

/// Renders a view under `conditions` and develops it: lit by its sun (with shadows), through
/// its air and camera. The frame's `rgb` is the developed 8-bit image; its depth and ids are
/// the rasteriser's.
pub(crate) fn render_under(
    city: &City,
    view: &ViewConfig,
    pose: &ViewPose,
    camera: &Camera,
    conditions: &Conditions,
) -> Result<Frame, TrainError> {
    let sun = ref_capture::conditions::sun_light(conditions, true)?;
    let illum = Illumination { sun: sun.as_ref(), keep_linear: true };
    let mut frame = ref_raster::render_lit(&city.raster, camera, &view.raster(), &illum)?;
    let linear = frame
        .linear_rgb
        .as_deref()
        .ok_or_else(|| TrainError::config("conditions", "the rasteriser returned no linear image"))?;
    // The drone flies along its heading (as the benchmark's flights do); in the camera frame
    // (OpenCV: x right, y down, z forward) that velocity is camera_from_world times the world's.
    let world = ref_capture::conditions::velocity_m_s(&pose.drone(), conditions.viewpoint.speed_m_s);
    let v = camera.world_from_camera.matrix3.transpose() * world;
    let exposure = ref_sensor::Exposure {
        width: frame.width,
        height: frame.height,
        linear_rgb: linear,
        depth_m: &frame.depth_m,
        pinhole: ref_sensor::Pinhole::of(camera),
        velocity_in_camera_m_s: [v.x, v.y, v.z],
        noise_seed: conditions.seed,
        lens: None,
    };
    let d = ref_sensor::develop(&exposure, &conditions.camera, &conditions.atmosphere)
        .map_err(|e| TrainError::config("conditions", e.to_string()))?;
    frame.rgb = d.rgb;
    frame.linear_rgb = None;
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::streams::{Stream, stream};

    #[test]
    fn defaults_and_their_extremes_are_valid_and_bad_ranges_are_named() {
        ConditionsConfig::default().validate().unwrap_or_else(|e| panic!("{e}"));
        let bad = |c: ConditionsConfig, field: &str| {
            let e = c.validate().err().unwrap_or_else(|| panic!("{field}: accepted"));
            assert!(e.to_string().contains(field), "{field}: {e}");
        };
        let d = ConditionsConfig::default;
        bad(ConditionsConfig { sun_elevation_deg: [50.0, 20.0], ..d() }, "sun_elevation_deg");
        bad(ConditionsConfig { sun_elevation_deg: [0.0, 20.0], ..d() }, "sun_elevation_deg");
        bad(ConditionsConfig { exposure_ev: [f32::NAN, 0.0], ..d() }, "exposure_ev");
        bad(ConditionsConfig { jpeg_probability: 1.5, ..d() }, "jpeg_probability");
        bad(ConditionsConfig { max_exposure_time_s: -0.01, ..d() }, "max_exposure_time_s");
        bad(ConditionsConfig { jpeg_quality: [0, 90], ..d() }, "jpeg_quality");
    }

    #[test]
    fn a_ramp_phases_conditions_in_linearly() {
        let c = ConditionsConfig { ramp_pairs: 1000, ..ConditionsConfig::random() };
        let mut rng = stream(5, 0, Stream::Conditions);
        let on = |range: std::ops::Range<u64>, rng: &mut Pcg64| {
            range.clone().filter(|&i| c.applies_to(i, rng.random::<f64>())).count() as f64
                / (range.end - range.start) as f64
        };
        let (early, late, after) = (on(0..200, &mut rng), on(800..1000, &mut rng), on(1000..1200, &mut rng));
        assert!(early < 0.2 && late > 0.8 && after == 1.0, "{early} {late} {after}");
        assert!(!ConditionsConfig { ramp_pairs: 10, ..ConditionsConfig::default() }.applies_to(50, 0.0), "off is off");
        assert!(ConditionsConfig::random().applies_to(0, 0.999), "no ramp: every pair");
    }

    #[test]
    fn draws_are_deterministic_span_the_ranges_and_cost_the_same_draws_when_disabled() {
        let on = ConditionsConfig { enabled: true, ..ConditionsConfig::default() };
        let draw = |c: &ConditionsConfig, i| {
            let mut rng = stream(3, i, Stream::Conditions);
            let got = c.draw(&mut rng);
            (got, rng.random::<u64>())
        };
        let (a, after_a) = draw(&on, 0);
        assert_eq!(draw(&on, 0).0, a);
        let (none, after_none) = draw(&ConditionsConfig::default(), 0);
        assert!(none.is_none());
        assert_eq!(after_a, after_none, "the stream after the draw does not depend on `enabled`");
        let draws: Vec<Conditions> = (0..400).map(|i| draw(&on, i).0.unwrap_or_default()).collect();
        for c in &draws {
            c.validate("drawn").unwrap_or_else(|e| panic!("{e}"));
            let (_, el) = c.light.sun.resolve("sun").unwrap_or_else(|e| panic!("{e}"));
            assert!((15.0..=70.0).contains(&el), "{el}");
            assert!((-1.5..=0.7).contains(&c.camera.exposure_ev));
            assert!(c.camera.distortion.is_none(), "nothing may move a pixel");
        }
        let share = |f: &dyn Fn(&Conditions) -> bool| draws.iter().filter(|c| f(c)).count() as f64 / 400.0;
        assert!((share(&|c| matches!(c.camera.codec, Codec::Jpeg { .. })) - 0.5).abs() < 0.1);
        assert!((share(&|c| c.atmosphere.visibility_m.is_some()) - 0.5).abs() < 0.1);
        assert!((share(&|c| c.camera.exposure_time_s > 0.0) - 0.3).abs() < 0.1);
        assert!(share(&|c| c.camera.exposure_ev < -1.0) > 0.1 && share(&|c| c.camera.exposure_ev > 0.3) > 0.1);
        assert!(share(&|c| c.light.sun_colour_rgb[2] < 0.75) > 0.05, "some evening suns");
    }
}
