//! End-to-end tests of the `ref-dataset` binary in temporary folders.

use ref_testkit as common;

use std::path::Path;
use std::process::{Command, Output};

use common::cli::code::{BUSY, DAMAGED, INPUT, OUTPUT, USAGE};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ref-dataset"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap_or_else(|e| panic!("cannot run ref-dataset: {e}"))
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(o.status.success(), "ref-dataset {args:?} failed: {}", stderr(&o));
    stdout(&o)
}

fn info_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["scene", "info", "--json"];
    all.extend_from_slice(args);
    serde_json::from_str(&ok(&all)).unwrap_or_else(|e| panic!("scene info {args:?}: bad JSON: {e}"))
}

#[test]
fn default_scene_info_describes_the_city() {
    let text = ok(&["scene", "info"]);
    assert!(text.contains("procedural city (seed 0)"), "{text}");
    let json = info_json(&[]);
    assert!(json["triangles"].as_u64().unwrap_or(0) > 10_000, "{json}");
    assert!(json["textures"].as_array().is_some_and(|t| !t.is_empty()));
    let size = &json["bounds"]["size_m"];
    assert!(size[0].as_f64().unwrap_or(0.0) > 100.0 && size[2].as_f64().unwrap_or(0.0) > 100.0, "{size}");
}

#[test]
fn scene_info_works_on_every_shared_asset() {
    let Some(assets) = common::asset("") else { return };
    let mut files = common::files_with_ext(&assets, &["gltf", "glb"]);
    let objs = common::files_with_ext(&assets, &["obj"]);
    assert!(!objs.is_empty());
    files.extend(objs.iter().cloned());
    for f in &files {
        let path = f.to_string_lossy().into_owned();
        let mut args = vec!["scene", "info", "--json", path.as_str()];
        if path.ends_with(".obj") {
            args.extend(["--up", "z"]);
        }
        let json: serde_json::Value = serde_json::from_str(&ok(&args)).unwrap_or_else(|e| panic!("{path}: {e}"));
        assert!(json["triangles"].as_u64().is_some(), "{path}");
        assert!(json["memory"]["total_bytes"].as_u64().is_some(), "{path}");
    }
    // Text form of a textured photogrammetry tile names its texture size.
    let tile = assets.join("helsinki/glb/Tile_+1997_+2684.glb");
    let text = ok(&["scene", "info", &tile.to_string_lossy()]);
    assert!(text.contains("4096x4096") && text.contains("triangles  45931"), "{text}");
}

#[test]
fn damaged_inputs_exit_3_with_one_clear_error() {
    for case in common::bad_cases::cases() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = (case.write)(dir.path());
        let o = run(&["scene", "info", &path.to_string_lossy()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(INPUT), "{}: exit code {:?}, stderr {err}", case.name, o.status.code());
        assert!(!err.contains("panicked"), "{}: panicked: {err}", case.name);
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        assert!(err.starts_with("error: ") && err.contains(&name), "{}: {err}", case.name);
        assert_eq!(err.trim_end().lines().count(), 1, "{}: one line expected: {err}", case.name);
        assert!(stdout(&o).is_empty(), "{}: nothing on stdout", case.name);
    }
}

#[test]
fn bad_arguments_exit_2() {
    for args in
        [&["scene", "info", "city:notanumber"][..], &["scene", "frobnicate"], &["scene", "synth", "--jpeg", "0"]]
    {
        let o = run(args);
        assert_eq!(o.status.code(), Some(USAGE), "{args:?}: {}", stderr(&o));
    }
}

fn synth(out: &Path, seed: &str, threads: &str) {
    let o = bin()
        .args(["scene", "synth", "--seed", seed, "--out", &out.to_string_lossy()])
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(o.status.success(), "synth failed: {}", stderr(&o));
}

#[test]
fn synth_writes_a_deterministic_glb_that_reimports_identically() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (a, b) = (dir.path().join("a.glb"), dir.path().join("sub/b.glb"));
    synth(&a, "3", "1");
    synth(&b, "3", "2");
    let (ba, bb) = (std::fs::read(&a).unwrap_or_default(), std::fs::read(&b).unwrap_or_default());
    assert!(!ba.is_empty());
    assert!(ba == bb, "the same seed must give byte-identical GLBs with 1 and 2 threads");
    // Nothing but the two outputs was left behind (no temporary files).
    let leftovers: Vec<_> =
        std::fs::read_dir(dir.path()).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
    assert_eq!(leftovers.len(), 2, "{leftovers:?}");

    // The GLB holds the same scene as the in-memory generator.
    let scene =
        ref_synth::generate(&ref_synth::CityConfig { seed: 3, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let back = ref_import::load(&a, &ref_import::ImportOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.triangle_count(), scene.triangle_count());
    assert_eq!(back.images.len(), scene.images.len());
    for (x, y) in back.images.iter().zip(&scene.images) {
        assert!(x.pixels == y.pixels, "PNG textures must round-trip losslessly");
    }
    let (p, q) =
        (back.bounds().unwrap_or_else(|| panic!("no bounds")), scene.bounds().unwrap_or_else(|| panic!("no bounds")));
    assert!(p.min.distance(q.min) < 1e-3 && p.max.distance(q.max) < 1e-3);
    let json = info_json(&[&a.to_string_lossy()]);
    assert_eq!(json["triangles"].as_u64(), Some(scene.triangle_count() as u64));

    // A different seed gives a different city.
    let c = dir.path().join("c.glb");
    synth(&c, "4", "2");
    assert!(std::fs::read(&c).unwrap_or_default() != ba);
}

#[test]
fn synth_into_an_unwritable_place_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, b"x").unwrap_or_else(|e| panic!("{e}"));
    let out = blocker.join("city.glb");
    let o = run(&["scene", "synth", "--out", &out.to_string_lossy()]);
    assert_eq!(o.status.code(), Some(OUTPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("file"), "{}", stderr(&o));
    let left: Vec<_> = std::fs::read_dir(dir.path()).into_iter().flatten().flatten().collect();
    assert_eq!(left.len(), 1, "only the blocking file may remain");
}

/// The default city passes the Khronos glTF validator with no errors and no warnings.
/// Needs Node.js and `npm ci` in tools/gltf-validate; skipped without them unless
/// `REF_REQUIRE_VALIDATOR=1` (CI).
#[test]
fn default_city_passes_the_khronos_validator() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tool = root.join("tools/gltf-validate");
    let have_node = Command::new("node").arg("--version").output().is_ok_and(|o| o.status.success());
    if !have_node || !tool.join("node_modules/gltf-validator").is_dir() {
        assert!(
            std::env::var("REF_REQUIRE_VALIDATOR").as_deref() != Ok("1"),
            "REF_REQUIRE_VALIDATOR=1 but node or tools/gltf-validate/node_modules is missing (run npm ci there)"
        );
        eprintln!("skipped: node or tools/gltf-validate/node_modules not found (cd tools/gltf-validate && npm ci)");
        return;
    }
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let glb = dir.path().join("city.glb");
    synth(&glb, "0", "2");
    let o = Command::new("node")
        .arg(tool.join("validate.mjs"))
        .arg("--strict")
        .arg(&glb)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let report = format!("{}{}", stdout(&o), stderr(&o));
    assert!(o.status.success(), "validator failed:\n{report}");
    assert!(report.contains("0 errors, 0 warnings"), "{report}");
}

#[test]
fn synth_tile_as_obj_round_trips_through_scene_info() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("tile.obj");
    let text = ok(&[
        "scene",
        "synth",
        "--kind",
        "tile",
        "--triangles",
        "2000",
        "--texture-px",
        "64",
        "--up",
        "z",
        "--out",
        &out.to_string_lossy(),
    ]);
    assert!(text.contains("2048 triangles"), "{text}");
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["tile.mtl", "tile.obj", "tile_0.png"], "OBJ, MTL and texture, no temporary folder");
    let z = info_json(&[&out.to_string_lossy(), "--up", "z"]);
    assert_eq!(z["triangles"].as_u64(), Some(2048));
    assert_eq!(z["textures"][0]["width"].as_u64(), Some(64));
    // Read back Z-up, the tile is flat in x-z (250 m) and low in y, as generated.
    let size = &z["bounds"]["size_m"];
    assert!(size[0].as_f64().unwrap_or(0.0) > 249.0 && size[1].as_f64().unwrap_or(99.0) < 20.0, "{size}");
}

#[test]
fn bench_render_reports_throughput_and_round_trips_its_views_file() {
    let Some(glb) = common::asset("khronos/BoxTextured/glTF-Binary/BoxTextured.glb") else { return };
    let glb = glb.to_string_lossy().into_owned();
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("tempdir: {e}"));
    let views = dir.path().join("views.json");
    let views_s = views.to_string_lossy().into_owned();
    let common_args = ["--size", "64x48", "--repeats", "1", "--altitude-m", "3", "--json"];
    let mut args = vec!["bench", "render", "--scene", glb.as_str(), "--write-views", views_s.as_str()];
    args.extend_from_slice(&common_args);
    let report: serde_json::Value = serde_json::from_str(&ok(&args)).unwrap_or_else(|e| panic!("bad JSON: {e}"));
    assert_eq!(report["views_per_rig_frame"], 8);
    assert_eq!(report["width"], 64);
    assert_eq!(report["samples"], 4);
    assert!(report["views_per_s"].as_f64().is_some_and(|v| v > 0.0), "{report}");
    assert!(
        report["triangles_rasterised_per_view"].as_f64().is_some_and(|v| v > 0.0),
        "the box must be in view: {report}"
    );

    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&views).unwrap_or_else(|e| panic!("views file: {e}")))
            .unwrap_or_else(|e| panic!("views JSON: {e}"));
    assert_eq!(file["views"].as_array().map(Vec::len), Some(8));
    assert_eq!(file["width"], 64);

    // The same cameras read back give the same work.
    let again: serde_json::Value =
        serde_json::from_str(&ok(&["bench", "render", "--views-file", views_s.as_str(), "--repeats", "1", "--json"]))
            .unwrap_or_else(|e| panic!("bad JSON: {e}"));
    for key in ["triangles_rasterised_per_view", "shader_invocations_per_view", "width", "height", "samples"] {
        assert_eq!(again[key], report[key], "{key}");
    }
}

#[test]
fn bench_render_rejects_bad_arguments_and_files() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("tempdir: {e}"));
    let missing = dir.path().join("missing.json");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"scene\": \"city\"}").unwrap_or_else(|e| panic!("write: {e}"));
    let cases: Vec<(Vec<String>, &str, i32)> = vec![
        (vec!["--size".into(), "0x48".into()], "--size", USAGE),
        (vec!["--size".into(), "640by480".into()], "--size", USAGE),
        (vec!["--samples".into(), "3".into()], "samples", USAGE),
        (vec!["--views-file".into(), missing.to_string_lossy().into_owned()], "missing.json", INPUT),
        (vec!["--views-file".into(), bad.to_string_lossy().into_owned()], "bad.json", INPUT),
    ];
    for (extra, needle, code) in cases {
        let mut args = vec!["bench".to_owned(), "render".to_owned(), "--repeats".to_owned(), "1".to_owned()];
        args.extend(extra);
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(&argv);
        assert_eq!(o.status.code(), Some(code), "{argv:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{argv:?}: {}", stderr(&o));
    }
}

#[test]
fn traj_plan_for_the_default_scene_reproduces_the_committed_files() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().display().to_string();
    let text = ok(&["traj", "plan", "--out-dir", &out]);
    assert!(text.contains("brown: 200 poses") && text.contains("yellow: 20 queries"), "{text}");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../trajectories");
    for name in ["brown.json", "yellow.json"] {
        let planned = std::fs::read_to_string(dir.path().join(name)).unwrap_or_default();
        let committed = std::fs::read_to_string(repo.join(name)).unwrap_or_default();
        assert!(
            planned == committed,
            "trajectories/{name} is not what `ref-dataset traj plan` writes; run it to update the file"
        );
    }
}

#[test]
fn render_writes_an_indexed_set_resumes_and_refuses_another_config() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("ds").display().to_string();
    let small = ["--size", "64x48", "--samples", "1", "--out", out.as_str()];
    let args = |extra: &[&'static str]| -> Vec<String> {
        ["render"].iter().chain(extra).chain(small.iter()).map(|s| s.to_string()).collect()
    };
    let run_args = |a: Vec<String>| run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let o = run_args(args(&["--traj", "brown", "--cams", "8", "--limit", "2"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("16 images rendered"), "{}", stdout(&o));
    let root = dir.path().join("ds");
    for rel in [
        "manifest.json",
        "brown/poses.csv",
        "brown/intrinsics.json",
        "brown/trajectory.json",
        "brown/rig.json",
        "brown/cam0_yaw0/00000.png",
        "brown/cam7_yaw180/00001.png",
        "brown/depth/cam6_yaw90/00001.depth.png",
    ] {
        assert!(root.join(rel).is_file(), "{rel} missing");
    }
    let intrinsics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root.join("brown/intrinsics.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    let fx = intrinsics["cameras"]["cam3_yaw45"]["fx_px"].as_f64().unwrap_or(0.0);
    assert!((fx - 40.0).abs() < 1e-3, "fx {fx} for 64 px at the rig's 77.32 degree FOV");
    let o = run_args(args(&["--traj", "brown", "--limit", "2"]));
    assert!(stdout(&o).contains("0 images rendered, 16 verified"), "{}", stdout(&o));
    // Another image size into the same folder: refused (exit 3), nothing touched.
    let before = std::fs::read(root.join("manifest.json")).unwrap_or_default();
    let o = run(&["render", "--traj", "brown", "--limit", "2", "--size", "32x24", "--samples", "1", "--out", &out]);
    assert_eq!(o.status.code(), Some(INPUT));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(root.join("manifest.json")).unwrap_or_default(), before);
}

#[test]
fn render_rejects_bad_input_with_its_exit_code() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("ds").display().to_string();
    let rig = dir.path().join("rig.json");
    std::fs::write(&rig, r#"{"cameras": [{"yaw": "45deg"}]}"#).unwrap_or_else(|e| panic!("{e}"));
    let rig = rig.display().to_string();
    let outside = dir.path().join("far.json");
    std::fs::write(
        &outside,
        r#"{"name": "far", "waypoints_m": [[0, 0], [5000, 0]], "altitude": {"above_ground": {"altitude_m": 120}},
            "spacing": {"count": {"count": 10}}, "heading": {"along_path": {}}}"#,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let outside = outside.display().to_string();
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, b"x").unwrap_or_else(|e| panic!("{e}"));
    let blocked = blocker.join("ds").display().to_string();
    let cases: [(&[&str], &str, i32); 6] = [
        (&["render", "--traj", "green", "--out", &out], "unknown trajectory", INPUT),
        (&["render", "--traj", "brown", "--cams", "9", "--out", &out], "--cams 9", USAGE),
        (&["render", "--traj", "brown", "--shard", "3/2", "--out", &out], "--shard '3/2'", USAGE),
        (&["render", "--traj", "brown", "--rig", &rig, "--out", &out], "unknown field `yaw`", INPUT),
        (&["render", "--traj", &outside, "--out", &out], "outside the scene bounds", INPUT),
        (&["render", "--traj", "brown", "--limit", "1", "--size", "32x24", "--out", &blocked], "file/ds", OUTPUT),
    ];
    for (args, want, code) in cases {
        let o = run(args);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: expected '{want}' in: {}", stderr(&o));
    }
    assert!(!dir.path().join("ds").exists(), "nothing written for bad input");
}

#[test]
fn traj_show_draws_the_map() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("map.png");
    ok(&["traj", "show", "--size", "300", "--out", &out.display().to_string()]);
    let bytes = std::fs::read(&out).unwrap_or_default();
    assert!(bytes.starts_with(b"\x89PNG"), "not a PNG");
}

#[test]
fn traj_plan_and_render_work_on_a_real_photogrammetry_tile() {
    let Some(tile) = common::asset("helsinki/glb/Tile_+1993_+2682.glb") else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let tile = tile.display().to_string();
    let plans = dir.path().join("plans").display().to_string();
    let text = ok(&["traj", "plan", "--scene", &tile, "--out-dir", &plans]);
    assert!(text.contains("brown: 200 poses"), "{text}");
    let brown = format!("{plans}/brown.json");
    let yellow = format!("{plans}/yellow.json");
    let out = dir.path().join("ds").display().to_string();
    let common_args = ["--scene", tile.as_str(), "--size", "64x48", "--samples", "1", "--out", out.as_str()];
    let mut a = vec!["render", "--traj", brown.as_str(), "--limit", "3"];
    a.extend(common_args);
    let text = ok(&a);
    assert!(text.contains("24 images rendered"), "{text}");
    // The query file finds its reference (brown.json) next to it.
    let mut a = vec!["render", "--traj", yellow.as_str(), "--limit", "1"];
    a.extend(common_args);
    let text = ok(&a);
    assert!(text.contains("1 images rendered"), "{text}");
}

#[test]
fn publish_verify_and_export_through_the_binary() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = dir.path().join("tiny");
    let out = ds.display().to_string();
    // A complete dataset: every brown pose at a small size, then the queries (ground truth).
    let small = ["--size", "32x24", "--samples", "1", "--out", out.as_str()];
    let mut a = vec!["render", "--traj", "brown"];
    a.extend(small);
    ok(&a);
    let mut a = vec!["render", "--traj", "yellow"];
    a.extend(small);
    assert!(ok(&a).contains("ground truth"));
    let tar = dir.path().join("tiny.tar.zst").display().to_string();
    let mcap = dir.path().join("tiny.mcap").display().to_string();
    let text = ok(&["publish", "--dataset", &out, "--out", &tar, "--out", &mcap]);
    assert!(text.contains("tiny.tar.zst") && text.contains("tiny.mcap"), "{text}");
    assert!(ok(&["verify", &tar]).contains("OK"));
    assert!(ok(&["verify", &mcap]).contains("OK"));
    assert!(ok(&["verify", &out]).contains("OK"));
    let colmap = dir.path().join("colmap").display().to_string();
    ok(&["export", "colmap", "--dataset", &out, "--out", &colmap]);
    let pairs = dir.path().join("pairs").display().to_string();
    ok(&["export", "pairs", "--dataset", &out, "--positives-only", "--out", &pairs]);
    assert!(dir.path().join("pairs/pairs-yellow-cam7_yaw180.txt").is_file());

    // Damage: a truncated archive and an edited dataset both exit 4 and name the problem.
    let bytes = std::fs::read(&tar).unwrap_or_default();
    std::fs::write(&tar, &bytes[..bytes.len() / 2]).unwrap_or_else(|e| panic!("{e}"));
    let o = run(&["verify", &tar]);
    assert_eq!(o.status.code(), Some(DAMAGED), "{}", stderr(&o));
    assert!(stderr(&o).contains("truncated") || stderr(&o).contains("missing"), "{}", stderr(&o));
    std::fs::write(ds.join("brown/cam5_yaw75/00010.png"), b"edited").unwrap_or_else(|e| panic!("{e}"));
    let o = run(&["publish", "--dataset", &out, "--out", &tar]);
    assert_eq!(o.status.code(), Some(DAMAGED));
    assert!(stderr(&o).contains("brown/cam5_yaw75/00010.png"), "{}", stderr(&o));
    let o = run(&["verify", &out]);
    assert_eq!(o.status.code(), Some(DAMAGED));
}

#[test]
fn extract_writes_feature_files_and_refuses_bad_input() {
    let Some(shared) = common::shared() else { return };
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = tmp.path().join("feats");
    let img = shared.join("golden/r2d2/input.png");
    let (img_s, out_s) = (img.to_string_lossy().into_owned(), out.to_string_lossy().into_owned());
    // SIFT needs no weights; the feature file reads back with the right header.
    ok(&["extract", "--method", "sift", &img_s, "--out", &out_s]);
    let f = ref_features::read_features(&out.join("input.png.sift.safetensors")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(f.header.method, "sift");
    assert_eq!((f.header.width, f.header.height), (256, 192));
    assert!(f.features.len() > 100 && f.features.dim == 128);
    // SIFT files carry orientation and octave: entries at one location differ in orientation.
    assert_eq!((f.features.orientations_deg.len(), f.features.octaves.len()), (f.features.len(), f.features.len()));
    let mut seen = std::collections::BTreeMap::new();
    for (k, a) in f.features.keypoints.iter().zip(&f.features.orientations_deg) {
        if let Some(other) = seen.insert((k.x.to_bits(), k.y.to_bits(), k.scale.to_bits()), *a) {
            assert_ne!(other, *a, "two entries at one location with one orientation");
        }
    }
    // R2D2 with the official weights: the golden default extraction (384 keypoints).
    let w = shared.join("weights/r2d2/r2d2_WASF_N16.pt").to_string_lossy().into_owned();
    let s = ok(&["extract", "--method", "r2d2", "--weights", &w, &img_s, "--out", &out_s]);
    assert!(s.contains("384 keypoints"), "{s}");
    // A checkpoint of another network, an unreadable image (exit 3), missing weights (2): named.
    let rord = shared.join("golden/d2net_rord/d2net_rord_random.pth").to_string_lossy().into_owned();
    let o = run(&["extract", "--method", "r2d2", "--weights", &rord, &img_s, "--out", &out_s]);
    assert_eq!(o.status.code(), Some(INPUT));
    assert!(
        stderr(&o).contains("d2net_rord_random.pth") && stderr(&o).contains("not a r2d2 checkpoint"),
        "{}",
        stderr(&o)
    );
    let bad = tmp.path().join("bad.png");
    std::fs::write(&bad, b"not an image").unwrap_or_else(|e| panic!("{e}"));
    let o = run(&["extract", "--method", "sift", &bad.to_string_lossy(), "--out", &out_s]);
    assert_eq!(o.status.code(), Some(INPUT));
    assert!(stderr(&o).contains("bad.png"), "{}", stderr(&o));
    assert!(!out.join("bad.png.sift.safetensors").exists());
    let o = run(&["extract", "--method", "r2d2", &img_s, "--out", &out_s]);
    assert_eq!(o.status.code(), Some(USAGE));
    assert!(stderr(&o).contains("--weights is required"), "{}", stderr(&o));
}

#[test]
fn eval_without_a_dataset_exits_3_naming_it() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let o = run(&["eval", "--method", "sift", "--dataset", &tmp.path().join("none").to_string_lossy()]);
    assert_eq!(o.status.code(), Some(INPUT));
    assert!(stderr(&o).contains("none"), "{}", stderr(&o));
}

#[test]
fn train_builds_the_ref_architecture_the_flags_give() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("k5.safetensors");
    let o = out.to_string_lossy().into_owned();
    let mut tiny = common::cli::TINY_TRAIN.to_vec();
    tiny[2] = "ref";
    tiny.extend(["--out", &o, "--fields", "2,3", "--dilations", "1,2", "--kernel", "5", "--group", "4"]);
    let mut first = tiny.clone();
    first.extend(["--steps", "1"]);
    ok(&first);
    let config =
        std::fs::read_to_string(dir.path().join("k5.safetensors.train/config.json")).unwrap_or_else(|e| panic!("{e}"));
    let config: serde_json::Value = serde_json::from_str(&config).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        config["arch"]["ref"],
        serde_json::json!({"fields": [2, 3], "dilations": [1, 2], "kernel": 5, "group": 4, "post_convs": 0})
    );
    // The checkpoint records it, and the extractor builds that network from the file alone.
    let bytes = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
    let header = u64::from_le_bytes(bytes[..8].try_into().unwrap_or_default()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + header]).unwrap_or_else(|e| panic!("{e}"));
    let meta: serde_json::Value =
        serde_json::from_str(header["__metadata__"]["ref_arch"].as_str().unwrap_or_default()).unwrap_or_default();
    assert_eq!(meta, serde_json::json!({"fields": [2, 3], "dilations": [1, 2], "kernel": 5, "group": 4}));
    // Any picture will do as the extractor's input: the run's loss plot.
    let img = dir.path().join("k5.safetensors.train/loss.png");
    let f = dir.path().join("f").to_string_lossy().into_owned();
    ok(&["extract", "--method", "ref", "--weights", &o, img.to_string_lossy().as_ref(), "--out", &f, "--top-k", "20"]);
    // Unpooled, a C4 network's descriptor holds 4 orientation channels for each of its 3 fields.
    let (img_s, fu) = (img.to_string_lossy(), dir.path().join("fu").to_string_lossy().into_owned());
    ok(&["extract", "--method", "ref", "--weights", &o, img_s.as_ref(), "--out", &fu, "--top-k", "20", "--unpooled"]);
    let pooled =
        ref_features::read_features(&Path::new(&f).join("loss.png.ref.safetensors")).unwrap_or_else(|e| panic!("{e}"));
    let unpooled =
        ref_features::read_features(&Path::new(&fu).join("loss.png.ref.safetensors")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((pooled.features.dim, unpooled.features.dim), (3, 12));
    // Another architecture on --resume is a clash, like any other changed setting.
    let mut resume: Vec<&str> = tiny.iter().map(|a| if *a == "5" { "3" } else { a }).collect();
    resume.extend(["--steps", "2", "--resume"]);
    let o2 = run(&resume);
    assert_eq!(o2.status.code(), Some(INPUT), "{}", stderr(&o2));
    assert!(stderr(&o2).contains("only --steps may change"), "{}", stderr(&o2));
    // ReF's settings are refused for RoRD-style; a layer count the dilations do not match, and
    // an even kernel, are refused before anything is written.
    for (args, says) in [
        (vec!["--arch", "rord-style", "--kernel", "5"], "settings of --arch ref"),
        (vec!["--arch", "rord-style", "--group", "4"], "settings of --arch ref"),
        (vec!["--arch", "rord-style", "--post-convs", "3"], "settings of --arch ref"),
        (vec!["--arch", "ref", "--mchan", "1"], "settings of --arch rord-style"),
        (vec!["--arch", "ref", "--fields", "4,8"], "give --dilations"),
        (vec!["--arch", "ref", "--kernel", "4"], "odd"),
    ] {
        let fresh = dir.path().join("x.safetensors").to_string_lossy().into_owned();
        let mut a = vec!["train", "--out", &fresh, "--steps", "1", "--quiet"];
        a.extend(args.iter().copied());
        let o = run(&a);
        assert_eq!(o.status.code(), Some(USAGE), "{a:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{a:?}: {}", stderr(&o));
        assert!(!dir.path().join("x.safetensors.train").exists());
    }
}

/// `--conditions random` trains on views under drawn flight conditions: recorded in the run's
/// config (and the tint off), a clash with `plain` on resume, refused for an unknown name.
#[test]
fn train_under_random_flight_conditions() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let o = dir.path().join("lit.safetensors").to_string_lossy().into_owned();
    let args = |steps: &'static str, conditions: &'static str, resume: bool| {
        let mut a = common::cli::TINY_TRAIN.to_vec();
        a.extend(["--out", o.as_str(), "--steps", steps, "--conditions", conditions]);
        if resume {
            a.push("--resume");
        }
        a
    };
    ok(&args("1", "random", false));
    let cfg =
        std::fs::read_to_string(dir.path().join("lit.safetensors.train/config.json")).unwrap_or_else(|e| panic!("{e}"));
    let cfg: serde_json::Value = serde_json::from_str(&cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg["data"]["conditions"]["enabled"], serde_json::json!(true), "{cfg}");
    assert_eq!(cfg["data"]["tint"]["enabled"], serde_json::json!(false), "{cfg}");
    let o2 = run(&args("2", "plain", true));
    assert_eq!(o2.status.code(), Some(INPUT), "{}", stderr(&o2));
    assert!(stderr(&o2).contains("only --steps may change"), "{}", stderr(&o2));
    ok(&args("2", "random", true));
    let fresh = dir.path().join("y.safetensors").to_string_lossy().into_owned();
    let o4 = run(&["train", "--arch", "ref", "--out", &fresh, "--conditions-ramp", "100", "--quiet"]);
    assert_eq!(o4.status.code(), Some(USAGE), "{}", stderr(&o4));
    assert!(stderr(&o4).contains("--conditions-ramp"), "{}", stderr(&o4));
    let o3 = run(&["train", "--arch", "ref", "--out", &fresh, "--conditions", "sunny", "--quiet"]);
    assert_eq!(o3.status.code(), Some(USAGE), "{}", stderr(&o3));
    assert!(stderr(&o3).contains("--conditions"), "{}", stderr(&o3));
}

/// `--init` fine-tunes: a run started from another run's checkpoint records the file's SHA-256
/// and says so in its checkpoint's label; the checkpoint decides the architecture (flags that
/// would change it, a ReF checkpoint for `--arch rord-style` and a missing file are refused
/// before anything is written), and `--resume` accepts only the file the run began from.
/// `--rotation full` draws RoRD-style's rotations over the whole circle from the first step;
/// `--rotation-step-deg` widens the adaptive range faster.
#[test]
fn train_init_fine_tunes_from_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let train = |out: &str, steps: &'static str, extra: &[&str]| {
        let mut a = common::cli::TINY_TRAIN.to_vec();
        a.extend(["--out", out, "--steps", steps]);
        a.extend(extra.iter().copied());
        run(&a)
    };
    let (base, tuned) = (path("base.safetensors"), path("tuned.safetensors"));
    let o = train(&base, "1", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = train(&tuned, "1", &["--init", &base, "--rotation", "full"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(dir.path().join("tuned.safetensors.train/config.json"))
        .unwrap_or_else(|e| panic!("{e}"));
    let cfg: serde_json::Value = serde_json::from_str(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let (sha, _) = ref_dataset_format::hash::sha256_file(Path::new(&base)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg["init"]["sha256"], serde_json::json!(sha), "{cfg}");
    assert_eq!(cfg["data"]["rotation"]["adaptive"], serde_json::Value::Null, "--rotation full: {cfg}");
    assert_eq!(cfg["data"]["rotation"]["ramp_pairs"], serde_json::json!(0), "{cfg}");
    let ck = ref_weights::load(Path::new(&tuned)).unwrap_or_else(|e| panic!("{e}"));
    let label = ck.extra.get("label").and_then(|v| v.as_str()).unwrap_or_default().to_string();
    assert!(label.contains("fine-tuned from base.safetensors"), "{label}");
    // A run from scratch records no init.
    let cfg0 = std::fs::read_to_string(dir.path().join("base.safetensors.train/config.json")).unwrap_or_default();
    assert!(!cfg0.contains("\"init\""), "{cfg0}");
    // Resumed: the same file is fine, another is refused, and a run from scratch takes none.
    let o = train(&tuned, "2", &["--init", &base, "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights");
    let rord = shipped.join("rord-style.safetensors").to_string_lossy().into_owned();
    let o = train(&tuned, "3", &["--init", &rord, "--resume"]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("fine-tuned from"), "{}", stderr(&o));
    let o = train(&base, "2", &["--init", &rord, "--resume"]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("random weights"), "{}", stderr(&o));
    // Refused before anything is written.
    let refmodel = shipped.join("ref.safetensors").to_string_lossy().into_owned();
    let missing = path("none.safetensors");
    for (extra, code, says) in [
        (vec!["--init", base.as_str(), "--mchan", "1"], USAGE, "leave them out"),
        (vec!["--init", refmodel.as_str()], USAGE, "holds a ref network"),
        (vec!["--init", missing.as_str()], INPUT, "none.safetensors"),
    ] {
        let fresh = path("x.safetensors");
        let o = train(&fresh, "1", &extra);
        assert_eq!(o.status.code(), Some(code), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{extra:?}: {}", stderr(&o));
        assert!(!dir.path().join("x.safetensors.train").exists(), "{extra:?}");
    }
    for (extra, says) in [
        (vec!["--arch", "ref", "--rotation", "full"], "--rotation"),
        (vec!["--arch", "rord-style", "--rotation", "full", "--rotation-step-deg", "2"], "--rotation-step-deg"),
        (vec!["--arch", "rord-style", "--rotation-step-deg", "0"], "above 0"),
    ] {
        let fresh = path("x.safetensors");
        let mut a = vec!["train", "--out", fresh.as_str(), "--quiet"];
        a.extend(extra.iter().copied());
        let o = run(&a);
        assert_eq!(o.status.code(), Some(USAGE), "{a:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{a:?}: {}", stderr(&o));
        assert!(!dir.path().join("x.safetensors.train").exists(), "{a:?}");
    }
    // A faster adaptive range is recorded in the config.
    let quick = path("quick.safetensors");
    let o = train(&quick, "1", &["--init", &base, "--rotation-step-deg", "1.5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(dir.path().join("quick.safetensors.train/config.json")).unwrap_or_default();
    let cfg: serde_json::Value = serde_json::from_str(&cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg["data"]["rotation"]["adaptive"]["step_deg"], serde_json::json!(1.5), "{cfg}");
}

#[test]
fn train_checkpoints_resumes_and_refuses_a_clash() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("tiny.safetensors");
    let o = out.to_string_lossy().into_owned();
    let mut tiny = common::cli::TINY_TRAIN.to_vec();
    tiny.extend(["--out", &o]);
    let mut first = tiny.to_vec();
    first.extend(["--steps", "2"]);
    ok(&first);
    let state = dir.path().join("tiny.safetensors.train");
    let log = |p: &Path| std::fs::read_to_string(p.join("log.jsonl")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log(&state).lines().count(), 2);
    assert!(log(&state).contains("\"rotation_range_deg\":0.0"), "RoRD-style's adaptive range starts at 0");
    assert!(state.join("loss.svg").is_file() && state.join("config.json").is_file());
    // Again without --resume: refused, nothing touched.
    let before = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
    let o2 = run(&first);
    assert_eq!(o2.status.code(), Some(INPUT), "{}", stderr(&o2));
    assert!(stderr(&o2).contains("--resume"), "{}", stderr(&o2));
    assert_eq!(std::fs::read(&out).unwrap_or_else(|e| panic!("{e}")), before);
    // --resume continues to step 3 with the same first two log lines.
    let two = log(&state);
    let mut resume = tiny.to_vec();
    resume.extend(["--steps", "3", "--resume"]);
    ok(&resume);
    let three = log(&state);
    assert_eq!(three.lines().count(), 3);
    let strip = |l: &str| l.split("\"seconds\"").next().unwrap_or_default().to_string();
    assert_eq!(two.lines().map(strip).collect::<Vec<_>>(), three.lines().take(2).map(strip).collect::<Vec<_>>());
    // Another setting on --resume is a clash.
    let mut clash = resume.clone();
    clash.extend(["--lr", "0.01"]);
    let o3 = run(&clash);
    assert_eq!(o3.status.code(), Some(INPUT), "{}", stderr(&o3));
    // A removed inference checkpoint is written again from the state, the same bytes.
    let written = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_file(&out).unwrap_or_else(|e| panic!("{e}"));
    let o5 = run(&resume);
    assert!(o5.status.success() && stderr(&o5).contains("rewritten"), "{}", stderr(&o5));
    assert_eq!(std::fs::read(&out).unwrap_or_else(|e| panic!("{e}")), written);
    assert_eq!(log(&state), three, "rewriting trains nothing");
    // A damaged state (one mantissa bit of its first tensor value, or a log line) is refused on
    // resume, exit 4, naming the file, and nothing is written.
    let state_file = state.join("state.safetensors");
    let good = std::fs::read(&state_file).unwrap_or_else(|e| panic!("{e}"));
    let header = u64::from_le_bytes(good[..8].try_into().unwrap_or_default()) as usize;
    let mut flipped = good.clone();
    flipped[8 + header] ^= 1;
    let good_log = log(&state);
    let mut first: serde_json::Value =
        serde_json::from_str(good_log.lines().next().unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    first["total"] = serde_json::json!(first["total"].as_f64().unwrap_or_default() + 0.5);
    let damaged_log = good_log.replacen(good_log.lines().next().unwrap_or_default(), &first.to_string(), 1);
    assert_ne!(damaged_log, good_log);
    for (file, bytes, other) in [
        (state_file.clone(), flipped, None),
        (state.join("log.jsonl"), damaged_log.into_bytes(), Some(good_log.clone().into_bytes())),
    ] {
        let saved = other.unwrap_or_else(|| good.clone());
        std::fs::write(&file, &bytes).unwrap_or_else(|e| panic!("{e}"));
        let o = run(&resume);
        assert_eq!(o.status.code(), Some(DAMAGED), "{}", stderr(&o));
        assert!(stderr(&o).contains("state.safetensors") && stderr(&o).contains("damaged"), "{}", stderr(&o));
        assert_eq!(std::fs::read(&out).unwrap_or_else(|e| panic!("{e}")), written);
        std::fs::write(&file, saved).unwrap_or_else(|e| panic!("{e}"));
    }
    ok(&resume);
    assert_eq!(std::fs::read(&out).unwrap_or_else(|e| panic!("{e}")), written, "restored: resumes as before");
    // A run started under another recipe (here: another learning rate in its config.json)
    // resumes with its own settings.
    let cfg_path = state.join("config.json");
    let cfg = std::fs::read_to_string(&cfg_path).unwrap_or_else(|e| panic!("{e}"));
    assert!(cfg.contains("\"lr\": 0.0005,"), "{cfg}");
    std::fs::write(&cfg_path, cfg.replace("\"lr\": 0.0005,", "\"lr\": 0.0004,")).unwrap_or_else(|e| panic!("{e}"));
    let mut four = tiny.to_vec();
    four.extend(["--steps", "4", "--resume"]);
    ok(&four);
    assert_eq!(log(&state).lines().count(), 4);
    assert!(std::fs::read_to_string(&cfg_path).unwrap_or_default().contains("\"lr\": 0.0004,"));
    // ... and --arch must still name its network.
    let mut other = four.clone();
    other[2] = "ref";
    let o6 = run(&other);
    assert_eq!(o6.status.code(), Some(INPUT), "{}", stderr(&o6));
    assert!(stderr(&o6).contains("trains rord-style"), "{}", stderr(&o6));
    // The result is a checkpoint the benchmark loads, labelled RoRD-style.
    if let Some(shared) = common::shared() {
        let feats = dir.path().join("feats");
        let img = shared.join("golden/r2d2/input.png");
        let f = feats.to_string_lossy().into_owned();
        ok(&[
            "extract",
            "--method",
            "rord",
            "--weights",
            &o,
            img.to_string_lossy().as_ref(),
            "--out",
            &f,
            "--top-k",
            "50",
        ]);
        assert!(feats.join("input.png.rord-style.safetensors").is_file(), "features are named rord-style");
    }
    // Bad output name: a usage error.
    let bad = dir.path().join("x.bin").to_string_lossy().into_owned();
    let o4 = run(&["train", "--arch", "ref", "--out", &bad, "--steps", "1", "--quiet"]);
    assert_eq!(o4.status.code(), Some(USAGE));
    assert!(stderr(&o4).contains("x.bin"), "{}", stderr(&o4));
}

#[test]
fn names_that_leave_the_dataset_and_inputs_a_command_cannot_use_are_refused() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    // A trajectory named ".." would write beside the dataset: refused before anything is made.
    let traj = tmp.path().join("t.json");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../trajectories/brown.json"))
        .unwrap_or_else(|e| panic!("{e}"))
        .replacen("\"name\": \"brown\"", "\"name\": \"..\"", 1);
    std::fs::write(&traj, text).unwrap_or_else(|e| panic!("{e}"));
    let out = tmp.path().join("ds");
    let o = run(&["render", "--traj", &traj.to_string_lossy(), "--out", &out.to_string_lossy(), "--limit", "1"]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("'..'") && stderr(&o).contains("folder"), "{}", stderr(&o));
    assert!(!out.exists() && std::fs::read_dir(tmp.path()).map(|d| d.count()).unwrap_or(0) == 1);
    // scene synth writes GLB or OBJ only, so an .fbx name would hold GLB bytes.
    let fbx = tmp.path().join("x.fbx");
    let o = run(&["scene", "synth", "--out", &fbx.to_string_lossy()]);
    assert_eq!(o.status.code(), Some(USAGE));
    assert!(stderr(&o).contains("x.fbx") && stderr(&o).contains(".glb or .obj"), "{}", stderr(&o));
    assert!(!fbx.exists());
    // --resume with no run to resume is an error, not a fresh start.
    let w = tmp.path().join("w.safetensors");
    let o = run(&["train", "--arch", "ref", "--out", &w.to_string_lossy(), "--steps", "1", "--resume", "--quiet"]);
    assert_eq!(o.status.code(), Some(INPUT));
    assert!(stderr(&o).contains("no training state to resume"), "{}", stderr(&o));
    // Weights for a network no method uses are not ignored.
    let o = run(&["match", "a.png", "b.png", "--method", "sift", "--weights", "ref=x.safetensors", "--out", "p.png"]);
    assert_eq!(o.status.code(), Some(USAGE));
    assert!(stderr(&o).contains("--weights ref=") && stderr(&o).contains("no network"), "{}", stderr(&o));
}

#[test]
fn completions_man_pages_and_json_reports() {
    let bash = ok(&["completions", "bash"]);
    assert!(bash.contains("ref-dataset") && bash.contains("render") && bash.contains("--traj"), "{bash}");
    let man = ok(&["man"]);
    assert!(man.contains(".TH ref-dataset 1") && man.contains("eval"), "{man}");
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    ok(&["man", "--out", &tmp.path().to_string_lossy()]);
    for page in ["ref-dataset.1", "ref-dataset-render.1", "ref-dataset-eval.1", "ref-dataset-methods.1"] {
        let text = std::fs::read_to_string(tmp.path().join(page)).unwrap_or_else(|e| panic!("{page}: {e}"));
        assert!(text.starts_with(".ie") && text.contains(".TH"), "{page}");
    }
    let methods: serde_json::Value =
        serde_json::from_str(&ok(&["methods", "--json"])).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = methods.as_array().into_iter().flatten().filter_map(|m| m["name"].as_str()).collect();
    assert_eq!(
        names,
        [
            "ref",
            "rord-style",
            "r2d2",
            "sift",
            "ensemble",
            "ref-rotation-prior",
            "ref-undilated",
            "ref-c4-undilated",
            "ref-c16-undilated",
            "ref-post3-undilated"
        ]
    );
    assert_eq!(methods[4]["extractors"].as_array().map(Vec::len), Some(2), "the ensemble pools two extractors");
    // The ablation presets name their own shipped networks.
    for (k, file) in [
        (6, "ref-undilated.safetensors"),
        (7, "ref-c4-undilated.safetensors"),
        (8, "ref-c16-undilated.safetensors"),
        (9, "ref-post3-undilated.safetensors"),
    ] {
        let w = methods[k]["default_weights"][0].as_str().unwrap_or_default();
        assert!(w.ends_with(file), "{}: {w}", methods[k]["name"]);
    }
    // A dataset verified as JSON.
    let ds = tmp.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["verify", "--json", &ds.to_string_lossy()])).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((v["kind"].as_str(), v["ok"].as_bool()), (Some("dataset"), Some(true)), "{v}");
    assert!(v["summary"]["files"].as_u64().unwrap_or(0) > 400, "{v}");
}

#[test]
fn a_folder_in_use_is_refused_and_a_killed_runs_lock_is_taken_over() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = tmp.path().join("ds");
    let o = out.to_string_lossy().into_owned();
    let render = ["render", "--traj", "brown", "--size", "32x24", "--samples", "1", "--limit", "3", "--out", &o];
    // Two renders into one folder at once: exactly one runs, the other names the holder.
    let spawn = || bin().args(render).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn();
    let (a, b) = (spawn(), spawn());
    let (a, b) = (a.and_then(|c| c.wait_with_output()), b.and_then(|c| c.wait_with_output()));
    let (a, b) = (a.unwrap_or_else(|e| panic!("{e}")), b.unwrap_or_else(|e| panic!("{e}")));
    let codes = [a.status.code(), b.status.code()];
    assert!(codes.contains(&Some(0)), "neither ran: {} / {}", stderr(&a), stderr(&b));
    if codes.contains(&Some(BUSY)) {
        let loser = if a.status.success() { &b } else { &a };
        assert!(
            stderr(loser).contains("in use by `ref-dataset render") && stderr(loser).contains("process"),
            "{}",
            stderr(loser)
        );
    }
    assert!(!out.join(".ref-dataset.lock").exists(), "the lock is released");
    // A lock held by a live process (this test) refuses; one of a process that is gone is taken over.
    let lock = out.join(".ref-dataset.lock");
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default().trim().to_owned();
    std::fs::write(&lock, format!("pid={}\nhost={host}\ncommand=test\n", std::process::id()))
        .unwrap_or_else(|e| panic!("{e}"));
    let r = run(&render);
    assert_eq!(r.status.code(), Some(BUSY), "{}", stderr(&r));
    assert!(stderr(&r).contains("in use by `test`"), "{}", stderr(&r));
    let mut child = std::process::Command::new("true").spawn().unwrap_or_else(|e| panic!("{e}"));
    let dead = child.id();
    let _ = child.wait();
    std::fs::write(&lock, format!("pid={dead}\nhost={host}\ncommand=killed render\n"))
        .unwrap_or_else(|e| panic!("{e}"));
    let r = run(&render);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("took over the lock of `killed render`"), "{}", stderr(&r));
    assert!(!lock.exists());
}

#[test]
fn extract_takes_a_whole_dataset_without_collisions_and_resumes() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let feats = tmp.path().join("feats");
    let (d, f) = (ds.to_string_lossy().into_owned(), feats.to_string_lossy().into_owned());
    let extract = || -> serde_json::Value {
        let args = ["extract", "--method", "sift", "--dataset", &d, "--out", &f, "--top-k", "64", "--json"];
        serde_json::from_str(&ok(&args)).unwrap_or_else(|e| panic!("{e}"))
    };
    let first = extract();
    let images = first["images"].as_u64().unwrap_or(0);
    assert_eq!(images, 8 * 30 + 4, "every colour image of brown and yellow: {first}");
    assert_eq!(first["extracted"].as_u64(), Some(images));
    // Same file names in two camera folders: mirrored, not collided.
    for rel in ["brown/cam0_yaw0/00003.png", "brown/cam3_yaw45/00003.png"] {
        let file = feats.join(format!("{rel}.sift.safetensors"));
        let h = ref_features::read_features(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(h.header.image.ends_with(rel), "{}", h.header.image);
    }
    // A second run keeps every file.
    let again = extract();
    assert_eq!((again["extracted"].as_u64(), again["kept"].as_u64()), (Some(0), Some(images)));
    // Listed images from two folders are named relative to the folder they share.
    let two = tmp.path().join("two");
    let a = ds.join("brown/cam0_yaw0/00003.png").to_string_lossy().into_owned();
    let b = ds.join("brown/cam3_yaw45/00003.png").to_string_lossy().into_owned();
    ok(&["extract", "--method", "sift", &a, &b, "--out", &two.to_string_lossy(), "--top-k", "16"]);
    assert!(two.join("cam0_yaw0/00003.png.sift.safetensors").is_file());
    assert!(two.join("cam3_yaw45/00003.png.sift.safetensors").is_file());
}

/// sha256 of `render --traj brown --cams 2 --limit 1 --size 96x72 --samples 4` images
/// (cam0, cam1) written by the renderer before flight conditions existed (commit c603d86):
/// the `identical` preset must keep reproducing them byte for byte.
const PLAIN_IMAGES_SHA256: [(&str, &str); 2] =
    [("brown/cam0_yaw0/00000.png", PLAIN_CAM0), ("brown/cam1_yaw15/00000.png", PLAIN_CAM1)];
const PLAIN_CAM0: &str = "e4f3592b4c6bbc2b324df261910ab3bbc417736b4c9d30943e105f26c2e1262f";
const PLAIN_CAM1: &str = "df8a3d07b32eba3db16272827b731e4147a1ff2086b99b14464ec9ac3235e40d";

fn sha256_hex(path: &Path) -> String {
    ref_dataset_format::hash::sha256_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).0
}

#[test]
fn identical_conditions_reproduce_the_plain_images_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let render = |sub: &str, conditions: Option<&str>| {
        let out = dir.path().join(sub).display().to_string();
        let mut args =
            vec!["render", "--traj", "brown", "--cams", "2", "--limit", "1", "--size", "96x72", "--out", &out];
        if let Some(c) = conditions {
            args.extend(["--conditions", c]);
        }
        ok(&args);
        dir.path().join(sub)
    };
    let plain = render("identical", Some("identical"));
    for (rel, want) in PLAIN_IMAGES_SHA256 {
        assert_eq!(sha256_hex(&plain.join(rel)), want, "{rel}");
    }
    // Negative control: the default (revisit, whose reference flight is lit's) changes them.
    let default = render("default", None);
    assert_ne!(sha256_hex(&default.join(PLAIN_IMAGES_SHA256[0].0)), PLAIN_IMAGES_SHA256[0].1);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(default.join("manifest.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(manifest["trajectories"]["brown"]["conditions"]["name"], "revisit/reference");
}

#[test]
fn conditions_are_listed_recorded_and_deterministic() {
    let list: serde_json::Value =
        serde_json::from_str(&ok(&["conditions", "list", "--json"])).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = list.as_array().map_or(vec![], |a| a.iter().filter_map(|p| p["name"].as_str()).collect());
    for want in [
        "identical",
        "lit",
        "time-of-day",
        "exposure",
        "noise",
        "blur",
        "jpeg",
        "altitude",
        "attitude",
        "haze",
        "revisit",
        "hard",
    ] {
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    assert!(ok(&["conditions", "list"]).contains("revisit:"));
    // `show` writes a file that `render --conditions` takes back.
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let file = dir.path().join("revisit.toml");
    std::fs::write(&file, ok(&["conditions", "show", "revisit"])).unwrap_or_else(|e| panic!("{e}"));
    let file = file.display().to_string();
    let render = |sub: &str, conditions: &str, threads: &str| {
        let out = dir.path().join(sub).display().to_string();
        for traj in ["brown", "yellow"] {
            let o = bin()
                .args(["render", "--traj", traj, "--cams", if traj == "brown" { "2" } else { "1" }])
                .args(["--limit", "1", "--size", "96x72", "--conditions", conditions, "--out", &out])
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(o.status.success(), "{traj} {conditions}: {}", stderr(&o));
        }
        dir.path().join(sub)
    };
    let a = render("a", "revisit", "1");
    let b = render("b", &file, "2");
    for rel in ["brown/cam0_yaw0/00000.png", "brown/cam1_yaw15/00000.png", "yellow/poses.csv"] {
        assert_eq!(sha256_hex(&a.join(rel)), sha256_hex(&b.join(rel)), "{rel}: same conditions, same bytes");
    }
    // A dataset's own conditions.json re-renders the flight exactly.
    let again = dir.path().join("again").display().to_string();
    let recorded = a.join("yellow/conditions.json").display().to_string();
    ok(&["render", "--traj", "yellow", "--limit", "1", "--size", "96x72", "--conditions", &recorded, "--out", &again]);
    let first_query = |d: &Path| {
        let cam = d.join("yellow/cam0_yaw0");
        let name = std::fs::read_dir(&cam).ok().and_then(|mut r| r.next()).and_then(|e| e.ok()).map(|e| e.path());
        name.map(|p| sha256_hex(&p)).unwrap_or_default()
    };
    assert_eq!(first_query(&a), first_query(&dir.path().join("again")));
    let yellow = std::fs::read_dir(a.join("yellow/cam0_yaw0")).map_or(0, |d| d.count());
    assert_eq!(yellow, 1);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("manifest.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(manifest["trajectories"]["brown"]["conditions"]["name"], "revisit/reference");
    assert_eq!(manifest["trajectories"]["yellow"]["conditions"]["name"], "revisit/query");
    assert_eq!(manifest["trajectories"]["yellow"]["conditions"]["camera"]["codec"]["quality"], 80);
    // Other conditions into the same folder: refused, as another rig would be (hard's
    // reference flight is revisit's, so the reference is accepted as already rendered).
    let out = a.display().to_string();
    let o = run(&[
        "render",
        "--traj",
        "brown",
        "--cams",
        "2",
        "--limit",
        "1",
        "--size",
        "96x72",
        "--conditions",
        "hard",
        "--out",
        &out,
    ]);
    assert!(o.status.success() && stdout(&o).contains("0 images rendered"), "{}", stdout(&o));
    let o =
        run(&["render", "--traj", "yellow", "--limit", "1", "--size", "96x72", "--conditions", "hard", "--out", &out]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    // The query's poses are the flown ones (altitude x1.2, attitude jitter), not the plan.
    let flown = std::fs::read_to_string(a.join("yellow/poses.csv")).unwrap_or_default();
    let plain_dir = dir.path().join("plain").display().to_string();
    ok(&[
        "render",
        "--traj",
        "yellow",
        "--limit",
        "1",
        "--size",
        "96x72",
        "--conditions",
        "identical",
        "--out",
        &plain_dir,
    ]);
    let planned = std::fs::read_to_string(dir.path().join("plain/yellow/poses.csv")).unwrap_or_default();
    assert_ne!(flown, planned);
}

#[test]
fn bad_conditions_exit_3_and_render_nothing() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("ds").display().to_string();
    let cases = [
        ("unknown.toml", "[query.camera]\nexposure = 1.0\n", "unknown field `exposure`"),
        ("nan.toml", "[query.camera]\nexposure_ev = nan\n", "query.camera.exposure_ev"),
        ("range.json", r#"{"viewpoint": {"altitude_ratio": 9}}"#, "conditions.viewpoint.altitude_ratio"),
        ("negative.toml", "[reference.camera]\nexposure_time_s = -0.001\n", "reference.camera.exposure_time_s"),
        (
            "night.toml",
            "[reference.light]\nmodel = \"sun\"\nsun = { latitude_deg = 60.0, day_of_year = 355, solar_time_h = 23.0 }\n",
            "elevation_deg",
        ),
        ("broken.json", "{", "broken.json"),
    ];
    for (name, text, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
        let o = run(&[
            "render",
            "--traj",
            "brown",
            "--limit",
            "1",
            "--size",
            "32x24",
            "--conditions",
            &path.display().to_string(),
            "--out",
            &out,
        ]);
        assert_eq!(o.status.code(), Some(INPUT), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{name}: expected '{want}' in {}", stderr(&o));
    }
    let o = run(&["render", "--traj", "brown", "--conditions", "dusk-ish", "--out", &out]);
    assert_eq!(o.status.code(), Some(USAGE));
    assert!(stderr(&o).contains("conditions list"), "{}", stderr(&o));
    assert!(!dir.path().join("ds").exists(), "nothing written for bad conditions");
}

#[test]
fn traj_plan_benchmark_preset_has_100_queries() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().display().to_string();
    let text = ok(&["traj", "plan", "--preset", "benchmark", "--out-dir", &out]);
    assert!(text.contains("yellow: 100 queries"), "{text}");
    assert!(text.contains("brown: 500 poses"), "{text}");
    let yellow: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("yellow.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(yellow["spacing"]["count"]["count"], 100);
}

/// Runs the binary, killing it after `limit`: a read without end fails the test instead of
/// hanging it.
fn run_bounded(args: &[&str], limit: std::time::Duration) -> Output {
    let mut child = bin()
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let start = std::time::Instant::now();
    while child.try_wait().ok().flatten().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("ref-dataset {args:?} still running after {limit:?}: an unbounded read?");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn special_files_in_datasets_and_checkpoints_are_refused_not_read() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    common::fixture::tiny_dataset(&ds);
    let d = ds.to_string_lossy().into_owned();
    let limit = std::time::Duration::from_secs(120);
    // One image of the dataset becomes a link to /dev/zero (its size reads as 0, its content
    // never ends).
    let image = ds.join("brown/cam0_yaw0/00003.png");
    assert!(image.is_file());
    std::fs::remove_file(&image).unwrap_or_else(|e| panic!("{e}"));
    std::os::unix::fs::symlink("/dev/zero", &image).unwrap_or_else(|e| panic!("{e}"));
    let out = |n: &str| tmp.path().join(n).to_string_lossy().into_owned();
    // Checking the dataset against its manifest (every command but `eval --no-verify`) finds
    // it damaged (4); reading the image without that check is an input error (3).
    let commands: Vec<(Vec<String>, i32)> = [
        (vec!["verify", d.as_str()], DAMAGED),
        (vec!["publish", "--dataset", d.as_str(), "--out", &out("x.tar.zst")], DAMAGED),
        (vec!["export", "colmap", "--dataset", d.as_str(), "--out", &out("colmap")], DAMAGED),
        (vec!["eval", "--dataset", d.as_str(), "--out", &out("res"), "--method", "sift"], DAMAGED),
        (vec!["eval", "--dataset", d.as_str(), "--out", &out("res"), "--method", "sift", "--no-verify"], INPUT),
        (vec!["extract", "--dataset", d.as_str(), "--out", &out("feats"), "--method", "sift"], DAMAGED),
    ]
    .iter()
    .map(|(a, c)| (a.iter().map(|s| (*s).to_owned()).collect(), *c))
    .collect();
    for (args, code) in &commands {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run_bounded(&a, limit);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(*code), "{a:?}: {e}");
        assert!(e.contains("00003.png") && e.contains("not a regular file"), "{a:?}: {e}");
        assert!(!e.contains("panicked"), "{a:?}: {e}");
    }
    // A checkpoint that is a link to /dev/zero.
    let ck = tmp.path().join("w.safetensors");
    std::os::unix::fs::symlink("/dev/zero", &ck).unwrap_or_else(|e| panic!("{e}"));
    let png = ds.join("brown/cam0_yaw0/00004.png").to_string_lossy().into_owned();
    let c = ck.to_string_lossy().into_owned();
    let o = run_bounded(&["extract", "--method", "ref", "--weights", &c, &png, "--out", &out("f2")], limit);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("w.safetensors") && stderr(&o).contains("not a regular file"), "{}", stderr(&o));
}

#[test]
fn errors_are_one_line_with_the_position_and_no_repeated_clause() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
        p.to_string_lossy().into_owned()
    };
    let out = tmp.path().join("ds").to_string_lossy().into_owned();
    let picture = tmp.path().join("matches.svg").to_string_lossy().into_owned();
    let rig = write("r.toml", "[model]\nwidth = \"x\"\n");
    let traj = write("t.toml", "name = \"t\"\nwaypoints_m = [[0,0],[1,\n");
    let cond = write("c.toml", "[x\n");
    let method = write("m.toml", "\n[extractor\n");
    let cases: [(Vec<&str>, &str); 4] = [
        (vec!["render", "--traj", "brown", "--rig", &rig, "--out", &out, "--limit", "1"], "line 2, column 9"),
        (vec!["render", "--traj", &traj, "--out", &out, "--limit", "1"], "line 2, column 25"),
        (vec!["render", "--traj", "brown", "--conditions", &cond, "--out", &out, "--limit", "1"], "line 1, column 3"),
        (vec!["match", "a.png", "b.png", "--method", &method, "--out", &picture], "line 2, column 11"),
    ];
    for (args, position) in &cases {
        let o = run(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(INPUT), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: not one line: {e}");
        assert!(e.contains(position), "{args:?}: no {position}: {e}");
    }
    // An empty scene: the cause is said once.
    let empty = write("e.obj", "v 0 0 0\n");
    let o = run(&["scene", "info", &empty]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(INPUT), "{e}");
    assert_eq!(e.matches("scene is empty").count(), 1, "{e}");
}

#[test]
fn a_state_from_before_checksums_resumes_with_a_warning() {
    // The shipped weights' training states were written before states carried a checksum.
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights");
    let out = tmp.path().join("rord-style.safetensors");
    std::fs::copy(weights.join("rord-style.safetensors"), &out).unwrap_or_else(|e| panic!("{e}"));
    let state = tmp.path().join("rord-style.safetensors.train");
    std::fs::create_dir(&state).unwrap_or_else(|e| panic!("{e}"));
    for f in ["config.json", "log.jsonl", "state.safetensors"] {
        std::fs::copy(weights.join("rord-style.safetensors.train").join(f), state.join(f))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let before = std::fs::read(&out).unwrap_or_default();
    let o = run(&["train", "--arch", "rord-style", "--out", &out.to_string_lossy(), "--steps", "1", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("resumed unverified"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap_or_default(), before, "nothing trained: the run is past step 1");
}

#[test]
fn exit_codes_are_listed_and_a_bug_is_one_line_with_code_1() {
    let help = ok(&["--help"]);
    for line in
        ["0  success", "1  internal error", "2  usage", "3  input error", "4  damaged", "5  output error", "6  busy"]
    {
        assert!(help.contains(line), "--help lacks '{line}': {help}");
    }
    let o = bin()
        .args(["methods"])
        .env("REF_DATASET_TEST_PANIC", "1")
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.starts_with("error: internal error") && e.contains("please report"), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
    // Negative control: the same command without the variable succeeds.
    ok(&["methods"]);
}

#[test]
fn a_full_disk_is_an_output_error_naming_the_output_and_leaving_nothing() {
    // The file size limit stands in for a full disk (writes past it fail with EFBIG once
    // SIGXFSZ is ignored, and an ignored signal stays ignored across exec).
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("city.glb");
    let o = Command::new("sh")
        .args(["-c", "trap '' XFSZ; ulimit -f 64; exec \"$0\" \"$@\""])
        .arg(env!("CARGO_BIN_EXE_ref-dataset"))
        .args(["scene", "synth", "--out", &out.to_string_lossy()])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(OUTPUT), "{e}");
    assert!(e.contains("city.glb") && e.contains("cannot write") && !e.contains(".city.glb."), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
    assert!(left.is_empty(), "nothing may be left behind: {left:?}");
    // Negative control: without the limit the same command writes the file.
    ok(&["scene", "synth", "--out", &out.to_string_lossy()]);
    assert!(out.is_file());
}

#[test]
fn eval_runs_the_pydegensac_verifier_and_says_so() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    common::fixture::tiny_dataset(&ds);
    let (d, out) = (ds.to_string_lossy().into_owned(), tmp.path().join("res").to_string_lossy().into_owned());
    let args = ["eval", "--dataset", &d, "--out", &out, "--method", "sift", "--top-k", "128", "--max-queries", "2"];
    let mut with: Vec<&str> = args.to_vec();
    with.extend(["--verifier", "pydegensac"]);
    ok(&with);
    let md = std::fs::read_to_string(Path::new(&out).join("sift/recall.md")).unwrap_or_else(|e| panic!("{e}"));
    assert!(md.contains("pydegensac-equivalent RANSAC (Sampson error, symmetric check, MSAC)"), "{md}");
    let json = std::fs::read_to_string(Path::new(&out).join("sift/recall.json")).unwrap_or_else(|e| panic!("{e}"));
    assert!(json.contains(r#""verifier": "pydegensac""#), "the choice is recorded with the results");
    // The default run records no verifier field (results of earlier versions read the same).
    let out2 = tmp.path().join("res2").to_string_lossy().into_owned();
    let mut without: Vec<&str> = args.to_vec();
    without[4] = &out2;
    ok(&without);
    let json = std::fs::read_to_string(Path::new(&out2).join("sift/recall.json")).unwrap_or_else(|e| panic!("{e}"));
    assert!(!json.contains("verifier"), "{json}");
    let e = run(&[&args[..], &["--verifier", "opencv"]].concat());
    assert_eq!(e.status.code(), Some(USAGE));
}

#[test]
fn bench_benchmark_times_every_stage_of_a_fresh_run() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = tmp.path().join("b");
    let o = out.to_string_lossy().into_owned();
    let args = ["bench", "benchmark", "--out", &o, "--method", "sift", "--max-queries", "1", "--size", "64x48"];
    let text = ok(&args);
    for stage in ["render brown", "render yellow", "eval sift", "  extract sift", "  match sift", "total"] {
        assert!(text.lines().any(|l| l.starts_with(stage)), "no `{stage}` row:\n{text}");
    }
    assert!(text.contains("mean Recall@1 sift:") && text.contains("a short run"), "{text}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("benchmark.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    let stages = report["stages"].as_array().cloned().unwrap_or_default();
    assert_eq!(stages.len(), 5, "{stages:?}");
    let wall: f64 = stages
        .iter()
        .filter(|s| !s["name"].as_str().unwrap_or("").starts_with(' '))
        .map(|s| s["wall_s"].as_f64().unwrap_or(-1.0))
        .sum();
    let total = report["total_wall_s"].as_f64().unwrap_or(0.0);
    assert!(wall > 0.0 && wall <= total, "the stages ({wall} s) fit in the total ({total} s)");
    assert!(stages[0]["cpu_s"].as_f64().is_some_and(|c| c > 0.0), "the render's CPU time is measured");
    // It evaluated the dataset it rendered, with a fresh cache.
    let run_json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results/sift/run.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    let cache = &run_json["cache"][0];
    assert!(cache["reused"] == 0 && cache["extracted"].as_u64().is_some_and(|n| n > 0), "{run_json}");
    // A second run into the same folder is refused (its timings would not be of a fresh run)
    // and leaves the first run alone.
    let o2 = run(&args);
    assert_eq!(o2.status.code(), Some(USAGE), "{}", stderr(&o2));
    assert!(stderr(&o2).contains("--force"), "{}", stderr(&o2));
    assert!(out.join("benchmark.json").is_file());
    // A failing stage fails the benchmark, naming it; --force emptied the folder first.
    let o3 = run(&["bench", "benchmark", "--out", &o, "--method", "sift", "--conditions", "no-such-preset", "--force"]);
    assert_ne!(o3.status.code(), Some(0));
    assert!(stderr(&o3).contains("stage `render brown` failed"), "{}", stderr(&o3));
    assert!(!out.join("benchmark.json").exists() && !out.join("results").exists(), "--force started over");
    // A folder with something else in it is never emptied.
    let other = tmp.path().join("other");
    std::fs::create_dir_all(&other).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(other.join("notes.txt"), "mine").unwrap_or_else(|e| panic!("{e}"));
    let oo = other.to_string_lossy().into_owned();
    let o4 = run(&["bench", "benchmark", "--out", &oo, "--method", "sift", "--force"]);
    assert_eq!(o4.status.code(), Some(USAGE), "{}", stderr(&o4));
    assert!(other.join("notes.txt").is_file(), "never removed");
    // An unknown method is refused before anything is rendered.
    let bad = tmp.path().join("bad");
    let o5 = run(&["bench", "benchmark", "--out", &bad.to_string_lossy(), "--method", "sift,no-such-method"]);
    assert_eq!(o5.status.code(), Some(USAGE), "{}", stderr(&o5));
    assert!(stderr(&o5).contains("no-such-method") && !bad.join("dataset").exists(), "{}", stderr(&o5));
}

#[test]
fn bench_compare_counts_changed_decisions_and_feature_drift_between_two_runs() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    common::fixture::tiny_dataset(&ds);
    let d = ds.to_string_lossy().into_owned();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for (out, k) in [(&a, "128"), (&b, "1")] {
        let o = out.to_string_lossy().into_owned();
        ok(&["eval", "--dataset", &d, "--out", &o, "--method", "sift", "--top-k", k, "--max-queries", "2"]);
    }
    let (ra, rb) = (a.join("sift").to_string_lossy().into_owned(), b.join("sift").to_string_lossy().into_owned());
    let (ca, cb) = (a.join("cache").to_string_lossy().into_owned(), b.join("cache").to_string_lossy().into_owned());
    let report = |args: &[&str]| -> serde_json::Value {
        let mut all = vec!["bench", "compare", "--json"];
        all.extend_from_slice(args);
        serde_json::from_str(&ok(&all)).unwrap_or_else(|e| panic!("bench compare {args:?}: {e}"))
    };
    // A run against itself: nothing changed, every keypoint in place.
    let same = report(&[&ra, &ra, "--cache", &ca]);
    let groups = same["decisions"]["groups"].as_array().cloned().unwrap_or_default();
    let all = groups.last().cloned().unwrap_or_default();
    assert_eq!(all["label"], "all");
    assert!(all["retrievals"].as_u64().is_some_and(|n| n > 0) && all["top1_changed"] == 0, "{same}");
    let f = &same["features"][0];
    assert!(f["images"].as_u64().is_some_and(|n| n > 0) && f["same_position"] == f["keypoints_b"], "{f}");
    assert_eq!(f["new"], 0);
    // The best keypoint of each image is one of its 128 best: it is at one of a's positions with
    // the same descriptor (the drift measure pairs by image, not by cache key).
    let sub = report(&[&ra, &rb, "--cache", &ca, &cb]);
    let f = &sub["features"][0];
    let (ka, kb) = (f["keypoints_a"].as_u64().unwrap_or(0), f["keypoints_b"].as_u64().unwrap_or(0));
    assert!(kb > 0 && kb < ka && f["same_position"].as_u64() == Some(kb), "{f}");
    assert!(f["cosine_min"].as_f64().is_some_and(|c| c > 0.999_999), "{f}");
    let text = ok(&["bench", "compare", &ra, &rb]);
    assert!(text.contains("top-1 reference changed:") && text.contains("| all |"), "{text}");
    // Bad input: a folder without results, another dataset's run, features not in the cache.
    let o = run(&["bench", "compare", &ra, &tmp.path().to_string_lossy()]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("recall.json"), "{}", stderr(&o));
    let other = tmp.path().join("other.json");
    let text = std::fs::read_to_string(Path::new(&ra).join("recall.json")).unwrap_or_default();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    v["dataset"] = "elsewhere".into();
    std::fs::write(&other, v.to_string()).unwrap_or_else(|e| panic!("{e}"));
    let o = run(&["bench", "compare", &ra, &other.to_string_lossy()]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("different datasets"), "{}", stderr(&o));
    let o = run(&["bench", "compare", &ra, &rb, "--cache", &ca]);
    assert_eq!(o.status.code(), Some(INPUT), "b's features are not in a's cache: {}", stderr(&o));
    assert!(stderr(&o).contains("no sift features"), "{}", stderr(&o));
    // `bench spread`: the two runs' Recall@N per angle, as each run's own rows give them.
    let sp: serde_json::Value =
        serde_json::from_str(&ok(&["bench", "spread", "--json", &ra, &rb])).unwrap_or_else(|e| panic!("{e}"));
    let own = |r: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(Path::new(r).join("recall.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let (oa, ob) = (own(&ra), own(&rb));
    let first = &sp["rows"][0];
    assert_eq!(first["label"], oa["rows"][0]["label"], "{sp}");
    assert_eq!(first["recall_at"]["1"]["values"][0], oa["rows"][0]["recall_at"]["1"], "{sp}");
    assert_eq!(first["recall_at"]["1"]["values"][1], ob["rows"][0]["recall_at"]["1"], "{sp}");
    assert!(sp["same_features"].as_array().is_some_and(Vec::is_empty), "{sp}");
    let text = ok(&["bench", "spread", &ra, &ra]);
    assert!(text.contains("over 2 runs") && text.contains("have the same features"), "{text}");
    let o = run(&["bench", "spread", &ra]);
    assert_eq!(o.status.code(), Some(USAGE), "one run is no spread: {}", stderr(&o));
    let o = run(&["bench", "spread", &ra, &other.to_string_lossy()]);
    assert_eq!(o.status.code(), Some(INPUT), "{}", stderr(&o));
    assert!(stderr(&o).contains("different datasets"), "{}", stderr(&o));
}
