//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod bad_cases;
mod shared;

// Not every test target uses both.
#[allow(unused_imports)]
pub use shared::{asset, shared};

use std::path::{Path, PathBuf};

/// Every file under `dir` whose extension is in `exts`, sorted.
pub fn files_with_ext(dir: &Path, exts: &[&str]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p
                .extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| exts.contains(&x.to_ascii_lowercase().as_str()))
            {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}
