//! A tiny rendered dataset for the publishing tests: a 240 x 200 m textured ground with three
//! boxes, brown (8 cameras, 30 poses) and yellow (1 camera, 4 queries) at 64 x 48 with
//! ground truth.
#![allow(dead_code)]

#[path = "../../../ref-capture/tests/fixture/mod.rs"]
mod fixture;

use fixture::{fixture, job};
use ref_capture::dataset::{Quiet, render_trajectory};
use ref_capture::truth::{OverlapConfig, write_ground_truth};
use std::path::Path;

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
