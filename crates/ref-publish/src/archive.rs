//! The benchmark archive: a deterministic `.tar.zst` that anyone can verify.
//!
//! Layout (every path under one folder named after the dataset):
//! `NAME/DATASET_CARD.md`, `NAME/SHA256SUMS` (`sha256sum -c` format, every other file),
//! `NAME/manifest.json`, then every file the manifest lists, and `NAME/results/...` when the
//! dataset folder has results, in sorted order. Entries carry mode 0644, mtime 0 and no owner,
//! and zstd runs single-threaded at a fixed level, so the same dataset gives the same bytes.

use ref_dataset_format::hash::{Sha256Hasher, sha256_hex};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::PublishError;
use ref_dataset_format::Dataset;
use ref_dataset_format::name_files;

/// The checksum list's name in the archive.
pub const SHA256SUMS: &str = "SHA256SUMS";
/// The card's name in the archive.
pub const CARD: &str = "DATASET_CARD.md";

/// What was written.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ArchiveReport {
    /// The archive.
    pub path: PathBuf,
    /// Files in it.
    pub files: usize,
    /// Bytes of the files before compression.
    pub content_bytes: u64,
    /// Bytes of the archive.
    pub bytes: u64,
}

/// What verification found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ArchiveSummary {
    /// The folder inside the archive.
    pub name: String,
    /// Files checked.
    pub files: usize,
    /// Bytes checked.
    pub bytes: u64,
}

/// Folders of a results directory that are not results (the feature cache of `ref-dataset eval`).
const NOT_RESULTS: [&str; 1] = ["cache"];

/// The files to archive besides the card and the sums, as (path inside the archive folder,
/// file on disk): the manifest, its files, and the evaluation results under `results/`: those
/// of `results` when given, else the dataset folder's own `results/` if present. The feature
/// cache (`cache/`) is left out.
fn content_files(ds: &Dataset, results: Option<&Path>) -> Result<Vec<(String, PathBuf)>, PublishError> {
    let mut files: Vec<(String, PathBuf)> =
        vec![(ref_dataset_format::manifest::MANIFEST.to_owned(), ds.root.join(ref_dataset_format::manifest::MANIFEST))];
    files.extend(ds.manifest.files.keys().map(|k| (k.clone(), ds.root.join(k))));
    let own = ds.root.join("results");
    let results = match results {
        Some(r) => Some(r.to_owned()),
        None => own.is_dir().then_some(own),
    };
    if let Some(results) = results {
        if !results.is_dir() {
            return Err(PublishError::io(&results, "the results folder does not exist"));
        }
        let mut stack = vec![results.clone()];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).map_err(|e| PublishError::io(&dir, e))? {
                let p = e.map_err(|e| PublishError::io(&dir, e))?.path();
                let rel = p.strip_prefix(&results).unwrap_or(&p);
                let rel = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
                if p.is_dir() {
                    if !(dir == results && NOT_RESULTS.contains(&rel.as_str())) {
                        stack.push(p);
                    }
                } else {
                    files.push((format!("results/{rel}"), p));
                }
            }
        }
    }
    files.sort();
    files.dedup_by(|a, b| a.0 == b.0);
    Ok(files)
}

fn header(size: u64) -> tar::Header {
    let mut h = tar::Header::new_ustar();
    h.set_size(size);
    h.set_mode(0o644);
    h.set_mtime(0);
    h.set_uid(0);
    h.set_gid(0);
    h.set_entry_type(tar::EntryType::Regular);
    h
}

/// Writes the archive of a verified dataset with the card. Call [`Dataset::verify`] first:
/// the sums of the listed files are taken from the manifest (an unverified, altered file would
/// then disagree with `SHA256SUMS`, which [`verify_archive`] reports).
///
/// `results` is the folder whose evaluation results go under `results/` (`ref-dataset eval`
/// writes `results/<dataset name>/`); `None` takes the dataset folder's own `results/` if any.
pub fn write_archive(
    ds: &Dataset,
    card: &str,
    results: Option<&Path>,
    out: &Path,
    zstd_level: i32,
) -> Result<ArchiveReport, PublishError> {
    let files = content_files(ds, results)?;
    let mut sums = String::new();
    let mut card_and_files: Vec<(String, Vec<u8>)> = vec![(CARD.to_owned(), card.as_bytes().to_vec())];
    // The sums cover the card and every file. Files the manifest lists take its sha256, which
    // `Dataset::verify` has just checked; only the others (the manifest itself, results) are
    // hashed here. Every file is then streamed into the archive once, keeping memory flat.
    sums.push_str(&format!("{}  {CARD}\n", sha256_hex(card.as_bytes())));
    for (rel, path) in &files {
        let sha = match ds.manifest.files.get(rel) {
            Some(record) => record.sha256.clone(),
            None => ref_dataset_format::hash::sha256_file(path)?.0,
        };
        sums.push_str(&format!("{sha}  {rel}\n"));
    }
    card_and_files.push((SHA256SUMS.to_owned(), sums.into_bytes()));

    // Written under a temporary name, synced and renamed into place by the commit at the end;
    // an error on the way drops the file and removes the temporary.
    let file = ref_dataset_format::AtomicFile::create(out)?;
    let tmp = file.temporary().to_owned();
    let enc = zstd::stream::Encoder::new(file, zstd_level).map_err(|e| PublishError::io(&tmp, e))?;
    let mut tar = tar::Builder::new(enc);
    tar.mode(tar::HeaderMode::Deterministic);
    let mut content = 0u64;
    for (name, bytes) in &card_and_files {
        let mut h = header(bytes.len() as u64);
        tar.append_data(&mut h, format!("{}/{name}", ds.name), bytes.as_slice())
            .map_err(|e| PublishError::io(&tmp, e))?;
        content += bytes.len() as u64;
    }
    for (rel, path) in &files {
        let len =
            ref_files::regular_file(path, ref_files::MAX_DATASET_FILE_BYTES).map_err(|e| PublishError::io(path, e))?;
        let f = std::fs::File::open(path).map_err(|e| PublishError::io(path, e))?.take(len);
        let mut h = header(len);
        tar.append_data(&mut h, format!("{}/{rel}", ds.name), f).map_err(|e| PublishError::io(path, e))?;
        content += len;
    }
    let enc = tar.into_inner().map_err(|e| PublishError::io(&tmp, e))?;
    enc.finish().map_err(|e| PublishError::io(&tmp, e))?.commit()?;
    let bytes = std::fs::metadata(out).map_err(|e| PublishError::io(out, e))?.len();
    Ok(ArchiveReport { path: out.to_owned(), files: card_and_files.len() + files.len(), content_bytes: content, bytes })
}

/// Reads the whole archive, hashing every file, and checks it against its `SHA256SUMS` and
/// its `manifest.json`. The error names every missing, extra or altered file, or where the
/// archive is truncated or corrupt.
pub fn verify_archive(path: &Path) -> Result<ArchiveSummary, PublishError> {
    let damaged = |problem: String| PublishError::Damaged { path: path.to_owned(), problem };
    let file = ref_files::open_regular(path, u64::MAX).map_err(|e| PublishError::io(path, e))?;
    let dec = zstd::stream::Decoder::new(file).map_err(|e| damaged(format!("not a zstd stream: {e}")))?;
    let mut tar = tar::Archive::new(dec);
    let mut hashes: BTreeMap<String, (String, u64)> = BTreeMap::new();
    let mut sums_text: Option<String> = None;
    let mut manifest_bytes: Option<Vec<u8>> = None;
    let mut root: Option<String> = None;
    let mut last = String::from("(start)");
    let entries = tar.entries().map_err(|e| damaged(format!("not a tar archive: {e}")))?;
    for entry in entries {
        let mut entry = entry.map_err(|e| damaged(format!("truncated or corrupt after {last}: {e}")))?;
        let name =
            entry.path().map_err(|e| damaged(format!("bad entry name after {last}: {e}")))?.display().to_string();
        let (top, rel) =
            name.split_once('/').ok_or_else(|| damaged(format!("entry '{name}' is not inside a dataset folder")))?;
        match &root {
            None => root = Some(top.to_owned()),
            Some(r) if r != top => return Err(damaged(format!("entry '{name}' is outside the folder '{r}/'"))),
            Some(_) => {}
        }
        let mut hasher = Sha256Hasher::new();
        let mut buf = vec![0u8; 1 << 16];
        let mut size = 0u64;
        let keep = rel == SHA256SUMS || rel == ref_dataset_format::manifest::MANIFEST;
        let mut kept = Vec::new();
        loop {
            let n = entry.read(&mut buf).map_err(|e| damaged(format!("truncated or corrupt in {rel}: {e}")))?;
            if n == 0 {
                break;
            }
            hasher.update(&buf[..n]);
            if keep {
                kept.extend_from_slice(&buf[..n]);
            }
            size += n as u64;
        }
        let sha: String = hasher.finish_hex();
        if rel == SHA256SUMS {
            sums_text = Some(String::from_utf8(kept).map_err(|_| damaged("SHA256SUMS is not text".into()))?);
        } else {
            if rel == ref_dataset_format::manifest::MANIFEST {
                manifest_bytes = Some(kept);
            }
            if hashes.insert(rel.to_owned(), (sha, size)).is_some() {
                return Err(damaged(format!("{rel} appears twice")));
            }
        }
        last = rel.to_owned();
    }
    // Nothing may follow the tar's end: not inside the zstd stream (beyond zero padding), not
    // after it (appended bytes do not decode as another frame).
    let mut rest = Vec::new();
    match std::io::Read::read_to_end(&mut tar.into_inner(), &mut rest) {
        Err(e) => return Err(damaged(format!("bytes after the end of the archive ({e})"))),
        Ok(_) if rest.iter().any(|&b| b != 0) => {
            return Err(damaged(format!("{} bytes of data after the end of the archive", rest.len())));
        }
        Ok(_) => {}
    }
    let sums_text = sums_text.ok_or_else(|| damaged("no SHA256SUMS in the archive".into()))?;
    let mut listed: BTreeMap<String, String> = BTreeMap::new();
    for (n, line) in sums_text.lines().enumerate() {
        let (sha, rel) =
            line.split_once("  ").ok_or_else(|| damaged(format!("SHA256SUMS line {} is malformed", n + 1)))?;
        listed.insert(rel.to_owned(), sha.to_owned());
    }
    let missing: Vec<String> = listed.keys().filter(|k| !hashes.contains_key(*k)).cloned().collect();
    let extra: Vec<String> = hashes.keys().filter(|k| !listed.contains_key(*k)).cloned().collect();
    let altered: Vec<String> =
        listed.iter().filter(|(k, sha)| hashes.get(*k).is_some_and(|h| &h.0 != *sha)).map(|(k, _)| k.clone()).collect();
    let mut problems = Vec::new();
    if !missing.is_empty() {
        problems.push(format!("{} missing: {}", missing.len(), name_files(&missing)));
    }
    if !extra.is_empty() {
        problems.push(format!("{} not in SHA256SUMS: {}", extra.len(), name_files(&extra)));
    }
    if !altered.is_empty() {
        problems.push(format!("{} altered (sha256 differs from SHA256SUMS): {}", altered.len(), name_files(&altered)));
    }
    // The manifest must agree with the sums for every file it lists.
    match manifest_bytes {
        None => problems.push("no manifest.json in the archive".into()),
        Some(bytes) => {
            let manifest = ref_dataset_format::manifest::Manifest::parse(&bytes, Path::new("manifest.json"))
                .map_err(|e| damaged(format!("{e}")))?;
            let disagree: Vec<String> = manifest
                .files
                .iter()
                .filter(|(k, rec)| hashes.get(*k).is_none_or(|h| h.0 != rec.sha256 || h.1 != rec.bytes))
                .map(|(k, _)| k.clone())
                .collect();
            if !disagree.is_empty() {
                problems.push(format!(
                    "{} files differ from manifest.json or are absent: {}",
                    disagree.len(),
                    name_files(&disagree)
                ));
            }
        }
    }
    if !problems.is_empty() {
        return Err(damaged(problems.join("; ")));
    }
    Ok(ArchiveSummary {
        name: root.unwrap_or_default(),
        files: hashes.len() + 1,
        bytes: hashes.values().map(|h| h.1).sum(),
    })
}
