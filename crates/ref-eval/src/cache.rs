//! Features computed once per image and extractor and reused.
//!
//! A cache entry is `<root>/<method>/<sha256(fingerprint)[..16]>/<key>.safetensors` with
//! `key = sha256(image sha256, extractor fingerprint)`: a change of the image, the weights or
//! any setting gives another key. Entries are ordinary feature files (`ref_features::file`)
//! that record the image's sha256 and a checksum of their content; one whose header names
//! another method or fingerprint is refused, one that cannot be read, fails its checksum or
//! holds another image's features is recomputed (counted as repaired).

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use ref_features::{FeatureExtractor, Features, RgbImage, fingerprint_hash};

use crate::protocol::Image;
use crate::{EvalError, Progress};

/// A feature cache folder.
#[derive(Debug, Clone)]
pub struct FeatureCache {
    pub root: PathBuf,
}

/// What [`FeatureCache::ensure`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CacheStats {
    pub reused: usize,
    pub extracted: usize,
    /// Of the extracted: entries that could not be read and were computed again.
    pub repaired: usize,
}

/// Reads an image for extraction.
pub fn read_image(path: &Path) -> Result<RgbImage, EvalError> {
    let bytes = ref_files::read_regular(path, ref_files::MAX_DATASET_FILE_BYTES).map_err(|e| EvalError::io(path, e))?;
    let (w, h, data) = ref_dataset_format::image::decode_rgb8(&bytes).map_err(|e| EvalError::io(path, e))?;
    RgbImage::new(w, h, data).ok_or_else(|| EvalError::io(path, "inconsistent image size"))
}

impl FeatureCache {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        FeatureCache { root: root.into() }
    }

    /// The folder of one extractor configuration's entries (`method` and `fingerprint` as
    /// the extractor gives them, or as `recall.json` records them).
    pub fn folder(&self, method: &str, fingerprint: &str) -> PathBuf {
        let dir = fingerprint_hash(&[fingerprint.as_bytes()]);
        self.root.join(method).join(&dir[..16])
    }

    /// The entry of an image (by content hash) for an extractor.
    pub fn entry(&self, extractor: &dyn FeatureExtractor, image_sha256: &str) -> PathBuf {
        let fp = extractor.fingerprint();
        let key = fingerprint_hash(&[image_sha256.as_bytes(), fp.as_bytes()]);
        self.folder(extractor.method(), &fp).join(format!("{}.safetensors", &key[..32]))
    }

    /// Reads a cached entry; `Ok(None)` when absent or unreadable.
    pub fn get(&self, extractor: &dyn FeatureExtractor, image_sha256: &str) -> Result<Option<Features>, EvalError> {
        let p = self.entry(extractor, image_sha256);
        if !p.is_file() {
            return Ok(None);
        }
        // Unreadable, damaged (its checksum) or another image's: recomputed.
        let Ok(f) = ref_features::read_features(&p) else { return Ok(None) };
        if f.header.image_sha256.as_deref().is_some_and(|s| s != image_sha256) {
            return Ok(None);
        }
        if f.header.method != extractor.method() || f.header.fingerprint != extractor.fingerprint() {
            return Err(EvalError::Dataset {
                path: p,
                problem: format!(
                    "holds {} features (fingerprint {}), not {} features of this configuration",
                    f.header.method,
                    &f.header.fingerprint[..12.min(f.header.fingerprint.len())],
                    extractor.method()
                ),
            });
        }
        Ok(Some(f.features))
    }

    /// Features of one image, from the cache or extracted (and stored).
    pub fn load_or_extract(
        &self,
        extractor: &dyn FeatureExtractor,
        dataset_root: &Path,
        image: &Image,
    ) -> Result<(Features, bool), EvalError> {
        self.load_or_extract_file(extractor, dataset_root, &image.path, &image.sha256)
    }

    /// Features of the image at `path` (relative to `dataset_root`) whose manifest sha256 is
    /// `image_sha256`, from the cache or extracted (and stored); `true` when extracted.
    pub fn load_or_extract_file(
        &self,
        extractor: &dyn FeatureExtractor,
        dataset_root: &Path,
        path: &str,
        image_sha256: &str,
    ) -> Result<(Features, bool), EvalError> {
        if let Some(f) = self.get(extractor, image_sha256)? {
            return Ok((f, false));
        }
        let file = dataset_root.join(path);
        let img = read_image(&file)?;
        let f = extractor.extract(&img).map_err(|e| EvalError::Dataset {
            path: file.clone(),
            problem: format!("{} extraction failed: {e}", extractor.method()),
        })?;
        let bytes =
            ref_features::to_bytes_of(extractor.method(), &extractor.fingerprint(), path, Some(image_sha256), &f)?;
        ref_dataset_format::write_atomic(&self.entry(extractor, image_sha256), &bytes)?;
        Ok((f, true))
    }

    /// Makes sure every image has features, extracting the missing ones with `jobs` images
    /// in flight.
    pub fn ensure(
        &self,
        extractor: &dyn FeatureExtractor,
        dataset_root: &Path,
        images: &[&Image],
        jobs: usize,
        progress: &dyn Progress,
    ) -> Result<CacheStats, EvalError> {
        let mut todo = Vec::new();
        let mut stats = CacheStats::default();
        for img in images {
            let p = self.entry(extractor, &img.sha256);
            match p.is_file().then(|| self.get(extractor, &img.sha256)).transpose()?.flatten() {
                Some(_) => stats.reused += 1,
                None => {
                    if p.is_file() {
                        stats.repaired += 1;
                    }
                    todo.push(*img);
                }
            }
        }
        progress.start(&format!("extract {}", extractor.method()), todo.len() as u64);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs.max(1))
            .build()
            .map_err(|e| EvalError::Config(e.to_string()))?;
        let results: Vec<Result<(), EvalError>> = pool.install(|| {
            todo.par_iter()
                .map(|img| {
                    let r = self.load_or_extract(extractor, dataset_root, img).map(|_| ());
                    progress.inc(1);
                    r
                })
                .collect()
        });
        progress.finish();
        for r in results {
            r?;
        }
        stats.extracted = todo.len();
        Ok(stats)
    }
}
