//! Tiled scenes larger than the tile memory are streamed (each view loads only the tiles it
//! may see, from a cache of prepared tiles): the trajectory planned over them, the images,
//! depth and manifest are byte for byte those of the merged scene, and the cache really
//! evicts and reloads.

use std::collections::BTreeMap;
use std::path::Path;

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

fn ok(args: &[&str]) -> String {
    ref_testkit::cli::ok(BIN, args)
}

/// Every file under `dir` (relative path to bytes).
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap_or_else(|e| panic!("{e}")).path();
            let name = p.strip_prefix(dir).unwrap_or_else(|e| panic!("{e}")).to_string_lossy().into_owned();
            if p.is_dir() {
                stack.push(p);
            } else if !name.starts_with('.') && !name.contains("/.") {
                out.insert(name, std::fs::read(&p).unwrap_or_else(|e| panic!("{e}")));
            }
        }
    }
    out
}

#[test]
fn streamed_tiles_give_the_merged_scenes_plan_images_and_manifest() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let at = |p: &str| tmp.path().join(p).to_string_lossy().into_owned();
    let tiles = at("tiles");
    ok(&[
        "scene",
        "synth",
        "--kind",
        "tile",
        "--grid",
        "3",
        "--triangles",
        "4000",
        "--texture-px",
        "256",
        "--size-m",
        "60",
        "--jpeg",
        "90",
        "--out",
        &tiles,
    ]);
    let names: Vec<String> = files(Path::new(&tiles)).into_keys().filter(|k| k.ends_with(".obj")).collect();
    assert_eq!(names.len(), 9, "{names:?}");

    // Plans over the merged and the streamed scene (1 MiB holds about two of the nine tiles).
    let plan = |memory: &str, dir: &str| {
        ok(&[
            "traj",
            "plan",
            "--scene",
            &tiles,
            "--out-dir",
            dir,
            "--altitude-m",
            "30",
            "--reference-positions",
            "16",
            "--query-positions",
            "3",
            "--tile-memory",
            memory,
        ])
    };
    let (plans_a, plans_b) = (at("plans-all"), at("plans-1"));
    plan("all", &plans_a);
    plan("1", &plans_b);
    let (pa, pb) = (files(Path::new(&plans_a)), files(Path::new(&plans_b)));
    assert!(pa.contains_key("brown.json") && pa.contains_key("yellow.json"), "{:?}", pa.keys());
    assert_eq!(pa, pb, "the plan depends on the tile memory");

    let render = |memory: &str, out: &str, traj: &str| {
        let t = format!("{plans_a}/{traj}.json");
        ok(&[
            "render",
            "--scene",
            &tiles,
            "--traj",
            &t,
            "--size",
            "96x72",
            "--samples",
            "2",
            "--out",
            out,
            "--tile-memory",
            memory,
            "--json",
        ])
    };
    let (ds_a, ds_b) = (at("ds-all"), at("ds-1"));
    for traj in ["brown", "yellow"] {
        let merged: serde_json::Value =
            serde_json::from_str(&render("all", &ds_a, traj)).unwrap_or_else(|e| panic!("{e}"));
        assert!(merged.get("tile_cache").is_none(), "a merged scene has no tile cache: {merged}");
        let streamed: serde_json::Value =
            serde_json::from_str(&render("1", &ds_b, traj)).unwrap_or_else(|e| panic!("{e}"));
        let cache = &streamed["tile_cache"];
        let n = |k: &str| cache[k].as_u64().unwrap_or_else(|| panic!("{k} in {streamed}"));
        // Two opening passes read every tile; views then reload evicted tiles.
        assert!(n("loads") > 18 && n("evictions") > 0 && n("hits") > 0, "{cache}");
        // Over budget only by the tiles one batch of views needs at once, not all nine
        // (about 0.6 MiB each).
        assert!(n("peak_cached_bytes") < 9 * 600_000, "{cache}");
    }
    let (a, b) = (files(Path::new(&ds_a)), files(Path::new(&ds_b)));
    assert!(a.keys().filter(|k| k.ends_with(".png")).count() >= 16 * 8, "{:?}", a.keys().take(5).collect::<Vec<_>>());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(*v == b[k], "{k} differs between the merged and the streamed scene");
    }
}
