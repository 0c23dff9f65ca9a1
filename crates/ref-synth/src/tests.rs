//! Whole-city tests: determinism, validity, winding, scale and texture detail.

use super::*;
use ref_scene::Scene;
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::OnceLock;

fn default_city() -> &'static Scene {
    static CITY: OnceLock<Scene> = OnceLock::new();
    CITY.get_or_init(|| match generate(&CityConfig::default()) {
        Ok(s) => s,
        Err(e) => panic!("default city failed: {e}"),
    })
}

fn small() -> CityConfig {
    CityConfig { seed: 7, size_m: 300.0, texture_px: 64, ..CityConfig::default() }
}

fn fingerprint(s: &Scene) -> u64 {
    let mut h = DefaultHasher::new();
    for m in &s.meshes {
        m.name.hash(&mut h);
        m.material.hash(&mut h);
        for p in &m.positions {
            p.to_array().map(f32::to_bits).hash(&mut h);
        }
        for c in m.colors.iter().flatten() {
            c.to_array().map(f32::to_bits).hash(&mut h);
        }
        for uv in m.uvs.iter().flatten() {
            uv.to_array().map(f32::to_bits).hash(&mut h);
        }
        m.triangles.hash(&mut h);
    }
    for i in &s.images {
        i.pixels.hash(&mut h);
    }
    h.finish()
}

fn in_pool(threads: usize, c: &CityConfig) -> Scene {
    let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(p) => p,
        Err(e) => panic!("thread pool: {e}"),
    };
    match pool.install(|| generate(c)) {
        Ok(s) => s,
        Err(e) => panic!("generate: {e}"),
    }
}

#[test]
fn deterministic_across_runs_and_thread_counts() {
    let a = fingerprint(default_city());
    let b = fingerprint(&in_pool(1, &CityConfig::default()));
    assert_eq!(a, b, "default city differs between runs / thread counts");
    let c = small();
    let one = fingerprint(&in_pool(1, &c));
    let two = fingerprint(&in_pool(2, &c));
    let again = fingerprint(&in_pool(2, &c));
    assert_eq!(one, two);
    assert_eq!(two, again);
}

#[test]
fn seeds_change_the_city() {
    let a = in_pool(2, &small());
    let b = in_pool(2, &CityConfig { seed: 8, ..small() });
    assert_ne!(fingerprint(&a), fingerprint(&b));
    assert_ne!(a.triangle_count(), b.triangle_count());
    assert_ne!(a.images[0].pixels, b.images[0].pixels);
}

#[test]
fn default_city_is_valid_and_in_range() {
    let s = default_city();
    assert!(s.validate().is_ok());
    let tris = s.triangle_count();
    assert!((100_000..=600_000).contains(&tris), "{tris} triangles");
    let Some(b) = s.bounds() else { panic!("no bounds") };
    let half = 300.0 + 0.6;
    assert!(b.min.x >= -half && b.max.x <= half && b.min.z >= -half && b.max.z <= half, "{b:?}");
    assert!(b.min.y >= -3.0 && b.max.y <= 70.0, "{b:?}");
    assert!(b.max.y > 25.0, "no tall buildings: {b:?}");
    assert_eq!(s.materials.len(), 14);
    for m in &s.materials {
        assert!(m.base_color_texture.is_some(), "{} has no texture", m.name);
        assert!(!m.unlit);
    }
    for m in &s.meshes {
        assert!(m.normals.is_some() && m.uvs.is_some() && m.colors.is_some(), "{}", m.name);
        for c in m.colors.iter().flatten() {
            assert!(c.min_element() >= 0.0 && c.max_element() <= 1.0, "{}: colour {c}", m.name);
        }
    }
    // Every kind of content is present.
    for cat in [
        "road",
        "marking",
        "pavement",
        "ground",
        "kerb",
        "water",
        "bank",
        "bridge",
        "wall",
        "roof",
        "roof_object",
        "tree",
        "car",
        "furniture",
    ] {
        assert!(s.meshes.iter().any(|m| m.name.split('/').nth(1) == Some(cat)), "no {cat} meshes");
    }
    let raw: usize = s.images.iter().map(|i| i.pixels.len()).sum();
    assert!(raw <= 14 * 512 * 512 * 3);
}

fn category(name: &str) -> Option<builder::Category> {
    use builder::Category::*;
    let c = name.split('/').nth(1)?;
    [Road, Marking, Pavement, Ground, Kerb, Water, Bank, Bridge, Wall, Roof, RoofObject, Tree, Car, Furniture]
        .into_iter()
        .find(|k| k.name() == c)
}

#[test]
fn winding_matches_normals_and_up_surfaces_face_up() {
    let s = default_city();
    for m in &s.meshes {
        let Some(cat) = category(&m.name) else { panic!("unknown category in {}", m.name) };
        let Some(normals) = &m.normals else { continue };
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a);
            let vn = normals[t[0] as usize] + normals[t[1] as usize] + normals[t[2] as usize];
            assert!(n.dot(vn) > 0.0, "{}: triangle {t:?} winds against its normals", m.name);
            if cat.faces_up() {
                assert!(n.y > 0.0, "{}: triangle {t:?} does not face up ({n})", m.name);
            }
        }
    }
}

/// Mean absolute Laplacian of the luminance (0-255 scale).
fn laplacian(img: &ref_scene::Image) -> f32 {
    let (w, h) = (img.width as usize, img.height as usize);
    let lum: Vec<f32> =
        img.pixels.chunks(3).map(|p| 0.3 * p[0] as f32 + 0.59 * p[1] as f32 + 0.11 * p[2] as f32).collect();
    let mut sum = 0.0;
    for y in 0..h {
        for x in 0..w {
            let at = |dx: isize, dy: isize| {
                let xx = (x as isize + dx).rem_euclid(w as isize) as usize;
                let yy = (y as isize + dy).rem_euclid(h as isize) as usize;
                lum[yy * w + xx]
            };
            sum += (4.0 * at(0, 0) - at(1, 0) - at(-1, 0) - at(0, 1) - at(0, -1)).abs();
        }
    }
    sum / (w * h) as f32
}

/// Luminance standard deviation of the image downsampled 4x (structure that survives
/// mipmapping at drone distances).
fn coarse_contrast(img: &ref_scene::Image) -> f32 {
    let (w, h) = (img.width as usize / 4, img.height as usize / 4);
    let mut v = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for dy in 0..4 {
                for dx in 0..4 {
                    let i = ((y * 4 + dy) * img.width as usize + x * 4 + dx) * 3;
                    s += 0.3 * img.pixels[i] as f32 + 0.59 * img.pixels[i + 1] as f32 + 0.11 * img.pixels[i + 2] as f32;
                }
            }
            v.push(s / 16.0);
        }
    }
    let mean = v.iter().sum::<f32>() / v.len() as f32;
    (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / v.len() as f32).sqrt()
}

/// Mean absolute luminance step between columns `a` and `b` (wrapping) and rows `a`, `b`.
fn step(img: &ref_scene::Image, a: usize, b: usize) -> f32 {
    let n = img.width as usize;
    let lum = |x: usize, y: usize| {
        let i = (y * n + x) * 3;
        0.3 * img.pixels[i] as f32 + 0.59 * img.pixels[i + 1] as f32 + 0.11 * img.pixels[i + 2] as f32
    };
    let mut s = 0.0;
    for k in 0..n {
        s += (lum(a, k) - lum(b, k)).abs() + (lum(k, a) - lum(k, b)).abs();
    }
    s / (2 * n) as f32
}

#[test]
fn tiled_textures_are_seamless() {
    let s = default_city();
    for img in s.images.iter().filter(|i| i.name != "props_atlas") {
        let n = img.width as usize;
        let seam = step(img, n - 1, 0);
        let inside = (0..n - 1).map(|k| step(img, k, k + 1)).fold(0.0, f32::max);
        assert!(seam <= inside * 1.05 + 0.5, "{}: seam step {seam:.1} vs largest interior step {inside:.1}", img.name);
    }
}

#[test]
fn textures_carry_high_frequency_detail() {
    let s = default_city();
    assert_eq!(s.images.len(), 14);
    for img in &s.images {
        assert_eq!((img.width, img.height), (512, 512));
        let lap = laplacian(img);
        let contrast = coarse_contrast(img);
        assert!(lap > 4.0, "{}: mean |laplacian| {lap:.2} too low", img.name);
        assert!(contrast > 6.0, "{}: coarse contrast {contrast:.2} too low", img.name);
    }
}

#[test]
fn bad_configs_are_rejected() {
    let bad = [
        CityConfig { size_m: 0.0, ..CityConfig::default() },
        CityConfig { size_m: -5.0, ..CityConfig::default() },
        CityConfig { size_m: f32::NAN, ..CityConfig::default() },
        CityConfig { texture_px: 500, ..CityConfig::default() },
        CityConfig { texture_px: 16, ..CityConfig::default() },
        CityConfig { tree_density: -1.0, ..CityConfig::default() },
        CityConfig { car_density: f32::INFINITY, ..CityConfig::default() },
    ];
    for c in bad {
        assert!(generate(&c).is_err(), "{c:?} accepted");
    }
    assert!(matches!(generate(&CityConfig { size_m: 0.0, ..CityConfig::default() }), Err(SynthError::Size(_))));
}

#[test]
fn no_river_option_and_densities() {
    let s = in_pool(2, &CityConfig { river: false, tree_density: 0.0, car_density: 0.0, ..small() });
    assert!(!s.meshes.iter().any(|m| m.name.starts_with("synth/bank/") || m.name.starts_with("synth/bridge/")));
    assert!(!s.meshes.iter().any(|m| m.name.starts_with("synth/car/")));
    assert!(s.validate().is_ok());
}

#[test]
fn car_changes_move_only_cars() {
    let base = in_pool(2, &small());
    let changes = CarChanges { seed: 3, removed_fraction: 0.3, moved_fraction: 0.3, added_fraction: 0.3 };
    let changed_config = CityConfig { car_changes: Some(changes), ..small() };
    let changed = in_pool(2, &changed_config);
    assert_eq!(fingerprint(&in_pool(1, &changed_config)), fingerprint(&changed), "deterministic");
    let split = |s: &Scene| -> (Vec<u64>, usize) {
        let mut other = Vec::new();
        let mut car_vertices = 0;
        for m in &s.meshes {
            if m.name.starts_with("synth/car/") {
                car_vertices += m.positions.len();
            } else {
                let one = Scene { meshes: vec![m.clone()], ..Scene::default() };
                other.push(fingerprint(&one));
            }
        }
        (other, car_vertices)
    };
    let (base_other, base_cars) = split(&base);
    let (changed_other, changed_cars) = split(&changed);
    assert_eq!(base_other, changed_other, "everything but the cars is the same city");
    assert_ne!(fingerprint(&base), fingerprint(&changed), "the cars changed");
    assert!(base_cars > 0 && changed_cars > 0);
    // No changes at all gives the base city exactly; a different change seed another one.
    let none = CarChanges { seed: 3, removed_fraction: 0.0, moved_fraction: 0.0, added_fraction: 0.0 };
    assert_eq!(fingerprint(&in_pool(2, &CityConfig { car_changes: Some(none), ..small() })), fingerprint(&base));
    let other_seed = CityConfig { car_changes: Some(CarChanges { seed: 4, ..changes }), ..small() };
    assert_ne!(fingerprint(&in_pool(2, &other_seed)), fingerprint(&changed));
    // Removing every car leaves none; bad fractions are refused.
    let all_gone = CarChanges { seed: 1, removed_fraction: 1.0, moved_fraction: 0.0, added_fraction: 0.0 };
    let (_, cars) = split(&in_pool(2, &CityConfig { car_changes: Some(all_gone), ..small() }));
    assert_eq!(cars, 0);
    let bad = CityConfig { car_changes: Some(CarChanges { removed_fraction: f32::NAN, ..changes }), ..small() };
    assert!(matches!(generate(&bad), Err(SynthError::Fraction { .. })));
}
