//! Training pairs with dense ground-truth flow: rendered pairs, synthetic homography pairs and
//! the rotation augmentation, each pair a pure function of `(config, seed, index)`.
//!
//! Stages, one module each: `streams` (a random stream per seed, pair and purpose) -> `city`
//! (the procedural cities, never the evaluation seed) -> `view` (drone poses, rendering) ->
//! `rendered` / `synthetic` (the two kinds of pair, with `flow` and `warp`) -> `photometric`
//! (tint and jitter) -> `rotation` (the RoRD-style augmentation) -> `write` (folders of
//! pairs: PNG, `npy`, manifest).
//!
//! ```no_run
//! use ref_train::data::{DataConfig, PairSource};
//! let source = PairSource::new(DataConfig::preset("ref").unwrap(), 1).unwrap();
//! let pair = source.pair(0).unwrap();
//! // For pixel (x, y) of a, where it is in b (pixel-index coordinates), or NaN.
//! let [bx, by] = pair.flow[10 * pair.a.width as usize + 20];
//! # let _ = (bx, by);
//! ```

mod city;
mod conditions;
mod flow;
mod npy;
mod photometric;
mod rendered;
mod rotation;
mod streams;
mod synthetic;
mod view;
pub mod warp;
mod write;

use rand::Rng;
use ref_features::RgbImage;
use serde::{Deserialize, Serialize};

pub use city::{CitiesConfig, EVALUATION_SEED};
pub use conditions::ConditionsConfig;
pub use flow::{ColourError, DepthTolerance, FlowCounts, NO_FLOW, flow_colour_error};
pub use npy::{decode_flow_npy, encode_flow_npy};
pub use photometric::{JitterConfig, TintConfig};
pub use rendered::{RenderedConfig, RenderedInfo};
pub use rotation::{AdaptiveRange, RotationConfig, RotationInfo, RotationWarp};
pub use synthetic::{SyntheticConfig, SyntheticInfo};
pub use view::{MIN_SIDE_PX, ViewConfig, ViewPose};
pub use write::{MANIFEST, PairFiles, PairRecord, PairsManifest, WriteReport, pair_file_names, write_pairs};

use crate::TrainError;
use city::CityCache;
use streams::{Stream, stream};

/// Everything that decides the pairs (with the seed and the index).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataConfig {
    /// The cities rendered pairs and synthetic pairs' source views come from.
    pub cities: CitiesConfig,
    /// The camera, render and crop sizes, and the range of drone poses.
    pub view: ViewConfig,
    /// How the two views of a rendered pair differ.
    pub rendered: RenderedConfig,
    /// The homography and photometric jitter of synthetic pairs.
    pub synthetic: SyntheticConfig,
    /// Fraction of pairs that are synthetic, 0 to 1 (each pair draws its kind). Default 0.5.
    pub synthetic_fraction: f64,
    /// The time-of-day tint of rendered views.
    pub tint: TintConfig,
    /// Flight conditions (sun and shadows, camera, haze) drawn per view; off by default.
    #[serde(skip_serializing_if = "ConditionsConfig::is_default")]
    pub conditions: ConditionsConfig,
    /// The rotation augmentation of `b` (off by default: the ReF recipe).
    pub rotation: RotationConfig,
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            cities: CitiesConfig::default(),
            view: ViewConfig::default(),
            rendered: RenderedConfig::default(),
            synthetic: SyntheticConfig::default(),
            synthetic_fraction: 0.5,
            tint: TintConfig::default(),
            conditions: ConditionsConfig::default(),
            rotation: RotationConfig::default(),
        }
    }
}

/// The named recipes: name and what it is.
pub const PRESETS: [(&str, &str); 2] = [
    ("ref", "ReF: rendered and synthetic pairs, small yaw differences (+-15 deg), no rotation augmentation"),
    (
        "rord",
        "RoRD-style baseline: the same pairs with b rotated uniformly over 0-360 deg plus small shear and perspective",
    ),
];

impl DataConfig {
    /// A named recipe (see [`PRESETS`]). The two share every pair but the rotation of `b`.
    pub fn preset(name: &str) -> Option<DataConfig> {
        match name {
            "ref" => Some(DataConfig::default()),
            "rord" => Some(DataConfig {
                rotation: RotationConfig { enabled: true, ..RotationConfig::default() },
                ..DataConfig::default()
            }),
            _ => None,
        }
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), TrainError> {
        self.cities.validate()?;
        self.view.validate()?;
        self.rendered.validate()?;
        self.synthetic.validate()?;
        self.tint.validate("tint")?;
        self.conditions.validate()?;
        self.rotation.validate()?;
        if !(self.synthetic_fraction.is_finite() && (0.0..=1.0).contains(&self.synthetic_fraction)) {
            return Err(TrainError::config(
                "synthetic_fraction",
                format!("{} is outside [0, 1]", self.synthetic_fraction),
            ));
        }
        // The highest first view must leave room in the city for its footprint and b's.
        let reach = self.view.altitude_max_m * (self.view.reach_per_m() + self.rendered.extra_per_m(&self.view));
        let half = f64::from(self.cities.size_m) / 2.0;
        if reach >= half {
            return Err(TrainError::config(
                "view.altitude_max_m",
                format!(
                    "at {} m the views reach {reach:.1} m from the drone, more than the city's half side {half} m",
                    self.view.altitude_max_m
                ),
            ));
        }
        Ok(())
    }
}

/// How a pair was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
// One per pair, beside some 100 KB of pixels: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum PairKind {
    /// Two rendered views.
    Rendered(RenderedInfo),
    /// One rendered view and its homography warp.
    Synthetic(SyntheticInfo),
}

/// Everything recorded about a pair besides its pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairInfo {
    /// The pair's index.
    pub index: u64,
    /// How it was made.
    pub kind: PairKind,
    /// The rotation augmentation of `b`, when enabled.
    pub rotation: Option<RotationInfo>,
    /// Why pixels of `a` have or lack a correspondence.
    pub counts: FlowCounts,
}

/// A training pair. `flow[y * a.width + x]` is where pixel `(x, y)` of `a` is in `b`
/// (pixel-index coordinates, R2D2's `aflow`), `[NaN, NaN]` where it has no correspondence
/// (sky, outside `b`, occluded in `b`).
#[derive(Clone, Debug, PartialEq)]
pub struct Pair {
    /// The first image.
    pub a: RgbImage,
    /// The second image.
    pub b: RgbImage,
    /// Absolute flow from `a` to `b`, one entry per pixel of `a`, row-major.
    pub flow: Vec<[f32; 2]>,
    /// How it was made.
    pub info: PairInfo,
}

/// Yields pair `i` of a configuration and seed on demand, from any thread.
#[derive(Debug)]
pub struct PairSource {
    config: DataConfig,
    seed: u64,
    cities: CityCache,
}

impl PairSource {
    /// Checks the config (refusing the evaluation scene's seed); cities are generated when a
    /// pair first needs them.
    pub fn new(config: DataConfig, seed: u64) -> Result<PairSource, TrainError> {
        config.validate()?;
        let cities = CityCache::new(config.cities.clone())?;
        Ok(PairSource { config, seed, cities })
    }

    /// The config.
    pub fn config(&self) -> &DataConfig {
        &self.config
    }

    /// The data seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Pair `index`: the same bytes for the same config, seed and index, whatever the thread
    /// count or the order pairs are asked for.
    pub fn pair(&self, index: u64) -> Result<Pair, TrainError> {
        self.pair_within(index, None)
    }

    /// Pair `index` with `b`'s rotation drawn within `rotation_range` degrees either way
    /// instead of the config's schedule (the trainer's adaptive range); the same draw.
    pub fn pair_within(&self, index: u64, rotation_range: Option<f64>) -> Result<Pair, TrainError> {
        let mut kind_rng = stream(self.seed, index, Stream::Kind);
        let synthetic = kind_rng.random::<f64>() < self.config.synthetic_fraction;
        let k = kind_rng.random_range(0..self.cities.len());
        let (city, city_seed) = (self.cities.get(k)?, self.cities.seed(k));
        let c = &self.config;
        let mut look_rng = stream(self.seed, index, Stream::Conditions);
        let mut looks = [c.conditions.draw(&mut look_rng), c.conditions.draw(&mut look_rng)];
        // Drawn after the looks, so a ramp leaves every pair's drawn conditions as they were.
        if !c.conditions.applies_to(index, look_rng.random::<f64>()) {
            looks = [None, None];
        }
        let (a, b, mut flow, mut counts, kind) = if synthetic {
            let mut streams = synthetic::SyntheticStreams {
                view: stream(self.seed, index, Stream::View),
                homography: stream(self.seed, index, Stream::Homography),
                jitter: stream(self.seed, index, Stream::Jitter),
            };
            let p = synthetic::synthetic_pair(
                &city,
                city_seed,
                &c.view,
                &c.synthetic,
                &c.tint,
                looks[0].as_ref(),
                &mut streams,
            )
            .map_err(|e| in_pair(index, e))?;
            (p.a, p.b, p.flow, p.counts, PairKind::Synthetic(p.info))
        } else {
            let mut rng = stream(self.seed, index, Stream::View);
            let p = rendered::rendered_pair(
                &city,
                city_seed,
                &c.view,
                &c.rendered,
                &c.tint,
                [looks[0].as_ref(), looks[1].as_ref()],
                &mut rng,
            )
            .map_err(|e| in_pair(index, e))?;
            (p.a, p.b, p.flow, p.counts, PairKind::Rendered(p.info))
        };
        let (b, rotation) = if c.rotation.enabled {
            let mut rng = stream(self.seed, index, Stream::Rotation);
            let warp = match rotation_range {
                Some(r) => c.rotation.draw_within(r, &mut rng),
                None => c.rotation.draw(index, &mut rng),
            };
            let (rotated, new_b_from_b) = warp.apply(&b, &mut flow, &mut counts)?;
            (rotated, Some(RotationInfo { warp, new_b_from_b }))
        } else {
            (b, None)
        };
        Ok(Pair { a, b, flow, info: PairInfo { index, kind, rotation, counts } })
    }
}

/// Names the pair in errors that do not already.
fn in_pair(index: u64, e: TrainError) -> TrainError {
    match e {
        TrainError::Config { .. } | TrainError::EvaluationSeed { .. } | TrainError::Pair { .. } => e,
        other => TrainError::Pair { index, problem: other.to_string() },
    }
}

/// Applies a rotation augmentation to any pair (for pairs made elsewhere, or a fixed angle):
/// `b` is warped and the flow moved with it; `info.rotation` records it (composed after any
/// earlier one).
pub fn rotate_pair(pair: &mut Pair, warp: &RotationWarp) -> Result<(), TrainError> {
    let (rotated, new_b_from_b) = warp.apply(&pair.b, &mut pair.flow, &mut pair.info.counts)?;
    pair.b = rotated;
    let composed = match &pair.info.rotation {
        Some(earlier) => new_b_from_b.then_after(&earlier.new_b_from_b),
        None => new_b_from_b,
    };
    pair.info.rotation = Some(RotationInfo { warp: *warp, new_b_from_b: composed });
    Ok(())
}
