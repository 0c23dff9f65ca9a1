//! Flight conditions: under what light, through what camera, in what air and along how
//! displaced a path each flight of a dataset is flown.
//!
//! A [`Conditions`] value belongs to one flight and is recorded in that trajectory's part of
//! the dataset manifest. A [`Preset`] pairs the conditions of the reference flight with those
//! of the query flight: `identical` is the paper's setup (both flights the same, and the
//! images exactly what the renderer drew before conditions existed); the others change one
//! thing or a graded mix between the flights ([`presets`], `ref-dataset conditions list`).
//! Files (TOML or JSON) hold either one flight's conditions or a pair with `[reference]` and
//! `[query]` tables ([`ConditionsFile`]).
//!
//! Every quantity is physical and says its unit; everything random (noise, attitude jitter)
//! is drawn from [`Conditions::seed`], so the same conditions give the same images.
//!
//! # Conventions
//! World frame as everywhere in the project: Y up, metres. For the sun, +X is east and -Z is
//! north; azimuth is measured from north towards east (clockwise seen from above), elevation
//! above the horizon.

mod light;
mod presets;
mod viewpoint;

pub use light::{Light, LightModel, Shading, SunPosition, solar_position};
pub use presets::{Preset, find, presets};
pub use ref_sensor::{Atmosphere, CameraEffects, Codec, RadTan, SensorNoise, ToneCurve};
pub use ref_synth::CarChanges;
pub use viewpoint::Viewpoint;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The `format` tag of a conditions file written into a dataset (`<traj>/conditions.json`);
/// files may carry it or not.
pub const FORMAT: &str = "ref-dataset.conditions/1";

/// Removes a top-level `format` tag equal to [`FORMAT`]; another value is an error.
fn strip_format(found: Option<String>, path: &Path) -> Result<(), ConditionsError> {
    match found {
        None => Ok(()),
        Some(f) if f == FORMAT => Ok(()),
        Some(f) => Err(ConditionsError::Parse {
            path: path.to_owned(),
            problem: format!("format '{f}' is not a conditions file ({FORMAT})"),
        }),
    }
}

/// Why conditions cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConditionsError {
    /// A conditions file could not be read.
    #[error("{path}: {problem}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What happened.
        problem: String,
    },
    /// A file's text is not valid conditions (unknown key, wrong type).
    #[error("{path}: {problem}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A value is out of range or not a number; the field is named.
    #[error("{field}: {problem}")]
    Value {
        /// The field (`query.camera.exposure_time_s`).
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// A name that is neither a preset nor a file.
    #[error("conditions '{0}': not a preset (see `ref-dataset conditions list`) and not a .toml or .json file")]
    Unknown(String),
}

impl From<ref_sensor::SensorError> for ConditionsError {
    fn from(e: ref_sensor::SensorError) -> Self {
        match e {
            ref_sensor::SensorError::Setting { field, problem } => ConditionsError::Value { field, problem },
            other => ConditionsError::Value { field: "camera".into(), problem: other.to_string() },
        }
    }
}

pub(crate) fn range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConditionsError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ConditionsError::Value { field: field.into(), problem: format!("{value} is outside {lo} to {hi}") })
    }
}

/// The conditions of one flight. The default is `identical`'s: unlit textures, no camera
/// effects, clear air, the trajectory flown as planned.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Conditions {
    /// Where these conditions come from (`identical/reference`, `my.toml/query`); informative.
    pub name: String,
    /// Seed of everything random in these conditions (noise, attitude jitter).
    pub seed: u64,
    /// The light.
    pub light: Light,
    /// The camera after the lens.
    pub camera: CameraEffects,
    /// The air.
    pub atmosphere: Atmosphere,
    /// Changes to the flown path and attitude.
    pub viewpoint: Viewpoint,
    /// Changes to the scene itself (the procedural city's parked cars).
    pub scene_changes: SceneChanges,
}

/// What differs in the scene itself between flights.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneChanges {
    /// Parked cars removed, moved and added (procedural city only); `None` = as generated.
    pub parked_cars: Option<ref_synth::CarChanges>,
}

impl SceneChanges {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ConditionsError> {
        if let Some(c) = &self.parked_cars {
            let f = |n: &str| format!("{prefix}.parked_cars.{n}");
            range(&f("removed_fraction"), f64::from(c.removed_fraction), 0.0, 1.0)?;
            range(&f("moved_fraction"), f64::from(c.moved_fraction), 0.0, 1.0)?;
            range(&f("added_fraction"), f64::from(c.added_fraction), 0.0, 1.0)?;
            range(&f("removed_fraction + moved_fraction"), f64::from(c.removed_fraction + c.moved_fraction), 0.0, 1.0)?;
        }
        Ok(())
    }
}

impl Conditions {
    /// Checks every field; errors name the field under `prefix` (`reference`, `query`).
    pub fn validate(&self, prefix: &str) -> Result<(), ConditionsError> {
        self.light.validate(&format!("{prefix}.light"))?;
        self.camera.validate(&format!("{prefix}.camera"))?;
        self.atmosphere.validate(&format!("{prefix}.atmosphere"))?;
        self.viewpoint.validate(&format!("{prefix}.viewpoint"))?;
        self.scene_changes.validate(&format!("{prefix}.scene_changes"))?;
        Ok(())
    }

    /// Whether the rendered images are the rasteriser's own (unlit, no camera effects, clear
    /// air): the images of datasets made before conditions existed.
    pub fn renders_plain(&self) -> bool {
        self.light.model == LightModel::Unlit && self.camera.is_identity() && self.atmosphere.is_clear()
    }

    /// Whether the flight sees exactly the planned scene from the planned poses as the
    /// renderer draws it plainly (what `identical` is).
    pub fn is_plain(&self) -> bool {
        self.renders_plain() && self.viewpoint.is_planned() && self.scene_changes.parked_cars.is_none()
    }

    /// One line on what these conditions change (`plain (unlit, no camera effects)` for
    /// `identical`'s).
    pub fn summary(&self) -> String {
        let c = self;
        if c.is_plain() {
            return "plain (unlit, no camera effects)".into();
        }
        let mut parts = Vec::new();
        if c.light.model == crate::LightModel::Sun {
            match c.light.sun.resolve("sun") {
                Ok((az, el)) => parts
                    .push(format!("sun az {az:.0} el {el:.0} deg{}", if c.light.shadows { " shadows" } else { "" })),
                Err(e) => parts.push(e.to_string()),
            }
        }
        let cam = &c.camera;
        if cam.exposure_ev != 0.0 {
            parts.push(format!("{:+.1} EV", cam.exposure_ev));
        }
        if cam.white_balance_gain_rgb != [1.0; 3] {
            parts.push(format!("WB {:?}", cam.white_balance_gain_rgb));
        }
        if let Some(n) = cam.noise {
            parts.push(format!("noise {:.0} e- well, {:.0} e- read", n.full_well_e, n.read_noise_e));
        }
        if cam.exposure_time_s > 0.0 {
            parts.push(format!("1/{:.0} s at {:.0} m/s", 1.0 / cam.exposure_time_s, c.viewpoint.speed_m_s));
        }
        if cam.vignetting_cos4 > 0.0 {
            parts.push(format!("vignetting {:.1}", cam.vignetting_cos4));
        }
        if let crate::Codec::Jpeg { quality } = cam.codec {
            parts.push(format!("JPEG {quality}"));
        }
        if let Some(d) = cam.distortion {
            parts.push(format!("lens k1 {:+.3} k2 {:+.3}", d.k1, d.k2));
        }
        if let Some(v) = c.atmosphere.visibility_m {
            parts.push(format!("visibility {:.1} km", v / 1000.0));
        }
        let v = &c.viewpoint;
        if v.altitude_ratio != 1.0 {
            parts.push(format!("altitude x{:.2}", v.altitude_ratio));
        }
        if v.lateral_offset_m != 0.0 {
            parts.push(format!("offset {:+.0} m", v.lateral_offset_m));
        }
        if v.pitch_jitter_deg > 0.0 || v.roll_jitter_deg > 0.0 || v.yaw_jitter_deg > 0.0 {
            parts.push(format!(
                "jitter pitch {:.1} roll {:.1} yaw {:.1} deg",
                v.pitch_jitter_deg, v.roll_jitter_deg, v.yaw_jitter_deg
            ));
        }
        if v.heading_offset_deg != 0.0 {
            parts.push(format!("crossing at {:.0} deg", v.heading_offset_deg));
        }
        if let Some(p) = c.scene_changes.parked_cars {
            parts.push(format!(
                "cars removed {:.0} %, moved {:.0} %, added {:.0} %",
                p.removed_fraction * 100.0,
                p.moved_fraction * 100.0,
                p.added_fraction * 100.0
            ));
        }
        parts.join(", ")
    }

    /// The preset these conditions are a flight of, when they are exactly that flight's
    /// (so `render --conditions NAME` reproduces them).
    pub fn preset(&self) -> Option<(Preset, Flight)> {
        let (name, flight) = self.name.split_once('/')?;
        let flight = match flight {
            "reference" => Flight::Reference,
            "query" => Flight::Query,
            _ => return None,
        };
        let p = find(name)?;
        (p.for_flight(flight) == self).then_some((p, flight))
    }

    /// Whether two conditions render the same images (the name aside).
    pub fn same_images(&self, other: &Conditions) -> bool {
        Conditions { name: String::new(), ..self.clone() } == Conditions { name: String::new(), ..other.clone() }
    }
}

/// Which flight of a pair a render is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flight {
    /// The reference flight (the database).
    Reference,
    /// The query flight.
    Query,
}

impl Flight {
    /// `reference` or `query`.
    pub fn key(self) -> &'static str {
        match self {
            Flight::Reference => "reference",
            Flight::Query => "query",
        }
    }
}

/// What a conditions file holds.
#[derive(Clone, Debug, PartialEq)]
pub enum ConditionsFile {
    /// One flight's conditions (used for whichever flight is rendered).
    Single(Box<Conditions>),
    /// A pair, as a preset.
    Pair(Box<Preset>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PairFile {
    #[serde(default)]
    description: String,
    #[serde(default)]
    reference: Conditions,
    #[serde(default)]
    query: Conditions,
}

impl ConditionsFile {
    /// Parses a file's text (`toml` or JSON).
    pub fn parse(text: &str, toml_syntax: bool, path: &Path) -> Result<ConditionsFile, ConditionsError> {
        let perr = |problem: String| ConditionsError::Parse { path: path.to_owned(), problem };
        let stem = path.file_name().map_or_else(|| "conditions".to_owned(), |n| n.to_string_lossy().into_owned());
        // TOML is deserialised from its own value (JSON has no NaN, so a `nan` would turn
        // into a type error instead of the range error that names the field).
        let (is_pair, pair, single): (bool, Result<PairFile, String>, Result<Conditions, String>) = if toml_syntax {
            let mut t: toml::Table = toml::from_str(text)
                .map_err(|e: toml::de::Error| perr(ref_files::located(text, e.span(), e.message())))?;
            strip_format(t.remove("format").map(|v| v.as_str().map_or_else(|| format!("{v:?}"), str::to_owned)), path)?;
            let is_pair = t.contains_key("reference") || t.contains_key("query");
            let v = toml::Value::Table(t);
            if is_pair {
                (true, v.try_into().map_err(|e: toml::de::Error| e.to_string()), Err(String::new()))
            } else {
                (false, Err(String::new()), v.try_into().map_err(|e: toml::de::Error| e.to_string()))
            }
        } else {
            let mut v: serde_json::Value = serde_json::from_str(text).map_err(|e| perr(e.to_string()))?;
            let tag = v.as_object_mut().and_then(|o| o.remove("format"));
            strip_format(tag.map(|t| t.as_str().map_or_else(|| t.to_string(), str::to_owned)), path)?;
            let is_pair = v.as_object().is_some_and(|o| o.contains_key("reference") || o.contains_key("query"));
            if is_pair {
                (true, serde_json::from_value(v).map_err(|e| e.to_string()), Err(String::new()))
            } else {
                (false, Err(String::new()), serde_json::from_value(v).map_err(|e| e.to_string()))
            }
        };
        let out = if is_pair {
            let p = pair.map_err(perr)?;
            let mut preset = Preset { name: stem, description: p.description, reference: p.reference, query: p.query };
            preset.reference.validate("reference")?;
            preset.query.validate("query")?;
            for (c, f) in [(&mut preset.reference, Flight::Reference), (&mut preset.query, Flight::Query)] {
                if c.name.is_empty() {
                    c.name = format!("{}/{}", preset.name, f.key());
                }
            }
            ConditionsFile::Pair(Box::new(preset))
        } else {
            let mut c = single.map_err(perr)?;
            c.validate("conditions")?;
            if c.name.is_empty() {
                c.name = stem;
            }
            ConditionsFile::Single(Box::new(c))
        };
        Ok(out)
    }

    /// Reads a `.toml` or `.json` file.
    pub fn load(path: &Path) -> Result<ConditionsFile, ConditionsError> {
        let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES)
            .map_err(|e| ConditionsError::Io { path: path.to_owned(), problem: e.to_string() })?;
        let toml_syntax = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        ConditionsFile::parse(&text, toml_syntax, path)
    }

    /// The conditions of `flight`.
    pub fn for_flight(&self, flight: Flight) -> Conditions {
        match self {
            ConditionsFile::Single(c) => (**c).clone(),
            ConditionsFile::Pair(p) => p.for_flight(flight).clone(),
        }
    }
}

impl ConditionsFile {
    /// What a `--conditions` argument names: a preset (as a pair), else a conditions file (an
    /// existing path, or one ending in `.toml` or `.json`, read and checked); any other word is
    /// an unknown preset. The one rule every command uses.
    pub fn from_arg(arg: &str) -> Result<ConditionsFile, ConditionsError> {
        if let Some(p) = find(arg) {
            return Ok(ConditionsFile::Pair(Box::new(p)));
        }
        let path = Path::new(arg);
        let named_as_file =
            path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml") || e.eq_ignore_ascii_case("json"));
        if !named_as_file && !path.exists() {
            return Err(ConditionsError::Unknown(arg.to_owned()));
        }
        ConditionsFile::load(path)
    }
}

/// Resolves a `--conditions` argument (a preset name, or a `.toml`/`.json` file) for a flight.
pub fn resolve(arg: &str, flight: Flight) -> Result<Conditions, ConditionsError> {
    Ok(ConditionsFile::from_arg(arg)?.for_flight(flight))
}

#[cfg(test)]
mod tests;
