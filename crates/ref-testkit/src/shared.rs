//! The shared third-party test data folder.

use std::path::{Path, PathBuf};

/// The `../shared` folder beside the project root (third-party test data), or `None` after
/// reporting "SKIPPED ...: ../shared not found" (see [`crate::skip`]). With `REF_REQUIRE_SHARED=1` (as CI sets it) a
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
    crate::skip(&format!("../shared not found (looked at {})", dir.display()));
    None
}

/// `shared()/assets/<rel>`.
pub fn asset(rel: &str) -> Option<PathBuf> {
    shared().map(|s| s.join("assets").join(rel))
}
