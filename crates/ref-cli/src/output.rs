//! Writing outputs without ever leaving a half-written file: data goes to a temporary file in
//! the destination folder, which is renamed over the destination once complete.

use std::path::Path;

/// Atomically writes `bytes` to `path` (temporary sibling + rename), the one mechanism
/// `ref_capture::manifest::write_atomic` provides for every output.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    Ok(ref_capture::manifest::write_atomic(path, bytes)?)
}
