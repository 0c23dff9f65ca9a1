//! Writing outputs without ever leaving a half-written file: data goes to a temporary file in
//! the destination folder, which is renamed over the destination once complete.

use anyhow::Context as _;
use std::path::Path;

/// Atomically writes `bytes` to `path` (temporary sibling + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_owned());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result =
        std::fs::write(&tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display())).and_then(|()| {
            std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot rename into place", path.display()))
        });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
