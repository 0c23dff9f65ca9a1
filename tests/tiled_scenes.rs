//! Scenes made of tiles through the binary: folders, globs, lists and ContextCapture-style
//! exports (levels of detail, `metadata.xml`, the Z-up default), the frame and tiles recorded
//! in the manifest, bad tile folders, and the whole benchmark chain (plan over content,
//! render, eval with SIFT) on the real contiguous Helsinki block.

use ref_testkit::cli::code::{INPUT, USAGE};
use std::path::Path;
use std::process::Output;

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

fn run(args: &[&str]) -> Output {
    ref_testkit::cli::run(BIN, args)
}

fn ok(args: &[&str]) -> String {
    ref_testkit::cli::ok(BIN, args)
}

fn fails(code: i32, args: &[&str]) -> String {
    ref_testkit::cli::fails(BIN, code, args)
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("bad JSON ({e}): {text}"))
}

fn write(path: &Path, text: &str) {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).unwrap_or_else(|e| panic!("{e}"));
    }
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// A square of `n x n` quads (2 triangles each) of side 10 m at height `z`, Z-up, at `x0`.
fn obj_grid(x0: f64, z: f64, n: usize) -> String {
    let mut s = String::new();
    for j in 0..=n {
        for i in 0..=n {
            s.push_str(&format!("v {} {} {z}\n", x0 + 10.0 * i as f64 / n as f64, 10.0 * j as f64 / n as f64));
        }
    }
    for j in 0..n {
        for i in 0..n {
            let v = |a: usize, b: usize| b * (n + 1) + a + 1;
            s.push_str(&format!(
                "f {} {} {}\nf {} {} {}\n",
                v(i, j),
                v(i + 1, j),
                v(i + 1, j + 1),
                v(i, j),
                v(i + 1, j + 1),
                v(i, j + 1)
            ));
        }
    }
    s
}

const METADATA: &str = "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<ModelMetadata version=\"1\">\n\t<SRS>EPSG:3879</SRS>\n\t<SRSOrigin>25490000,6668000,0</SRSOrigin>\n</ModelMetadata>\n";

#[test]
fn an_export_folder_takes_one_level_per_tile_in_its_frame() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let root = tmp.path().join("export");
    write(&root.join("metadata.xml"), METADATA);
    // Tile A: levels 16 (one file, 1 quad) and 17 (two files, 4 quads each); tile B: no levels.
    let a = root.join("Data/Tile_+000_+000");
    write(&a.join("Tile_+000_+000_L16_0.obj"), &obj_grid(0.0, 5.0, 1));
    write(&a.join("Tile_+000_+000_L17_00.obj"), &obj_grid(0.0, 5.0, 2));
    write(&a.join("Tile_+000_+000_L17_01.obj"), &obj_grid(0.0, 5.0, 2));
    write(&root.join("Data/Tile_+001_+000/Tile_+001_+000.obj"), &obj_grid(10.0, 5.0, 3));
    let r = root.to_string_lossy().into_owned();
    let info = |extra: &[&str]| {
        let mut a = vec!["scene", "info", "--json", r.as_str()];
        a.extend_from_slice(extra);
        json(&ok(&a))
    };
    let finest = info(&[]);
    let tiles = finest["tiles"].as_array().cloned().unwrap_or_default();
    assert_eq!(tiles.len(), 2, "{finest}");
    assert_eq!((tiles[0]["lod"].as_u64(), tiles[0]["files"].as_array().map(Vec::len)), (Some(17), Some(2)));
    assert_eq!(tiles[0]["triangles"].as_u64(), Some(16));
    assert_eq!((tiles[1]["lod"].as_u64(), tiles[1]["triangles"].as_u64()), (None, Some(18)));
    assert_eq!(finest["triangles"].as_u64(), Some(34));
    assert_eq!(finest["frame"]["srs"].as_str(), Some("EPSG:3879"));
    assert_eq!(finest["frame"]["srs_origin"], serde_json::json!([25_490_000.0, 6_668_000.0, 0.0]));
    // Z-up by default for an export: the tiles' height 5 m is the scene's y.
    let bounds = &finest["bounds"];
    assert_eq!((bounds["min_m"][1].as_f64(), bounds["max_m"][1].as_f64()), (Some(5.0), Some(5.0)), "{bounds}");
    // --up y reads the files as they are: their z (5 m) stays the scene z.
    let as_y = info(&["--up", "y"]);
    assert_eq!(as_y["bounds"]["min_m"][2].as_f64(), Some(5.0), "{}", as_y["bounds"]);
    assert_eq!(info(&["--lod", "coarsest"])["tiles"][0]["triangles"].as_u64(), Some(2));
    assert_eq!(info(&["--lod", "16"])["tiles"][0]["lod"].as_u64(), Some(16));
    assert_eq!(info(&["--lod", "99"])["tiles"][0]["lod"].as_u64(), Some(17), "the nearest level");
    // A list and a glob name the same tiles.
    let list = format!(
        "{},{}",
        a.join("Tile_+000_+000_L16_0.obj").display(),
        root.join("Data/Tile_+001_+000/Tile_+001_+000.obj").display()
    );
    assert_eq!(json(&ok(&["scene", "info", "--json", &list]))["triangles"].as_u64(), Some(20));
    let glob = format!("{}/Data/*/*.obj", root.display());
    assert_eq!(json(&ok(&["scene", "info", "--json", &glob]))["tiles"].as_array().map(Vec::len), Some(2));
}

#[test]
fn bad_tile_folders_exit_3_naming_the_problem() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap_or_else(|e| panic!("{e}"));
    let e = fails(INPUT, &["scene", "info", &empty.to_string_lossy()]);
    assert!(e.contains("no tiles") && e.contains("empty"), "{e}");
    // Tiles of two exports in different frames.
    for (name, origin) in [("one", "0,0,0"), ("two", "100,0,0")] {
        let d = tmp.path().join(name);
        write(&d.join("metadata.xml"), &METADATA.replace("25490000,6668000,0", origin));
        write(&d.join("Data/Tile_a/Tile_a.obj"), &obj_grid(0.0, 0.0, 1));
    }
    let both = format!("{}/*/Data/*/*.obj", tmp.path().display());
    let e = fails(INPUT, &["scene", "info", &both]);
    assert!(e.contains("another frame") && e.contains("metadata.xml"), "{e}");
    // A damaged metadata.xml is named.
    let bad = tmp.path().join("bad");
    write(&bad.join("metadata.xml"), "<ModelMetadata><SRSOrigin>x</SRSOrigin></ModelMetadata>");
    write(&bad.join("Data/Tile_a/Tile_a.obj"), &obj_grid(0.0, 0.0, 1));
    let e = fails(INPUT, &["scene", "info", &bad.to_string_lossy()]);
    assert!(e.contains("metadata.xml") && e.contains("SRSOrigin"), "{e}");
    // A listed file that is missing.
    let e = fails(
        INPUT,
        &[
            "scene",
            "info",
            &format!("{},{}/nope.obj", bad.join("Data/Tile_a/Tile_a.obj").display(), tmp.path().display()),
        ],
    );
    assert!(e.contains("nope.obj"), "{e}");
}

/// The real contiguous block of seven Helsinki tiles.
const BLOCK: &str = "helsinki/obj/Tile_+199[2345]_+268?/*.obj";

#[test]
fn the_benchmark_runs_on_the_real_helsinki_block() {
    let Some(assets) = ref_testkit::shared().map(|s| s.join("assets")) else { return };
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let scene = assets.join(BLOCK).to_string_lossy().into_owned();
    let info = json(&ok(&["scene", "info", "--json", &scene]));
    assert_eq!(info["tiles"].as_array().map(Vec::len), Some(7), "seven contiguous tiles");
    assert_eq!(info["frame"]["srs"].as_str(), Some("EPSG:3879+5773"));

    let plans = tmp.path().join("plans").to_string_lossy().into_owned();
    let plan = |prefer: &str| {
        run(&[
            "traj",
            "plan",
            "--scene",
            &scene,
            "--out-dir",
            &plans,
            "--altitude-m",
            "60",
            "--reference-positions",
            "25",
            "--query-positions",
            "5",
            "--prefer",
            prefer,
        ])
    };
    // Surveying the block's whole bounding box flies over void (missing tiles): refused.
    let cover = plan("cover");
    assert!(!cover.status.success(), "the cover survey of the L-shaped block should not fit");
    let text = String::from_utf8_lossy(&plan("auto").stdout).into_owned();
    assert!(text.contains("Content: content score"), "{text}");

    let ds = tmp.path().join("ds").to_string_lossy().into_owned();
    let common = [
        "--scene",
        scene.as_str(),
        "--size",
        "160x120",
        "--samples",
        "1",
        "--conditions",
        "identical",
        "--out",
        ds.as_str(),
    ];
    for traj in ["brown", "yellow"] {
        let t = format!("{plans}/{traj}.json");
        let mut a = vec!["render", "--traj", t.as_str()];
        a.extend(common);
        ok(&a);
    }
    let manifest: serde_json::Value =
        json(&std::fs::read_to_string(Path::new(&ds).join("manifest.json")).unwrap_or_else(|e| panic!("{e}")));
    assert_eq!(manifest["scene"]["tiles"].as_array().map(Vec::len), Some(7), "{}", manifest["scene"]);
    assert_eq!(manifest["scene"]["frame"]["srs_origin"], serde_json::json!([25_490_000.0, 6_668_000.0, 0.0]));

    let out = tmp.path().join("results").to_string_lossy().into_owned();
    let summary = json(&ok(&["eval", "--dataset", &ds, "--out", &out, "--method", "sift", "--top-k", "512", "--json"]));
    let rows = summary["methods"][0]["rows"].as_array().cloned().unwrap_or_default();
    let labels: Vec<&str> = rows.iter().filter_map(|r| r["label"].as_str()).collect();
    assert_eq!(labels, ["0", "15", "30", "45", "60", "75", "90", "180", "mean"], "{summary}");
    for r in &rows {
        let n = r["queries"].as_u64().unwrap_or(0);
        assert!(n == 5 || (r["label"] == "mean" && n == 40), "{r}");
        let r1 = r["recall_at"]["1"].as_f64().unwrap_or(-1.0);
        assert!((0.0..=100.0).contains(&r1), "{r}");
    }

    // The real tiles streamed (256 MiB holds about two of the seven, textures and mip chains):
    // the same images as the merged scene.
    let streamed = tmp.path().join("ds-streamed").to_string_lossy().into_owned();
    let t = format!("{plans}/brown.json");
    let mut a = vec!["render", "--traj", t.as_str(), "--limit", "8", "--tile-memory", "256", "--json"];
    a.extend(common);
    let n = a.len();
    a[n - 1] = streamed.as_str();
    let report = json(&ok(&a));
    // Streamed: every tile read on both opening passes, and more when views need them.
    assert!(report["tile_cache"]["loads"].as_u64().is_some_and(|n| n > 14), "{report}");
    let images = Path::new(&streamed).join("brown");
    let mut compared = 0;
    for cam in std::fs::read_dir(&images).unwrap_or_else(|e| panic!("{e}")) {
        let cam = cam.unwrap_or_else(|e| panic!("{e}")).path();
        if !cam.is_dir() {
            continue;
        }
        for f in std::fs::read_dir(&cam).unwrap_or_else(|e| panic!("{e}")) {
            let f = f.unwrap_or_else(|e| panic!("{e}")).path();
            let rel = f.strip_prefix(&streamed).unwrap_or_else(|e| panic!("{e}"));
            let merged = Path::new(&ds).join(rel);
            let same = std::fs::read(&f).ok() == std::fs::read(&merged).ok();
            assert!(same, "{} differs between the merged and the streamed block", rel.display());
            compared += 1;
        }
    }
    assert!(compared >= 8 * 8, "{compared} files compared");
}

#[test]
fn three_d_tiles_load_through_every_command_with_their_frame() {
    let Some(assets) = ref_testkit::shared().map(|s| s.join("assets/3dtiles")) else { return };
    let p = |rel: &str| assets.join(rel).to_string_lossy().into_owned();
    let trees = json(&ok(&["scene", "info", "--json", &p("1.0/TilesetWithTreeBillboards")]));
    assert_eq!(trees["tiles"].as_array().map(Vec::len), Some(1), "{}", trees["tiles"]);
    assert_eq!(trees["triangles"].as_u64(), Some(51_900), "25 instanced trees");
    assert_eq!(trees["frame"]["srs"].as_str(), Some("EPSG:4978"));
    let quadtree = json(&ok(&["scene", "info", "--json", "--tiles-finest", &p("1.1/SparseImplicitQuadtree")]));
    assert_eq!(quadtree["tiles"].as_array().map(Vec::len), Some(32), "the available content tiles");
    // Seen from far away, the screen-space error selects no content at all: an error, exit 3.
    let e = fails(INPUT, &["scene", "info", "--tiles-distance-m", "100000", &p("1.1/SparseImplicitQuadtree")]);
    assert!(e.contains("SparseImplicitQuadtree"), "{e}");

    // Plan, render and record the tileset's frame in the manifest.
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let scene = p("1.0/TilesetWithRequestVolume");
    let plans = tmp.path().join("p").to_string_lossy().into_owned();
    ok(&[
        "traj",
        "plan",
        "--scene",
        &scene,
        "--out-dir",
        &plans,
        "--reference-positions",
        "10",
        "--query-positions",
        "2",
    ]);
    let ds = tmp.path().join("ds").to_string_lossy().into_owned();
    let brown = format!("{plans}/brown.json");
    ok(&[
        "render",
        "--scene",
        &scene,
        "--traj",
        &brown,
        "--size",
        "64x48",
        "--samples",
        "1",
        "--limit",
        "2",
        "--out",
        &ds,
    ]);
    let m = json(&std::fs::read_to_string(Path::new(&ds).join("manifest.json")).unwrap_or_else(|e| panic!("{e}")));
    assert_eq!(m["scene"]["frame"]["srs"].as_str(), Some("EPSG:4978"), "{}", m["scene"]);
    let tiles: Vec<&str> = m["scene"]["tiles"]
        .as_array()
        .map(|t| t.iter().filter_map(|x| x["name"].as_str()).collect())
        .unwrap_or_default();
    assert!(tiles.contains(&"building.b3dm"), "{tiles:?}");
}

#[test]
fn the_gsd_level_of_detail_takes_the_coarsest_level_fine_enough() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let dir = tmp.path().join("lod").join("Tile_+000_+000");
    // A 60 m tile: level 16 with a 64 px texture (0.94 m texels), level 17 with 128 px (0.47 m).
    for (level, px) in [(16, "64"), (17, "128")] {
        let out = dir.join(format!("Tile_+000_+000_L{level}.obj")).to_string_lossy().into_owned();
        ok(&[
            "scene",
            "synth",
            "--kind",
            "tile",
            "--texture-px",
            px,
            "--triangles",
            "200",
            "--size-m",
            "60",
            "--out",
            &out,
        ]);
    }
    let scene = tmp.path().join("lod").to_string_lossy().into_owned();
    for (lod, want) in [("gsd:1.0", 16), ("gsd:0.5", 17), ("gsd:0.1", 17), ("finest", 17), ("coarsest", 16)] {
        let info = json(&ok(&["scene", "info", "--json", &scene, "--lod", lod]));
        assert_eq!(info["tiles"][0]["lod"].as_u64(), Some(want), "--lod {lod}: {}", info["tiles"]);
    }
    for bad in ["gsd:0", "gsd:x", "gsd:-1"] {
        let e = fails(USAGE, &["scene", "info", &scene, "--lod", bad]);
        assert!(e.contains("gsd:METRES_PER_PIXEL"), "{bad}: {e}");
    }
}
