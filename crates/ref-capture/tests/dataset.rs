//! End to end on a small textured scene: plan, render, resume, repair, shard and merge,
//! refuse conflicts, determinism across thread counts, ground truth.

use glam::{Vec2, Vec3, Vec4};
use ref_capture::dataset::{Quiet, RenderJob, Shard, render_trajectory};
use ref_capture::depth::DepthFormat;
use ref_capture::manifest::{MANIFEST, Manifest, SceneRecord};
use ref_capture::plan::{PlanConfig, plan};
use ref_capture::surface::SurfaceMap;
use ref_capture::truth::{GroundTruth, OverlapConfig, write_ground_truth};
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

fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{e}")).flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap_or(&p).display().to_string();
                out.push((rel, std::fs::read(&p).unwrap_or_else(|e| panic!("{e}"))));
            }
        }
    }
    out.sort();
    out
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn plan_keeps_the_protocol() {
    let f = fixture();
    let brown = ref_capture::dataset::sample_checked(&f.brown, &f.surface).unwrap_or_else(|e| panic!("{e}"));
    let yellow = ref_capture::dataset::sample_checked(&f.yellow, &f.surface).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((brown.len(), yellow.len()), (30, 4));
    let idx = ref_capture::dataset::image_indices(&f.yellow, &yellow, Some(&brown)).unwrap_or_else(|e| panic!("{e}"));
    let mut straight = 0;
    for (q, &i) in yellow.iter().zip(&idx) {
        let r = &brown[i as usize];
        let d = ref_capture::dataset::ground_distance(q, r);
        // A few metres beside, never the same picture; heading a few degrees off.
        assert!(d > 1.0 && d < 0.6 * f.brown.length_m() / 29.0 + 4.5, "query {} is {d} m from {i}", q.index);
        // 3 degrees off the path; on a turn the nearest reference's heading differs by the
        // turn between them too.
        let dh = ((q.heading_rad - r.heading_rad).to_degrees() + 180.0).rem_euclid(360.0) - 180.0;
        assert!((dh - 3.0).abs() < 20.0, "heading difference {dh}");
        straight += usize::from((dh - 3.0).abs() < 1e-6);
        assert!(q.position.y > 20.0 + 10.0, "above the tallest box with clearance: {}", q.position.y);
    }
    assert!(straight >= 2, "only {straight} queries on straight legs");
}

#[test]
fn render_resume_repair_and_determinism() {
    let f = fixture();
    let (a, b) = (tmp(), tmp());
    let first = render_trajectory(&job(&f, a.path(), false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((first.images_rendered, first.images_wanted, first.complete), (240, 240, true));
    let m = Manifest::read(&a.path().join(MANIFEST)).unwrap_or_else(|e| panic!("{e}"));
    // 240 colour images + 240 depth images + trajectory, rig, intrinsics, poses.
    assert_eq!(m.files.len(), 484, "{:?}", m.files.keys().take(5).collect::<Vec<_>>());
    assert!(m.files.contains_key("brown/cam7_yaw180/00029.png"));
    assert!(m.files.contains_key("brown/depth/cam3_yaw45/00000.depth.png"));
    let csv = std::fs::read_to_string(a.path().join("brown/poses.csv")).unwrap_or_default();
    assert_eq!(csv.lines().count(), 1 + 240);

    // A second run verifies and renders nothing.
    let again = render_trajectory(&job(&f, a.path(), false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((again.images_rendered, again.images_verified), (0, 240));
    // A corrupted and a missing file are redone (their pose's 8 views), nothing else.
    let bad = a.path().join("brown/cam2_yaw30/00007.png");
    std::fs::write(&bad, b"not a png").unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_file(a.path().join("brown/depth/cam5_yaw75/00011.depth.png")).unwrap_or_else(|e| panic!("{e}"));
    let repaired = render_trajectory(&job(&f, a.path(), false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(repaired.images_rendered, 16);

    // Same inputs on one thread: byte-identical dataset.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| render_trajectory(&job(&f, b.path(), false), &Quiet)).unwrap_or_else(|e| panic!("{e}"));
    let (ta, tb) = (tree(a.path()), tree(b.path()));
    assert_eq!(ta.len(), tb.len());
    for (x, y) in ta.iter().zip(&tb) {
        assert!(x == y, "{} differs", x.0);
    }
}

#[test]
fn shards_merge_and_conflicts_are_refused() {
    let f = fixture();
    let (whole, sharded) = (tmp(), tmp());
    render_trajectory(&job(&f, whole.path(), false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    for index in 0..3 {
        let mut j = job(&f, sharded.path(), false);
        j.shard = Some(Shard { index, count: 3 });
        let r = render_trajectory(&j, &Quiet).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.images_rendered, 80);
        assert!(r.manifest.display().to_string().contains(&format!("shard{index}of3")));
    }
    assert!(!sharded.path().join(MANIFEST).exists());
    // The unsharded run is the merge: it verifies every shard's files and renders nothing.
    let merged = render_trajectory(&job(&f, sharded.path(), false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((merged.images_rendered, merged.complete), (0, true));
    assert_eq!(tree(whole.path()), tree(sharded.path()), "merged shards equal one run, shard manifests removed");

    // Another image size is another dataset: refused, then replaced with force.
    let mut other = job(&f, whole.path(), false);
    other.rig.model.width = 32;
    other.rig.model.height = 24;
    let e = render_trajectory(&other, &Quiet).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("another trajectory, rig or depth setting") && e.contains("--force"), "{e}");
    other.force = true;
    let r = render_trajectory(&other, &Quiet).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.images_rendered, 240);
    let m = Manifest::read(&whole.path().join(MANIFEST)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.trajectories["brown"].rig.model.width, 32);
    // Another scene in the same folder is refused too.
    let mut j = job(&f, whole.path(), false);
    j.scene_record.hash = "0".repeat(64);
    let e = render_trajectory(&j, &Quiet).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("another scene"), "{e}");
}

#[test]
fn bad_trajectories_name_the_problem_and_write_nothing() {
    let f = fixture();
    let dir = tmp();
    let out = dir.path().join("ds");
    let mut j = job(&f, &out, false);
    j.trajectory.waypoints_m[0] = [-500.0, 0.0];
    let e = render_trajectory(&j, &Quiet).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("outside the scene bounds") && e.contains("waypoint 0"), "{e}");
    let mut j = job(&f, &out, false);
    j.trajectory.altitude = ref_rig::Altitude::Absolute { y_m: 10.0 };
    let e = render_trajectory(&j, &Quiet).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("under the ground or inside the scene"), "{e}");
    assert!(!out.exists(), "nothing written for a bad trajectory");
    // A file where the dataset folder should be.
    let blocked = dir.path().join("file");
    std::fs::write(&blocked, b"x").unwrap_or_else(|e| panic!("{e}"));
    let e = render_trajectory(&job(&f, &blocked, false), &Quiet).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains(&blocked.display().to_string()), "{e}");
}

#[test]
fn ground_truth_by_index_and_by_overlap() {
    let f = fixture();
    let dir = tmp();
    render_trajectory(&job(&f, dir.path(), false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    let q = render_trajectory(&job(&f, dir.path(), true), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(q.images_rendered, 4);
    let path = write_ground_truth(dir.path(), "yellow", &f.surface, &OverlapConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let gt: GroundTruth =
        serde_json::from_slice(&std::fs::read(&path).unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(gt.queries.len(), 4);
    for q in &gt.queries {
        assert_eq!(q.image_index, q.true_reference, "queries are indexed by their true reference");
        let t = q.true_reference;
        assert_eq!(q.positives, (t.saturating_sub(2)..=(t + 2).min(29)).collect::<Vec<_>>());
        // The true reference's yaw-0 view sees most of the query (4 m aside, 3 degrees off).
        let at = |cam: &str, i: u32| {
            gt.queries
                .iter()
                .find(|x| x.pose_index == q.pose_index)
                .and_then(|x| x.overlap.get(cam).and_then(|v| v.iter().find(|e| e.0 == i)).map(|e| e.1))
        };
        let own = at("cam0_yaw0", t).unwrap_or(0.0);
        assert!(own > 0.7, "query {}: overlap with its reference {own}", q.pose_index);
        // The yaw-90 camera at the same place still overlaps (a 48 x 48 square of 64 x 48).
        let turned = at("cam6_yaw90", t).unwrap_or(0.0);
        assert!(turned > 0.5 && turned < own, "yaw 90: {turned}");
        // Far references overlap less than near ones.
        let far = q.overlap["cam0_yaw0"].iter().filter(|e| e.0.abs_diff(t) > 8).map(|e| e.1).fold(0.0f32, f32::max);
        assert!(far < own, "far {far} vs own {own}");
    }
    let m = Manifest::read(&dir.path().join(MANIFEST)).unwrap_or_else(|e| panic!("{e}"));
    assert!(m.files.contains_key("yellow/ground_truth.json"));
}
