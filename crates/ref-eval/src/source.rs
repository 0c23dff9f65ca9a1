//! Stored features and matches: a method evaluated from files another tool (or an earlier
//! `extract`) wrote, instead of an extractor run through the cache.
//!
//! - [`FeatureStore`]: features by image (the image's path relative to the dataset root):
//!   [`HlocFeatures`] (an hloc `features.h5`) or [`FeatureFolder`] (a folder of our feature
//!   files as `extract --dataset D --out DIR` writes them, `<image>.<method>.safetensors`).
//!   Scored with our matcher (MNN) and RANSAC.
//! - [`MatchStore`]: matches by image pair, [`HlocMatches`] (an hloc `matches.h5`), used
//!   instead of MNN with the store's keypoints, so detector-free and learned matchers are
//!   verified by our RANSAC.
//!
//! A stored method is identified by the sha256 of its files (its fingerprint), which the
//! results and the shard parts record, so `eval --shard` / `--merge` refuse parts scored with
//! other files. [`check`] looks up every image and pair of a run before anything is scored:
//! a missing image or pair is an error naming it, never a skipped candidate.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ref_features::Features;
use ref_match::Match;

use crate::EvalError;

/// Features of the benchmark's images, looked up by the image's path in the dataset.
pub trait FeatureStore: Send + Sync {
    /// The name results record for its features (`external`).
    fn method(&self) -> &str;
    /// The identity of the stored features: the sha256 of the file(s).
    fn fingerprint(&self) -> String;
    /// What `recall.json`'s `method_config` records of it (format, file name, sha256).
    fn describe(&self) -> serde_json::Value;
    /// The number of keypoints and the descriptor length of `image`, reading no values;
    /// `None` when the store has no features for it, an error when they are malformed.
    fn shape(&self, image: &str) -> Result<Option<(usize, usize)>, EvalError>;
    /// The features of `image`.
    fn features(&self, image: &str) -> Result<Features, EvalError>;
}

/// Matches of image pairs, looked up by the two images' paths in the dataset.
pub trait MatchStore: Send + Sync {
    /// The name results record for its matches (`external-matches`).
    fn method(&self) -> &str;
    fn fingerprint(&self) -> String;
    fn describe(&self) -> serde_json::Value;
    /// Whether the pair is stored (`false`: missing), checking its shape against the
    /// keypoint counts of the query (`nq`) and the reference (`nr`).
    fn check(&self, query: &str, reference: &str, nq: usize, nr: usize) -> Result<bool, EvalError>;
    /// The pair's matches, query keypoint to reference keypoint; `similarity` is the stored
    /// matching score.
    fn matches(&self, query: &str, reference: &str, nq: usize, nr: usize) -> Result<Vec<Match>, EvalError>;
}

fn sha256_of(path: &Path) -> Result<String, EvalError> {
    Ok(ref_dataset_format::hash::sha256_file(path)?.0)
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// An hloc `features.h5`. HDF5 calls are serialised (libhdf5 is not thread-safe), so the file
/// sits behind a lock.
#[derive(Debug)]
pub struct HlocFeatures {
    file: Mutex<ref_hloc::FeaturesFile>,
    name: String,
    sha256: String,
}

impl HlocFeatures {
    /// Opens the file and hashes it.
    pub fn open(path: &Path) -> Result<HlocFeatures, EvalError> {
        let file = ref_hloc::FeaturesFile::open(path)?;
        Ok(HlocFeatures { file: Mutex::new(file), name: file_name(path), sha256: sha256_of(path)? })
    }

    fn with<T>(&self, f: impl FnOnce(&ref_hloc::FeaturesFile) -> T) -> T {
        let guard = self.file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&guard)
    }
}

impl FeatureStore for HlocFeatures {
    fn method(&self) -> &str {
        "external"
    }
    fn fingerprint(&self) -> String {
        format!("hloc-features:sha256:{}", self.sha256)
    }
    fn describe(&self) -> serde_json::Value {
        serde_json::json!({ "format": "hloc features.h5", "file": self.name, "sha256": self.sha256 })
    }
    fn shape(&self, image: &str) -> Result<Option<(usize, usize)>, EvalError> {
        self.with(|f| {
            if !f.contains(image) {
                return Ok(None);
            }
            let s = f.shape(image)?;
            Ok(Some((s.count, s.dim)))
        })
    }
    fn features(&self, image: &str) -> Result<Features, EvalError> {
        Ok(self.with(|f| f.read(image))?)
    }
}

/// An hloc `matches.h5`.
#[derive(Debug)]
pub struct HlocMatches {
    file: Mutex<ref_hloc::MatchesFile>,
    name: String,
    sha256: String,
}

impl HlocMatches {
    /// Opens the file and hashes it.
    pub fn open(path: &Path) -> Result<HlocMatches, EvalError> {
        let file = ref_hloc::MatchesFile::open(path)?;
        Ok(HlocMatches { file: Mutex::new(file), name: file_name(path), sha256: sha256_of(path)? })
    }

    fn with<T>(&self, f: impl FnOnce(&ref_hloc::MatchesFile) -> T) -> T {
        let guard = self.file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&guard)
    }
}

impl MatchStore for HlocMatches {
    fn method(&self) -> &str {
        "external-matches"
    }
    fn fingerprint(&self) -> String {
        format!("hloc-matches:sha256:{}", self.sha256)
    }
    fn describe(&self) -> serde_json::Value {
        serde_json::json!({ "format": "hloc matches.h5", "file": self.name, "sha256": self.sha256 })
    }
    fn check(&self, query: &str, reference: &str, nq: usize, nr: usize) -> Result<bool, EvalError> {
        self.with(|f| {
            if f.find(query, reference).is_none() {
                return Ok(false);
            }
            f.check(query, reference, nq, nr)?;
            Ok(true)
        })
    }
    fn matches(&self, query: &str, reference: &str, nq: usize, nr: usize) -> Result<Vec<Match>, EvalError> {
        let m = self.with(|f| f.read(query, reference, nq, nr))?;
        Ok(m.into_iter().map(|m| Match { query: m.first, reference: m.second, similarity: m.score }).collect())
    }
}

/// A folder of our feature files, `<image>.<method>.safetensors` with `<image>` the image's
/// path relative to the dataset root (what `extract --dataset D --out DIR` writes). The folder
/// must hold one method's files.
#[derive(Debug)]
pub struct FeatureFolder {
    root: PathBuf,
    method: String,
    files: BTreeMap<String, PathBuf>,
    sha256: String,
}

impl FeatureFolder {
    /// Lists the folder's feature files and hashes them (names and contents).
    pub fn open(root: &Path) -> Result<FeatureFolder, EvalError> {
        let mut found: BTreeMap<String, BTreeMap<String, PathBuf>> = BTreeMap::new();
        let mut stack = vec![root.to_path_buf()];
        while let Some(dir) = stack.pop() {
            let entries = std::fs::read_dir(&dir).map_err(|e| EvalError::io(&dir, e))?;
            for entry in entries {
                let path = entry.map_err(|e| EvalError::io(&dir, e))?.path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                let Ok(rel) = path.strip_prefix(root) else { continue };
                let rel = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
                let Some((image, method)) = rel.strip_suffix(".safetensors").and_then(|s| s.rsplit_once('.')) else {
                    continue;
                };
                if image.starts_with('.') || image.contains("/.") {
                    continue; // temporary files of writes in progress
                }
                found.entry(method.to_string()).or_default().insert(image.to_string(), path.clone());
            }
        }
        let mut methods = found.into_iter();
        let Some((method, files)) = methods.next() else {
            return Err(EvalError::Dataset {
                path: root.to_path_buf(),
                problem: "holds no feature files (<image>.<method>.safetensors, as `extract --dataset` writes)".into(),
            });
        };
        if let Some((other, _)) = methods.next() {
            return Err(EvalError::Dataset {
                path: root.to_path_buf(),
                problem: format!(
                    "holds feature files of several methods (`{method}`, `{other}`, ...); give a folder with one \
                     method's files"
                ),
            });
        }
        let mut h = ref_dataset_format::hash::Sha256Hasher::new();
        for (image, path) in &files {
            let sha = sha256_of(path)?;
            h.update(format!("{sha} {image}\n").as_bytes());
        }
        Ok(FeatureFolder { root: root.to_path_buf(), method, files, sha256: h.finish_hex() })
    }

    fn read(&self, image: &str) -> Result<Option<ref_features::FeatureFile>, EvalError> {
        let Some(path) = self.files.get(image) else { return Ok(None) };
        Ok(Some(ref_features::read_features(path)?))
    }
}

impl FeatureStore for FeatureFolder {
    fn method(&self) -> &str {
        &self.method
    }
    fn fingerprint(&self) -> String {
        format!("ref-features-folder:sha256:{}", self.sha256)
    }
    fn describe(&self) -> serde_json::Value {
        let name = file_name(&self.root);
        serde_json::json!({ "format": "ref-features/1 folder", "folder": name, "method": self.method, "sha256": self.sha256 })
    }
    fn shape(&self, image: &str) -> Result<Option<(usize, usize)>, EvalError> {
        Ok(self.read(image)?.map(|f| (f.features.len(), f.features.dim)))
    }
    fn features(&self, image: &str) -> Result<Features, EvalError> {
        self.read(image)?.map(|f| f.features).ok_or_else(|| EvalError::Dataset {
            path: self.root.clone(),
            problem: format!("has no features for `{image}`"),
        })
    }
}

/// At most this many missing names are listed in an error.
const LISTED: usize = 8;

fn listing(names: &[String]) -> String {
    let mut s = names.iter().take(LISTED).map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ");
    if names.len() > LISTED {
        s.push_str(&format!(" and {} more", names.len() - LISTED));
    }
    s
}

/// Checks a stored method before scoring: every image in `images` has features of one
/// descriptor length, and, with `matches`, every `(query, reference)` of `pairs` is stored
/// with the shape its images' keypoints give. Returns the keypoint counts by image.
pub fn check<'a>(
    store: &dyn FeatureStore,
    matches: Option<&dyn MatchStore>,
    images: &[&'a str],
    pairs: &[(&'a str, &'a str)],
) -> Result<HashMap<&'a str, usize>, EvalError> {
    let mut counts = HashMap::new();
    let mut missing = Vec::new();
    let mut dim: Option<(usize, &str)> = None;
    for &image in images {
        match store.shape(image)? {
            None => missing.push(image.to_string()),
            Some((n, d)) => {
                match dim {
                    None => dim = Some((d, image)),
                    Some((d0, first)) if d0 != d => {
                        return Err(EvalError::Config(format!(
                            "stored features: `{image}` has {d}-dimensional descriptors, `{first}` {d0}-dimensional \
                             (one method's features have one length)"
                        )));
                    }
                    Some(_) => {}
                }
                counts.insert(image, n);
            }
        }
    }
    if !missing.is_empty() {
        return Err(EvalError::Config(format!(
            "stored features ({}): no features for {} of the {} images the benchmark reads: {} (image names are paths \
             relative to the dataset root, e.g. `{}`)",
            store.describe()["file"].as_str().or(store.describe()["folder"].as_str()).unwrap_or("features"),
            missing.len(),
            images.len(),
            listing(&missing),
            images.first().copied().unwrap_or_default()
        )));
    }
    let Some(m) = matches else { return Ok(counts) };
    let mut absent = Vec::new();
    for &(q, r) in pairs {
        let (nq, nr) = (counts.get(q).copied().unwrap_or(0), counts.get(r).copied().unwrap_or(0));
        if !m.check(q, r, nq, nr)? {
            absent.push(format!("{q} {r}"));
        }
    }
    if !absent.is_empty() {
        return Err(EvalError::Config(format!(
            "stored matches ({}): no matches for {} of the {} pairs the benchmark scores: {} (hloc's names_to_pair \
             groups, either order; `ref-dataset export pairs` writes the pair lists)",
            m.describe()["file"].as_str().unwrap_or("matches"),
            absent.len(),
            pairs.len(),
            listing(&absent)
        )));
    }
    Ok(counts)
}
