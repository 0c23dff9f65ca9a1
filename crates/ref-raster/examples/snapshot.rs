//! Renders one view of a scene to PNG files (colour, depth, ids) for eyeballing.
//!
//! `cargo run --release -p ref-raster --example snapshot -- [SCENE.glb|city] OUT_PREFIX [altitude_m] [yaw_deg]`

use std::time::Instant;

use glam::{DAffine3, DMat3, DVec3};
use ref_raster::{Camera, RasterConfig, RasterScene, render};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let scene_arg = args.get(1).map_or("city", String::as_str);
    let out = args.get(2).map_or("/tmp/snapshot", String::as_str);
    let scene = if scene_arg == "city" {
        ref_synth::generate(&ref_synth::CityConfig::default())?
    } else {
        ref_import::load(std::path::Path::new(scene_arg), &ref_import::ImportOptions::default())?
    };
    let b = scene.bounds().ok_or("empty scene")?;
    let centre = b.center().as_dvec3();
    let altitude: f64 = args.get(3).map_or(Ok(120.0), |a| a.parse())?;
    let yaw: f64 = args.get(4).map_or(Ok(0.0), |a| a.parse())?;
    let t = Instant::now();
    let prepared = RasterScene::new(&scene)?;
    eprintln!("prepare {:?}, {} tris, {} chunks", t.elapsed(), prepared.triangle_count(), prepared.chunk_count());
    // Looking straight down: camera z = world -y; image x = world +x, image y = world +z at yaw 0.
    let down = DMat3::from_cols(DVec3::X, DVec3::Z, DVec3::NEG_Y);
    let rot = DMat3::from_rotation_y(-yaw.to_radians()) * down;
    let eye = DVec3::new(centre.x, f64::from(b.max.y) + altitude, centre.z);
    let camera = Camera::from_fov(640, 480, 70.0, DAffine3::from_mat3_translation(rot, eye));
    let config = RasterConfig::default();
    let t = Instant::now();
    let frame = render(&prepared, &camera, &config)?;
    eprintln!("render {:?} {:?}", t.elapsed(), frame.stats);
    let t = Instant::now();
    for _ in 0..10 {
        render(&prepared, &camera, &config)?;
    }
    eprintln!("render x10 {:?}", t.elapsed());
    image::save_buffer(format!("{out}.png"), &frame.rgb, 640, 480, image::ExtendedColorType::Rgb8)?;
    let max = frame.depth_m.iter().cloned().fold(0.0f32, f32::max);
    let d: Vec<u8> = frame.depth_m.iter().map(|&d| if d > 0.0 { (255.0 * d / max) as u8 } else { 0 }).collect();
    image::save_buffer(format!("{out}_depth.png"), &d, 640, 480, image::ExtendedColorType::L8)?;
    Ok(())
}
