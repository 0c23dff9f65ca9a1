//! Rasteriser throughput: rig frames (8 nadir views of 640x480, 4 samples) over the
//! procedural city and, when `../shared` is present, a real Helsinki photogrammetry tile.
//!
//! `cargo bench -p ref-raster --bench raster`. Throughput is reported in pixels per second
//! for the rig frames and the lit-view group, and in submitted triangles per second for the
//! single-view group. The lit-view group compares, in the same run, the unlit render with
//! `render_lit` with and without shadows (default `SunLight`: 1024 px shadow map, 1.5 texel PCF;
//! and a 512 px map).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use ref_raster::{Camera, Illumination, RasterConfig, RasterScene, SunLight, render, render_lit, render_views};
use std::path::Path;

const YAWS_DEG: [f64; 8] = [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 180.0];

fn rig(scene: &ref_scene::Scene) -> Vec<Camera> {
    let Some(b) = scene.bounds() else { return Vec::new() };
    let c = b.center().as_dvec3();
    let eye = DVec3::new(c.x, f64::from(b.max.y) + 120.0, c.z);
    YAWS_DEG.iter().map(|y| Camera::from_fov(640, 480, 77.3196, Camera::nadir_pose(eye, y.to_radians()))).collect()
}

fn scenes() -> Vec<(&'static str, ref_scene::Scene)> {
    let mut out = Vec::new();
    if let Ok(city) = ref_synth::generate(&ref_synth::CityConfig::default()) {
        out.push(("city", city));
    }
    let tile = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets/helsinki/glb/Tile_+1997_+2684.glb");
    match ref_import::load(&tile, &ref_import::ImportOptions::default()) {
        Ok(s) => out.push(("helsinki", s)),
        Err(_) => eprintln!("skipped: ../shared not found (the Helsinki tile bench)"),
    }
    out
}

fn bench(c: &mut Criterion) {
    let config = RasterConfig::default();
    for (name, scene) in scenes() {
        let Ok(prepared) = RasterScene::new(&scene) else { continue };
        let cameras = rig(&scene);
        let mut group = c.benchmark_group("rig_frame_640x480x8_4spp");
        group.sample_size(10);
        group.throughput(Throughput::Elements(640 * 480 * cameras.len() as u64));
        group.bench_function(name, |b| b.iter(|| render_views(&prepared, &cameras, &config)));
        group.finish();

        let Ok(frame) = render(&prepared, &cameras[0], &config) else { continue };
        let mut group = c.benchmark_group("view_triangles_submitted");
        group.sample_size(10);
        group.throughput(Throughput::Elements(frame.stats.triangles_submitted));
        group.bench_function(name, |b| b.iter(|| render(&prepared, &cameras[0], &config)));
        group.finish();

        let mut group = c.benchmark_group(format!("lit_view_640x480_4spp/{name}"));
        group.sample_size(20);
        group.throughput(Throughput::Elements(640 * 480));
        let shadowed = SunLight::default();
        let open = SunLight { shadows: false, ..SunLight::default() };
        group.bench_function("unlit", |b| b.iter(|| render(&prepared, &cameras[0], &config)));
        group.bench_function("lit", |b| {
            b.iter(|| {
                render_lit(&prepared, &cameras[0], &config, &Illumination { sun: Some(&open), keep_linear: false })
            })
        });
        group.bench_function("lit_shadows", |b| {
            b.iter(|| {
                render_lit(&prepared, &cameras[0], &config, &Illumination { sun: Some(&shadowed), keep_linear: false })
            })
        });
        let coarse = SunLight { shadow_map_px: 512, ..SunLight::default() };
        group.bench_function("lit_shadows_512px", |b| {
            b.iter(|| {
                render_lit(&prepared, &cameras[0], &config, &Illumination { sun: Some(&coarse), keep_linear: false })
            })
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
