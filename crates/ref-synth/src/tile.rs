//! A photogrammetry-like tile for load and memory benchmarks: one heightfield mesh of a chosen
//! triangle count under one large photo-like texture atlas, as reality-mesh exports (Helsinki,
//! UrbanScene3D) come. Not a city: only its size matters.

use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;
use ref_scene::{Image, Material, Mesh, PixelFormat, Sampler, Scene, Texture, TextureRef};

/// Parameters of [`tile`].
#[derive(Clone, Debug, PartialEq)]
pub struct TileConfig {
    /// Seed of the height and texture noise.
    pub seed: u64,
    /// Approximate triangle count (rounded to a square grid; at least 2, at most 200 million).
    pub triangles: u64,
    /// Side of the square texture atlas in pixels, 16 to 32768.
    pub texture_px: u32,
    /// Side of the tile in metres.
    pub size_m: f32,
}

impl Default for TileConfig {
    fn default() -> Self {
        Self { seed: 0, triangles: 10_000_000, texture_px: 16_384, size_m: 250.0 }
    }
}

/// Why a tile could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TileError {
    /// A parameter is out of its documented range.
    #[error("tile {name} = {value} is out of range ({range})")]
    Range {
        /// The field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        range: &'static str,
    },
}

fn hash(seed: u64, x: u64, y: u64) -> u64 {
    let mut h = seed ^ x.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^ (h >> 33)
}

fn unit(h: u64) -> f32 {
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Value noise at cell size `cell` (pixels), smooth between lattice points.
fn value_noise(seed: u64, x: u32, y: u32, cell: u32) -> f32 {
    let (cx, cy) = (x / cell, y / cell);
    let (fx, fy) = ((x % cell) as f32 / cell as f32, (y % cell) as f32 / cell as f32);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let v = |i: u32, j: u32| unit(hash(seed, u64::from(cx + i), u64::from(cy + j)));
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * sx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * sx;
    top + (bottom - top) * sy
}

/// Generates the tile.
pub fn tile(config: &TileConfig) -> Result<Scene, TileError> {
    if !(2..=200_000_000).contains(&config.triangles) {
        return Err(TileError::Range { name: "triangles", value: config.triangles as f64, range: "2 to 200000000" });
    }
    if !(16..=32_768).contains(&config.texture_px) {
        return Err(TileError::Range { name: "texture_px", value: f64::from(config.texture_px), range: "16 to 32768" });
    }
    if !config.size_m.is_finite() || config.size_m <= 0.0 || config.size_m > 100_000.0 {
        return Err(TileError::Range { name: "size_m", value: f64::from(config.size_m), range: "(0, 100000] m" });
    }
    let cells = ((config.triangles as f64 / 2.0).sqrt().ceil() as u32).max(1);
    let n = cells + 1;
    let size = config.size_m;
    let seed = config.seed;
    let positions: Vec<Vec3> = (0..n * n)
        .into_par_iter()
        .map(|i| {
            let (gx, gz) = (i % n, i / n);
            let (u, v) = (gx as f32 / cells as f32, gz as f32 / cells as f32);
            let h = 6.0 * (u * 7.0).sin() * (v * 5.0).cos()
                + 1.5 * value_noise(seed, gx, gz, 8)
                + 0.3 * unit(hash(seed, u64::from(gx), u64::from(gz)));
            Vec3::new((u - 0.5) * size, h, (v - 0.5) * size)
        })
        .collect();
    let uvs: Vec<Vec2> =
        (0..n * n).map(|i| Vec2::new((i % n) as f32 / cells as f32, (i / n) as f32 / cells as f32)).collect();
    let triangles: Vec<[u32; 3]> = (0..cells * cells)
        .into_par_iter()
        .flat_map_iter(|c| {
            let (x, z) = (c % cells, c / cells);
            let a = z * n + x;
            let (b, d) = (a + 1, a + n);
            let e = d + 1;
            // Counter-clockwise seen from +Y (x right, z towards the viewer).
            [[a, d, b], [b, d, e]]
        })
        .collect();

    let px = config.texture_px;
    let pixels: Vec<u8> = (0..px)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..px).flat_map(move |x| {
                let base = 0.45 * value_noise(seed ^ 1, x, y, 256)
                    + 0.3 * value_noise(seed ^ 2, x, y, 32)
                    + 0.25 * value_noise(seed ^ 3, x, y, 4);
                let grain = unit(hash(seed ^ 4, u64::from(x), u64::from(y)));
                let l = (base * 0.85 + grain * 0.15).clamp(0.0, 1.0);
                [(60.0 + 150.0 * l) as u8, (70.0 + 140.0 * l) as u8, (55.0 + 120.0 * l) as u8]
            })
        })
        .collect();
    let mut scene = Scene::default();
    scene.images.push(Image { name: "tile_atlas".into(), width: px, height: px, format: PixelFormat::Rgb8, pixels });
    scene.textures.push(Texture { name: "tile_atlas".into(), image: 0, sampler: Sampler::default() });
    scene.materials.push(Material {
        name: "tile".into(),
        base_color_factor: Vec4::ONE,
        base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
        double_sided: true,
        unlit: true,
        ..Material::default()
    });
    scene.push_mesh(Mesh {
        id: 0,
        name: "tile".into(),
        material: 0,
        positions,
        normals: None,
        uvs: Some(uvs),
        colors: None,
        triangles,
    });
    Ok(scene)
}

#[cfg(test)]
mod tile_tests {
    use super::*;

    #[test]
    fn tile_has_the_requested_size_and_faces_up() {
        let s = tile(&TileConfig { triangles: 20_000, texture_px: 64, ..Default::default() })
            .unwrap_or_else(|e| panic!("{e}"));
        s.validate().unwrap_or_else(|e| panic!("{e}"));
        let t = s.triangle_count() as f64;
        assert!((20_000.0..20_600.0).contains(&t), "{t}");
        let m = &s.meshes[0];
        for tri in m.triangles.iter().take(100) {
            let [a, b, c] = tri.map(|i| m.positions[i as usize]);
            assert!((b - a).cross(c - a).y > 0.0);
        }
        assert!(tile(&TileConfig { triangles: 0, ..Default::default() }).is_err());
    }
}
