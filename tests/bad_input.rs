//! Every kind of damaged input gives one clear error that names the file and the problem,
//! and never panics (cases in `common/bad_cases.rs`; the CLI's exit code is checked in
//! `cli.rs`).

use ref_testkit as common;

use ref_import::{ImportOptions, load};

#[test]
fn each_damaged_input_is_reported_clearly() {
    let mut failures = Vec::new();
    for case in common::bad_cases::cases() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = (case.write)(dir.path());
        let result = std::panic::catch_unwind(|| load(&path, &ImportOptions::default()));
        let message = match result {
            Err(_) => {
                failures.push(format!("{}: panicked", case.name));
                continue;
            }
            Ok(Ok(scene)) => {
                failures.push(format!(
                    "{}: loaded ({} triangles) instead of failing",
                    case.name,
                    scene.triangle_count()
                ));
                continue;
            }
            Ok(Err(e)) => e.to_string(),
        };
        let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let mut missing: Vec<&str> = case.expect.iter().copied().filter(|want| !message.contains(want)).collect();
        if !message.contains(&file_name) {
            missing.push("the file name");
        }
        if !missing.is_empty() {
            failures.push(format!("{}: message lacks {missing:?}: {message}", case.name));
        }
        println!("{:<40} {message}", case.name);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_valid_base_cases_load() {
    // The damaged cases are edits of these; they must load when undamaged, or the test
    // above would pass for the wrong reason.
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (json, bin) = common::bad_cases::triangle();
    std::fs::write(dir.path().join("tri.bin"), &bin).unwrap_or_else(|e| panic!("{e}"));
    let gltf = dir.path().join("ok.gltf");
    std::fs::write(&gltf, serde_json::to_vec(&json).unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    let glb = dir.path().join("ok.glb");
    std::fs::write(&glb, common::bad_cases::glb_bytes(&json, &bin)).unwrap_or_else(|e| panic!("{e}"));
    let obj = dir.path().join("ok.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap_or_else(|e| panic!("{e}"));
    for p in [gltf, glb, obj] {
        let scene = load(&p, &ImportOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(scene.triangle_count(), 1, "{}", p.display());
    }
}

/// Truncations and byte flips of real files never panic: every damaged copy either loads or
/// gives an error (deterministic pseudo-random damage, so a failure reproduces).
#[test]
fn random_damage_never_panics() {
    let Some(k) = common::asset("khronos") else { return };
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut panics = Vec::new();
    for rel in
        ["Duck/glTF-Binary/Duck.glb", "BoxInterleaved/glTF-Binary/BoxInterleaved.glb", "Fox_modified_normals/Fox.glb"]
    {
        let path = k.join(rel);
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let json_end = 20 + u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        let mut variants: Vec<Vec<u8>> = (0..40).map(|i| bytes[..bytes.len() * i / 40].to_vec()).collect();
        for _ in 0..150 {
            let mut v = bytes.clone();
            // Half the flips hit the JSON chunk (structure), half the binary chunk (data).
            let at =
                if next() % 2 == 0 { 20 + (next() as usize) % (json_end - 20) } else { (next() as usize) % v.len() };
            v[at] = (next() & 0xFF) as u8;
            variants.push(v);
        }
        for (i, v) in variants.iter().enumerate() {
            let r = std::panic::catch_unwind(|| ref_import::import_gltf_bytes(&path, v).map(|s| s.triangle_count()));
            if r.is_err() {
                panics.push(format!("{rel} variant {i}"));
            }
        }
    }
    assert!(panics.is_empty(), "panicked on: {panics:?}");
}
