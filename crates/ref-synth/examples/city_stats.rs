//! Generates a city and prints what it contains and how long it took.
//!
//! `cargo run -p ref-synth --release --example city_stats -- [seed] [size_m] [texture_px]`

use std::collections::BTreeMap;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let defaults = ref_synth::CityConfig::default();
    let config = ref_synth::CityConfig {
        seed: args.first().and_then(|s| s.parse().ok()).unwrap_or(defaults.seed),
        size_m: args.get(1).and_then(|s| s.parse().ok()).unwrap_or(defaults.size_m),
        texture_px: args.get(2).and_then(|s| s.parse().ok()).unwrap_or(defaults.texture_px),
        ..defaults
    };
    let start = Instant::now();
    let scene = match ref_synth::generate(&config) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let elapsed = start.elapsed();
    println!("{config:?}");
    println!(
        "generated in {:.0} ms: {} meshes, {} triangles, {} vertices, {:.1} MB resident",
        elapsed.as_secs_f64() * 1e3,
        scene.meshes.len(),
        scene.triangle_count(),
        scene.vertex_count(),
        scene.memory_bytes() as f64 / 1e6
    );
    if let Some(b) = scene.bounds() {
        println!("bounds: min {:?} max {:?}", b.min, b.max);
    }
    let mut by_category: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &scene.meshes {
        *by_category.entry(m.name.split('/').nth(1).unwrap_or("?")).or_default() += m.triangles.len();
    }
    for (category, triangles) in by_category {
        println!("  {category:12} {triangles:8} triangles");
    }
    for image in &scene.images {
        println!("  texture {:16} {}x{} {:?}", image.name, image.width, image.height, image.format);
    }
}
