//! One view from scene to frame: cull chunks, geometry (transform, clip, setup) in parallel
//! over chunks, bin, raster and resolve in parallel over tiles, assemble. A lit render first
//! draws the view's shadow map the same way, depth only (see `crate::shadow`).

use glam::{DMat3, Mat3, Vec3};
use rayon::prelude::*;
use std::cell::RefCell;

use crate::bin::{Tiling, bin};
use crate::camera::Camera;
use crate::clip::Planes;
use crate::color::decode_table;
use crate::config::{AntiAliasing, CullMode, RasterConfig, sample_positions};
use crate::error::RasterError;
use crate::frame::{Frame, FrameStats};
use crate::geometry::{ViewTransform, process_chunk};
use crate::light::{Illumination, SunLight, ViewLight};
use crate::raster::{RasterContext, TileBuffers, raster_tile};
use crate::resolve::{resolve_depth, shade_and_resolve};
use crate::scene::RasterScene;
use crate::setup::Tri;
use crate::shadow::{ShadowMap, fit};
use crate::texture::SampleParams;

/// Renders one view. Output is bit-identical for any rayon thread count.
pub fn render(scene: &RasterScene, camera: &Camera, config: &RasterConfig) -> Result<Frame, RasterError> {
    config.validate()?;
    camera.validate()?;
    Ok(render_valid(scene, camera, config, None, false))
}

/// Renders several views (in parallel over views and tiles); frames come back in the order
/// of `cameras`.
pub fn render_views(scene: &RasterScene, cameras: &[Camera], config: &RasterConfig) -> Result<Vec<Frame>, RasterError> {
    render_views_lit(scene, cameras, config, &Illumination::default())
}

/// Renders one view lit by `illum`'s sun with cast shadows (see [`crate::SunLight`]), and
/// with [`Frame::linear_rgb`] when `illum.keep_linear`. Without a sun the frame's buffers are
/// bit-identical to [`render`]'s. Output is bit-identical for any rayon thread count.
///
/// ```
/// use glam::{DVec3, Vec3};
/// use ref_raster::{Camera, Illumination, RasterConfig, RasterScene, SunLight, render_lit};
/// use ref_scene::{Material, Mesh, Scene};
///
/// let mut scene = Scene::default();
/// scene.materials.push(Material::default());
/// scene.meshes.push(Mesh {
///     positions: vec![Vec3::new(-10.0, 0.0, -10.0), Vec3::new(10.0, 0.0, -10.0), Vec3::new(0.0, 0.0, 10.0)],
///     triangles: vec![[0, 2, 1]],
///     ..Mesh::default()
/// });
/// let prepared = RasterScene::new(&scene).unwrap();
/// let camera = Camera::from_fov(64, 48, 60.0, Camera::nadir_pose(DVec3::new(0.0, 50.0, 0.0), 0.0));
/// // The sun straight overhead: an albedo-1 surface facing up gets sun + sky = 1.5.
/// let sun = SunLight { direction_to_sun: [0.0, 1.0, 0.0], sun_rgb: [1.0; 3], sky_rgb: [0.5; 3], ..SunLight::default() };
/// let illum = Illumination { sun: Some(&sun), keep_linear: true };
/// let frame = render_lit(&prepared, &camera, &RasterConfig::default(), &illum).unwrap();
/// let linear = frame.linear_rgb.unwrap();
/// let centre = (24 * 64 + 32) * 3;
/// assert!((linear[centre] - 1.5).abs() < 1e-4);
/// assert_eq!(frame.rgb[centre], 255); // clamped in the 8-bit image
/// ```
pub fn render_lit(
    scene: &RasterScene,
    camera: &Camera,
    config: &RasterConfig,
    illum: &Illumination<'_>,
) -> Result<Frame, RasterError> {
    config.validate()?;
    camera.validate()?;
    illum.validate()?;
    Ok(render_illuminated(scene, camera, config, illum))
}

/// [`render_lit`] for several views (in parallel over views and tiles); each view's shadow map
/// is the one [`render_lit`] would draw for it, drawn once for all views that share it (the
/// yawed cameras of one pose); frames come back in the order of `cameras`.
pub fn render_views_lit(
    scene: &RasterScene,
    cameras: &[Camera],
    config: &RasterConfig,
    illum: &Illumination<'_>,
) -> Result<Vec<Frame>, RasterError> {
    config.validate()?;
    illum.validate()?;
    for (i, c) in cameras.iter().enumerate() {
        c.validate().map_err(|e| match e {
            RasterError::Camera { problem } => RasterError::Camera { problem: format!("view {i}: {problem}") },
            other => other,
        })?;
    }
    let Some(sun) = illum.sun else {
        return Ok(cameras.par_iter().map(|c| render_illuminated(scene, c, config, illum)).collect());
    };
    // Shadow cameras per view; views with the same one (a rig's yawed copies) share its map.
    let l = sun.above_horizon();
    let fitted: Vec<Option<crate::shadow::ShadowCamera>> = cameras
        .iter()
        .map(|c| match (l, sun.shadows) {
            (Some(l), true) => scene.bounds().and_then(|b| fit(b, c, sun, l)),
            _ => None,
        })
        .collect();
    let mut distinct: Vec<crate::shadow::ShadowCamera> = Vec::new();
    for s in fitted.iter().flatten() {
        if !distinct.contains(s) {
            distinct.push(*s);
        }
    }
    let drawn: Vec<Vec<f32>> = distinct.par_iter().map(|s| draw_depth(scene, &s.camera, config)).collect();
    Ok(cameras
        .par_iter()
        .zip(fitted.par_iter())
        .map(|(c, f)| {
            let light = match l {
                None => ViewLight { sun_rgb: [0.0; 3], sky_rgb: sun.sky_rgb, shadow: None },
                Some(_) => ViewLight {
                    sun_rgb: sun.sun_rgb,
                    sky_rgb: sun.sky_rgb,
                    shadow: f.and_then(|s| {
                        let k = distinct.iter().position(|d| *d == s)?;
                        Some(ShadowMap::new(c, &s, sun, &drawn[k]))
                    }),
                },
            };
            render_valid(scene, c, config, Some((&light, sun_dir(illum))), illum.keep_linear)
        })
        .collect())
}

/// Whether `camera` may see anything inside the box `min..max` (world frame): `false` only
/// when the box lies wholly outside one plane of the view frustum, the test the rasteriser
/// culls chunks with. A box that contains a chunk's box is rejected only if the chunk's is,
/// so parts of a scene whose bounds `camera` cannot see can be left out of a
/// [`RasterScene::compose`]d scene without changing the frame. Pad the box by a little to
/// stay clear of rounding at its corners.
pub fn may_see(camera: &Camera, min: Vec3, max: Vec3) -> bool {
    !view_transform(camera, &RasterConfig::default()).rejects_box(min, max)
}

fn render_illuminated(scene: &RasterScene, camera: &Camera, config: &RasterConfig, illum: &Illumination<'_>) -> Frame {
    let light = illum.sun.map(|sun| view_light(scene, camera, config, sun));
    render_valid(scene, camera, config, light.as_ref().map(|l| (l, sun_dir(illum))), illum.keep_linear)
}

/// The unit direction to the sun of a lit render (the horizon test is `view_light`'s).
fn sun_dir(illum: &Illumination<'_>) -> Vec3 {
    illum.sun.map_or(Vec3::Y, |s| Vec3::from(s.direction_to_sun).normalize_or(Vec3::Y))
}

/// The sun for one view, with its shadow map drawn.
fn view_light(scene: &RasterScene, camera: &Camera, config: &RasterConfig, sun: &SunLight) -> ViewLight {
    let Some(l) = sun.above_horizon() else {
        return ViewLight { sun_rgb: [0.0; 3], sky_rgb: sun.sky_rgb, shadow: None };
    };
    let shadow = if sun.shadows {
        scene.bounds().and_then(|b| fit(b, camera, sun, l)).map(|shadow_camera| {
            let inv_depth = draw_depth(scene, &shadow_camera.camera, config);
            ShadowMap::new(camera, &shadow_camera, sun, &inv_depth)
        })
    } else {
        None
    };
    ViewLight { sun_rgb: sun.sun_rgb, sky_rgb: sun.sky_rgb, shadow }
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
        light_dir: None,
        depth_only: false,
    }
}

/// Geometry of every chunk in view, triangles in chunk order.
fn geometry(scene: &RasterScene, view: &ViewTransform) -> (Vec<Tri>, FrameStats) {
    let mut stats = FrameStats { chunks: scene.chunks.len() as u64, ..FrameStats::default() };
    let per_chunk: Vec<(Vec<Tri>, FrameStats)> = scene
        .chunks
        .par_iter()
        .filter(|c| !view.rejects_box(c.min, c.max))
        .map(|c| process_chunk(scene, c, view))
        .collect();
    stats.chunks_drawn = per_chunk.len() as u64;
    let mut tris = Vec::with_capacity(per_chunk.iter().map(|c| c.0.len()).sum());
    for (t, s) in per_chunk {
        stats.add(&s);
        tris.extend(t);
    }
    (tris, stats)
}

fn sample_params(config: &RasterConfig) -> SampleParams {
    SampleParams {
        max_anisotropy: config.max_anisotropy,
        lod_bias: 0.0,
        mipmaps: config.mipmaps,
        policy: config.filter_policy,
    }
}

/// Rasterises every tile (in parallel) and hands its buffers to `resolve`; results in tile order.
fn draw_tiles<T: Send>(
    ctx: &RasterContext<'_>,
    tris: &[Tri],
    tiling: &Tiling,
    resolve: impl Fn(&TileBuffers) -> T + Sync,
) -> Vec<(T, FrameStats)> {
    let bins = bin(tris, tiling);
    bins.par_iter()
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
                let s = raster_tile(ctx, tris, list, buf);
                (resolve(buf), s)
            })
        })
        .collect()
}

/// Draws `camera`'s depth only, one sample per pixel, with the glTF culling rule (back faces of
/// single-sided materials dropped; see `crate::shadow`): `1 / W` per pixel, row-major, 0 where
/// nothing is.
fn draw_depth(scene: &RasterScene, camera: &Camera, config: &RasterConfig) -> Vec<f32> {
    let view = ViewTransform { cull: CullMode::Material, depth_only: true, ..view_transform(camera, config) };
    let (tris, _) = geometry(scene, &view);
    let tiling = Tiling::new(camera.width, camera.height, config.tile_px);
    let ctx = RasterContext {
        scene,
        params: sample_params(config),
        antialiasing: AntiAliasing::Msaa,
        sample_pos: sample_positions(1),
        sky: [0.0; 3],
        light: None,
        keep_linear: false,
    };
    let tiles = draw_tiles(&ctx, &tris, &tiling, resolve_depth);
    let width = camera.width as usize;
    let mut out = vec![0.0; width * camera.height as usize];
    for (i, (px, _)) in tiles.into_iter().enumerate() {
        let (x0, y0, w, h) = tiling.rect(i);
        let (x0, y0, w, h) = (x0 as usize, y0 as usize, w as usize, h as usize);
        for row in 0..h {
            let dst = (y0 + row) * width + x0;
            out[dst..dst + w].copy_from_slice(&px[row * w..(row + 1) * w]);
        }
    }
    out
}

/// Renders a validated view; `light` is the sun of a lit render and its unit direction.
fn render_valid(
    scene: &RasterScene,
    camera: &Camera,
    config: &RasterConfig,
    light: Option<(&ViewLight, Vec3)>,
    keep_linear: bool,
) -> Frame {
    let view = ViewTransform { light_dir: light.map(|l| l.1), ..view_transform(camera, config) };
    let (tris, stats) = geometry(scene, &view);

    // Bin, then raster and resolve each tile.
    let tiling = Tiling::new(camera.width, camera.height, config.tile_px);
    let lut = decode_table();
    let sky = config.sky_srgb.map(|c| lut[c as usize]);
    let ctx = RasterContext {
        scene,
        params: sample_params(config),
        antialiasing: config.antialiasing,
        sample_pos: sample_positions(config.samples),
        sky,
        light: light.map(|l| l.0),
        keep_linear,
    };
    let tiles = draw_tiles(&ctx, &tris, &tiling, |buf| shade_and_resolve(&ctx, &tris, buf));

    let (width, height) = (camera.width as usize, camera.height as usize);
    let mut frame = Frame {
        width: camera.width,
        height: camera.height,
        rgb: vec![0; width * height * 3],
        depth_m: vec![0.0; width * height],
        mesh_id: vec![0; width * height],
        material_id: vec![0; width * height],
        linear_rgb: keep_linear.then(|| vec![0.0; width * height * 3]),
        stats,
    };
    for (i, (px, mut s)) in tiles.into_iter().enumerate() {
        s.shader_invocations = px.shader_invocations;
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
            if let Some(linear) = &mut frame.linear_rgb {
                linear[dst * 3..(dst + w) * 3].copy_from_slice(&px.linear[src * 3..(src + w) * 3]);
            }
        }
    }
    frame
}
