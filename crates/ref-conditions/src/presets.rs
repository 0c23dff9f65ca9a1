//! Named pairs of flight conditions, from the paper's setup to a hard revisit.
//!
//! Every preset but `identical` keeps the reference flight at one base (`lit`: a midsummer
//! morning at Helsinki's latitude, sun-lit with shadows, a clean camera) and changes the
//! query flight: one thing at a time (`time-of-day`, `exposure`, `noise`, `blur`, `jpeg`,
//! `altitude`, `attitude`, `haze`, `lens`, `cars`, `crossing-45`), or graded mixes of all of them (`mild`, `revisit`,
//! `hard`), so a reader sees which change costs which method what.

use serde::Serialize;

use ref_synth::CarChanges;

use crate::{
    Atmosphere, CameraEffects, Codec, Conditions, Flight, Light, LightModel, RadTan, SceneChanges, SensorNoise,
    SunPosition, ToneCurve, Viewpoint,
};

/// Conditions for both flights of a dataset.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Preset {
    /// Its name (`identical`, `revisit`, ...).
    pub name: String,
    /// One sentence on what changes between the flights.
    pub description: String,
    /// The reference flight's conditions.
    pub reference: Conditions,
    /// The query flight's conditions.
    pub query: Conditions,
}

impl Preset {
    /// The conditions of one flight.
    pub fn for_flight(&self, flight: Flight) -> &Conditions {
        match flight {
            Flight::Reference => &self.reference,
            Flight::Query => &self.query,
        }
    }
}

/// Latitude of Helsinki, degrees north (the real photogrammetry tiles' city).
const LATITUDE_DEG: f64 = 60.17;
/// Midsummer.
const DAY: f64 = 172.0;

fn sunlit(solar_time_h: f64) -> Light {
    Light { model: LightModel::Sun, sun: SunPosition::solar(LATITUDE_DEG, DAY, solar_time_h), ..Light::default() }
}

/// A clean camera: sRGB, a large-sensor noise floor, lossless.
fn clean_camera() -> CameraEffects {
    CameraEffects { noise: Some(SensorNoise { full_well_e: 20_000.0, read_noise_e: 4.0 }), ..CameraEffects::default() }
}

fn base() -> Conditions {
    Conditions { light: sunlit(10.5), camera: clean_camera(), seed: 1, ..Conditions::default() }
}

struct Change {
    cars: Option<CarChanges>,
    solar_time_h: Option<f64>,
    sun_colour_rgb: Option<[f32; 3]>,
    camera: Option<CameraEffects>,
    air: Option<Atmosphere>,
    view: Option<Viewpoint>,
}

const NONE: Change =
    Change { cars: None, solar_time_h: None, sun_colour_rgb: None, camera: None, air: None, view: None };

fn query(change: Change) -> Conditions {
    let mut c = base();
    c.seed = 2;
    if let Some(t) = change.solar_time_h {
        c.light = sunlit(t);
    }
    if let Some(rgb) = change.sun_colour_rgb {
        c.light.sun_colour_rgb = rgb;
    }
    if let Some(cam) = change.camera {
        c.camera = cam;
    }
    if let Some(air) = change.air {
        c.atmosphere = air;
    }
    if let Some(v) = change.view {
        c.viewpoint = v;
    }
    c.scene_changes = SceneChanges { parked_cars: change.cars };
    c
}

fn cars(seed: u64, fraction: f32) -> Option<CarChanges> {
    Some(CarChanges { seed, removed_fraction: fraction, moved_fraction: fraction, added_fraction: fraction })
}

fn preset(name: &str, description: &str, reference: Conditions, query: Conditions) -> Preset {
    let mut p = Preset { name: name.into(), description: description.into(), reference, query };
    p.reference.name = format!("{name}/reference");
    p.query.name = format!("{name}/query");
    p
}

fn noise(full_well_e: f32, read_noise_e: f32) -> Option<SensorNoise> {
    Some(SensorNoise { full_well_e, read_noise_e })
}

fn haze(visibility_m: f32) -> Atmosphere {
    Atmosphere { visibility_m: Some(visibility_m), ..Atmosphere::default() }
}

/// Every preset, in order from the paper's setup to the hardest.
pub fn presets() -> Vec<Preset> {
    let cam = clean_camera();
    let view = Viewpoint::default();
    let evening = [1.0, 0.86, 0.7];
    vec![
        preset(
            "identical",
            "the paper's setup: both flights unlit, no camera effects, clear air (the renderer's plain images)",
            Conditions::default(),
            Conditions::default(),
        ),
        preset("lit", "both flights sun-lit at 10:30 with shadows, the same clean camera", base(), {
            let mut q = base();
            q.seed = 2;
            q
        }),
        preset(
            "time-of-day",
            "queries at 16:30 instead of 10:30: the sun moves from south-east to west, shadows turn",
            base(),
            query(Change { solar_time_h: Some(16.5), ..NONE }),
        ),
        preset(
            "exposure",
            "queries 1 stop under-exposed with a warm white balance",
            base(),
            query(Change {
                camera: Some(CameraEffects { exposure_ev: -1.0, white_balance_gain_rgb: [1.15, 1.0, 0.82], ..cam }),
                ..NONE
            }),
        ),
        preset(
            "noise",
            "queries from a small sensor at high gain (3,000 e- full well, 12 e- read noise)",
            base(),
            query(Change { camera: Some(CameraEffects { noise: noise(3_000.0, 12.0), ..cam }), ..NONE }),
        ),
        preset(
            "blur",
            "queries with 1/30 s exposures at 12 m/s (about 2 px of motion blur at 120 m)",
            base(),
            query(Change {
                camera: Some(CameraEffects { exposure_time_s: 1.0 / 30.0, ..cam }),
                view: Some(Viewpoint { speed_m_s: 12.0, ..view }),
                ..NONE
            }),
        ),
        preset(
            "jpeg",
            "queries stored as JPEG at quality 60",
            base(),
            query(Change { camera: Some(CameraEffects { codec: Codec::Jpeg { quality: 60 }, ..cam }), ..NONE }),
        ),
        preset(
            "altitude",
            "queries flown 30 % higher above the ground (a scale change of 1.3)",
            base(),
            query(Change { view: Some(Viewpoint { altitude_ratio: 1.3, ..view }), ..NONE }),
        ),
        preset(
            "attitude",
            "queries with random pitch and roll (4 degrees standard deviation) and 10 m further sideways",
            base(),
            query(Change {
                view: Some(Viewpoint { pitch_jitter_deg: 4.0, roll_jitter_deg: 4.0, lateral_offset_m: 10.0, ..view }),
                ..NONE
            }),
        ),
        preset(
            "haze",
            "queries through haze of 2 km visibility (about 20 % airlight at 120 m)",
            base(),
            query(Change { air: Some(haze(2_000.0)), ..NONE }),
        ),
        preset(
            "lens",
            "queries through a distorting lens (barrel, OpenCV k1 = -0.10, k2 = 0.02, slight decentring)",
            base(),
            query(Change {
                camera: Some(CameraEffects {
                    distortion: Some(RadTan { k1: -0.10, k2: 0.02, p1: 0.0005, p2: -0.0005, k3: 0.0 }),
                    ..cam
                }),
                ..NONE
            }),
        ),
        preset(
            "cars",
            "another day's parking: a quarter of the parked cars gone, a quarter moved, a quarter of the empty bays \
             filled",
            base(),
            query(Change { cars: cars(7, 0.25), ..NONE }),
        ),
        preset(
            "crossing-45",
            "queries cross the reference path at 45 degrees (a real crossing: heading and motion turned, not a \
             yawed camera); at reference yaw a the relative rotation is |a - 45|",
            base(),
            query(Change { view: Some(Viewpoint { heading_offset_deg: 45.0, ..view }), ..NONE }),
        ),
        preset(
            "mild",
            "a revisit at 12:30: slightly darker, JPEG 90, 10 % higher, 1.5 degrees of attitude jitter",
            base(),
            query(Change {
                solar_time_h: Some(12.5),
                camera: Some(CameraEffects {
                    exposure_ev: -0.3,
                    codec: Codec::Jpeg { quality: 90 },
                    noise: noise(10_000.0, 6.0),
                    ..cam
                }),
                view: Some(Viewpoint { altitude_ratio: 1.1, pitch_jitter_deg: 1.5, roll_jitter_deg: 1.5, ..view }),
                ..NONE
            }),
        ),
        preset(
            "revisit",
            "a revisit at 15:30 by another drone: 0.7 stop darker and warmer, noisier, slight motion blur, JPEG \
             80, vignetting, a slight barrel lens, 20 % higher, 3 degrees of attitude jitter, 6 km visibility, 15 % \
             of the cars changed",
            base(),
            query(Change {
                solar_time_h: Some(15.5),
                camera: Some(CameraEffects {
                    exposure_ev: -0.7,
                    white_balance_gain_rgb: [1.08, 1.0, 0.9],
                    vignetting_cos4: 0.5,
                    exposure_time_s: 1.0 / 60.0,
                    noise: noise(6_000.0, 8.0),
                    tone: ToneCurve::Reinhard { white: 2.0 },
                    codec: Codec::Jpeg { quality: 80 },
                    distortion: Some(RadTan { k1: -0.05, k2: 0.01, p1: 0.0, p2: 0.0, k3: 0.0 }),
                }),
                cars: cars(11, 0.15),
                air: Some(haze(6_000.0)),
                view: Some(Viewpoint { altitude_ratio: 1.2, pitch_jitter_deg: 3.0, roll_jitter_deg: 3.0, ..view }),
                ..NONE
            }),
        ),
        preset(
            "hard",
            "an evening revisit at 18:00 (low warm sun, long shadows): 1 stop darker, high gain, 1/30 s blur, \
             JPEG 60, strong vignetting, 30 % higher, 5 degrees of attitude jitter, 3 km visibility, 30 % of the cars \
             changed",
            base(),
            query(Change {
                solar_time_h: Some(18.0),
                sun_colour_rgb: Some(evening),
                camera: Some(CameraEffects {
                    exposure_ev: -1.0,
                    white_balance_gain_rgb: [1.0, 1.0, 1.0],
                    vignetting_cos4: 0.7,
                    exposure_time_s: 1.0 / 30.0,
                    noise: noise(2_500.0, 12.0),
                    tone: ToneCurve::Reinhard { white: 2.0 },
                    codec: Codec::Jpeg { quality: 60 },
                    distortion: Some(RadTan { k1: -0.12, k2: 0.03, p1: 0.0008, p2: -0.0006, k3: 0.0 }),
                }),
                cars: cars(13, 0.3),
                air: Some(haze(3_000.0)),
                view: Some(Viewpoint {
                    altitude_ratio: 1.3,
                    pitch_jitter_deg: 5.0,
                    roll_jitter_deg: 5.0,
                    yaw_jitter_deg: 2.0,
                    speed_m_s: 12.0,
                    ..view
                }),
            }),
        ),
    ]
}

/// The preset of that name.
pub fn find(name: &str) -> Option<Preset> {
    presets().into_iter().find(|p| p.name == name)
}
