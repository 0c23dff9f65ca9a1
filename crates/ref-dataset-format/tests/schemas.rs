//! The JSON Schemas under `docs/schemas/` describe what the dataset format really writes: a
//! rendered tiny dataset validates against them with Python's `jsonschema`, and a damaged copy
//! (a wrong `format`, an unknown field) does not.

use ref_testkit::python::{python_with, run_helper};
use std::path::Path;

fn schemas() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/schemas")
}

#[test]
fn real_outputs_validate_against_the_schemas_and_damage_does_not() {
    let Some(python) = python_with(&["jsonschema"]) else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = dir.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let report = run_helper(&python, "check_schemas.py", &[&schemas(), &ds]);
    for file in [
        "manifest.json",
        "brown/intrinsics.json",
        "brown/rig.json",
        "brown/trajectory.json",
        "brown/conditions.json",
        "yellow/ground_truth.json",
    ] {
        assert!(report.contains(&format!("{file}: valid")), "{file} not validated:\n{report}");
    }
    // Negative control: the same check fails on a damaged file.
    let intrinsics = ds.join("brown/intrinsics.json");
    let text = std::fs::read_to_string(&intrinsics).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&intrinsics, text.replacen("\"conventions\"", "\"unexpected\": 1,\n  \"conventions\"", 1))
        .unwrap_or_else(|e| panic!("{e}"));
    let o = std::process::Command::new(&python)
        .arg(ref_testkit::python::helper("check_schemas.py"))
        .args([&schemas(), &ds])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success() && out.contains("unexpected"), "a damaged file passed:\n{out}");
}
