//! Shared by the fuzz targets: a scratch folder per process for parsers that read files.
#![allow(dead_code)]

use std::path::PathBuf;

/// This process's scratch folder (created once).
pub fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ref-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    dir
}

/// Writes `bytes` to `name` in the scratch folder; its path.
pub fn file(name: &str, bytes: &[u8]) -> PathBuf {
    let p = scratch().join(name);
    let _ = std::fs::write(&p, bytes);
    p
}

/// `data` split at its first zero byte (all of it and nothing when there is none).
pub fn split(data: &[u8]) -> (&[u8], &[u8]) {
    match data.iter().position(|&b| b == 0) {
        Some(k) => (&data[..k], &data[k + 1..]),
        None => (data, &[]),
    }
}
