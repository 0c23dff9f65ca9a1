//! Procedural textured city: the project's embedded default scene.
//!
//! [`generate`] turns a [`CityConfig`] into a renderer-ready [`ref_scene::Scene`]: a square
//! city of `size_m` metres centred on the origin, seen best from a drone looking straight
//! down (ground sampling 0.1-0.2 m per pixel). It contains an irregular street grid with
//! lane markings, zebra crossings, parking lanes, manholes and drains; pavements with kerbs
//! and street trees; blocks of town houses, detached houses with gardens, office towers,
//! courtyard buildings, parks (paths, ponds, playgrounds, fountains), car parks and plazas;
//! a river with banks, quay walls and bridges; parked cars of many colours; and roofs with
//! tiles, gravel, membranes, metal, solar panels, AC units, skylights, chimneys.
//!
//! # What this crate owns
//! Everything between a seed and a [`ref_scene::Scene`], in stages (one module each):
//! `layout` (street grid, super-blocks, river and bridges, land use), `textures` (procedural
//! texture synthesis on a wrap-around `canvas` with periodic `noise`), `ground` (roads,
//! markings, pavements, kerbs, river banks, bridges), `blocks` (parcels and their content),
//! `buildings` (footprints, walls, roofs, roof equipment), `props` (trees, cars, furniture)
//! and `builder` (mesh building and binning). It does no I/O: writing the scene to a file
//! or rendering it is someone else's job. Separately, [`tile`] makes a photogrammetry-like
//! heightfield tile of a chosen size for load benchmarks (not a city).
//!
//! # Conventions
//! The [`ref_scene`] frame: right-handed, +Y up, metres, counter-clockwise front faces,
//! UV (0, 0) at the top-left of an image. Carriageways are at y = 0, pavements and block
//! interiors at [`KERB_M`], water at [`WATER_Y_M`]; the tallest buildings reach about 65 m.
//! The city is bare beyond its square: keep camera footprints inside it.
//! Meshes are grouped by category, material and 150 m chunk and named
//! `synth/<category>/<material>/chunk_<i>_<j>`, with categories `road`, `marking`, `pavement`,
//! `ground`, `kerb`, `water`, `bank`, `bridge`, `wall`, `roof`, `roof_object`, `tree`, `car` and
//! `furniture` (so cars or vegetation can be masked by name). Every mesh has normals, UVs and
//! linear vertex colours (per-instance tints multiplying the texture). Every material is lit,
//! white, and textured with a tileable sRGB texture (`Repeat`, trilinear).
//!
//! # Determinism
//! The same configuration gives a bit-identical scene on every run and for any rayon thread
//! count: every object draws from its own random stream seeded from `(seed, object id)`,
//! textures are generated independently and collected in a fixed order, and geometry is
//! binned in ordered maps.

// Geometry helpers take positions, heights, materials and tints explicitly.
#![allow(clippy::too_many_arguments)]

mod blocks;
mod builder;
mod buildings;
mod canvas;
mod geom;
mod ground;
mod layout;
mod noise;
mod props;
mod textures;
mod tile;

#[cfg(test)]
mod tests;

pub use tile::{TileConfig, TileError, tile};

use builder::{Mat, SceneBuilder};
use glam::Vec4;
use ref_scene::{AlphaMode, Material, Sampler, Scene, Texture, TextureRef};

/// Height of pavements and block interiors above the carriageway (which is at y = 0), metres.
pub const KERB_M: f32 = layout::KERB;
/// Height of the river's water surface, metres.
pub const WATER_Y_M: f32 = layout::WATER_Y;

/// Parameters of the generated city.
#[derive(Clone, Debug, PartialEq)]
pub struct CityConfig {
    /// Seed of every random choice; different seeds give different cities.
    pub seed: u64,
    /// Side of the square city in metres (x and z span `[-size_m / 2, size_m / 2]`);
    /// 100 to 2000. Default 600.
    pub size_m: f32,
    /// Side in pixels of each of the 14 square textures; a power of two from 32 to 4096.
    /// Default 512 (each texture repeats every 6-24 m, so 512 px gives 1-5 cm per texel).
    pub texture_px: u32,
    /// Whether a river (with bridges) crosses the city. Default true.
    pub river: bool,
    /// Multiplier on the number of trees, 0 to 4. Default 1.
    pub tree_density: f32,
    /// Multiplier on the number of parked cars, 0 to 4. Default 1.
    pub car_density: f32,
    /// Parked cars changed from the city of this seed (another day's parking); `None` (the
    /// default) is the city itself. Nothing but cars changes.
    pub car_changes: Option<CarChanges>,
}

/// How parked cars differ from the base city: each parked car is removed or moved with the
/// given probabilities, and each empty bay of a street parking lane or car park is filled
/// with a new car with `added_fraction`. Decided per parking place from `seed` and the place,
/// so the same changes give the same city and the rest of the city is untouched.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarChanges {
    /// Seed of the changes (independent of the city's).
    pub seed: u64,
    /// Probability that a parked car is gone, 0 to 1.
    pub removed_fraction: f32,
    /// Probability that a parked car stands elsewhere in its bay (up to 0.8 m along it,
    /// turned by up to 6 degrees), 0 to 1.
    pub moved_fraction: f32,
    /// Probability that an empty bay (street parking and car parks) holds a new car, 0 to 1.
    pub added_fraction: f32,
}

impl Default for CityConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            size_m: 600.0,
            texture_px: 512,
            river: true,
            tree_density: 1.0,
            car_density: 1.0,
            car_changes: None,
        }
    }
}

/// Why a city could not be generated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SynthError {
    /// `size_m` is not a finite number in the supported range.
    #[error("city size {0} m is out of range (100 to 2000 m)")]
    Size(f32),
    /// `texture_px` is not a power of two in the supported range.
    #[error("texture size {0} px must be a power of two from 32 to 4096")]
    TextureSize(u32),
    /// A density multiplier is not a finite number in the supported range.
    #[error("{name} = {value} is out of range (0 to 4)")]
    Density {
        /// Which field.
        name: &'static str,
        /// Its value.
        value: f32,
    },
    /// A probability is not a finite number in [0, 1].
    #[error("{name} = {value} is out of range (0 to 1)")]
    Fraction {
        /// Which field.
        name: &'static str,
        /// Its value.
        value: f32,
    },
    /// The generated scene failed validation (a bug in this crate).
    #[error("generated scene is inconsistent: {0}")]
    Scene(#[from] ref_scene::SceneError),
}

impl CityConfig {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), SynthError> {
        if !self.size_m.is_finite() || !(100.0..=2000.0).contains(&self.size_m) {
            return Err(SynthError::Size(self.size_m));
        }
        if !self.texture_px.is_power_of_two() || !(32..=4096).contains(&self.texture_px) {
            return Err(SynthError::TextureSize(self.texture_px));
        }
        for (name, value) in [("tree_density", self.tree_density), ("car_density", self.car_density)] {
            if !value.is_finite() || !(0.0..=4.0).contains(&value) {
                return Err(SynthError::Density { name, value });
            }
        }
        if let Some(c) = &self.car_changes {
            for (name, value) in [
                ("car_changes.removed_fraction", c.removed_fraction),
                ("car_changes.moved_fraction", c.moved_fraction),
                ("car_changes.added_fraction", c.added_fraction),
            ] {
                if !value.is_finite() || !(0.0..=1.0).contains(&value) {
                    return Err(SynthError::Fraction { name, value });
                }
            }
            if c.removed_fraction + c.moved_fraction > 1.0 {
                return Err(SynthError::Fraction {
                    name: "car_changes.removed_fraction + moved_fraction",
                    value: c.removed_fraction + c.moved_fraction,
                });
            }
        }
        Ok(())
    }
}

/// Generates the city described by `config`.
pub fn generate(config: &CityConfig) -> Result<Scene, SynthError> {
    config.validate()?;
    let (images, sb) =
        rayon::join(|| textures::synthesize(config.seed, config.texture_px as usize), || build_geometry(config));
    let mut scene = Scene::default();
    for (i, (m, image)) in Mat::ALL.iter().zip(images).enumerate() {
        let index = u32::try_from(i).unwrap_or(u32::MAX);
        scene.images.push(image);
        scene.textures.push(Texture { name: m.name().to_owned(), image: index, sampler: Sampler::default() });
        scene.materials.push(Material {
            name: format!("synth_{}", m.name()),
            base_color_factor: Vec4::ONE,
            base_color_texture: Some(TextureRef { texture: index, tex_coord: 0, transform: None }),
            alpha_mode: AlphaMode::Opaque,
            double_sided: false,
            unlit: false,
        });
    }
    sb.finish(&mut scene);
    scene.validate()?;
    Ok(scene)
}

fn build_geometry(config: &CityConfig) -> SceneBuilder {
    let half = config.size_m * 0.5;
    let plan = layout::Layout::generate(config.seed, half, config.river);
    let mut sb = SceneBuilder::new(half, config.car_changes);
    ground::streets(&mut sb, &plan, config.seed, config.car_density);
    ground::river(&mut sb, &plan, config.seed);
    let dens = blocks::Density { trees: config.tree_density, cars: config.car_density };
    for b in &plan.blocks {
        blocks::block(&mut sb, &plan, b, config.seed, dens);
    }
    sb
}
