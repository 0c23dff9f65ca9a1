//! Small tilesets written into temporary folders: the transform chain placed exactly, and
//! damaged or hostile inputs each rejected with one error that names the file (never a
//! panic).

use ref_tiles::{TilesError, TilesOptions, load_tileset};
use std::path::{Path, PathBuf};

/// A one-triangle GLB, vertices as given (glTF's Y-up frame).
fn triangle_glb(v: [[f32; 3]; 3]) -> Vec<u8> {
    let bin: Vec<u8> = v.iter().flatten().flat_map(|f| f.to_le_bytes()).collect();
    let min: Vec<f32> = (0..3).map(|i| v.iter().map(|p| p[i]).fold(f32::MAX, f32::min)).collect();
    let max: Vec<f32> = (0..3).map(|i| v.iter().map(|p| p[i]).fold(f32::MIN, f32::max)).collect();
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": min, "max": max}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "buffers": [{"byteLength": 36}]
    });
    let mut json = serde_json::to_vec(&json).unwrap_or_default();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

fn b3dm(ft_json: &str, glb: &[u8]) -> Vec<u8> {
    let mut ft = ft_json.as_bytes().to_vec();
    while !(28 + ft.len()).is_multiple_of(8) {
        ft.push(b' ');
    }
    let len = 28 + ft.len() + glb.len();
    let mut out = b"b3dm".to_vec();
    for v in [1, len as u32, ft.len() as u32, 0, 0, 0] {
        out.extend(v.to_le_bytes());
    }
    out.extend(ft);
    out.extend(glb);
    out
}

fn write(dir: &Path, rel: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(rel);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap_or_else(|e| panic!("{e}"));
    }
    std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
    p
}

/// A tileset whose root has the given contents, a box volume around the origin.
fn tileset(contents: &[&str]) -> String {
    let contents: Vec<serde_json::Value> = contents.iter().map(|u| serde_json::json!({"uri": u})).collect();
    serde_json::json!({
        "asset": {"version": "1.1"},
        "geometricError": 10,
        "root": {
            "boundingVolume": {"box": [0, 0, 0, 1000, 0, 0, 0, 1000, 0, 0, 0, 1000]},
            "geometricError": 0, "refine": "ADD", "contents": contents
        }
    })
    .to_string()
}

fn error(path: &Path, options: &TilesOptions) -> String {
    match std::panic::catch_unwind(|| load_tileset(path, options)) {
        Err(_) => panic!("{}: panicked", path.display()),
        Ok(Ok((s, _))) => panic!("{}: loaded {} triangles instead of failing", path.display(), s.triangle_count()),
        Ok(Err(e)) => e.to_string(),
    }
}

#[test]
fn transforms_rtc_and_axes_compose_in_the_specified_order() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let glb = triangle_glb([[1.0, 2.0, 3.0], [2.0, 2.0, 3.0], [1.0, 3.0, 3.0]]);
    write(dir.path(), "t/a.b3dm", b3dm(r#"{"BATCH_LENGTH":0,"RTC_CENTER":[10,20,30]}"#, &glb));
    write(dir.path(), "t/b.glb", &glb);
    let ts = serde_json::json!({
        "asset": {"version": "1.0"},
        "geometricError": 10,
        "root": {
            "boundingVolume": {"sphere": [0, 0, 0, 500]}, "geometricError": 10, "refine": "ADD",
            "transform": [1,0,0,0, 0,1,0,0, 0,0,1,0, 100,0,0,1],
            "children": [
                {"boundingVolume": {"sphere": [0, 0, 0, 200]}, "geometricError": 0, "content": {"uri": "t/a.b3dm"},
                 "transform": [0,1,0,0, -1,0,0,0, 0,0,1,0, 0,0,5,1]},
                {"boundingVolume": {"sphere": [0, 0, 0, 200]}, "geometricError": 0, "content": {"uri": "t/b.glb"}}
            ]
        }
    });
    let path = write(dir.path(), "tileset.json", ts.to_string());
    let (scene, report) =
        load_tileset(&path, &TilesOptions { finest: true, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(report.tiles.len(), 2);
    // b3dm: glTF (1,2,3) -> Z-up (1,-3,2) -> + RTC (11,17,32) -> child (rotate 90 degrees about
    // z, + (0,0,5)): (-17,11,37) -> parent (+100 x): (83,11,37) -> Y-up (83,37,-11).
    assert_eq!(scene.meshes[0].positions[0].to_array(), [83.0, 37.0, -11.0]);
    // glb: (1,2,3) -> Z-up (1,-3,2) -> parent (101,-3,2) -> Y-up (101,2,3).
    assert_eq!(scene.meshes[1].positions[0].to_array(), [101.0, 2.0, 3.0]);
    // The child's 90-degree rotation keeps the triangle's winding (counter-clockwise).
    assert_eq!(scene.meshes[0].triangles, vec![[0, 1, 2]]);
    assert_eq!(report.frame, ref_tiles::OutputFrame::Tileset);
}

#[test]
fn a_missing_content_file_is_named() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = write(dir.path(), "tileset.json", tileset(&["tiles/missing.b3dm"]));
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("missing.b3dm") && e.contains("missing file") && e.contains("tileset.json"), "{e}");
}

#[test]
fn tilesets_referencing_themselves_or_each_other_are_cycles() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = write(dir.path(), "tileset.json", tileset(&["tileset.json"]));
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("cycle") && e.matches("tileset.json").count() >= 2, "{e}");

    write(dir.path(), "a.json", tileset(&["sub/b.json"]));
    write(dir.path(), "sub/b.json", tileset(&["../a.json"]));
    let path = write(dir.path(), "top.json", tileset(&["a.json"]));
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("cycle") && e.contains("top.json -> ") && e.contains("b.json") && e.ends_with("a.json"), "{e}");

    // The same external tileset twice (not a loop) is fine.
    write(dir.path(), "leaf.json", tileset(&["x.glb"]));
    write(dir.path(), "x.glb", triangle_glb([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]));
    let path = write(dir.path(), "twice.json", tileset(&["leaf.json", "leaf.json"]));
    let (_, report) = load_tileset(&path, &TilesOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((report.tiles.len(), report.external_tilesets), (2, 2));
}

#[test]
fn a_b3dm_with_a_corrupt_feature_table_length_is_named() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let glb = triangle_glb([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let mut bytes = b3dm(r#"{"BATCH_LENGTH":0}"#, &glb);
    bytes[12..16].copy_from_slice(&1_000_000u32.to_le_bytes());
    write(dir.path(), "bad.b3dm", bytes);
    let path = write(dir.path(), "tileset.json", tileset(&["bad.b3dm"]));
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("bad.b3dm") && e.contains("feature table") && e.contains("out of range"), "{e}");

    write(dir.path(), "nobatch.b3dm", b3dm(r#"{"RTC_CENTER":[0,0,0]}"#, &glb));
    let path = write(dir.path(), "t2.json", tileset(&["nobatch.b3dm"]));
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("nobatch.b3dm") && e.contains("BATCH_LENGTH"), "{e}");
}

/// An implicit quadtree tileset with one subtree file (2 levels) with the given bytes of tile
/// and content availability.
fn implicit(dir: &Path, tile_bits: &[u8], content_bits: &[u8]) -> PathBuf {
    let mut bin = tile_bits.to_vec();
    bin.resize(8, 0);
    bin.extend(content_bits);
    bin.resize(16, 0);
    let json = serde_json::json!({
        "buffers": [{"byteLength": 16}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": tile_bits.len()},
                        {"buffer": 0, "byteOffset": 8, "byteLength": content_bits.len()}],
        "tileAvailability": {"bitstream": 0},
        "contentAvailability": [{"bitstream": 1}],
        "childSubtreeAvailability": {"constant": 0}
    });
    let mut json = serde_json::to_vec(&json).unwrap_or_default();
    while !json.len().is_multiple_of(8) {
        json.push(b' ');
    }
    let mut file = b"subt".to_vec();
    file.extend(1u32.to_le_bytes());
    file.extend((json.len() as u64).to_le_bytes());
    file.extend((bin.len() as u64).to_le_bytes());
    file.extend(json);
    file.extend(bin);
    write(dir, "subtrees/0.0.0.subtree", file);
    let ts = serde_json::json!({
        "asset": {"version": "1.1"}, "geometricError": 10,
        "root": {
            "boundingVolume": {"box": [0.5, 0.5, 0, 0.5, 0, 0, 0, 0.5, 0, 0, 0, 0.1]},
            "geometricError": 10, "refine": "REPLACE",
            "content": {"uri": "c/{level}_{x}_{y}.glb"},
            "implicitTiling": {"subdivisionScheme": "QUADTREE", "subtreeLevels": 2, "availableLevels": 2,
                               "subtrees": {"uri": "subtrees/{level}.{x}.{y}.subtree"}}
        }
    });
    write(dir, "tileset.json", ts.to_string())
}

#[test]
fn implicit_tiles_follow_availability_and_inconsistent_subtrees_are_named() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    // Tiles: root + children 1 and 2 (bits 0, 2, 3); content at the children.
    let path = implicit(dir.path(), &[0b0000_1101], &[0b0000_1100]);
    for (x, y) in [(1, 0), (0, 1)] {
        let (x0, y0) = (x as f32 * 0.5, y as f32 * 0.5);
        // Z-up (x, y, 0) is glTF (x, 0, -y).
        let glb = triangle_glb([[x0, 0.0, -y0], [x0 + 0.5, 0.0, -y0], [x0, 0.0, -y0 - 0.5]]);
        write(dir.path(), &format!("c/1_{x}_{y}.glb"), glb);
    }
    let (scene, report) =
        load_tileset(&path, &TilesOptions { finest: true, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let uris: Vec<&str> = report.tiles.iter().map(|t| t.uri.as_str()).collect();
    assert_eq!(uris, ["c/1_1_0.glb", "c/1_0_1.glb"]);
    assert_eq!(report.tiles_visited, 3);
    assert_eq!(scene.triangle_count(), 2);
    for t in &report.tiles {
        let b = scene.meshes[t.first_mesh as usize].bounds().unwrap_or_else(|| panic!("no triangles"));
        let inside = (0..3)
            .all(|i| f64::from(b.min[i]) >= t.bounds.min[i] - 1e-6 && f64::from(b.max[i]) <= t.bounds.max[i] + 1e-6);
        assert!(inside, "{}: {b:?} outside {:?}", t.uri, t.bounds);
    }

    // Content where there is no tile (bit 1: child 0 is not available).
    let path = implicit(dir.path(), &[0b0000_1101], &[0b0000_0010]);
    let e = error(&path, &TilesOptions { finest: true, ..Default::default() });
    assert!(e.contains("0.0.0.subtree") && e.contains("inconsistent availability"), "{e}");
    // A tile bitstream too short: 2 levels need 5 bits, an empty view gives none.
    let path = implicit(dir.path(), &[], &[0]);
    let e = error(&path, &TilesOptions { finest: true, ..Default::default() });
    assert!(e.contains("0.0.0.subtree") && e.contains("too short"), "{e}");
}

#[test]
fn uris_must_stay_in_the_folder_and_be_local() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let inner = dir.path().join("inner");
    write(dir.path(), "outside.glb", triangle_glb([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]));
    for (uri, want) in [
        ("../outside.glb", "leaves the tileset's folder"),
        ("a/../../outside.glb", "leaves the tileset's folder"),
        ("/etc/hosts", "absolute paths are not allowed"),
        ("https://example.com/tile.b3dm", "remote content not supported"),
        ("http://example.com/tileset.json", "remote content not supported"),
    ] {
        let path = write(&inner, "tileset.json", tileset(&[uri]));
        let e = error(&path, &TilesOptions::default());
        assert!(e.contains(want) && e.contains("tileset.json") && e.contains(uri), "{uri}: {e}");
    }
    // A link inside the folder pointing out of it.
    #[cfg(unix)]
    {
        let _ = std::fs::remove_file(inner.join("link.glb"));
        std::os::unix::fs::symlink(dir.path().join("outside.glb"), inner.join("link.glb"))
            .unwrap_or_else(|e| panic!("{e}"));
        let path = write(&inner, "tileset.json", tileset(&["link.glb"]));
        let e = error(&path, &TilesOptions::default());
        assert!(e.contains("link.glb") && e.contains("outside the tileset's folder"), "{e}");
    }
}

#[test]
fn bad_volumes_versions_and_caps_are_reported() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ts = tileset(&["a.glb"]).replace("[0,0,0,1000,0,0,0,1000,0,0,0,1000]", "[0,0,0,1000,0,0,0,1000,0,0,0]");
    let path = write(dir.path(), "box.json", ts);
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("box.json") && e.contains("bad bounding volume") && e.contains("12 expected"), "{e}");

    let path = write(dir.path(), "v2.json", tileset(&["a.glb"]).replace("\"1.1\"", "\"2.0\""));
    let e = error(&path, &TilesOptions::default());
    assert!(e.contains("v2.json") && e.contains("version 2.0 is not supported"), "{e}");

    // The cap is checked before content is read: these files do not exist.
    let many: Vec<String> = (0..5).map(|i| format!("missing{i}.b3dm")).collect();
    let refs: Vec<&str> = many.iter().map(String::as_str).collect();
    let path = write(dir.path(), "many.json", tileset(&refs));
    let r = load_tileset(&path, &TilesOptions { max_tiles: 3, ..Default::default() });
    assert!(matches!(r, Err(TilesError::TooManyTiles { cap: 3, .. })), "{:?}", r.err());

    let path = write(dir.path(), "pnts.json", tileset(&["p.pnts", "u.vctr"]));
    write(dir.path(), "p.pnts", b"pnts\x01\0\0\0");
    write(dir.path(), "u.vctr", b"vctr\x01\0\0\0");
    let (scene, report) = load_tileset(&path, &TilesOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene.triangle_count(), 0);
    assert!(report.warnings.iter().any(|w| w.contains("p.pnts") && w.contains("point cloud")));
    assert!(report.warnings.iter().any(|w| w.contains("u.vctr") && w.contains("unknown")));
}

#[test]
fn truncated_and_damaged_tiles_never_panic() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let glb = triangle_glb([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let good = b3dm(r#"{"BATCH_LENGTH":0,"RTC_CENTER":[1,2,3]}"#, &glb);
    let path = write(dir.path(), "tileset.json", tileset(&["t.b3dm"]));
    write(dir.path(), "t.b3dm", &good);
    assert!(load_tileset(&path, &TilesOptions::default()).is_ok());
    let mut failures = 0;
    for n in (0..good.len()).step_by(3) {
        write(dir.path(), "t.b3dm", &good[..n]);
        failures += usize::from(std::panic::catch_unwind(|| load_tileset(&path, &TilesOptions::default())).is_err());
    }
    for i in (0..good.len()).step_by(5) {
        let mut bad = good.clone();
        bad[i] ^= 0xA5;
        write(dir.path(), "t.b3dm", &bad);
        failures += usize::from(std::panic::catch_unwind(|| load_tileset(&path, &TilesOptions::default())).is_err());
    }
    assert_eq!(failures, 0);
}
