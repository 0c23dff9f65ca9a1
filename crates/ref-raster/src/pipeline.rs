//! One view from scene to frame: cull chunks, geometry (transform, clip, setup) in parallel
//! over chunks, bin, raster and resolve in parallel over tiles, assemble.

use glam::{DMat3, Mat3, Vec3};
use rayon::prelude::*;
use std::cell::RefCell;

use crate::bin::{Tiling, bin};
use crate::camera::Camera;
use crate::clip::Planes;
use crate::color::decode_table;
use crate::config::{RasterConfig, sample_positions};
use crate::error::RasterError;
use crate::frame::{Frame, FrameStats};
use crate::geometry::{ViewTransform, process_chunk};
use crate::raster::{RasterContext, TileBuffers, raster_tile};
use crate::resolve::shade_and_resolve;
use crate::scene::RasterScene;
use crate::setup::Tri;
use crate::texture::SampleParams;

/// Renders one view. Output is bit-identical for any rayon thread count.
pub fn render(scene: &RasterScene, camera: &Camera, config: &RasterConfig) -> Result<Frame, RasterError> {
    config.validate()?;
    camera.validate()?;
    Ok(render_valid(scene, camera, config))
}

/// Renders several views (in parallel over views and tiles); frames come back in the order
/// of `cameras`.
pub fn render_views(scene: &RasterScene, cameras: &[Camera], config: &RasterConfig) -> Result<Vec<Frame>, RasterError> {
    config.validate()?;
    for (i, c) in cameras.iter().enumerate() {
        c.validate().map_err(|e| match e {
            RasterError::Camera { problem } => RasterError::Camera { problem: format!("view {i}: {problem}") },
            other => other,
        })?;
    }
    Ok(cameras.par_iter().map(|c| render_valid(scene, c, config)).collect())
}

fn view_transform(camera: &Camera, config: &RasterConfig) -> ViewTransform {
    let cw = camera.camera_from_world();
    let k = DMat3::from_cols_array_2d(&camera.k()).transpose();
    let m = k * cw.matrix3;
    let t = k * cw.translation;
    ViewTransform {
        m: Mat3::from_cols(m.x_axis.as_vec3(), m.y_axis.as_vec3(), m.z_axis.as_vec3()),
        t: t.as_vec3(),
        planes: Planes::new(camera.width, camera.height, camera.near_m as f32, camera.far_m as f32),
        width: camera.width,
        height: camera.height,
        cull: config.cull,
        sun: Vec3::from(config.sun_direction).normalize_or(Vec3::Y),
        ambient: config.ambient,
    }
}

fn render_valid(scene: &RasterScene, camera: &Camera, config: &RasterConfig) -> Frame {
    let view = view_transform(camera, config);
    let mut stats = FrameStats { chunks: scene.chunks.len() as u64, ..FrameStats::default() };

    // Geometry, in chunk order.
    let per_chunk: Vec<(Vec<Tri>, FrameStats)> = scene
        .chunks
        .par_iter()
        .filter(|c| !view.rejects_box(c.min, c.max))
        .map(|c| process_chunk(scene, c, &view))
        .collect();
    stats.chunks_drawn = per_chunk.len() as u64;
    let mut tris = Vec::with_capacity(per_chunk.iter().map(|c| c.0.len()).sum());
    for (t, s) in per_chunk {
        stats.add(&s);
        tris.extend(t);
    }

    // Bin, then raster and resolve each tile.
    let tiling = Tiling::new(camera.width, camera.height, config.tile_px);
    let bins = bin(&tris, &tiling);
    let lut = decode_table();
    let sky = config.sky_srgb.map(|c| lut[c as usize]);
    let ctx = RasterContext {
        scene,
        params: SampleParams {
            max_anisotropy: config.max_anisotropy,
            lod_bias: 0.0,
            mipmaps: config.mipmaps,
            policy: config.filter_policy,
        },
        antialiasing: config.antialiasing,
        sample_pos: sample_positions(config.samples),
        sky,
    };
    let tiles: Vec<_> = bins
        .par_iter()
        .enumerate()
        .map(|(i, list)| {
            let (x0, y0, w, h) = tiling.rect(i);
            // Each worker thread keeps its tile buffers between tiles and frames.
            thread_local! {
                static BUFFERS: RefCell<Option<TileBuffers>> = const { RefCell::new(None) };
            }
            BUFFERS.with_borrow_mut(|slot| {
                let buf = match slot {
                    Some(b) => {
                        b.reset(x0, y0, w, h, ctx.sample_pos.len());
                        b
                    }
                    None => slot.insert(TileBuffers::new(x0, y0, w, h, ctx.sample_pos.len())),
                };
                let mut s = raster_tile(&ctx, &tris, list, buf);
                let pixels = shade_and_resolve(&ctx, &tris, buf);
                s.shader_invocations = pixels.shader_invocations;
                (pixels, s)
            })
        })
        .collect();

    let (width, height) = (camera.width as usize, camera.height as usize);
    let mut frame = Frame {
        width: camera.width,
        height: camera.height,
        rgb: vec![0; width * height * 3],
        depth_m: vec![0.0; width * height],
        mesh_id: vec![0; width * height],
        material_id: vec![0; width * height],
        stats,
    };
    for (i, (px, s)) in tiles.into_iter().enumerate() {
        frame.stats.add(&s);
        let (x0, y0, w, h) = tiling.rect(i);
        let (x0, y0, w, h) = (x0 as usize, y0 as usize, w as usize, h as usize);
        for row in 0..h {
            let dst = (y0 + row) * width + x0;
            let src = row * w;
            frame.rgb[dst * 3..(dst + w) * 3].copy_from_slice(&px.rgb[src * 3..(src + w) * 3]);
            frame.depth_m[dst..dst + w].copy_from_slice(&px.depth_m[src..src + w]);
            frame.mesh_id[dst..dst + w].copy_from_slice(&px.mesh_id[src..src + w]);
            frame.material_id[dst..dst + w].copy_from_slice(&px.material_id[src..src + w]);
        }
    }
    frame
}
