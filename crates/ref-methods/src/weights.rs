//! The weights this project trains and ships (`ref-dataset train`), used when a method names
//! none: `weights/ref.safetensors` for `ref` and `weights/rord-style.safetensors` for `rord`
//! (an R2D2-architecture network trained with rotation augmentation, reported as
//! `rord-style`), and the ablation presets' own files (`ref-undilated`, `ref-c4-undilated`,
//! `ref-c16-undilated`, `ref-post3-undilated`). They are looked up in `$REF_WEIGHTS_DIR`,
//! then `./weights`, then the source tree this binary was built from. R2D2 has no shipped
//! default: its official checkpoints are loaded with `--weights`.

use std::path::{Path, PathBuf};

use crate::{Kind, MethodError};

/// The shipped file of a kind, `None` for kinds without one.
pub fn shipped_file(kind: Kind) -> Option<&'static str> {
    match kind {
        Kind::Ref => Some("ref.safetensors"),
        Kind::Rord => Some("rord-style.safetensors"),
        Kind::R2d2 | Kind::Sift => None,
    }
}

/// The folders searched, in order.
pub fn search_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("REF_WEIGHTS_DIR") {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("weights"));
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights"));
    dirs
}

/// The shipped weights of a kind: `Ok(None)` for kinds without any, an error when the file is
/// in none of the folders.
pub fn default_weights(kind: Kind) -> Result<Option<PathBuf>, MethodError> {
    let Some(file) = shipped_file(kind) else { return Ok(None) };
    shipped(kind, file).map(Some)
}

/// A shipped weights file of a kind by name, from the first of [`search_dirs`] that has it; an
/// error naming the folders searched when none does.
pub fn shipped(kind: Kind, file: &str) -> Result<PathBuf, MethodError> {
    let dirs = search_dirs();
    for d in &dirs {
        let p = d.join(file);
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(MethodError::invalid(
        format!("no {} weights given", kind.name()),
        format!(
            "the shipped {file} is in none of {}; pass --weights PATH",
            dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        ),
    ))
}
