//! Analytic and Khronos-sample tests of the CPU rasteriser through its public API only.
//!
//! Every expectation is computed independently of the renderer: depths and texture
//! coordinates by casting f64 rays through pixel centres (integer + 0.5, OpenCV camera frame),
//! coverage by exact counting over triangles rendered alone and together, texel colours from
//! the asset files decoded here with the `image` crate and the raw glTF buffers. Each
//! tolerance is stated next to its assertion with the reason for it.
//!
//! Set `REF_RASTER_DEBUG_PNG=1` to write the rendered frames as PNGs under the system
//! temporary directory (nothing is written otherwise).
// Test code: a failed set-up step (a scene that does not prepare, a missing asset file)
// should stop the test with its message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

// Only the shared-data helpers: the rest of `common` needs dev-dependencies (base64,
// serde_json) that this package does not have.
use ref_testkit as common;

use glam::{DAffine3, DMat3, DVec2, DVec3, Vec2, Vec3, Vec4};
use ref_raster::color::{decode_table, encode};
use ref_raster::{
    AntiAliasing, Camera, CullMode, FilterPolicy, Frame, RasterConfig, RasterScene, render, render_views,
};
use ref_scene::{Filter, Image, Material, Mesh, MinFilter, PixelFormat, Sampler, Scene, Texture, TextureRef, Wrap};
use std::path::Path;

// ---------------------------------------------------------------------------------------
// Helpers: scenes, cameras, rays.
// ---------------------------------------------------------------------------------------

/// An unlit material of the given linear colour (emitted as is: no Lambert term).
fn unlit(name: &str, linear_rgb: [f32; 3]) -> Material {
    Material {
        name: name.to_owned(),
        base_color_factor: Vec4::new(linear_rgb[0], linear_rgb[1], linear_rgb[2], 1.0),
        unlit: true,
        ..Material::default()
    }
}

fn mesh(name: &str, material: u32, positions: Vec<Vec3>, triangles: Vec<[u32; 3]>, uvs: Option<Vec<Vec2>>) -> Mesh {
    Mesh { name: name.to_owned(), material, positions, triangles, uvs, ..Mesh::default() }
}

fn prepare(scene: &Scene) -> RasterScene {
    scene.validate().expect("test scene is consistent");
    RasterScene::new(scene).expect("test scene prepares")
}

/// A pinhole camera with square pixels and a centred principal point.
fn pinhole(width: u32, height: u32, f_px: f64, world_from_camera: DAffine3) -> Camera {
    Camera::pinhole(width, height, f_px, world_from_camera)
}

fn look_at(eye: DVec3, target: DVec3, up: DVec3) -> DAffine3 {
    Camera::look_at(eye, target, up).expect("view direction is not parallel to up")
}

/// The ray through pixel position `(u, v)` (pixel centres at integer + 0.5): origin and a
/// world-frame direction whose camera-frame z component is 1, so the ray parameter of a hit
/// is its depth along the optical axis.
fn ray(cam: &Camera, u: f64, v: f64) -> (DVec3, DVec3) {
    let d = DVec3::new((u - cam.cx_px) / cam.fx_px, (v - cam.cy_px) / cam.fy_px, 1.0);
    (cam.world_from_camera.translation, cam.world_from_camera.matrix3 * d)
}

/// Ray parameter and barycentrics `(b0, b1, b2)` of the ray's intersection with the plane of
/// triangle `t` (not only inside it); `None` when the ray is parallel to the plane.
fn ray_plane_bary(origin: DVec3, dir: DVec3, t: [DVec3; 3]) -> Option<(f64, [f64; 3])> {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = origin - t[0];
    let b1 = s.dot(p) / det;
    let q = s.cross(e1);
    let b2 = dir.dot(q) / det;
    let depth = e2.dot(q) / det;
    Some((depth, [1.0 - b1 - b2, b1, b2]))
}

/// Whether a hit is in front of the near plane and inside the triangle.
fn inside(hit: Option<(f64, [f64; 3])>, near_m: f64) -> bool {
    hit.is_some_and(|(d, b)| d >= near_m && b.iter().all(|&x| x >= 0.0))
}

/// Depth tolerance, as a screen-space distance. Coverage uses vertices snapped to 1/256 pixel,
/// but the depth (1/W) plane goes through the exact projected vertices, so the only error left
/// is f32 evaluation of the plane (about 1e-7 relative of values up to 1/near_m, i.e. a few
/// 1e-6 of depth). At grazing angles a tiny screen shift is a large depth change, so errors are
/// measured as the screen shift of the plane that explains them:
/// |1/d_rendered - 1/d_true| / |grad(1/d)| pixels. 0.002 px is 5x the worst seen (0.0004 px);
/// planes through snapped vertices would be off by up to 0.0028 px, a depth read at the wrong
/// sample position or interpolated affinely by a large fraction of a pixel.
const DEPTH_SHIFT_TOL_PX: f64 = 0.002;

/// The screen shift (pixels) of the plane of `tri` that makes it have depth `got` at the
/// centre of pixel `(x, y)`; see [`DEPTH_SHIFT_TOL_PX`].
fn depth_shift_px(cam: &Camera, tri: [DVec3; 3], x: u32, y: u32, got: f64) -> f64 {
    let inv_depth = |u: f64, v: f64| {
        let (o, d) = ray(cam, u, v);
        1.0 / ray_plane_bary(o, d, tri).expect("not parallel").0
    };
    let (u, v) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
    let at = inv_depth(u, v);
    // 1/depth is affine in (u, v), so one-pixel differences are its exact gradient.
    let grad = DVec2::new(inv_depth(u + 1.0, v) - at, inv_depth(u, v + 1.0) - at).length();
    (1.0 / got - at).abs() / grad
}

/// Evaluates `f` at the pixel's centre and its four corners; `Some(value)` when all five
/// agree (the pixel is unambiguously inside one region), `None` near a boundary.
fn unambiguous<T: PartialEq>(x: u32, y: u32, f: impl Fn(f64, f64) -> T) -> Option<T> {
    let (x, y) = (f64::from(x), f64::from(y));
    let centre = f(x + 0.5, y + 0.5);
    let corners = [(x, y), (x + 1.0, y), (x, y + 1.0), (x + 1.0, y + 1.0)];
    corners.iter().all(|&(u, v)| f(u, v) == centre).then_some(centre)
}

fn pixels(cam: &Camera) -> impl Iterator<Item = (u32, u32)> {
    let (w, h) = (cam.width, cam.height);
    (0..h).flat_map(move |y| (0..w).map(move |x| (x, y)))
}

fn idx(frame: &Frame, x: u32, y: u32) -> usize {
    y as usize * frame.width as usize + x as usize
}

/// Writes the frame under the temporary directory when `REF_RASTER_DEBUG_PNG` is set.
fn debug_png(name: &str, frame: &Frame) {
    if std::env::var_os("REF_RASTER_DEBUG_PNG").is_none() {
        return;
    }
    let path = std::env::temp_dir().join(format!("ref_raster_test_{name}.png"));
    if let Some(img) = image::RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone()) {
        match img.save(&path) {
            Ok(()) => eprintln!("wrote {}", path.display()),
            Err(e) => eprintln!("could not write {}: {e}", path.display()),
        }
    }
}

fn config_1spp() -> RasterConfig {
    RasterConfig { samples: 1, ..RasterConfig::default() }
}

/// A square horizontal plane at `y = 0`, `half_m` in every direction, counter-clockwise seen
/// from above (its front faces +Y), with UVs `(x, z) / uv_period_m` when given.
fn ground_plane(half_m: f32, uv_period_m: Option<f32>) -> Mesh {
    let l = half_m;
    let positions = vec![Vec3::new(-l, 0.0, -l), Vec3::new(-l, 0.0, l), Vec3::new(l, 0.0, l), Vec3::new(l, 0.0, -l)];
    let uvs = uv_period_m.map(|p| positions.iter().map(|q| Vec2::new(q.x / p, q.z / p)).collect());
    mesh("ground", 0, positions, vec![[0, 1, 2], [0, 2, 3]], uvs)
}

// ---------------------------------------------------------------------------------------
// 1. Depth.
// ---------------------------------------------------------------------------------------

#[test]
fn plane_at_known_depth_renders_that_depth() {
    let mut scene = Scene::default();
    scene.materials.push(unlit("grey", [0.5; 3]));
    scene.push_mesh(ground_plane(1000.0, None));
    let prepared = prepare(&scene);
    let h = 37.5;

    // Straight down: every pixel sees the plane at camera z = h exactly. Back-face culling
    // is on, so this also checks that a counter-clockwise face seen from its front is drawn.
    // Default config (4x MSAA): the depth of the representative sample is h at every sample.
    let down =
        Camera::from_fov(160, 120, 60.0, look_at(DVec3::new(3.0, h, -2.0), DVec3::new(3.0, 0.0, -2.0), DVec3::NEG_Z));
    let config = RasterConfig { cull: CullMode::Back, ..RasterConfig::default() };
    let frame = render(&prepared, &down, &config).expect("renders");
    debug_png("plane_down", &frame);
    for (x, y) in pixels(&down) {
        let i = idx(&frame, x, y);
        assert_eq!((frame.mesh_id[i], frame.material_id[i]), (1, 1), "straight down: ids at pixel ({x}, {y})");
        let d = f64::from(frame.depth_m[i]);
        // 1e-6 relative: depth is 1 / (1/W) with 1/W a constant plane evaluated in f32
        // (about 6e-8 relative per operation); any real error (wrong plane, wrong axis,
        // depth of the wrong surface) is orders of magnitude larger.
        assert!((d - h).abs() <= 1e-6 * h, "straight down: depth {d} at pixel ({x}, {y}), expected {h}");
    }

    // Tilted 46 degrees below the horizon with a yawed, off-centre pose: the analytic depth
    // is the camera z of the ray/plane hit through the pixel centre (1 sample per pixel, at
    // the centre, so the rendered depth is exactly that point's).
    let tilted =
        Camera::from_fov(160, 120, 60.0, look_at(DVec3::new(3.0, h, -2.0), DVec3::new(20.0, 0.0, 30.0), DVec3::Y));
    let config = RasterConfig { samples: 1, cull: CullMode::Back, ..RasterConfig::default() };
    let frame = render(&prepared, &tilted, &config).expect("renders");
    debug_png("plane_tilted", &frame);
    let (mut worst, mut worst_rel) = (0.0f64, 0.0f64);
    for (x, y) in pixels(&tilted) {
        let i = idx(&frame, x, y);
        assert_eq!((frame.mesh_id[i], frame.material_id[i]), (1, 1), "tilted: ids at pixel ({x}, {y})");
        let (o, d) = ray(&tilted, f64::from(x) + 0.5, f64::from(y) + 0.5);
        let expected = -o.y / d.y;
        assert!(expected > 0.0 && expected < 200.0, "test set-up: every pixel should see the plane");
        let got = f64::from(frame.depth_m[i]);
        let tri = [DVec3::ZERO, DVec3::Z, DVec3::X];
        let shift = depth_shift_px(&tilted, tri, x, y, got);
        worst = worst.max(shift);
        worst_rel = worst_rel.max((got - expected).abs() / expected);
        assert!(
            shift <= DEPTH_SHIFT_TOL_PX,
            "tilted: depth {got} at pixel ({x}, {y}), expected {expected} (plane shifted by {shift:.4} px)"
        );
    }
    eprintln!("tilted plane: worst depth error {worst:.5} px of plane shift, {worst_rel:.2e} relative");
}

// ---------------------------------------------------------------------------------------
// 2. Coverage.
// ---------------------------------------------------------------------------------------

/// The fan's outer vertices as offsets in pixels from its centre (y down), in angular order,
/// forming a convex polygon. Edges from the centre run horizontally, vertically, diagonally
/// (through pixel centres every pixel or two) and along (1, 3), (3, -1), (-1, -3), (-3, 1),
/// which pass through the standard 4x sample positions (1/16 px units: (-2, -6), (6, -2),
/// (-6, 2), (2, 6) from the centre) every pixel; a few vertices are at quarter-pixel
/// positions. All values are multiples of 1/8, exact in f32 and on the 1/256 px grid.
const FAN: [(f64, f64); 17] = [
    (-19.5, -0.25),
    (-18.0, -6.0),
    (-14.0, -14.0),
    (-6.0, -18.0),
    (0.0, -20.0),
    (6.5, -19.125),
    (14.0, -14.0),
    (18.0, -6.0),
    (20.0, 0.0),
    (18.0, 6.0),
    (14.0, 14.0),
    (10.5, 16.25),
    (6.0, 18.0),
    (0.0, 20.0),
    (-6.0, 18.0),
    (-14.0, 14.0),
    (-18.0, 6.0),
];
/// Fan centre in pixels: exactly a pixel centre, the 1-sample sample point.
const FAN_CENTRE: (f64, f64) = (32.5, 32.5);
/// Camera of the coverage tests: 8 m above the plane y = 0 looking straight down, 128 px
/// focal length, so world (x, 0, z) projects to pixel (16 x + 32, 16 z + 32) exactly.
const FAN_PX_PER_M: f64 = 16.0;

fn fan_camera() -> Camera {
    // look_at with up -Z gives camera x = world +x, camera y = world +z, z = world -y.
    let cam = pinhole(64, 64, 128.0, look_at(DVec3::new(0.0, 8.0, 0.0), DVec3::ZERO, DVec3::NEG_Z));
    assert_eq!(cam.world_from_camera.matrix3, DMat3::from_cols(DVec3::X, DVec3::Z, DVec3::NEG_Y));
    cam
}

fn fan_pixel_to_world(p: (f64, f64)) -> Vec3 {
    let v = Vec3::new(((p.0 - 32.0) / FAN_PX_PER_M) as f32, 0.0, ((p.1 - 32.0) / FAN_PX_PER_M) as f32);
    assert_eq!(f64::from(v.x) * FAN_PX_PER_M + 32.0, p.0, "fan vertex must be exact in f32");
    assert_eq!(f64::from(v.z) * FAN_PX_PER_M + 32.0, p.1, "fan vertex must be exact in f32");
    v
}

/// Outer vertices in pixels.
fn fan_outer() -> Vec<(f64, f64)> {
    FAN.iter().map(|&(dx, dy)| (FAN_CENTRE.0 + dx, FAN_CENTRE.1 + dy)).collect()
}

/// The fan as one mesh per triangle (mesh i = triangle i, material `i % materials.len()`),
/// or only triangle `only` (as mesh 0).
fn fan_scene(only: Option<usize>, materials: &[Material]) -> Scene {
    let mut scene = Scene::default();
    scene.materials.extend_from_slice(materials);
    let outer = fan_outer();
    let c = fan_pixel_to_world(FAN_CENTRE);
    for i in 0..outer.len() {
        if only.is_some_and(|o| o != i) {
            continue;
        }
        let a = fan_pixel_to_world(outer[i]);
        let b = fan_pixel_to_world(outer[(i + 1) % outer.len()]);
        let m = (i % materials.len()) as u32;
        // (centre, a, b) turns clockwise on screen (y down), and the image is the view from
        // above (+Y): (centre, b, a) is counter-clockwise from above, its front faces the
        // camera.
        scene.push_mesh(mesh(&format!("fan {i}"), m, vec![c, b, a], vec![[0, 1, 2]], None));
    }
    scene
}

/// Signed area test: > 0 when `p` is to the right of a -> b on screen (y down), i.e. inside
/// for the clockwise-on-screen outer polygon.
fn side(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}

/// Whether the pixel square `(x, y)` lies strictly inside (`Some(true)`), strictly outside
/// (`Some(false)`) the convex polygon, or touches its boundary (`None`).
fn square_vs_convex(poly: &[(f64, f64)], x: u32, y: u32) -> Option<bool> {
    let (x, y) = (f64::from(x), f64::from(y));
    let corners = [(x, y), (x + 1.0, y), (x, y + 1.0), (x + 1.0, y + 1.0)];
    let n = poly.len();
    let all_in = corners.iter().all(|&p| (0..n).all(|k| side(poly[k], poly[(k + 1) % n], p) > 0.0));
    if all_in {
        return Some(true);
    }
    // Separated by one of the polygon's edges (sufficient for a convex polygon and a
    // square, up to the square's own axes, which the lenient `None` absorbs).
    let separated = (0..n).any(|k| corners.iter().all(|&p| side(poly[k], poly[(k + 1) % n], p) < 0.0));
    separated.then_some(false)
}

/// Covered sample count of every pixel, recovered from a white-on-black render: the pixel is
/// `encode(k / samples)` in linear light, one distinct byte per `k`.
fn coverage_counts(frame: &Frame, samples: u32) -> Vec<u32> {
    let codes: Vec<u8> = (0..=samples).map(|k| encode(k as f32 / samples as f32)).collect();
    frame
        .rgb
        .chunks_exact(3)
        .enumerate()
        .map(|(i, p)| {
            assert!(p[0] == p[1] && p[1] == p[2], "pixel {i}: grey expected, got {p:?}");
            codes
                .iter()
                .position(|&c| c == p[0])
                .unwrap_or_else(|| panic!("pixel {i}: {p:?} is not a whole number of covered samples out of {samples}"))
                as u32
        })
        .collect()
}

#[test]
fn shared_edge_covers_every_sample_exactly_once() {
    let cam = fan_camera();
    let outer = fan_outer();
    let n = outer.len();
    for k in 0..n {
        let turn = side(outer[k], outer[(k + 1) % n], outer[(k + 2) % n]);
        assert!(turn > 0.0, "test set-up: outer polygon must be convex (vertex {})", (k + 1) % n);
    }
    // Exact projections (the whole test relies on vertices landing where they are placed).
    for &p in outer.iter().chain([&FAN_CENTRE]) {
        let (u, v, _) = cam.project(fan_pixel_to_world(p)).expect("in front");
        assert_eq!((u, v), p, "test set-up: projection must be exact");
    }
    // The test must exercise the tie rule: count sample points lying exactly on interior
    // edges (exact arithmetic: every quantity is a small multiple of 1/16).
    let on_edge = |pt: (f64, f64)| {
        outer.iter().any(|&o| {
            let (dx, dy) = (o.0 - FAN_CENTRE.0, o.1 - FAN_CENTRE.1);
            let (px, py) = (pt.0 - FAN_CENTRE.0, pt.1 - FAN_CENTRE.1);
            dx * py - dy * px == 0.0 && px * dx + py * dy >= 0.0 && px * px + py * py <= dx * dx + dy * dy
        })
    };
    let centres = pixels(&cam).filter(|&(x, y)| on_edge((f64::from(x) + 0.5, f64::from(y) + 0.5))).count();
    assert!(centres >= 100, "test set-up: only {centres} pixel centres on interior edges");
    let d3d4 = [(-2.0, -6.0), (6.0, -2.0), (-6.0, 2.0), (2.0, 6.0)];
    let samples4 = pixels(&cam)
        .flat_map(|(x, y)| d3d4.map(|(sx, sy)| (f64::from(x) + 0.5 + sx / 16.0, f64::from(y) + 0.5 + sy / 16.0)))
        .filter(|&p| on_edge(p))
        .count();
    assert!(samples4 >= 40, "test set-up: only {samples4} 4x sample points on interior edges");

    let white = [unlit("white", [1.0; 3])];
    for samples in [1u32, 4, 16] {
        // Sky black and triangles white, so each pixel's colour counts its covered samples;
        // 16 px tiles so that edges also cross tile borders.
        let config = RasterConfig { samples, sky_srgb: [0, 0, 0], tile_px: 16, ..RasterConfig::default() };
        let fan = render(&prepare(&fan_scene(None, &white)), &cam, &config).expect("renders");
        debug_png(&format!("fan_{samples}"), &fan);
        let fan_k = coverage_counts(&fan, samples);
        let singles: Vec<Vec<u32>> = (0..n)
            .map(|i| {
                let f = render(&prepare(&fan_scene(Some(i), &white)), &cam, &config).expect("renders");
                assert_eq!(f.stats.triangles_rasterised, 1, "triangle {i} alone");
                let k = coverage_counts(&f, samples);
                if samples == 1 {
                    for (p, (&kk, &id)) in k.iter().zip(&f.mesh_id).enumerate() {
                        assert_eq!(id, kk, "triangle {i} alone, pixel {p}: mesh id vs colour");
                    }
                }
                k
            })
            .collect();
        for (x, y) in pixels(&cam) {
            let p = idx(&fan, x, y);
            let per_tri: Vec<(usize, u32)> = singles.iter().map(|k| k[p]).enumerate().filter(|&(_, k)| k > 0).collect();
            let sum: u32 = per_tri.iter().map(|&(_, k)| k).sum();
            // Exact: a sample on a shared edge belongs to exactly one of the triangles (the
            // top-left rule over exact integer edge functions). Drawn alone, the triangles'
            // coverages must add up to the fan's: more is double coverage (which the depth
            // test hides in the fan render), less would mean a triangle's coverage depends on
            // what else is drawn.
            assert_eq!(
                sum, fan_k[p],
                "{samples} spp, pixel ({x}, {y}): triangles alone cover {per_tri:?} (triangle, samples), the fan {}",
                fan_k[p]
            );
            assert!(sum <= samples, "{samples} spp, pixel ({x}, {y}): double coverage {per_tri:?}");
            if samples == 1 {
                // Pairwise disjoint sets, and the fan's id is that of the only triangle.
                assert!(per_tri.len() <= 1, "pixel ({x}, {y}) covered by triangles {per_tri:?}");
                let want = per_tri.first().map_or(0, |&(i, _)| i as u32 + 1);
                assert_eq!(fan.mesh_id[p], want, "pixel ({x}, {y}): fan mesh id");
            }
            match square_vs_convex(&outer, x, y) {
                // No cracks: every sample of a pixel wholly inside the fan is covered.
                Some(true) => assert_eq!(fan_k[p], samples, "{samples} spp, pixel ({x}, {y}) inside the fan: crack"),
                Some(false) => assert_eq!(fan_k[p], 0, "{samples} spp, pixel ({x}, {y}) outside the fan is covered"),
                None => {}
            }
        }

        if samples == 4 {
            // Distinct colours: a pixel whose square is inside one triangle has exactly that
            // triangle's colour (no sample of a neighbour or the sky leaks in; exact, as the
            // average of equal linear values encodes back to the same byte).
            let palette: Vec<Material> = (0..n)
                .map(|i| {
                    let t = i as f32 / n as f32;
                    unlit(&format!("c{i}"), [0.2 + 0.8 * t, 1.0 - 0.8 * t, if i % 2 == 0 { 0.9 } else { 0.1 }])
                })
                .collect();
            let colored = render(&prepare(&fan_scene(None, &palette)), &cam, &config).expect("renders");
            debug_png("fan_colored", &colored);
            let mut checked = 0;
            for (x, y) in pixels(&cam) {
                for i in 0..n {
                    // (centre, a, b) is in the same turning order as the outer polygon.
                    if square_vs_convex(&[FAN_CENTRE, outer[i], outer[(i + 1) % n]], x, y) == Some(true) {
                        let c = palette[i].base_color_factor;
                        let want = [encode(c.x), encode(c.y), encode(c.z)];
                        assert_eq!(colored.rgb_at(x, y), Some(want), "4 spp, pixel ({x}, {y}) inside triangle {i}");
                        checked += 1;
                    }
                }
            }
            assert!(checked > 300, "test set-up: only {checked} pixels wholly inside one triangle");
        }
    }
}

// ---------------------------------------------------------------------------------------
// 3. Perspective-correct texture coordinates.
// ---------------------------------------------------------------------------------------

/// A 256x256 texture whose texel (x, y) is sRGB (x, y, 128): the colour names the texel.
fn coordinate_texture() -> Image {
    let mut pixels = Vec::with_capacity(256 * 256 * 3);
    for y in 0..256u32 {
        for x in 0..256u32 {
            pixels.extend_from_slice(&[x as u8, y as u8, 128]);
        }
    }
    Image { name: "coordinates".into(), width: 256, height: 256, format: PixelFormat::Rgb8, pixels }
}

fn nearest_sampler(wrap: Wrap) -> Sampler {
    Sampler { mag_filter: Filter::Nearest, min_filter: MinFilter::Nearest, wrap_s: wrap, wrap_t: wrap }
}

fn textured_material(texture: u32) -> Material {
    Material {
        name: "textured".into(),
        base_color_texture: Some(TextureRef { texture, tex_coord: 0, transform: None }),
        ..Material::default()
    }
}

#[test]
fn tilted_textured_quad_has_perspective_correct_uvs() {
    // Camera at the world origin with the identity pose (world frame = camera frame: x
    // right, y down, z forward). The quad rises away from the camera from z = 2 to z = 12
    // (depth ratio 6), so perspective and affine interpolation differ by many texels.
    let cam = pinhole(128, 96, 100.0, DAffine3::IDENTITY);
    // Corners in the order far-left, near-left, near-right, far-right; UV (0, 0) at the
    // far-left corner, u along x, v from far (0) to near (1).
    let corners = [
        DVec3::new(-1.2, -1.5, 12.0),
        DVec3::new(-1.2, 0.8, 2.0),
        DVec3::new(1.2, 0.8, 2.0),
        DVec3::new(1.2, -1.5, 12.0),
    ];
    let uvs = [DVec2::new(0.0, 0.0), DVec2::new(0.0, 1.0), DVec2::new(1.0, 1.0), DVec2::new(1.0, 0.0)];
    let tris = [[0usize, 1, 2], [0, 2, 3]];
    let mut scene = Scene::default();
    scene.images.push(coordinate_texture());
    scene.textures.push(Texture { name: "coordinates".into(), image: 0, sampler: nearest_sampler(Wrap::ClampToEdge) });
    scene.materials.push(textured_material(0));
    scene.push_mesh(mesh(
        "quad",
        0,
        corners.iter().map(|c| c.as_vec3()).collect(),
        tris.iter().map(|t| t.map(|i| i as u32)).collect(),
        Some(uvs.iter().map(|u| u.as_vec2()).collect()),
    ));
    // The asset's nearest filter without mipmaps: each pixel shows exactly one texel, whose
    // colour survives decode and encode unchanged.
    let config =
        RasterConfig { samples: 1, filter_policy: FilterPolicy::Asset, mipmaps: false, ..RasterConfig::default() };
    let frame = render(&prepare(&scene), &cam, &config).expect("renders");
    debug_png("tilted_quad", &frame);

    // Screen positions of the corners, for the affine (wrong) interpolation.
    let screen: Vec<DVec2> = corners
        .iter()
        .map(|c| {
            let (u, v, _) = cam.project(c.as_vec3()).expect("in front");
            DVec2::new(u, v)
        })
        .collect();
    let affine_uv = |p: DVec2| -> Option<DVec2> {
        tris.iter().find_map(|t| {
            let (a, b, c) = (screen[t[0]], screen[t[1]], screen[t[2]]);
            let area = (b - a).perp_dot(c - a);
            let w1 = (p - a).perp_dot(c - a) / area;
            let w2 = (b - a).perp_dot(p - a) / area;
            let w0 = 1.0 - w1 - w2;
            (w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0).then(|| uvs[t[0]] * w0 + uvs[t[1]] * w1 + uvs[t[2]] * w2)
        })
    };
    let texel = |c: f64| (c * 256.0).floor().clamp(0.0, 255.0) as i64;
    let (mut checked, mut affine_off, mut worst_affine) = (0usize, 0usize, 0i64);
    for (x, y) in pixels(&cam) {
        // Analytic UV of the ray/plane hit through the pixel centre (the plane of triangle
        // 0; both triangles are coplanar and share the affine UV map of the plane).
        let hit = |u: f64, v: f64| {
            let (o, d) = ray(&cam, u, v);
            let (_, b) = ray_plane_bary(o, d, tris[0].map(|i| corners[i])).expect("not parallel");
            uvs[0] * b[0] + uvs[1] * b[1] + uvs[2] * b[2]
        };
        let uv = hit(f64::from(x) + 0.5, f64::from(y) + 0.5);
        let i = idx(&frame, x, y);
        // Clearly inside (UV margin 0.01: 2.5 texels, and at least 0.15 px on screen here,
        // far more than the 1/512 px of vertex snapping) or clearly outside (margin 0.03);
        // pixel centres in between are not asked about.
        let inside = uv.min_element() > 0.01 && uv.max_element() < 0.99;
        let outside = uv.min_element() < -0.03 || uv.max_element() > 1.03;
        if outside {
            assert_eq!(frame.mesh_id[i], 0, "pixel ({x}, {y}) outside the quad (uv {uv}) is covered");
            continue;
        }
        if !inside {
            continue;
        }
        assert_eq!(frame.mesh_id[i], 1, "pixel ({x}, {y}) inside the quad (uv {uv}) is not covered");
        let got = frame.rgb_at(x, y).expect("in image");
        let want = (texel(uv.x), texel(uv.y));
        // 1 texel: the renderer interpolates u/W, v/W and 1/W planes in f32 from vertices
        // snapped to 1/256 pixel, so a pixel centre within ~0.05 texel of a texel boundary
        // may floor to either neighbour. Affine interpolation is off by up to ~100 texels.
        let err = (i64::from(got[0]) - want.0).abs().max((i64::from(got[1]) - want.1).abs());
        assert!(
            err <= 1 && got[2] == 128,
            "pixel ({x}, {y}): rendered texel ({}, {}) (blue {}), analytic uv {uv} is texel {want:?}",
            got[0],
            got[1],
            got[2]
        );
        checked += 1;
        if let Some(a) = affine_uv(DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5)) {
            let e = (i64::from(got[0]) - texel(a.x)).abs().max((i64::from(got[1]) - texel(a.y)).abs());
            worst_affine = worst_affine.max(e);
            if e > 3 {
                affine_off += 1;
            }
        }
    }
    assert!(checked > 1500, "test set-up: only {checked} pixels checked");
    // The test discriminates: screen-space affine UVs would miss by more than 3 texels at a
    // large share of the checked pixels.
    assert!(
        worst_affine > 20 && affine_off * 4 > checked,
        "affine interpolation would pass too: worst {worst_affine} texels, {affine_off} of {checked} pixels off by > 3"
    );
    eprintln!(
        "tilted quad: {checked} pixels, affine would be off by > 3 texels at {affine_off} (worst {worst_affine})"
    );
}

// ---------------------------------------------------------------------------------------
// 4. Mipmapping.
// ---------------------------------------------------------------------------------------

#[test]
fn grazing_checkerboard_has_no_moire_with_mipmaps() {
    // 8x8 black/white texel checkerboard repeated every 0.4 m (5 cm texels): its first mip
    // level is already uniform linear grey 0.5, sRGB 188.
    let mut pixels = Vec::with_capacity(8 * 8 * 3);
    for y in 0..8u32 {
        for x in 0..8u32 {
            let c = if (x + y) % 2 == 0 { 255 } else { 0 };
            pixels.extend_from_slice(&[c, c, c]);
        }
    }
    let mut scene = Scene::default();
    scene.images.push(Image { name: "checker".into(), width: 8, height: 8, format: PixelFormat::Rgb8, pixels });
    scene.textures.push(Texture { name: "checker".into(), image: 0, sampler: Sampler::default() });
    scene.materials.push(textured_material(0));
    scene.push_mesh(ground_plane(1000.0, Some(0.4)));
    let prepared = prepare(&scene);

    // 4 m above the ground, 5 degrees below the horizon.
    let pitch = 5.0f64.to_radians();
    let eye = DVec3::new(0.3, 4.0, 0.7);
    let cam = Camera::from_fov(256, 192, 60.0, look_at(eye, eye + DVec3::new(0.0, -pitch.tan(), -1.0), DVec3::Y));
    // Distant band: rows whose centre ray meets the ground between 30 m (where one pixel
    // spans 30 m / 222 px = 2.7 texels across and far more along the view, so trilinear
    // filtering reads only mip levels >= 1) and 400 m (below the plane's far edge).
    let band: Vec<u32> = (0..cam.height)
        .filter(|&y| {
            let (o, d) = ray(&cam, cam.cx_px, f64::from(y) + 0.5);
            let t = -o.y / d.y;
            let dist = DVec2::new(d.x * t, d.z * t).length();
            t > 0.0 && (30.0..400.0).contains(&dist)
        })
        .collect();
    assert!(band.len() >= 20, "test set-up: distant band has only {} rows", band.len());

    // Metric: the standard deviation of the sRGB values across each row of the band.
    let row_std = |frame: &Frame, y: u32| -> f64 {
        let vals: Vec<f64> = (0..frame.width)
            .map(|x| {
                let i = idx(frame, x, y);
                assert_eq!(frame.mesh_id[i], 1, "pixel ({x}, {y}) of the distant band must show the ground");
                f64::from(frame.rgb[i * 3 + 1])
            })
            .collect();
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64).sqrt()
    };

    let with = render(&prepared, &cam, &RasterConfig::default()).expect("renders");
    debug_png("checker_mipmaps", &with);
    let without =
        render(&prepared, &cam, &RasterConfig { mipmaps: false, ..RasterConfig::default() }).expect("renders");
    debug_png("checker_no_mipmaps", &without);
    let std_with: Vec<f64> = band.iter().map(|&y| row_std(&with, y)).collect();
    let std_without: Vec<f64> = band.iter().map(|&y| row_std(&without, y)).collect();
    eprintln!("checker: row std with mipmaps {std_with:.2?}, without {std_without:.2?}");
    // With mipmaps the band is the uniform grey of the checker's average: a row std of at
    // most 2 sRGB levels allows the odd pixel one level off from rounding of the trilinear
    // blend; any residual checker or moire pattern gives tens of levels.
    let worst = std_with.iter().copied().fold(0.0, f64::max);
    assert!(worst <= 2.0, "moire with mipmaps: worst row std {worst:.2} sRGB levels (rows {band:?}: {std_with:.2?})");
    // And it is the average in linear light (0.5 -> sRGB 188), not in sRGB (128).
    for &y in &band {
        for x in (0..with.width).step_by(16) {
            let g = with.rgb_at(x, y).expect("in image")[1];
            // 2 levels: the mip chain and blend are rounded to 8 bits a few times.
            assert!(g.abs_diff(188) <= 2, "pixel ({x}, {y}) with mipmaps is {g}, expected grey 188");
        }
    }
    // Without mipmaps the same rows alias, and the metric must be far above the threshold
    // (5 times, on average over the band), or the test could not see moire at all. (A row
    // of random 0/255 texels would be near 128; the aliased rows are between 7 and 55: MSAA
    // shades once per pixel, so its samples do not average the aliasing away.)
    let mean_without = std_without.iter().sum::<f64>() / std_without.len() as f64;
    assert!(mean_without >= 10.0, "no aliasing without mipmaps? mean row std {mean_without:.2} ({std_without:.2?})");
}

// ---------------------------------------------------------------------------------------
// 5. Near-plane clipping.
// ---------------------------------------------------------------------------------------

/// Checks a render of one triangle against ray casting: pixels unambiguously on it (centre
/// and corners all hit it in front of the near plane) are covered with the analytic depth,
/// pixels unambiguously off it are sky. Pixels holding a projected vertex are skipped (a
/// vertex tip can poke into a pixel whose centre and corners all miss). Returns the number
/// of pixels checked as covered.
fn check_triangle_render(label: &str, cam: &Camera, tri: [DVec3; 3], frame: &Frame) -> usize {
    let vertex_pixels: Vec<(i64, i64)> = tri
        .iter()
        .filter_map(|p| cam.project(p.as_vec3()))
        .map(|(u, v, _)| (u.floor() as i64, v.floor() as i64))
        .collect();
    let mut covered = 0;
    let mut worst = (0.0f64, 0.0f64);
    for (x, y) in pixels(cam) {
        if vertex_pixels.contains(&(i64::from(x), i64::from(y))) {
            continue;
        }
        let on = unambiguous(x, y, |u, v| {
            let (o, d) = ray(cam, u, v);
            inside(ray_plane_bary(o, d, tri), cam.near_m)
        });
        let i = idx(frame, x, y);
        match on {
            Some(true) => {
                assert_eq!(frame.mesh_id[i], 1, "{label}: pixel ({x}, {y}) on the triangle is not covered");
                let (o, d) = ray(cam, f64::from(x) + 0.5, f64::from(y) + 0.5);
                let (expected, _) = ray_plane_bary(o, d, tri).expect("hit");
                let got = f64::from(frame.depth_m[i]);
                let shift = depth_shift_px(cam, tri, x, y, got);
                worst = (worst.0.max(shift), worst.1.max((got - expected).abs() / expected));
                assert!(
                    shift <= DEPTH_SHIFT_TOL_PX,
                    "{label}: pixel ({x}, {y}) depth {got}, expected {expected} (plane shifted by {shift:.4} px)"
                );
                covered += 1;
            }
            Some(false) => {
                assert_eq!(
                    (frame.mesh_id[i], frame.depth_m[i]),
                    (0, 0.0),
                    "{label}: pixel ({x}, {y}) is off the triangle (or behind the camera / near plane) but drawn"
                );
            }
            None => {}
        }
    }
    eprintln!("{label}: worst depth error {:.5} px of plane shift, {:.2e} relative", worst.0, worst.1);
    covered
}

#[test]
fn near_plane_clipping() {
    let cam = pinhole(128, 96, 100.0, DAffine3::IDENTITY);
    let config = config_1spp();
    let one = |tri: [DVec3; 3]| {
        let mut scene = Scene::default();
        scene.materials.push(unlit("white", [1.0; 3]));
        scene.push_mesh(mesh("tri", 0, tri.iter().map(|p| p.as_vec3()).collect(), vec![[0, 1, 2]], None));
        prepare(&scene)
    };

    // A floor 1 m below the camera (camera y is down) reaching 30 m behind it and 90 m
    // ahead: two vertices are behind the camera. Only rows below the horizon (v > 48) may
    // show it; a renderer that divides by a negative W would draw the part behind the
    // camera mirrored into the upper half.
    // Depths within DEPTH_SHIFT_TOL_PX of plane shift (see there).
    let floor = [DVec3::new(-60.0, 1.0, -30.0), DVec3::new(60.0, 1.0, -30.0), DVec3::new(0.0, 1.0, 90.0)];
    let frame = render(&one(floor), &cam, &config).expect("renders");
    debug_png("near_floor", &frame);
    assert!(frame.stats.triangles_clipped >= 1, "the floor crosses the near plane: {:?}", frame.stats);
    let covered = check_triangle_render("floor", &cam, floor, &frame);
    assert!(covered > 2000, "test set-up: floor covers only {covered} checked pixels");
    for (x, y) in pixels(&cam).filter(|&(_, y)| y < 48) {
        assert_eq!(frame.mesh_id[idx(&frame, x, y)], 0, "floor drawn above the horizon at ({x}, {y}): wrap-around");
    }

    // Wholly behind the camera: nothing.
    let behind = [DVec3::new(-5.0, 1.0, -1.0), DVec3::new(5.0, 1.0, -1.0), DVec3::new(0.0, -3.0, -10.0)];
    let frame = render(&one(behind), &cam, &config).expect("renders");
    assert!(frame.mesh_id.iter().all(|&m| m == 0), "a triangle behind the camera was drawn");
    assert!(frame.depth_m.iter().all(|&d| d == 0.0));
    assert_eq!(frame.stats.triangles_rasterised, 0, "{:?}", frame.stats);

    // A slanted wall from z = 0.4 m to 3 m, cut by a near plane at 1 m inside the image:
    // covered where the wall is beyond 1 m, sky where it is nearer.
    let cam_near = Camera { near_m: 1.0, ..cam };
    let wall = [DVec3::new(0.0, -0.1, 0.4), DVec3::new(1.5, -0.5, 3.0), DVec3::new(-1.2, 1.0, 2.5)];
    let frame = render(&one(wall), &cam_near, &config).expect("renders");
    debug_png("near_wall", &frame);
    assert!(frame.stats.triangles_clipped >= 1, "the wall crosses the near plane: {:?}", frame.stats);
    let covered = check_triangle_render("wall", &cam_near, wall, &frame);
    assert!(covered > 500, "test set-up: wall covers only {covered} checked pixels");
    let cut = pixels(&cam_near)
        .filter(|&(x, y)| {
            let (o, d) = ray(&cam_near, f64::from(x) + 0.5, f64::from(y) + 0.5);
            ray_plane_bary(o, d, wall).is_some_and(|(t, b)| t < 0.9 && b.iter().all(|&c| c > 0.0))
        })
        .count();
    assert!(cut > 500, "test set-up: the near plane must cut off a visible part ({cut} pixels)");
    for (i, &d) in frame.depth_m.iter().enumerate() {
        // 1e-6 relative: clipped vertices lie on W = near up to one f32 rounding of the
        // intersection, and pixel depths interpolate between them and farther vertices.
        assert!(
            d == 0.0 || f64::from(d) >= cam_near.near_m * (1.0 - 1e-6),
            "pixel {i} depth {d} is nearer than near_m"
        );
    }
}

// ---------------------------------------------------------------------------------------
// 6. Determinism.
// ---------------------------------------------------------------------------------------

fn assert_frames_identical(a: &Frame, b: &Frame, label: &str) {
    assert_eq!((a.width, a.height), (b.width, b.height), "{label}: size");
    let first = |what: &str, n: usize, same: &dyn Fn(usize) -> bool| {
        if let Some(i) = (0..n).find(|&i| !same(i)) {
            panic!("{label}: {what} differs first at pixel ({}, {})", i % a.width as usize, i / a.width as usize);
        }
    };
    let n = a.width as usize * a.height as usize;
    first("rgb", n, &|i| a.rgb[i * 3..i * 3 + 3] == b.rgb[i * 3..i * 3 + 3]);
    first("depth bits", n, &|i| a.depth_m[i].to_bits() == b.depth_m[i].to_bits());
    first("mesh id", n, &|i| a.mesh_id[i] == b.mesh_id[i]);
    first("material id", n, &|i| a.material_id[i] == b.material_id[i]);
    assert_eq!(a.stats, b.stats, "{label}: stats");
}

#[test]
fn frames_are_identical_for_1_and_n_threads() {
    let city = ref_synth::generate(&ref_synth::CityConfig::default()).expect("default city generates");
    let down = |x: f64, z: f64| {
        Camera::from_fov(320, 240, 60.0, look_at(DVec3::new(x, 120.0, z), DVec3::new(x, 0.0, z), DVec3::NEG_Z))
    };
    let cameras = [
        down(0.0, 0.0),
        down(-150.0, 80.0),
        down(110.0, -130.0),
        Camera::from_fov(320, 240, 70.0, look_at(DVec3::new(-260.0, 60.0, 240.0), DVec3::new(0.0, 0.0, 0.0), DVec3::Y)),
    ];
    let pool = |n: usize| rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("thread pool");
    let (pool1, pool4) = (pool(1), pool(4));
    // Scene preparation (chunking, mip chains) runs in the pools too.
    let scene1 = pool1.install(|| RasterScene::new(&city)).expect("prepares");
    let scene4 = pool4.install(|| RasterScene::new(&city)).expect("prepares");
    let config = RasterConfig::default();
    let one = pool1.install(|| render_views(&scene1, &cameras, &config)).expect("renders");
    let four = pool4.install(|| render_views(&scene4, &cameras, &config)).expect("renders");
    let again = pool4.install(|| render_views(&scene4, &cameras, &config)).expect("renders");
    for (k, f) in one.iter().enumerate() {
        debug_png(&format!("city_{k}"), f);
        // Not a trivial comparison: the views show the city.
        let drawn = f.mesh_id.iter().filter(|&&m| m != 0).count();
        assert!(drawn * 2 > f.mesh_id.len(), "view {k}: only {drawn} pixels drawn");
        assert!(f.stats.triangles_rasterised > 1000, "view {k}: {:?}", f.stats);
        assert_frames_identical(f, &four[k], &format!("view {k}, 1 vs 4 threads"));
        assert_frames_identical(&four[k], &again[k], &format!("view {k}, 4 threads twice"));
    }
    // render() of one view equals the same view from render_views().
    let single = pool4.install(|| render(&scene4, &cameras[3], &config)).expect("renders");
    assert_frames_identical(&single, &one[3], "render vs render_views");

    // Supersampling with 8 samples, the oblique view.
    let ssaa = RasterConfig { antialiasing: AntiAliasing::Ssaa, samples: 8, ..RasterConfig::default() };
    let a = pool1.install(|| render(&scene1, &cameras[3], &ssaa)).expect("renders");
    let b = pool4.install(|| render(&scene4, &cameras[3], &ssaa)).expect("renders");
    assert_frames_identical(&a, &b, "SSAA 8x, 1 vs 4 threads");
    assert!(a.stats.shader_invocations > 8 * 320 * 240 / 2, "SSAA shades per sample: {:?}", a.stats);
}

// ---------------------------------------------------------------------------------------
// 7. Texture orientation on Khronos samples.
// ---------------------------------------------------------------------------------------

fn load_asset(path: &Path) -> Scene {
    ref_import::load(path, &ref_import::ImportOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A glTF wrap mode applied to a texel index (written again here on purpose: the test predicts
/// colours with its own oracle, not with the renderer it checks).
fn wrap_index(i: i64, n: u32, mode: Wrap) -> u32 {
    let n = i64::from(n);
    let v = match mode {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let m = i.rem_euclid(2 * n);
            if m >= n { 2 * n - 1 - m } else { m }
        }
    };
    v as u32
}

/// A glTF wrap mode applied to a continuous texel coordinate (result in `[0, n]`).
fn wrap_coord(t: f64, n: u32, mode: Wrap) -> f64 {
    let n = f64::from(n);
    match mode {
        Wrap::Repeat => t.rem_euclid(n),
        Wrap::ClampToEdge => t.clamp(0.0, n),
        Wrap::MirroredRepeat => {
            let m = t.rem_euclid(2.0 * n);
            if m > n { 2.0 * n - m } else { m }
        }
    }
}

/// The texture as the test predicts it: the asset's image decoded here, its wrap modes, and
/// the material's linear colour factor.
struct TextureModel<'a> {
    img: &'a image::RgbImage,
    wrap: [Wrap; 2],
}

impl TextureModel<'_> {
    fn texel(&self, x: i64, y: i64) -> [u8; 3] {
        let (w, h) = self.img.dimensions();
        self.img.get_pixel(wrap_index(x, w, self.wrap[0]), wrap_index(y, h, self.wrap[1])).0
    }

    /// The per-channel sRGB range `[min, max]`, after the factor, of the texels within
    /// `radius` of texel position `t`; `None` where it is wider than 2 levels (the asset's
    /// flat areas are flat to a level or two), i.e. where the filtered value is not fixed by
    /// the texture alone.
    fn flat_range(&self, t: DVec2, radius: f64, factor: [f32; 3]) -> Option<[[u8; 2]; 3]> {
        let lut = decode_table();
        let mut range = [[255u8, 0u8]; 3];
        for y in (t.y - radius).floor() as i64..=(t.y + radius).floor() as i64 {
            for x in (t.x - radius).floor() as i64..=(t.x + radius).floor() as i64 {
                let c = self.texel(x, y);
                for (r, &v) in range.iter_mut().zip(&c) {
                    *r = [r[0].min(v), r[1].max(v)];
                }
            }
        }
        // Applying the factor is monotonic, so it maps the range's ends.
        let shaded: [[u8; 2]; 3] = std::array::from_fn(|k| range[k].map(|v| encode(factor[k] * lut[usize::from(v)])));
        shaded.iter().all(|r| r[1] - r[0] <= 2).then_some(shaded)
    }

    /// Bilinear filtering of level 0 at texel position `t` in linear light (texel centres
    /// at integer + 0.5), times the factor, encoded: what any correct sampler returns when it
    /// magnifies an sRGB texture with a linear filter.
    fn bilinear(&self, t: DVec2, factor: [f32; 3]) -> [u8; 3] {
        let lut = decode_table();
        let (x, y) = (t.x - 0.5, t.y - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (xi, yi) = (x0 as i64, y0 as i64);
        let taps = [
            (xi, yi, (1.0 - fx) * (1.0 - fy)),
            (xi + 1, yi, fx * (1.0 - fy)),
            (xi, yi + 1, (1.0 - fx) * fy),
            (xi + 1, yi + 1, fx * fy),
        ];
        std::array::from_fn(|k| {
            let v: f64 = taps.iter().map(|&(tx, ty, wt)| wt * f64::from(lut[usize::from(self.texel(tx, ty)[k])])).sum();
            encode((v * f64::from(factor[k])) as f32)
        })
    }
}

fn in_range(c: [u8; 3], r: &[[u8; 2]; 3], tol: u8) -> bool {
    (0..3).all(|k| c[k] >= r[k][0].saturating_sub(tol) && c[k] <= r[k][1].saturating_add(tol))
}

/// What a ray through a pixel position hits: a surface region (a face or square), the
/// texel position it maps to (continuous, in texels of level 0, before wrapping) and the
/// material's linear colour factor.
type Lookup<'a> = dyn Fn(f64, f64) -> Option<(usize, DVec2, [f32; 3])> + 'a;

/// Checked pixels and, per orientation error (texture flipped vertically, mirrored
/// horizontally, both), how many of them would have failed.
#[derive(Debug)]
struct OrientationReport {
    checked: usize,
    flips_caught: [usize; 3],
}

/// The texture-orientation oracle of the Khronos tests. For every pixel unambiguously inside
/// one region, the rendered colour is predicted from the texture in one of two ways:
/// - magnified and nearly isotropic (under 0.75 texel per pixel, axes within 20%): bilinear
///   filtering of level 0, exactly;
/// - otherwise, only where the texture is flat within the filter's reach: that flat colour
///   (trilinear and anisotropic filters average within about 2 footprints of the centre).
///
/// Each prediction is also made with the texture flipped vertically, mirrored horizontally
/// and both (in wrapped texel space); the report counts the pixels where those would fail.
/// Every `step`-th pixel along x and y is checked.
fn check_texture_orientation(
    label: &str,
    frame: &Frame,
    cam: &Camera,
    tex: &TextureModel<'_>,
    lookup: &Lookup<'_>,
    step: usize,
) -> OrientationReport {
    let (w, h) = tex.img.dimensions();
    let mut report = OrientationReport { checked: 0, flips_caught: [0; 3] };
    // Lookups at every pixel corner and centre (one more row and column of centres, for the
    // footprint), each computed once.
    let (gw, gh) = (cam.width as usize + 1, cam.height as usize + 1);
    let grid = |offset: f64| -> Vec<_> {
        (0..gh)
            .flat_map(|y| (0..gw).map(move |x| (x, y)))
            .map(|(x, y)| lookup(x as f64 + offset, y as f64 + offset))
            .collect()
    };
    let (corners, centres) = (grid(0.0), grid(0.5));
    for (x, y) in pixels(cam).filter(|&(x, y)| (x as usize).is_multiple_of(step) && (y as usize).is_multiple_of(step)) {
        let (xs, ys) = (x as usize, y as usize);
        let region_at = |g: &[Option<(usize, DVec2, [f32; 3])>], x: usize, y: usize| g[y * gw + x].map(|r| r.0);
        let region = region_at(&centres, xs, ys);
        // Unambiguous: the centre and the four corners are in the same region.
        let Some(region) = region else { continue };
        if [(xs, ys), (xs + 1, ys), (xs, ys + 1), (xs + 1, ys + 1)]
            .iter()
            .any(|&(cx, cy)| region_at(&corners, cx, cy) != Some(region))
        {
            continue;
        }
        let at = |x: usize, y: usize| centres[y * gw + x].filter(|r| r.0 == region);
        let (Some((_, t, factor)), Some((_, tx, _)), Some((_, ty, _))) = (at(xs, ys), at(xs + 1, ys), at(xs, ys + 1))
        else {
            continue;
        };
        let (fx, fy) = ((tx - t).length(), (ty - t).length());
        let (major, minor) = (fx.max(fy), fx.min(fy));
        let t = DVec2::new(wrap_coord(t.x, w, tex.wrap[0]), wrap_coord(t.y, h, tex.wrap[1]));
        let flips = [
            DVec2::new(t.x, f64::from(h) - t.y),
            DVec2::new(f64::from(w) - t.x, t.y),
            DVec2::new(f64::from(w) - t.x, f64::from(h) - t.y),
        ];
        let got = frame.rgb_at(x, y).expect("in image");
        if major < 0.75 && major < 1.2 * minor {
            let want = tex.bilinear(t, factor);
            // 2 levels: texture coordinates come from f32 planes through snapped vertices
            // (about 1e-3 texel here) and the sampler works in f32; at the sharpest edges of
            // the texture 1e-3 texel is under half a level.
            let close = |c: [u8; 3], want: [u8; 3], tol: u8| (0..3).all(|k| c[k].abs_diff(want[k]) <= tol);
            assert!(
                close(got, want, 2),
                "{label}: pixel ({x}, {y}) is {got:?}, bilinear at texel {t} gives {want:?} (region {region})"
            );
            for (k, f) in flips.iter().enumerate() {
                if !close(got, tex.bilinear(*f, factor), 40) {
                    report.flips_caught[k] += 1;
                }
            }
        } else {
            let radius = 2.5 * major + 2.0;
            let Some(want) = tex.flat_range(t, radius, factor) else { continue };
            // 2 levels beyond the texels' range: mip levels are averaged in linear light and
            // rounded to 8-bit sRGB, and the trilinear blend is rounded again.
            assert!(
                in_range(got, &want, 2),
                "{label}: pixel ({x}, {y}) is {got:?}, expected {want:?} (texel {t}, region {region}, radius {radius:.1})"
            );
            for (k, f) in flips.iter().enumerate() {
                if tex.flat_range(*f, radius, factor).is_some_and(|r| !in_range(got, &r, 40)) {
                    report.flips_caught[k] += 1;
                }
            }
        }
        report.checked += 1;
    }
    eprintln!("{label}: {report:?} (flipped V, mirrored U, both)");
    report
}

/// Asserts that each orientation error would have failed at `min` pixels at least.
fn assert_catches_flips(label: &str, report: &OrientationReport, min: usize) {
    for (k, name) in
        ["a vertically flipped", "a horizontally mirrored", "a rotated (flipped and mirrored)"].iter().enumerate()
    {
        assert!(
            report.flips_caught[k] >= min,
            "{label}: {name} texture would fail at only {} of {} pixels; the test would not catch it",
            report.flips_caught[k],
            report.checked
        );
    }
}

#[test]
fn box_textured_renders_right_way_round() {
    let Some(dir) = common::asset("khronos/BoxTextured") else { return };
    // The prediction uses the raw file, not the importer: BoxTextured0.bin as laid out by
    // BoxTextured.gltf (accessor 2: 24 VEC3 positions at byte 288; accessor 3: 24 VEC2
    // TEXCOORD_0 at byte 576; accessor 0: 36 u16 indices at byte 768; 840 bytes), under the
    // root node's matrix, which maps (x, y, z) to (x, z, -y). The three variants hold the
    // same geometry and image.
    let bin = std::fs::read(dir.join("glTF/BoxTextured0.bin")).expect("BoxTextured0.bin");
    assert_eq!(bin.len(), 840, "BoxTextured0.bin is not the expected file");
    let f32_at = |o: usize| f64::from(f32::from_le_bytes([bin[o], bin[o + 1], bin[o + 2], bin[o + 3]]));
    let positions: Vec<DVec3> =
        (0..24).map(|k| 288 + 12 * k).map(|o| DVec3::new(f32_at(o), f32_at(o + 8), -f32_at(o + 4))).collect();
    let uvs: Vec<DVec2> = (0..24).map(|k| 576 + 8 * k).map(|o| DVec2::new(f32_at(o), f32_at(o + 4))).collect();
    let indices: Vec<usize> =
        (0..36).map(|k| 768 + 2 * k).map(|o| usize::from(u16::from_le_bytes([bin[o], bin[o + 1]]))).collect();
    let img = image::open(dir.join("glTF/CesiumLogoFlat.png")).expect("CesiumLogoFlat.png decodes").to_rgb8();
    let size = DVec2::new(f64::from(img.width()), f64::from(img.height()));
    let lookup = |cam: Camera| {
        let (positions, uvs, indices) = (&positions, &uvs, &indices);
        move |u: f64, v: f64| -> Option<(usize, DVec2, [f32; 3])> {
            let (o, d) = ray(&cam, u, v);
            let mut best: Option<(f64, usize, DVec2)> = None;
            for (k, t) in indices.chunks_exact(3).enumerate() {
                let tri = [positions[t[0]], positions[t[1]], positions[t[2]]];
                if let Some((depth, b)) = ray_plane_bary(o, d, tri)
                    && depth > 0.0
                    && b.iter().all(|&c| c >= 0.0)
                    && best.is_none_or(|(bd, _, _)| depth < bd)
                {
                    // Region: the triangle. (A pixel straddling the diagonal of a face is
                    // shaded once per triangle, the second at a covered sample rather than
                    // the centre: MSAA's centroid rule, so it is not predicted.)
                    best = Some((depth, k, (uvs[t[0]] * b[0] + uvs[t[1]] * b[1] + uvs[t[2]] * b[2]) * size));
                }
            }
            best.map(|(_, face, t)| (face, t, [1.0; 3]))
        }
    };

    // The variants differ in their sampler: glTF/ has wrapS MIRRORED_REPEAT (33648) and
    // wrapT CLAMP_TO_EDGE (33071), the GLB and embedded files REPEAT (10497) for both. The
    // +Z face has u from 4 (left) to 3 (right), so the logo reads normally with mirrored
    // repeat and mirrored with repeat: both must come out as the file says.
    let variants = [
        ("glTF/BoxTextured.gltf", [Wrap::MirroredRepeat, Wrap::ClampToEdge]),
        ("glTF-Binary/BoxTextured.glb", [Wrap::Repeat, Wrap::Repeat]),
        ("glTF-Embedded/BoxTextured.gltf", [Wrap::Repeat, Wrap::Repeat]),
    ];
    // Front view of the +Z face (about 200 px for its 211 texels), and an oblique view of
    // the +X, +Y and +Z faces.
    let views = [
        ("front", pinhole(256, 256, 440.0, look_at(DVec3::new(0.0, 0.0, 2.5), DVec3::ZERO, DVec3::Y))),
        ("oblique", pinhole(256, 256, 300.0, look_at(DVec3::new(1.7, 1.4, 2.2), DVec3::ZERO, DVec3::Y))),
    ];
    for (file, wrap) in variants {
        let scene = load_asset(&dir.join(file));
        let s = scene.textures[0].sampler;
        assert_eq!([s.wrap_s, s.wrap_t], wrap, "{file}: imported sampler");
        let prepared = prepare(&scene);
        let tex = TextureModel { img: &img, wrap };
        let mut total = OrientationReport { checked: 0, flips_caught: [0; 3] };
        for (name, cam) in &views {
            let frame = render(&prepared, cam, &RasterConfig::default()).expect("renders");
            let label = format!("BoxTextured {file} {name}");
            debug_png(&label.replace(['/', ' ', '.'], "_"), &frame);
            // Every other pixel along x and y keeps the run short (the flat-texture oracle
            // scans a neighbourhood per pixel) and still checks thousands.
            let report = check_texture_orientation(&label, &frame, cam, &tex, &lookup(*cam), 2);
            assert!(report.checked > 1000, "{label}: only {} pixels predicted", report.checked);
            total.checked += report.checked;
            for k in 0..3 {
                total.flips_caught[k] += report.flips_caught[k];
            }
        }
        assert_catches_flips(&format!("BoxTextured {file}"), &total, 50);
    }
}

#[test]
fn texture_coordinate_test_orientation() {
    let Some(path) = common::asset("khronos/TextureCoordinateTest/glTF-Binary/TextureCoordinateTest.glb") else {
        return;
    };
    let scene = load_asset(&path);
    let prepared = prepare(&scene);
    // The texture, decoded here from the PNG embedded in the GLB's binary chunk (a PNG
    // decoder stops at IEND, so the slice may run on past it).
    let bytes = std::fs::read(&path).expect("GLB readable");
    let start = bytes.windows(8).position(|w| w == b"\x89PNG\r\n\x1a\n").expect("GLB embeds a PNG");
    let img =
        image::load_from_memory_with_format(&bytes[start..], image::ImageFormat::Png).expect("PNG decodes").to_rgb8();
    assert_eq!(img.dimensions(), (512, 512));
    // The file's sampler is {}: linear filters, REPEAT (no coordinate leaves [0, 1] here).
    let tex = TextureModel { img: &img, wrap: [Wrap::Repeat, Wrap::Repeat] };

    // What the asset shows (its design, read from the file): four 1 m squares in the plane
    // z = 0 facing +Z, each mapping the 0.4 x 0.4 UV corner of the texture that is labelled
    // with its position ("Top Left" ...), so that a renderer with UV (0, 0) at the image's
    // top left shows each label, and the checkered L beside it, in the matching corner of
    // the square. Per square: material name, world x and y ranges, the UV of its top-left
    // corner (min x, max y), and the base colour factor multiplying the texture (linear).
    struct Square {
        name: &'static str,
        x: [f64; 2],
        y: [f64; 2],
        uv0: [f64; 2],
        factor: [f32; 3],
    }
    let squares = [
        Square { name: "TopLeftMat", x: [-1.2, -0.2], y: [0.2, 1.2], uv0: [0.0, 0.0], factor: [0.8, 0.8, 0.0] },
        Square { name: "TopRightMat", x: [0.2, 1.2], y: [0.2, 1.2], uv0: [0.6, 0.0], factor: [0.8, 0.08, 0.0] },
        Square { name: "BottomLeftMat", x: [-1.2, -0.2], y: [-1.2, -0.2], uv0: [0.0, 0.6], factor: [0.0, 0.16, 0.8] },
        Square { name: "BottomRightMat", x: [0.2, 1.2], y: [-1.2, -0.2], uv0: [0.6, 0.6], factor: [0.0, 0.8, 0.0] },
    ];
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let lookup = |cam: Camera| {
        let squares = &squares;
        move |u: f64, v: f64| -> Option<(usize, DVec2, [f32; 3])> {
            let (o, d) = ray(&cam, u, v);
            // The squares' vertices are within 5e-7 m of z = 0.
            let p = o + d * (-o.z / d.z);
            squares.iter().enumerate().find_map(|(k, s)| {
                let inside = p.x > s.x[0] && p.x < s.x[1] && p.y > s.y[0] && p.y < s.y[1];
                inside.then(|| {
                    // Position in the square: a rightwards, b downwards, both 0 to 1.
                    let (a, b) = (p.x - s.x[0], s.y[1] - p.y);
                    let uv = DVec2::new(s.uv0[0] + 0.4 * a, s.uv0[1] + 0.4 * b);
                    // Region: the triangle. Every square is split along its top-left to
                    // bottom-right diagonal (indices 0 1 2, 3 1 0 with vertex 1 top left and
                    // 0 bottom right); a pixel straddling it is shaded once per triangle,
                    // the second at a covered sample (MSAA's centroid rule), so it is not
                    // predicted.
                    (2 * k + usize::from(a > b), DVec2::new(uv.x * w, uv.y * h), s.factor)
                })
            })
        }
    };

    // The whole model, upright, from 3 m: each square appears in its corner of the image (the
    // material at the centre of each image quadrant is the square of that name), with the
    // predicted colours. The texture is nearly symmetric under flips (the checkered Ls map
    // onto each other), so this view is not asked to tell orientations apart.
    let cam = pinhole(240, 240, 277.0, look_at(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y));
    let frame = render(&prepared, &cam, &RasterConfig::default()).expect("renders");
    debug_png("texture_coordinate_test", &frame);
    for (k, s) in squares.iter().enumerate() {
        let material =
            scene.materials.iter().position(|m| m.name == s.name).unwrap_or_else(|| panic!("no material {}", s.name));
        let (qx, qy) = ([60, 180][k % 2], [60, 180][k / 2]);
        assert_eq!(
            frame.material_id[idx(&frame, qx, qy)],
            material as u32 + 1,
            "image quadrant {k} should show {}",
            s.name
        );
    }
    let report = check_texture_orientation("TextureCoordinateTest", &frame, &cam, &tex, &lookup(cam), 1);
    assert!(report.checked > 10_000, "TextureCoordinateTest: only {} pixels predicted", report.checked);

    // Close-ups of each square's labelled corner, magnified (about 2 px per texel), where the
    // prediction is exact bilinear filtering: the labels' text is what tells a flipped or
    // mirrored texture apart.
    for (k, s) in squares.iter().enumerate() {
        // The labelled corner is the one nearest the model's outer corner.
        let corner =
            DVec3::new(if k % 2 == 0 { s.x[0] } else { s.x[1] }, if k / 2 == 0 { s.y[1] } else { s.y[0] }, 0.0);
        let centre = corner * 0.7 + DVec3::new((s.x[0] + s.x[1]) / 2.0, (s.y[0] + s.y[1]) / 2.0, 0.0) * 0.3;
        let eye = centre + DVec3::new(0.0, 0.0, 1.0);
        let cam = pinhole(192, 192, 420.0, look_at(eye, centre, DVec3::Y));
        let frame = render(&prepared, &cam, &RasterConfig::default()).expect("renders");
        debug_png(&format!("texture_coordinate_test_{}", s.name), &frame);
        let label = format!("TextureCoordinateTest close-up {}", s.name);
        let report = check_texture_orientation(&label, &frame, &cam, &tex, &lookup(cam), 1);
        assert!(report.checked > 20_000, "{label}: only {} pixels predicted", report.checked);
        assert_catches_flips(&label, &report, 100);
    }
}

// ---------------------------------------------------------------------------------------
// Alpha MASK, Lambert shading, back-face culling, bad input.
// ---------------------------------------------------------------------------------------

/// A square of side `2 * half` at height `y`, facing up (+y), with UVs (0,0) at the -x,-z
/// corner: counter-clockwise seen from above.
fn up_quad(name: &str, material: u32, y: f32, half: f32) -> Mesh {
    let p = vec![
        Vec3::new(-half, y, -half),
        Vec3::new(half, y, -half),
        Vec3::new(half, y, half),
        Vec3::new(-half, y, half),
    ];
    let uv = vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)];
    mesh(name, material, p, vec![[0, 2, 1], [0, 3, 2]], Some(uv))
}

fn nadir(width: u32, height: u32, f_px: f64, altitude_m: f64) -> Camera {
    Camera::pinhole(width, height, f_px, Camera::nadir_pose(DVec3::new(0.0, altitude_m, 0.0), 0.0))
}

#[test]
fn alpha_mask_discards_below_the_cutoff_and_shows_what_is_behind() {
    // Top quad: texture whose left half (u < 0.5) has alpha 0 and right half alpha 255, MASK
    // with cutoff 0.5, red. Below it: a green quad. Seen from above, the left half must show
    // green (and the green mesh's id and depth), the right half red.
    let (tw, th) = (8u32, 8u32);
    let mut pixels = Vec::new();
    for _y in 0..th {
        for x in 0..tw {
            pixels.extend_from_slice(&[255, 255, 255, if x < tw / 2 { 0 } else { 255 }]);
        }
    }
    let mut scene = Scene::default();
    scene.images.push(Image { name: "alpha".into(), width: tw, height: th, format: PixelFormat::Rgba8, pixels });
    let nearest = Sampler {
        mag_filter: Filter::Nearest,
        min_filter: MinFilter::Nearest,
        wrap_s: Wrap::ClampToEdge,
        wrap_t: Wrap::ClampToEdge,
    };
    scene.textures.push(Texture { name: "alpha".into(), image: 0, sampler: nearest });
    scene.materials.push(Material {
        base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
        alpha_mode: ref_scene::AlphaMode::Mask { cutoff: 0.5 },
        ..unlit("red mask", [1.0, 0.0, 0.0])
    });
    scene.materials.push(unlit("green", [0.0, 1.0, 0.0]));
    scene.meshes.push(up_quad("mask", 0, 1.0, 1.0));
    scene.meshes.push(Mesh { id: 1, ..up_quad("ground", 1, 0.0, 4.0) });
    let prepared = prepare(&scene);
    // 64 x 64 px, the mask quad (2 m wide at 9 m from the camera) spans 32 px.
    let cam = nadir(64, 64, 144.0, 10.0);
    for (samples, aa) in [(1, AntiAliasing::Msaa), (4, AntiAliasing::Msaa), (4, AntiAliasing::Ssaa)] {
        let config =
            RasterConfig { samples, antialiasing: aa, filter_policy: FilterPolicy::Asset, ..RasterConfig::default() };
        let f = render(&prepared, &cam, &config).unwrap();
        // Pixel columns 16..48 hold the quad; 16..32 is u < 0.5. Stay 2 px inside the edges.
        for y in 18..46 {
            for x in 18..30 {
                assert_eq!(f.rgb_at(x, y), Some([0, 255, 0]), "{samples} {aa:?}: ({x},{y}) is alpha 0");
                assert_eq!(f.mesh_id[(y * 64 + x) as usize], 2);
                assert!((f.depth_at(x, y).unwrap() - 10.0).abs() < 1e-4);
            }
            for x in 34..46 {
                assert_eq!(f.rgb_at(x, y), Some([255, 0, 0]), "{samples} {aa:?}: ({x},{y}) is opaque");
                assert_eq!(f.mesh_id[(y * 64 + x) as usize], 1);
                assert!((f.depth_at(x, y).unwrap() - 9.0).abs() < 1e-4);
            }
        }
    }
}

#[test]
fn untextured_lit_materials_get_lambert_from_the_sun() {
    // A lit grey quad facing up under a sun at 60 degrees from the zenith: linear colour
    // = base * (ambient + (1 - ambient) * cos 60) exactly (flat normal, constant over the quad),
    // so the sRGB byte is the exact encoding of that value (tolerance: none).
    let mut scene = Scene::default();
    scene.materials.push(Material {
        name: "lit".into(),
        base_color_factor: Vec4::new(0.8, 0.6, 0.4, 1.0),
        ..Material::default()
    });
    scene.meshes.push(up_quad("lit", 0, 0.0, 5.0));
    let prepared = prepare(&scene);
    let cam = nadir(32, 32, 40.0, 10.0);
    let sun = [60f32.to_radians().sin(), 60f32.to_radians().cos(), 0.0];
    for ambient in [0.0f32, 0.35] {
        let config = RasterConfig { sun_direction: sun, ambient, ..RasterConfig::default() };
        let f = render(&prepared, &cam, &config).unwrap();
        let l = ambient + (1.0 - ambient) * 0.5;
        let expected = [encode(0.8 * l), encode(0.6 * l), encode(0.4 * l)];
        for (x, y) in [(16, 16), (3, 5), (28, 30)] {
            let got = f.rgb_at(x, y).unwrap();
            for c in 0..3 {
                assert!(got[c].abs_diff(expected[c]) <= 1, "ambient {ambient}: ({x},{y}) {got:?} vs {expected:?}");
            }
        }
        // Seen from below, the face turned away from the sun gets the ambient term only.
        let below = Camera::pinhole(32, 32, 40.0, look_at(DVec3::new(0.0, -10.0, 0.0), DVec3::ZERO, DVec3::Z));
        let f = render(&prepared, &below, &config).unwrap();
        let got = f.rgb_at(16, 16).unwrap();
        assert_eq!(got, [encode(0.8 * ambient), encode(0.6 * ambient), encode(0.4 * ambient)]);
    }
}

#[test]
fn back_face_culling_is_off_by_default_and_follows_the_config() {
    let mut scene = Scene::default();
    scene.materials.push(unlit("single-sided", [1.0, 1.0, 1.0]));
    scene.materials.push(Material { double_sided: true, ..unlit("double-sided", [1.0, 1.0, 1.0]) });
    scene.meshes.push(up_quad("a", 0, 0.0, 5.0));
    let mut two = scene.clone();
    two.meshes[0].material = 1;
    let below = Camera::pinhole(16, 16, 8.0, look_at(DVec3::new(0.0, -10.0, 0.0), DVec3::ZERO, DVec3::Z));
    let above = nadir(16, 16, 8.0, 10.0);
    for (scene, double_sided) in [(scene, false), (two, true)] {
        let prepared = prepare(&scene);
        let drawn = |cam: &Camera, cull: CullMode| {
            let f = render(&prepared, cam, &RasterConfig { cull, ..RasterConfig::default() }).unwrap();
            f.mesh_id[8 * 16 + 8] == 1
        };
        assert!(drawn(&above, CullMode::None) && drawn(&below, CullMode::None), "default draws both sides");
        assert!(drawn(&above, CullMode::Back) && !drawn(&below, CullMode::Back), "front is counter-clockwise");
        assert!(drawn(&above, CullMode::Material));
        assert_eq!(drawn(&below, CullMode::Material), double_sided, "Material culls single-sided only");
    }
}

#[test]
fn bad_cameras_configs_and_scenes_are_rejected_with_the_reason() {
    let mut scene = Scene::default();
    scene.materials.push(unlit("m", [1.0, 1.0, 1.0]));
    scene.meshes.push(up_quad("q", 0, 0.0, 1.0));
    let prepared = prepare(&scene);
    let good = nadir(16, 16, 8.0, 10.0);
    let message = |r: Result<Frame, ref_raster::RasterError>| r.err().map(|e| e.to_string()).unwrap_or_default();
    let mut c = good;
    c.width = 0;
    assert!(message(render(&prepared, &c, &RasterConfig::default())).contains("image size"));
    let mut c = good;
    c.near_m = 0.0;
    assert!(message(render(&prepared, &c, &RasterConfig::default())).contains("clip range"));
    let mut c = good;
    c.fx_px = f64::NAN;
    assert!(message(render(&prepared, &c, &RasterConfig::default())).contains("fx_px"));
    let mut c = good;
    c.world_from_camera.matrix3 *= 2.0;
    assert!(message(render(&prepared, &c, &RasterConfig::default())).contains("rotation"));
    let config = RasterConfig { samples: 3, ..RasterConfig::default() };
    assert!(message(render(&prepared, &good, &config)).contains("samples"));
    let config = RasterConfig { tile_px: 7, ..RasterConfig::default() };
    assert!(message(render(&prepared, &good, &config)).contains("tile_px"));
    let mut c = good;
    c.height = 0;
    let e =
        render_views(&prepared, &[good, c], &RasterConfig::default()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("view 1"), "{e}");

    let mut broken = scene.clone();
    broken.meshes[0].triangles.push([0, 1, 9]);
    let e = RasterScene::new(&broken).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("mesh 0 'q'") && e.contains("refers past"), "{e}");
    let mut broken = scene.clone();
    broken.meshes[0].material = 5;
    let e = RasterScene::new(&broken).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("material 5 does not exist"), "{e}");
}

#[test]
fn tile_size_does_not_change_the_output() {
    // Tiles only schedule work: 2x2 quads never straddle tiles (tile sides are even) and the
    // bins are conservative, so any tile size gives the same bits.
    let Some(path) = common::asset("khronos/BoxTextured/glTF-Binary/BoxTextured.glb") else { return };
    let scene = ref_import::load(&path, &ref_import::ImportOptions::default()).unwrap();
    let prepared = prepare(&scene);
    let cam = Camera::pinhole(203, 151, 160.0, look_at(DVec3::new(1.2, 0.9, 1.7), DVec3::ZERO, DVec3::Y));
    let frames: Vec<Frame> = [8u32, 64, 512]
        .iter()
        .map(|&tile_px| render(&prepared, &cam, &RasterConfig { tile_px, ..RasterConfig::default() }).unwrap())
        .collect();
    assert!(frames[0].mesh_id.iter().any(|&m| m != 0), "the box is in view");
    for f in &frames[1..] {
        assert_eq!(f.rgb, frames[0].rgb);
        assert_eq!(f.mesh_id, frames[0].mesh_id);
        assert!(f.depth_m.iter().zip(&frames[0].depth_m).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(f.stats.samples_covered, frames[0].stats.samples_covered);
    }
}
