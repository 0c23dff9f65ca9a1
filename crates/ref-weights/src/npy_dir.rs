//! A directory of `.npy` files as a checkpoint ("safetensors-like" flat dumps).
//!
//! With an `index.tsv` (columns `file`, `key`, `dtype`, `shape`; a header row), the keys, order,
//! dtypes and shapes come from it and every file is checked against it. Without one, every
//! `*.npy` file is a tensor named by its file stem, in file-name order.

use std::collections::BTreeMap;
use std::path::Path;

use crate::checkpoint::{Checkpoint, Format};
use crate::error::Error;
use crate::npy::read_npy;
use crate::tensor::DType;

pub(crate) const INDEX: &str = "index.tsv";

pub(crate) fn load(dir: &Path) -> Result<Checkpoint, Error> {
    let index = dir.join(INDEX);
    let entries = if index.is_file() { from_index(&index, dir)? } else { from_listing(dir)? };
    Checkpoint::new(dir, Format::NpyDir, entries, BTreeMap::new())
}

fn from_listing(dir: &Path) -> Result<Vec<(String, crate::Tensor)>, Error> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let p = entry.map_err(|e| Error::io(dir, e))?.path();
        if p.extension().is_some_and(|e| e == "npy") && p.is_file() {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(Error::format(dir, "a directory without .npy files or index.tsv"));
    }
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let stem =
                p.file_stem().and_then(|s| s.to_str()).ok_or_else(|| Error::format(&p, "file name is not UTF-8"))?;
            Ok((stem.to_string(), read_npy(&p)?))
        })
        .collect()
}

/// `[6, 8, 1, 9]`, `[4]` or `[]`.
fn parse_shape(s: &str) -> Option<Vec<usize>> {
    let inner = s.trim().strip_prefix('[')?.strip_suffix(']')?.trim();
    if inner.is_empty() {
        return Some(Vec::new());
    }
    inner.split(',').map(|d| d.trim().parse().ok()).collect()
}

fn from_index(index: &Path, dir: &Path) -> Result<Vec<(String, crate::Tensor)>, Error> {
    let text = ref_files::read_text(index, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| Error::io(index, e))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, header)) if header.split('\t').take(4).eq(["file", "key", "dtype", "shape"]) => {}
        _ => return Err(Error::format(index, "the first row must be the header `file<TAB>key<TAB>dtype<TAB>shape`")),
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        let cols: Vec<&str> = line.split('\t').collect();
        let [file, key, dtype, shape] = cols[..] else {
            return Err(Error::format(index, format!("line {}: expected 4 tab-separated columns", n + 1)));
        };
        let dtype = DType::from_name(dtype)
            .ok_or_else(|| Error::format(index, format!("line {}: unknown dtype '{dtype}'", n + 1)))?;
        let shape =
            parse_shape(shape).ok_or_else(|| Error::format(index, format!("line {}: bad shape '{shape}'", n + 1)))?;
        let path = dir.join(file);
        let t = read_npy(&path)?;
        if t.dtype != dtype {
            return Err(Error::dtype(&path, key, format!("index.tsv says {dtype}, the file holds {}", t.dtype)));
        }
        if t.shape != shape {
            return Err(Error::shape(&path, key, format!("index.tsv says {shape:?}, the file holds {:?}", t.shape)));
        }
        out.push((key.to_string(), t));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_parse() {
        assert_eq!(parse_shape("[6, 8, 1, 9]"), Some(vec![6, 8, 1, 9]));
        assert_eq!(parse_shape("[]"), Some(vec![]));
        assert_eq!(parse_shape("[4]"), Some(vec![4]));
        assert_eq!(parse_shape("4"), None);
        assert_eq!(parse_shape("[a]"), None);
    }
}
