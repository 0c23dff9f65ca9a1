//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod bad_cases;

use std::path::{Path, PathBuf};

/// The `../shared` folder beside the project root (third-party test data), or `None` after
/// printing "skipped: ../shared not found". With `REF_REQUIRE_SHARED=1` (as CI sets it) a
/// missing folder fails the test instead. `REF_SHARED_DIR` overrides the location.
pub fn shared() -> Option<PathBuf> {
    let dir = match std::env::var_os("REF_SHARED_DIR") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
    };
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("REF_REQUIRE_SHARED").as_deref() == Ok("1") {
        panic!("../shared not found at {} but REF_REQUIRE_SHARED=1", dir.display());
    }
    eprintln!("skipped: ../shared not found (looked at {})", dir.display());
    None
}

/// `shared()/assets/<rel>`.
pub fn asset(rel: &str) -> Option<PathBuf> {
    shared().map(|s| s.join("assets").join(rel))
}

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
