//! End to end on a small textured scene: plan, render, resume, repair, shard and merge,
//! refuse conflicts, determinism across thread counts, ground truth.

use ref_capture::dataset::{Quiet, Shard, render_trajectory};
use ref_capture::truth::{GroundTruth, OverlapConfig, write_ground_truth};
use ref_dataset_format::manifest::{MANIFEST, Manifest};
use ref_testkit::fixture::{fixture, job};
use std::path::Path;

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
    // 240 colour images + 240 depth images + trajectory, rig, intrinsics, conditions, poses.
    assert_eq!(m.files.len(), 485, "{:?}", m.files.keys().take(5).collect::<Vec<_>>());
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

/// The true reference's yaw-0 overlap of every query, from a dataset whose reference and
/// query flights are flown under `reference` and `query`.
fn true_overlaps(reference: ref_conditions::Conditions, query: ref_conditions::Conditions) -> Vec<f32> {
    let f = fixture();
    let dir = tmp();
    let mut r = job(&f, dir.path(), false);
    r.conditions = reference;
    render_trajectory(&r, &Quiet).unwrap_or_else(|e| panic!("{e}"));
    let mut q = job(&f, dir.path(), true);
    q.conditions = query;
    render_trajectory(&q, &Quiet).unwrap_or_else(|e| panic!("{e}"));
    let path = write_ground_truth(dir.path(), "yellow", &f.surface, &OverlapConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let gt: GroundTruth =
        serde_json::from_slice(&std::fs::read(&path).unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    gt.queries
        .iter()
        .map(|q| {
            q.overlap.get("cam0_yaw0").and_then(|v| v.iter().find(|o| o.0 == q.true_reference)).map_or(0.0, |o| o.1)
        })
        .collect()
}

#[test]
fn ground_truth_uses_the_query_lens_and_flown_pose() {
    use ref_conditions::{CameraEffects, Conditions, RadTan, Viewpoint};
    let plain = true_overlaps(Conditions::default(), Conditions::default());
    // A strongly distorting lens on both flights: images and depth are warped alike, the
    // reprojection undistorts the query's pixels and distorts into the reference, so the true
    // references overlap about as much as without it (both images see a little more).
    let lens = Conditions {
        name: "lens".into(),
        camera: CameraEffects {
            distortion: Some(RadTan { k1: -0.2, k2: 0.05, p1: 0.001, p2: 0.0, k3: 0.0 }),
            ..CameraEffects::default()
        },
        ..Conditions::default()
    };
    let both = true_overlaps(lens.clone(), lens.clone());
    // The lens on the query alone: its wider view holds ground the pinhole reference cannot
    // see, so the fraction drops.
    let query_only = true_overlaps(Conditions::default(), lens);
    for ((p, b), q) in plain.iter().zip(&both).zip(&query_only) {
        assert!(*p > 0.5, "plain overlap {p}");
        assert!((p - b).abs() < 0.06, "overlap {b} with the lens on both flights vs {p} without");
        assert!(*q < *p - 0.05 && *q > 0.4, "overlap {q} with the lens on the query only vs {p}");
    }
    // Negative control: a query flown 30 m sideways overlaps its planned reference less.
    let shifted = true_overlaps(
        Conditions::default(),
        Conditions {
            name: "shift".into(),
            viewpoint: Viewpoint { lateral_offset_m: 30.0, ..Viewpoint::default() },
            ..Conditions::default()
        },
    );
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    assert!(mean(&shifted) < mean(&plain) - 0.1, "shifted {shifted:?} vs plain {plain:?}");
}
