//! Sun lighting and cast shadows ([`render_lit`]) through the public API only.
//!
//! Expectations are analytic (shadow edges from the box's height and the sun's elevation,
//! Lambert cosines) or comparisons with the unlit renderer; each tolerance is stated next to
//! its assertion with its reason. Pixel centres are at integer + 0.5 (see `Camera`).
// Test code: a failed set-up step should stop the test with its message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use glam::{DVec3, Vec2, Vec3, Vec4};
use ref_raster::color::encode;
use ref_raster::{
    AntiAliasing, Camera, Frame, Illumination, RasterConfig, RasterError, RasterScene, SunLight, render, render_lit,
    render_views_lit,
};
use ref_scene::{Image, Material, Mesh, PixelFormat, Sampler, Scene, Texture, TextureRef};

fn lit(name: &str, albedo: [f32; 3]) -> Material {
    Material {
        name: name.into(),
        base_color_factor: Vec4::new(albedo[0], albedo[1], albedo[2], 1.0),
        ..Material::default()
    }
}

/// Numbers the meshes (ids are their positions), validates and prepares.
fn prepare(scene: &Scene) -> RasterScene {
    let mut scene = scene.clone();
    for (i, m) in scene.meshes.iter_mut().enumerate() {
        m.id = i as u32;
    }
    scene.validate().expect("test scene is consistent");
    RasterScene::new(&scene).expect("test scene prepares")
}

/// A horizontal square of side `2 * half` at height `y`, counter-clockwise seen from above.
fn up_quad(name: &str, material: u32, y: f32, half: f32) -> Mesh {
    Mesh {
        name: name.into(),
        material,
        positions: vec![
            Vec3::new(-half, y, -half),
            Vec3::new(half, y, -half),
            Vec3::new(half, y, half),
            Vec3::new(-half, y, half),
        ],
        uvs: Some(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)]),
        triangles: vec![[0, 2, 1], [0, 3, 2]],
        ..Mesh::default()
    }
}

/// An axis-aligned box without a bottom face, from `lo` to `hi` (faces counter-clockwise
/// seen from outside).
fn open_box(name: &str, material: u32, lo: Vec3, hi: Vec3) -> Mesh {
    let c = |i: u32| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    let positions = (0..8).map(c).collect();
    // Quads as (a, b, c, d) counter-clockwise from outside.
    let quads = [[2, 6, 7, 3], [1, 3, 7, 5], [0, 4, 6, 2], [4, 5, 7, 6], [0, 2, 3, 1]];
    let triangles = quads.iter().flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]]).collect();
    Mesh { name: name.into(), material, positions, triangles, ..Mesh::default() }
}

fn sun_at(elevation_deg: f32, towards: Vec3) -> [f32; 3] {
    let e = elevation_deg.to_radians();
    let h = towards.normalize();
    [h.x * e.cos(), e.sin(), h.z * e.cos()]
}

fn red(frame: &Frame, x: u32, y: u32) -> f32 {
    let linear = frame.linear_rgb.as_ref().expect("linear kept");
    linear[(y as usize * frame.width as usize + x as usize) * 3]
}

/// Sub-pixel position where `values` (at pixel centres `first + k + 0.5`) first cross `level`.
fn crossing(values: &[f32], first: u32, level: f32) -> Option<f64> {
    let k = values.windows(2).position(|w| (w[0] < level) != (w[1] < level))?;
    let (a, b) = (f64::from(values[k]), f64::from(values[k + 1]));
    Some(f64::from(first) + k as f64 + 0.5 + (f64::from(level) - a) / (b - a))
}

// ---------------------------------------------------------------------------------------
// 1. An analytic shadow.
// ---------------------------------------------------------------------------------------

#[test]
fn box_shadow_edges_are_where_geometry_puts_them() {
    // A 10 x 10 x 20 m box on a 400 m ground plane; the sun at 35 degrees elevation towards
    // -x, so the shadow falls along +x: from the box's edge at x = 5 to x = 5 + 20 / tan 35
    // (33.56 m), and across z in [-5, 5].
    let mut scene = Scene::default();
    scene.materials.push(lit("ground", [1.0, 1.0, 1.0]));
    scene.meshes.push(up_quad("ground", 0, 0.0, 200.0));
    scene.meshes.push(open_box("box", 0, Vec3::new(-5.0, 0.0, -5.0), Vec3::new(5.0, 20.0, 5.0)));
    let prepared = prepare(&scene);
    // Nadir, 150 m above (15, 0, 0): image x = world x, image y = world z, 0.25 m per pixel.
    let (f_px, altitude, cx_world) = (600.0, 150.0, 15.0);
    let cam = Camera::pinhole(256, 256, f_px, Camera::nadir_pose(DVec3::new(cx_world, altitude, 0.0), 0.0));
    let u_of = |x: f64| f_px * (x - cx_world) / altitude + 128.0;
    let v_of = |z: f64| f_px * z / altitude + 128.0;
    let elevation = 35f32;
    let sun = SunLight {
        direction_to_sun: sun_at(elevation, Vec3::NEG_X),
        sun_rgb: [1.0; 3],
        sky_rgb: [0.1; 3],
        ..SunLight::default()
    };
    let config = RasterConfig::default();
    let illum = Illumination { sun: Some(&sun), keep_linear: true };
    let frame = render_lit(&prepared, &cam, &config, &illum).unwrap();
    // Ground: lit = sky + sun * sin(elevation), in shadow = sky (both exact up to f32 rounding).
    let lit_value = 0.1 + f64::from(elevation).to_radians().sin() as f32;
    let half = 0.5 * (0.1 + lit_value);

    let length_m = 20.0 / f64::from(elevation).to_radians().tan();
    let far_u = u_of(5.0 + length_m);
    for y in [118u32, 137] {
        // Tolerance 1 pixel (the brief's); the map's texels are about 0.05 m here, 1/5 pixel,
        // and the bilinear PCF puts the half-light level on the edge to within a texel.
        let row: Vec<f32> = (100..250).map(|x| red(&frame, x, y)).collect();
        let u = crossing(&row, 100, half).expect("the row crosses the shadow's far edge");
        assert!((u - far_u).abs() <= 1.0, "row {y}: far edge at u = {u:.2}, analytic {far_u:.2}");
        // Length: from the box's base (the first ground pixel: the base lies on the pixel
        // boundary u = 88 by construction, so this is exact) to the far edge, same tolerance.
        let base = (60..200).find(|&x| frame.mesh_id[(y * 256 + x) as usize] == 1).expect("ground beside the box");
        assert_eq!(f64::from(base), u_of(5.0), "row {y}: the box's base");
        let length_px = u - f64::from(base);
        let expected_px = length_m * f_px / altitude;
        assert!((length_px - expected_px).abs() <= 1.0, "row {y}: length {length_px:.2} px vs {expected_px:.2} px");
        // Inside the shadow only the sky; beyond it the sun (tolerance: f32 rounding).
        for x in [100, 150, 190] {
            assert!((red(&frame, x, y) - 0.1).abs() < 1e-4, "({x},{y}) is in the shadow: {}", red(&frame, x, y));
        }
        assert!((red(&frame, 230, y) - lit_value).abs() < 1e-4, "(230,{y}) is lit");
    }
    // The side edges at z = +-5, along the column at x = 20 m.
    let x = u_of(20.0) as u32;
    let column: Vec<f32> = (60..200).map(|y| red(&frame, x, y)).collect();
    let top = crossing(&column, 60, half).expect("the column enters the shadow");
    let bottom = crossing(&column[(top as usize - 60 + 1)..], top as u32 + 1, half).expect("and leaves it");
    assert!((top - v_of(-5.0)).abs() <= 1.0, "side edge at v = {top:.2}, analytic {:.2}", v_of(-5.0));
    assert!((bottom - v_of(5.0)).abs() <= 1.0, "side edge at v = {bottom:.2}, analytic {:.2}", v_of(5.0));
    // The 8-bit image agrees: shadow is darker than lit ground.
    assert!(frame.rgb_at(150, 118).unwrap()[0] < frame.rgb_at(230, 118).unwrap()[0]);

    // Negative control: without shadows the same ground is lit.
    let no_shadows = SunLight { shadows: false, ..sun.clone() };
    let illum = Illumination { sun: Some(&no_shadows), keep_linear: true };
    let frame = render_lit(&prepared, &cam, &config, &illum).unwrap();
    for x in [100, 150, 190, 230] {
        assert!((red(&frame, x, 118) - lit_value).abs() < 1e-4, "({x},118) is lit without shadows");
    }

    // A sun below the horizon lights nothing: the sky term only, everywhere on the ground.
    let night = SunLight { direction_to_sun: sun_at(-10.0, Vec3::NEG_X), ..sun.clone() };
    let frame = render_lit(&prepared, &cam, &config, &Illumination { sun: Some(&night), keep_linear: true }).unwrap();
    assert!((red(&frame, 230, 118) - 0.1).abs() < 1e-6);
}

// ---------------------------------------------------------------------------------------
// 2. Lambert's cosine law, textured and not, with shadows on (no self-shadowing).
// ---------------------------------------------------------------------------------------

fn uniform_texture(srgb: u8) -> Image {
    Image { name: "uniform".into(), width: 4, height: 4, format: PixelFormat::Rgb8, pixels: vec![srgb; 4 * 4 * 3] }
}

#[test]
fn tilting_the_sun_scales_the_light_by_the_cosine() {
    // Two quads side by side, one untextured, one with a uniform texture; vertex normals
    // (0, 2, 0): not unit, the renderer normalises them.
    let mut scene = Scene::default();
    scene.images.push(uniform_texture(200));
    scene.textures.push(Texture { name: "uniform".into(), image: 0, sampler: Sampler::default() });
    scene.materials.push(lit("plain", [0.8, 0.6, 0.4]));
    scene.materials.push(Material {
        base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
        ..lit("textured", [1.0, 1.0, 1.0])
    });
    for (k, dx) in [-2.5f32, 2.5].into_iter().enumerate() {
        let mut q = up_quad("quad", k as u32, 0.0, 2.4);
        for p in &mut q.positions {
            p.x += dx;
        }
        q.normals = Some(vec![Vec3::new(0.0, 2.0, 0.0); 4]);
        scene.meshes.push(q);
    }
    let prepared = prepare(&scene);
    let cam = Camera::pinhole(64, 32, 60.0, Camera::nadir_pose(DVec3::new(0.0, 10.0, 0.0), 0.0));
    let config = RasterConfig::default();
    let render_with = |direction_to_sun: [f32; 3]| {
        let sun = SunLight { direction_to_sun, sun_rgb: [1.0, 0.5, 0.25], sky_rgb: [0.0; 3], ..SunLight::default() };
        render_lit(&prepared, &cam, &config, &Illumination { sun: Some(&sun), keep_linear: true }).unwrap()
    };
    let facing = render_with([0.0, 1.0, 0.0]);
    let tilted = render_with(sun_at(30.0, Vec3::new(1.0, 0.0, 1.0))); // 60 degrees from the normal
    let (a, b) = (facing.linear_rgb.as_ref().unwrap(), tilted.linear_rgb.as_ref().unwrap());
    let texel = ref_raster::color::decode_table()[200];
    let mut checked = 0;
    for i in 0..64 * 32 {
        let mesh = facing.mesh_id[i];
        // Pixels wholly on one quad (its 4 samples), away from the seam between them.
        let (x, y) = (i % 64, i / 64);
        if mesh == 0 || (28..=35).contains(&x) || !(3..=60).contains(&x) || !(2..=29).contains(&y) {
            continue;
        }
        let albedo = if mesh == 1 { [0.8, 0.6, 0.4] } else { [texel; 3] };
        for c in 0..3 {
            let sun = [1.0, 0.5, 0.25][c];
            // Tolerances: the attributes are constant over the quads, so interpolation and
            // the average of 4 equal samples round by a few ulp (1e-5 relative); the texture is
            // uniform, so filtering returns the texel exactly up to the same rounding.
            let want = albedo[c] * sun;
            assert!((a[i * 3 + c] - want).abs() <= 1e-5 * want, "pixel {i} c{c}: facing {} vs {want}", a[i * 3 + c]);
            let ratio = b[i * 3 + c] / a[i * 3 + c];
            // cos 60 = 0.5; a shadow acne texel would drop the ratio towards 0.
            assert!((ratio - 0.5).abs() <= 1e-4, "pixel {i} c{c}: ratio {ratio}");
        }
        checked += 1;
    }
    assert!(checked > 1000, "only {checked} pixels checked");
}

// ---------------------------------------------------------------------------------------
// 3. Determinism.
// ---------------------------------------------------------------------------------------

fn assert_same(a: &Frame, b: &Frame, label: &str) {
    assert_eq!(a.rgb, b.rgb, "{label}: rgb");
    assert_eq!(a.mesh_id, b.mesh_id, "{label}: mesh ids");
    assert!(a.depth_m.iter().zip(&b.depth_m).all(|(x, y)| x.to_bits() == y.to_bits()), "{label}: depth");
    let (la, lb) = (a.linear_rgb.as_ref().unwrap(), b.linear_rgb.as_ref().unwrap());
    assert!(la.iter().zip(lb).all(|(x, y)| x.to_bits() == y.to_bits()), "{label}: linear rgb");
    assert_eq!(a.stats, b.stats, "{label}: stats");
}

#[test]
fn lit_frames_are_identical_for_1_and_n_threads() {
    let city = ref_synth::generate(&ref_synth::CityConfig { size_m: 300.0, texture_px: 64, ..Default::default() })
        .expect("city generates");
    let cameras = [
        Camera::from_fov(160, 120, 70.0, Camera::nadir_pose(DVec3::new(20.0, 110.0, -30.0), 0.4)),
        Camera::from_fov(
            160,
            120,
            70.0,
            Camera::look_at(DVec3::new(-140.0, 50.0, 120.0), DVec3::ZERO, DVec3::Y).expect("pose"),
        ),
    ];
    let sun = SunLight { direction_to_sun: sun_at(30.0, Vec3::new(0.3, 0.0, -1.0)), ..SunLight::default() };
    let illum = Illumination { sun: Some(&sun), keep_linear: true };
    let config = RasterConfig::default();
    let pool = |n: usize| rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("thread pool");
    let (pool1, pool4) = (pool(1), pool(4));
    let scene1 = pool1.install(|| RasterScene::new(&city)).expect("prepares");
    let scene4 = pool4.install(|| RasterScene::new(&city)).expect("prepares");
    let one = pool1.install(|| render_views_lit(&scene1, &cameras, &config, &illum)).expect("renders");
    let four = pool4.install(|| render_views_lit(&scene4, &cameras, &config, &illum)).expect("renders");
    for (k, f) in one.iter().enumerate() {
        // Not trivial: the views show the city, partly in shadow.
        let unlit = render(&scene1, &cameras[k], &config).unwrap();
        assert!(unlit.mesh_id.iter().filter(|&&m| m != 0).count() * 2 > unlit.mesh_id.len(), "view {k}");
        assert_same(f, &four[k], &format!("view {k}, 1 vs 4 threads"));
        let single = pool4.install(|| render_lit(&scene4, &cameras[k], &config, &illum)).expect("renders");
        assert_same(f, &single, &format!("view {k}, render_lit vs render_views_lit"));
    }
    // Shadows darken part of the nadir view.
    let no_shadows = SunLight { shadows: false, ..sun.clone() };
    let open = render_lit(&scene4, &cameras[0], &config, &Illumination { sun: Some(&no_shadows), keep_linear: true })
        .expect("renders");
    let (s, o) = (one[0].linear_rgb.as_ref().unwrap(), open.linear_rgb.as_ref().unwrap());
    let darker = s.iter().zip(o).filter(|(a, b)| **a < 0.9 * **b).count();
    assert!(darker > s.len() / 50, "only {darker} channels darkened by shadows");
}

// ---------------------------------------------------------------------------------------
// 4. No light: exactly the unlit renderer.
// ---------------------------------------------------------------------------------------

#[test]
fn no_sun_renders_exactly_as_render() {
    let mut pixels = Vec::with_capacity(64 * 64 * 3);
    for y in 0..64u32 {
        for x in 0..64u32 {
            pixels.extend_from_slice(&[(x * 4) as u8, (y * 4) as u8, 128]);
        }
    }
    let mut scene = Scene::default();
    scene.images.push(Image { name: "coordinates".into(), width: 64, height: 64, format: PixelFormat::Rgb8, pixels });
    scene.textures.push(Texture { name: "t".into(), image: 0, sampler: Sampler::default() });
    scene.materials.push(Material {
        base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
        ..lit("textured", [1.0, 0.9, 0.8])
    });
    scene.materials.push(lit("plain", [0.5, 0.7, 0.2]));
    scene.meshes.push(up_quad("floor", 0, 0.0, 6.0));
    scene.meshes.push(open_box("box", 1, Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 2.0, 1.0)));
    let prepared = prepare(&scene);
    let cam = Camera::from_fov(
        97,
        71,
        70.0,
        Camera::look_at(DVec3::new(4.0, 6.0, 7.0), DVec3::ZERO, DVec3::Y).expect("pose"),
    );
    for config in [
        RasterConfig::default(),
        RasterConfig { antialiasing: AntiAliasing::Ssaa, samples: 8, ..RasterConfig::default() },
    ] {
        let legacy = render(&prepared, &cam, &config).unwrap();
        assert!(legacy.mesh_id.contains(&1) && legacy.mesh_id.contains(&2));
        let same = render_lit(&prepared, &cam, &config, &Illumination::default()).unwrap();
        assert_eq!(same, legacy, "{:?}", config.antialiasing);
        assert!(same.linear_rgb.is_none());
        // Keeping linear colour changes nothing else, and encodes to the 8-bit image.
        let kept = render_lit(&prepared, &cam, &config, &Illumination { sun: None, keep_linear: true }).unwrap();
        assert_eq!(Frame { linear_rgb: None, ..kept.clone() }, legacy);
        let linear = kept.linear_rgb.as_ref().unwrap();
        assert!(linear.iter().zip(&kept.rgb).all(|(&l, &b)| encode(l) == b));
    }
}

// ---------------------------------------------------------------------------------------
// 5. Validation.
// ---------------------------------------------------------------------------------------

#[test]
fn bad_sun_lights_are_rejected_naming_the_field() {
    let mut scene = Scene::default();
    scene.materials.push(lit("m", [1.0; 3]));
    scene.meshes.push(up_quad("q", 0, 0.0, 1.0));
    let prepared = prepare(&scene);
    let cam = Camera::pinhole(16, 16, 8.0, Camera::nadir_pose(DVec3::new(0.0, 10.0, 0.0), 0.0));
    let config = RasterConfig::default();
    let cases = [
        ("direction_to_sun", SunLight { direction_to_sun: [f32::NAN, 1.0, 0.0], ..SunLight::default() }),
        ("direction_to_sun", SunLight { direction_to_sun: [0.0; 3], ..SunLight::default() }),
        ("sun_rgb", SunLight { sun_rgb: [1.0, -0.1, 1.0], ..SunLight::default() }),
        ("sky_rgb", SunLight { sky_rgb: [f32::INFINITY, 0.0, 0.0], ..SunLight::default() }),
        ("shadow_map_px", SunLight { shadow_map_px: 32, ..SunLight::default() }),
        ("shadow_map_px", SunLight { shadow_map_px: 16384, ..SunLight::default() }),
        ("shadow_filter_px", SunLight { shadow_filter_px: -1.0, ..SunLight::default() }),
        ("shadow_bias_m", SunLight { shadow_bias_m: f32::NAN, ..SunLight::default() }),
    ];
    for (field, sun) in &cases {
        let illum = Illumination { sun: Some(sun), keep_linear: false };
        match render_lit(&prepared, &cam, &config, &illum) {
            Err(RasterError::Light { field: f, problem }) => assert_eq!(f, *field, "{problem}"),
            other => panic!("{field}: expected a light error, got {:?}", other.map(|f| f.width)),
        }
        let e = render_views_lit(&prepared, &[cam], &config, &illum).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(field), "{e}");
    }
    assert!(SunLight::default().validate().is_ok());
}
