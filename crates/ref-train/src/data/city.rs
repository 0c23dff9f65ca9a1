//! The procedural cities pairs are rendered from: generated on first use, shared afterwards,
//! never the evaluation scene.

use std::sync::{Arc, Mutex};

use ref_capture::surface::SurfaceMap;
use ref_raster::RasterScene;
use serde::{Deserialize, Serialize};

use crate::TrainError;

/// The seed of the evaluation scene (the embedded default city, `ref_synth::CityConfig`'s
/// default, which `ref-dataset render` uses without `--scene`). Training data refuses it (a
/// test keeps the two equal).
pub const EVALUATION_SEED: u64 = 0;

/// Which procedural cities pairs come from, and their shape (see [`ref_synth::CityConfig`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CitiesConfig {
    /// City seeds; each pair picks one uniformly. Must not contain [`EVALUATION_SEED`].
    /// Default 1 to 4.
    pub seeds: Vec<u64>,
    /// Side of each square city, metres (100 to 2000). Default 600, as the evaluation city.
    pub size_m: f32,
    /// Texture side in pixels (a power of two, 32 to 4096). Default 512.
    pub texture_px: u32,
    /// Whether a river crosses each city. Default true.
    pub river: bool,
    /// Tree density multiplier (0 to 4). Default 1.
    pub tree_density: f32,
    /// Parked-car density multiplier (0 to 4). Default 1.
    pub car_density: f32,
}

impl Default for CitiesConfig {
    fn default() -> Self {
        CitiesConfig {
            seeds: vec![1, 2, 3, 4],
            size_m: 600.0,
            texture_px: 512,
            river: true,
            tree_density: 1.0,
            car_density: 1.0,
        }
    }
}

impl CitiesConfig {
    /// The generator's config for one seed.
    pub fn city(&self, seed: u64) -> ref_synth::CityConfig {
        ref_synth::CityConfig {
            seed,
            size_m: self.size_m,
            texture_px: self.texture_px,
            river: self.river,
            tree_density: self.tree_density,
            car_density: self.car_density,
            car_changes: None,
        }
    }

    /// Refuses the evaluation seed, an empty or repeated seed list and out-of-range shapes.
    pub fn validate(&self) -> Result<(), TrainError> {
        if self.seeds.is_empty() {
            return Err(TrainError::config("cities.seeds", "is empty"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for &seed in &self.seeds {
            if seed == EVALUATION_SEED {
                return Err(TrainError::EvaluationSeed { seed });
            }
            if !seen.insert(seed) {
                return Err(TrainError::config("cities.seeds", format!("seed {seed} is listed twice")));
            }
        }
        self.city(self.seeds[0]).validate().map_err(|source| TrainError::Synth { seed: self.seeds[0], source })
    }
}

/// One prepared city.
#[derive(Debug)]
pub(crate) struct City {
    pub(crate) raster: RasterScene,
    pub(crate) surface: SurfaceMap,
    /// Half the side of the square, metres.
    pub(crate) half_m: f64,
}

impl City {
    fn build(config: &ref_synth::CityConfig) -> Result<City, TrainError> {
        if config.seed == EVALUATION_SEED {
            return Err(TrainError::EvaluationSeed { seed: config.seed });
        }
        let scene = ref_synth::generate(config).map_err(|source| TrainError::Synth { seed: config.seed, source })?;
        let bounds = scene.bounds().ok_or_else(|| {
            TrainError::config("cities", format!("the city with seed {} has no geometry", config.seed))
        })?;
        let raster = RasterScene::new(&scene)?;
        drop(scene);
        let surface = SurfaceMap::for_scene(&raster, &bounds)?;
        Ok(City { raster, surface, half_m: f64::from(config.size_m) / 2.0 })
    }
}

/// Cities built on first use and kept: one slot per seed, each built once even when many
/// threads ask for it at the same time (the others wait). A city is a pure function of its
/// config, so when it is built does not change any pair.
#[derive(Debug)]
pub(crate) struct CityCache {
    config: CitiesConfig,
    slots: Vec<Mutex<Option<Arc<City>>>>,
}

impl CityCache {
    pub(crate) fn new(config: CitiesConfig) -> Result<CityCache, TrainError> {
        config.validate()?;
        let slots = config.seeds.iter().map(|_| Mutex::new(None)).collect();
        Ok(CityCache { config, slots })
    }

    pub(crate) fn seed(&self, k: usize) -> u64 {
        self.config.seeds[k]
    }

    pub(crate) fn len(&self) -> usize {
        self.slots.len()
    }

    /// City `k` (an index into the seed list).
    pub(crate) fn get(&self, k: usize) -> Result<Arc<City>, TrainError> {
        let mut slot = self.slots[k].lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(city) = slot.as_ref() {
            return Ok(Arc::clone(city));
        }
        let city = Arc::new(City::build(&self.config.city(self.config.seeds[k]))?);
        *slot = Some(Arc::clone(&city));
        Ok(city)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_evaluation_seed_is_the_default_city_and_is_refused() {
        assert_eq!(EVALUATION_SEED, ref_synth::CityConfig::default().seed);
        let bad = CitiesConfig { seeds: vec![3, EVALUATION_SEED], ..CitiesConfig::default() };
        assert!(matches!(bad.validate(), Err(TrainError::EvaluationSeed { seed: EVALUATION_SEED })));
        assert!(matches!(CityCache::new(bad), Err(TrainError::EvaluationSeed { .. })));
        assert!(City::build(&CitiesConfig::default().city(EVALUATION_SEED)).is_err());
        assert!(CitiesConfig { seeds: vec![], ..CitiesConfig::default() }.validate().is_err());
        assert!(CitiesConfig { seeds: vec![2, 2], ..CitiesConfig::default() }.validate().is_err());
        assert!(CitiesConfig::default().validate().is_ok());
    }
}
