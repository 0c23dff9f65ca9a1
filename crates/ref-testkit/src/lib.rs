//! Test helpers shared by the workspace's test targets (a dev-dependency only, never part of
//! the product):
//!
//! - [`shared`]: the third-party data folder `../shared` beside the project root, with the
//!   skip/require rule (`REF_REQUIRE_SHARED=1` turns a missing folder into a failure).
//! - [`python`]: a Python interpreter with the modules a peer check needs, and the helper
//!   scripts under `tests/helpers/` (`REF_REQUIRE_PEERS=1` turns a missing one into a failure).
//! - [`cli`]: running the `ref-dataset` binary from an integration test.
//! - [`bad_cases`]: damaged scene files every loader must reject with one clear error.
//! - [`fixture`]: the tiny textured scene with its planned trajectories and render jobs, and
//!   [`fixture::tiny_dataset`], a complete rendered dataset of it.
//! - [`matching`]: synthetic homography scenes, planted descriptors and the peer file format
//!   of the matching tests.
//! - [`values`]: deterministic pseudo-random values for numeric tests.
//!
//! A skipped check says so on the terminal even though the test harness captures test output:
//! [`skip`] writes to the process's standard error directly.
#![allow(missing_debug_implementations, clippy::unwrap_used, clippy::expect_used)]

pub mod bad_cases;
pub mod cli;
pub mod fixture;
pub mod matching;
pub mod python;
pub mod shared;
pub mod values;

pub use shared::{asset, shared};

use std::path::{Path, PathBuf};

/// Reports a skipped check where the person running the tests sees it: straight to standard
/// error, past the test harness's output capture (which hides `eprintln!` of passing tests).
pub fn skip(message: &str) {
    use std::io::Write as _;
    let name = std::thread::current().name().map(str::to_owned).unwrap_or_default();
    let _ = writeln!(std::io::stderr(), "\nSKIPPED {name}: {message}");
}

/// Every file under `dir` whose extension is in `exts`, sorted.
pub fn files_with_ext(dir: &Path, exts: &[&str]) -> Vec<PathBuf> {
    files_under(dir)
        .into_iter()
        .filter(|p| {
            p.extension().and_then(|x| x.to_str()).is_some_and(|x| exts.contains(&x.to_ascii_lowercase().as_str()))
        })
        .collect()
}

/// Every file under `dir` (hidden ones too), sorted.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}
