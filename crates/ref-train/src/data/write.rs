//! Folders of pairs: `<index:06>.a.png`, `<index:06>.b.png` (8-bit sRGB), `<index:06>.flow.npy`
//! (float32 `(H, W, 2)`, NaN without correspondence), `<index:06>.json` (how the pair was made:
//! [`crate::data::PairInfo`], with poses, cameras, homographies) and `manifest.json` (format, tool, seed,
//! resolved config, and per pair its kind, flow counts and its files' sha256 and size).
//!
//! The manifest holds only values that JSON round-trips exactly (strings, integers, and the
//! config, which is always printed from memory), so rewriting it on a resumed run gives the same
//! bytes; the per-pair floats live in the pair's own JSON file, written once.
//!
//! Every file is written to a temporary name and renamed into place; the manifest is rewritten
//! the same way after every batch. A second run over the same folder verifies the listed files
//! (size and sha256) and makes only the pairs that are missing or damaged; a folder made with
//! another config or seed is refused. Since pairs and encoders are deterministic, the folder's
//! bytes do not depend on the thread count, the batch size or how often the run was resumed.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;
use ref_dataset_format::hash::{sha256_file, sha256_hex};
use ref_dataset_format::write_atomic;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::npy::encode_flow_npy;
use crate::data::{DataConfig, FlowCounts, PairKind, PairSource};

/// The manifest's name in a pairs folder.
pub const MANIFEST: &str = "manifest.json";
/// The manifest's format tag.
pub const FORMAT: &str = "ref-train-pairs/1";

/// One written file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileEntry {
    /// Path relative to the folder.
    pub path: String,
    /// Lower-case hex sha256.
    pub sha256: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// The files of one pair.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairFiles {
    /// Image `a`.
    pub a: FileEntry,
    /// Image `b`.
    pub b: FileEntry,
    /// The flow.
    pub flow: FileEntry,
    /// The pair's [`PairInfo`] as JSON.
    pub info: FileEntry,
}

/// One pair in the manifest.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairRecord {
    /// The pair's index.
    pub index: u64,
    /// `rendered` or `synthetic`.
    pub kind: String,
    /// Whether `b` was rotated (the RoRD-style augmentation).
    pub rotated: bool,
    /// Why pixels of `a` have or lack a correspondence.
    pub counts: FlowCounts,
    /// Its files.
    pub files: PairFiles,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairsManifest {
    /// [`FORMAT`].
    pub format: String,
    /// The crate and version that wrote it.
    pub tool: String,
    /// What the flow files hold.
    pub flow_convention: String,
    /// The data seed.
    pub seed: u64,
    /// The resolved config.
    pub config: DataConfig,
    /// The pairs, by index.
    pub pairs: Vec<PairRecord>,
}

const FLOW_CONVENTION: &str = "flow[y, x] = [x', y']: pixel (x, y) of a is at (x', y') in b, pixel-index coordinates \
     (centre of the top-left pixel = (0, 0)); NaN = no correspondence (sky, outside b, occluded)";

/// What a run did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteReport {
    /// Pairs made and written now.
    pub written: u64,
    /// Pairs already present and verified.
    pub skipped: u64,
}

/// The file names of pair `index`: `a`, `b`, flow and info.
pub fn pair_file_names(index: u64) -> [String; 4] {
    [
        format!("{index:06}.a.png"),
        format!("{index:06}.b.png"),
        format!("{index:06}.flow.npy"),
        format!("{index:06}.json"),
    ]
}

fn verified(dir: &Path, entry: &FileEntry) -> bool {
    sha256_file(&dir.join(&entry.path)).is_ok_and(|(sha, bytes)| sha == entry.sha256 && bytes == entry.bytes)
}

fn read_manifest(dir: &Path, source: &PairSource) -> Result<BTreeMap<u64, PairRecord>, TrainError> {
    let path = dir.join(MANIFEST);
    let text = match ref_files::read_text(&path, ref_files::MAX_TEXT_FILE_BYTES) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(e) => return Err(TrainError::io(&path, e)),
    };
    let conflict = |problem: String| TrainError::Conflict { path: path.clone(), problem };
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| conflict(format!("not a pairs manifest: {e}")))?;
    if value.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
        return Err(conflict(format!("not a {FORMAT} manifest")));
    }
    // Configs are compared as JSON parsed from text on both sides: serde_json's float parsing
    // may differ from the value printed in the last bit, the printed text never does.
    let current = serde_json::to_string(source.config())
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t))
        .map_err(|e| conflict(format!("cannot encode the config: {e}")))?;
    let stored = value.get("config").cloned().unwrap_or_default();
    let manifest: PairsManifest =
        serde_json::from_value(value).map_err(|e| conflict(format!("unreadable manifest: {e}")))?;
    if manifest.seed != source.seed() {
        return Err(conflict(format!("made with seed {}, not {}", manifest.seed, source.seed())));
    }
    if stored != current {
        let differing: Vec<String> = match (&stored, &current) {
            (serde_json::Value::Object(o), serde_json::Value::Object(n)) => {
                n.keys().filter(|k| o.get(*k) != n.get(*k)).cloned().collect()
            }
            _ => vec!["config".into()],
        };
        return Err(conflict(format!("made with another config (differs in: {})", differing.join(", "))));
    }
    Ok(manifest.pairs.into_iter().map(|r| (r.index, r)).collect())
}

fn write_manifest(dir: &Path, source: &PairSource, records: &BTreeMap<u64, PairRecord>) -> Result<(), TrainError> {
    let manifest = PairsManifest {
        format: FORMAT.into(),
        tool: format!("ref-train {}", env!("CARGO_PKG_VERSION")),
        flow_convention: FLOW_CONVENTION.into(),
        seed: source.seed(),
        config: source.config().clone(),
        pairs: records.values().cloned().collect(),
    };
    let mut text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| TrainError::io(dir.join(MANIFEST), format!("cannot encode the manifest: {e}")))?;
    text.push('\n');
    Ok(write_atomic(&dir.join(MANIFEST), text.as_bytes())?)
}

fn write_one(dir: &Path, source: &PairSource, index: u64) -> Result<PairRecord, TrainError> {
    let pair = source.pair(index)?;
    let [name_a, name_b, name_flow, name_info] = pair_file_names(index);
    let png = |img: &ref_features::RgbImage, name: &str| {
        ref_dataset_format::image::encode_png_rgb8(&img.data, img.width, img.height)
            .map_err(|e| TrainError::io(dir.join(name), format!("cannot encode PNG: {e}")))
    };
    let mut info = serde_json::to_string_pretty(&pair.info)
        .map_err(|e| TrainError::io(dir.join(&name_info), format!("cannot encode: {e}")))?;
    info.push('\n');
    let outputs = [
        png(&pair.a, &name_a)?,
        png(&pair.b, &name_b)?,
        encode_flow_npy(&pair.flow, pair.a.width, pair.a.height),
        info.into_bytes(),
    ];
    let mut entries = Vec::with_capacity(4);
    for (name, bytes) in [name_a, name_b, name_flow, name_info].into_iter().zip(outputs) {
        write_atomic(&dir.join(&name), &bytes)?;
        entries.push(FileEntry { path: name, sha256: sha256_hex(&bytes), bytes: bytes.len() as u64 });
    }
    let [a, b, flow, info]: [FileEntry; 4] =
        entries.try_into().map_err(|_| TrainError::io(dir, "internal: not four files"))?;
    let kind = match pair.info.kind {
        PairKind::Rendered(_) => "rendered",
        PairKind::Synthetic(_) => "synthetic",
    };
    Ok(PairRecord {
        index,
        kind: kind.into(),
        rotated: pair.info.rotation.is_some(),
        counts: pair.info.counts,
        files: PairFiles { a, b, flow, info },
    })
}

/// Writes pairs `0..count` of `source` to `dir` (created if needed), skipping those already
/// there and verified. `batch` pairs are made in parallel between manifest updates (0: twice
/// the thread count). On an error the manifest keeps every pair finished before it.
pub fn write_pairs(source: &PairSource, dir: &Path, count: u64, batch: usize) -> Result<WriteReport, TrainError> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, format!("cannot create folder: {e}")))?;
    let mut records = read_manifest(dir, source)?;
    let todo: Vec<u64> = (0..count)
        .filter(|i| {
            !records
                .get(i)
                .is_some_and(|r| verified(dir, &r.files.a) && verified(dir, &r.files.b) && verified(dir, &r.files.flow))
        })
        .collect();
    let report = WriteReport { written: todo.len() as u64, skipped: count - todo.len() as u64 };
    let batch = if batch == 0 { 2 * rayon::current_num_threads() } else { batch };
    for chunk in todo.chunks(batch) {
        let results: Vec<Result<PairRecord, TrainError>> =
            chunk.par_iter().map(|&i| write_one(dir, source, i)).collect();
        let mut first_error = None;
        for r in results {
            match r {
                Ok(record) => {
                    records.insert(record.index, record);
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        write_manifest(dir, source, &records)?;
        if let Some(e) = first_error {
            return Err(e);
        }
    }
    if todo.is_empty() && !dir.join(MANIFEST).exists() {
        write_manifest(dir, source, &records)?;
    }
    Ok(report)
}
