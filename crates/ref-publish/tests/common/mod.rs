//! A tiny rendered dataset for the publishing tests: a 240 x 200 m textured ground with three
//! boxes, brown (8 cameras, 30 poses) and yellow (1 camera, 4 queries) at 64 x 48 with
//! ground truth.
#![allow(dead_code)]

use glam::{Vec2, Vec3, Vec4};
use ref_capture::dataset::{Quiet, RenderJob, render_trajectory};
use ref_capture::depth::DepthFormat;
use ref_capture::manifest::SceneRecord;
use ref_capture::plan::{PlanConfig, plan};
use ref_capture::surface::SurfaceMap;
use ref_capture::truth::{OverlapConfig, write_ground_truth};
use ref_raster::{RasterConfig, RasterScene};
use ref_rig::{CameraModel, Rig, Trajectory};
use ref_scene::{Image, Material, Mesh, PixelFormat, Scene, Texture, TextureRef};
use std::path::Path;

const MODEL: CameraModel = CameraModel { width: 64, height: 48, fov_x_deg: 77.3196, near_m: 1.0, far_m: 5000.0 };

/// A 240 x 200 m textured ground with a few boxes (6 to 20 m tall).
fn scene() -> Scene {
    let mut s = Scene::default();
    let n = 256u32;
    let mut pixels = Vec::with_capacity((n * n * 3) as usize);
    for y in 0..n {
        for x in 0..n {
            let h = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503)).wrapping_mul(2_246_822_519) >> 24;
            pixels.extend_from_slice(&[(h as u8) / 2 + 40, ((x * 7 + y * 3) % 256) as u8, ((x ^ y) % 256) as u8]);
        }
    }
    s.images.push(Image { name: "noise".into(), width: n, height: n, format: PixelFormat::Rgb8, pixels });
    s.textures.push(Texture { name: "noise".into(), image: 0, sampler: Default::default() });
    s.materials.push(Material {
        unlit: true,
        base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
        ..Material::default()
    });
    s.materials.push(Material { base_color_factor: Vec4::new(0.8, 0.3, 0.2, 1.0), ..Material::default() });
    let (x0, x1, z0, z1) = (-120.0f32, 120.0f32, -100.0f32, 100.0f32);
    s.meshes.push(Mesh {
        name: "ground".into(),
        positions: vec![Vec3::new(x0, 0.0, z0), Vec3::new(x1, 0.0, z0), Vec3::new(x1, 0.0, z1), Vec3::new(x0, 0.0, z1)],
        uvs: Some(vec![Vec2::new(0.0, 0.0), Vec2::new(12.0, 0.0), Vec2::new(12.0, 10.0), Vec2::new(0.0, 10.0)]),
        triangles: vec![[0, 2, 1], [0, 3, 2]],
        ..Mesh::default()
    });
    for (k, (cx, cz, h)) in
        [(-60.0f32, -40.0f32, 6.0f32), (10.0, 30.0, 20.0), (70.0, -20.0, 12.0)].into_iter().enumerate()
    {
        let (a, b) = (Vec3::new(cx - 8.0, 0.0, cz - 8.0), Vec3::new(cx + 8.0, h, cz + 8.0));
        let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let positions = vec![
            p(a.x, a.y, a.z),
            p(b.x, a.y, a.z),
            p(b.x, a.y, b.z),
            p(a.x, a.y, b.z),
            p(a.x, b.y, a.z),
            p(b.x, b.y, a.z),
            p(b.x, b.y, b.z),
            p(a.x, b.y, b.z),
        ];
        let triangles = vec![
            [4, 6, 5],
            [4, 7, 6],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ];
        s.meshes.push(Mesh {
            id: k as u32 + 1,
            name: format!("box{k}"),
            material: 1,
            positions,
            triangles,
            ..Mesh::default()
        });
    }
    s
}

struct Fixture {
    raster: RasterScene,
    surface: SurfaceMap,
    record: SceneRecord,
    brown: Trajectory,
    yellow: Trajectory,
}

fn fixture() -> Fixture {
    let s = scene();
    let bounds = s.bounds().unwrap_or_else(|| panic!("no bounds"));
    let raster = RasterScene::new(&s).unwrap_or_else(|e| panic!("{e}"));
    let surface = SurfaceMap::new(&raster, &bounds, 1.0, 30.0).unwrap_or_else(|e| panic!("{e}"));
    let config = PlanConfig { reference_positions: 30, query_positions: 4, camera: MODEL, ..PlanConfig::default() };
    let p = plan(&surface, &config).unwrap_or_else(|e| panic!("{e}"));
    let record =
        SceneRecord { source: "test".into(), hash: ref_capture::hash::scene_hash(&s), seed: None, triangles: 32 };
    Fixture { raster, surface, record, brown: p.reference, yellow: p.query }
}

fn job<'a>(f: &'a Fixture, dir: &Path, query: bool) -> RenderJob<'a> {
    let mut rig = if query { Rig::query() } else { Rig::reference() };
    rig.model = MODEL;
    RenderJob {
        out_dir: dir.to_owned(),
        scene: &f.raster,
        scene_record: f.record.clone(),
        surface: &f.surface,
        trajectory: if query { f.yellow.clone() } else { f.brown.clone() },
        reference: query.then(|| f.brown.clone()),
        rig,
        raster: RasterConfig { samples: 1, ..RasterConfig::default() },
        depth: DepthFormat::Png16,
        limit: None,
        shard: None,
        force: false,
        batch_poses: 3,
    }
}

/// Renders the tiny dataset (brown, yellow, ground truth) into `dir`.
pub fn tiny_dataset(dir: &Path) {
    let f = fixture();
    render_trajectory(&job(&f, dir, false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    render_trajectory(&job(&f, dir, true), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    write_ground_truth(dir, "yellow", &f.surface, &OverlapConfig::default()).unwrap_or_else(|e| panic!("{e}"));
}

/// A Python interpreter with the given modules (`REF_PYTHON`, else `python3`), for the checks
/// with real clients. `None` (and a "skipped" line) when there is none, unless
/// `REF_REQUIRE_PEERS=1` (CI), which makes it a failure.
pub fn python_with(modules: &[&str]) -> Option<std::path::PathBuf> {
    let python = std::env::var_os("REF_PYTHON").map(std::path::PathBuf::from).unwrap_or_else(|| "python3".into());
    let imports = format!("import {}", modules.join(", "));
    let ok = std::process::Command::new(&python).args(["-c", &imports]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    let msg = format!(
        "skipped: no Python with {} ({}); set REF_PYTHON or run `pip install {}`",
        modules.join(", "),
        python.display(),
        modules.join(" ")
    );
    if std::env::var("REF_REQUIRE_PEERS").is_ok_and(|v| v == "1") {
        panic!("{msg} (REF_REQUIRE_PEERS=1)");
    }
    eprintln!("{msg}");
    None
}

/// Runs a helper script under `tests/helpers/` and returns its stdout; panics with its output
/// when it fails.
pub fn run_helper(python: &Path, script: &str, args: &[&Path]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/helpers").join(script);
    let o = std::process::Command::new(python)
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (out, err) = (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned());
    assert!(o.status.success(), "{script} failed:\n{out}\n{err}");
    out
}
