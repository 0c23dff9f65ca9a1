//! [`Checkpoint`]: named tensors plus the plain values beside them, and [`load`], which picks the
//! reader by the file's content.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::tensor::Tensor;
use crate::value::Value;
use crate::{fsio, npy, npy_dir, safetensors, torch_legacy, torch_zip};

/// Which reader a checkpoint came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `torch.save` since torch 1.6: a zip archive holding `data.pkl` and `data/<key>`.
    TorchZip,
    /// `torch.save` before 1.6: pickles followed by raw storages.
    TorchLegacy,
    /// A safetensors file.
    Safetensors,
    /// One `.npy` file (one tensor, named by the file stem).
    Npy,
    /// A directory of `.npy` files, optionally with an `index.tsv`.
    NpyDir,
}

/// The tensors of one checkpoint, in the order the file stores them, and its non-tensor values.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The file (or directory) it was read from.
    pub path: PathBuf,
    /// The reader that read it.
    pub format: Format,
    entries: Vec<(String, Tensor)>,
    index: HashMap<String, usize>,
    /// Values beside the state dict: R2D2's `'net'` string, RoRD's `'epoch_idx'` and `'args'`
    /// (opaque), safetensors metadata (strings), non-tensor entries of the state dict.
    pub extra: BTreeMap<String, Value>,
}

impl Checkpoint {
    /// A checkpoint from named tensors; names must be unique.
    pub fn new(
        path: impl Into<PathBuf>,
        format: Format,
        entries: Vec<(String, Tensor)>,
        extra: BTreeMap<String, Value>,
    ) -> Result<Checkpoint, Error> {
        let path = path.into();
        let mut index = HashMap::with_capacity(entries.len());
        for (i, (name, _)) in entries.iter().enumerate() {
            if index.insert(name.clone(), i).is_some() {
                return Err(Error::format(&path, format!("tensor name '{name}' appears twice")));
            }
        }
        Ok(Checkpoint { path, format, entries, index, extra })
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.index.get(name).map(|&i| &self.entries[i].1)
    }

    /// The tensor called `name`, or an error that names the file, the key and a few similar keys.
    pub fn require(&self, name: &str) -> Result<&Tensor, Error> {
        self.get(name).ok_or_else(|| Error::MissingKey {
            path: self.path.clone(),
            key: name.to_string(),
            similar: similar_names(self.names(), name),
        })
    }

    /// Tensor names in file order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// `(name, tensor)` in file order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Tensor)> {
        self.entries.iter().map(|(n, t)| (n.as_str(), t))
    }

    /// All `(name, tensor)` pairs in file order.
    pub fn entries(&self) -> &[(String, Tensor)] {
        &self.entries
    }

    /// The `(name, tensor)` pairs, consuming the checkpoint.
    pub fn into_entries(self) -> Vec<(String, Tensor)> {
        self.entries
    }

    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there are no tensors.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Removes `prefix` (e.g. `"module."`, which `nn.DataParallel` adds) from every name that
    /// starts with it. A name whose stripped form is already taken keeps its prefix.
    pub fn strip_prefix(mut self, prefix: &str) -> Checkpoint {
        let mut taken: std::collections::HashSet<String> = self.entries.iter().map(|(n, _)| n.clone()).collect();
        for (name, _) in &mut self.entries {
            if let Some(rest) = name.strip_prefix(prefix)
                && !taken.contains(rest)
            {
                let rest = rest.to_string();
                taken.remove(name.as_str());
                taken.insert(rest.clone());
                *name = rest;
            }
        }
        self.index = self.entries.iter().enumerate().map(|(i, (n, _))| (n.clone(), i)).collect();
        self
    }
}

/// Up to three names that look like `key`: a name that ends with it (or that it ends with, the
/// usual `module.` mix-up) first, then by edit distance.
fn similar_names<'a>(names: impl Iterator<Item = &'a str>, key: &str) -> Vec<String> {
    let limit = (key.chars().count() / 3).max(3);
    let mut scored: Vec<(usize, usize, &str)> = names
        .enumerate()
        .filter_map(|(i, n)| {
            let score = if n.ends_with(key) || key.ends_with(n) { 0 } else { edit_distance(n, key) };
            (score <= limit).then_some((score, i, n))
        })
        .collect();
    scored.sort();
    scored.into_iter().take(3).map(|(_, _, n)| n.to_string()).collect()
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (row[j + 1] + 1).min(row[j] + 1).min(diag + usize::from(ca != cb));
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// Reads a checkpoint, choosing the reader by content (not by extension): a torch zip archive
/// (`PK\x03\x04`), a legacy torch file (a pickle of torch's magic number), a safetensors file
/// (a `u64` header length, then `{`), one `.npy` file (`\x93NUMPY`), or a directory of `.npy` files.
///
/// Pickles are interpreted, never executed. From a torch file, the tensors are those of the dict
/// under `'state_dict'` or `'model'` when the top-level dict has one (R2D2, RoRD), otherwise those
/// of the top-level dict; the other values go to [`Checkpoint::extra`].
pub fn load(path: &Path) -> Result<Checkpoint, Error> {
    if path.is_dir() {
        return npy_dir::load(path);
    }
    let data = fsio::read(path)?;
    // Order matters: a safetensors header length may well start with the byte 0x80, so the strict
    // checks run before "any other pickle", which the legacy reader then reports on.
    if data.starts_with(b"PK\x03\x04") {
        let (entries, extra) = torch_zip::read(path, &data)?;
        Checkpoint::new(path, Format::TorchZip, entries, extra)
    } else if npy::looks_like(&data) {
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Checkpoint::new(path, Format::Npy, vec![(stem, npy::decode(path, &data)?)], BTreeMap::new())
    } else if safetensors::looks_like(&data) {
        safetensors::load(path, &data)
    } else if torch_legacy::looks_like(&data) || data.first() == Some(&0x80) {
        let (entries, extra) = torch_legacy::read(path, &data)?;
        Checkpoint::new(path, Format::TorchLegacy, entries, extra)
    } else {
        let head: Vec<String> = data.iter().take(8).map(|b| format!("{b:02x}")).collect();
        Err(Error::format(
            path,
            format!(
                "not a checkpoint this crate reads (torch zip or legacy, safetensors, npy); it starts with {}",
                if head.is_empty() { "nothing (empty file)".to_string() } else { head.join(" ") }
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ck(names: &[&str]) -> Result<Checkpoint, Error> {
        let entries = names
            .iter()
            .map(|n| Ok((n.to_string(), Tensor::from_f32(vec![1], &[0.0])?)))
            .collect::<Result<_, Error>>()?;
        Checkpoint::new("w.pth", Format::TorchZip, entries, BTreeMap::new())
    }

    #[test]
    fn strip_prefix_keeps_order_and_avoids_collisions() -> Result<(), Error> {
        let c = ck(&["module.a", "module.b", "b", "c"])?.strip_prefix("module.");
        assert_eq!(c.names().collect::<Vec<_>>(), ["a", "module.b", "b", "c"]);
        assert!(c.get("a").is_some() && c.get("module.a").is_none());
        Ok(())
    }

    #[test]
    fn require_names_the_file_the_key_and_similar_keys() -> Result<(), Error> {
        let c = ck(&["module.ops.0.weight", "module.ops.0.bias", "module.ops.3.weight", "clf.weight"])?;
        let Err(e) = c.require("ops.0.weight") else { panic!("found") };
        let msg = e.to_string();
        assert!(msg.starts_with("w.pth: no tensor named 'ops.0.weight'"), "{msg}");
        match e {
            Error::MissingKey { similar, .. } => assert_eq!(similar[0], "module.ops.0.weight"),
            other => panic!("{other}"),
        }
        assert!(
            Checkpoint::new(
                "w.pth",
                Format::Npy,
                vec![("a".into(), Tensor::from_i64(vec![], &[1])?); 2],
                BTreeMap::new()
            )
            .is_err()
        );
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        Ok(())
    }
}
