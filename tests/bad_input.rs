//! Every kind of damaged input gives one clear error that names the file and the problem,
//! and never panics (cases in `common/bad_cases.rs`; the CLI's exit code is checked in
//! `cli.rs`).

mod common;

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
