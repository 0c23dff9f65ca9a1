//! `ref-dataset extract`: local features for images, one feature file per image.
//!
//! Methods: `r2d2` (`--weights` required), `ref` and `rord` (the shipped weights unless
//! `--weights` is given), and `sift` (no weights). Each image gives a feature file in the
//! format of `ref_features::file` (keypoints N x 3 `[x, y, scale]`, scores N, descriptors
//! N x D, and a JSON header), readable with Python's `safetensors` package:
//!
//! - images given on the command line: `<out>/<path>.<method>.safetensors`, `<path>` relative
//!   to the folder the images share (so one folder gives `<out>/<file name>...`, and
//!   `yellow/cam0_yaw0/00005.png` and `brown/cam3_yaw45/00005.png` never collide);
//! - `--dataset D`: every image of the dataset (checked against its manifest first), named
//!   by its path relative to `D` (`<out>/brown/cam3_yaw45/00005.png.<method>.safetensors`).
//!
//! - `--dataset D --cache C`: every image of the dataset into the feature cache `eval --cache C`
//!   reads (`results/<dataset>/cache` by default), with the configuration `eval --method
//!   <method>` resolves for the same flags (eval's 2048 keypoints unless `--top-k`), so that a
//!   cluster can extract in parallel before the evaluation.
//!
//! - `--out features.h5` (a name ending in `.h5`): one hloc features file for every image
//!   instead (`ref_hloc::features`: a group per image named as above, relative to the dataset
//!   root with `--dataset`; keypoints N x 2, descriptors D x N, scores, scales, image_size;
//!   float32), which hloc's matchers and `eval --features` read. It is written whole (no
//!   resume, no `--shard`).
//!
//! `--shard I/N` (or `auto` in a Slurm array or Kubernetes Indexed Job) extracts only the
//! images at positions `k % N == I` of that list; shards write disjoint files. A file already
//! there with this extractor's fingerprint is kept, so an interrupted run resumes.

use crate::exit::usage;
use std::path::{Component, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;
use ref_eval::cache::read_image;

use crate::args::ExtractorArgs;
use crate::progress::Bar;

#[derive(Debug, Args)]
pub struct ExtractArgs {
    #[command(flatten)]
    pub extractor: ExtractorArgs,
    /// Images (PNG or JPEG).
    #[arg(required_unless_present = "dataset")]
    pub images: Vec<PathBuf>,
    /// Every image of this dataset (written by `ref-dataset render`) instead of a list.
    #[arg(long, conflicts_with = "images")]
    pub dataset: Option<PathBuf>,
    /// Output folder.
    #[arg(long, required_unless_present = "cache")]
    pub out: Option<PathBuf>,
    /// With --dataset: write into this evaluation feature cache (what `eval --cache` reads,
    /// `results/<dataset>/cache` by default) instead of --out.
    #[arg(long, requires = "dataset", conflicts_with = "out")]
    pub cache: Option<PathBuf>,
    /// Extract only shard I of N of the images (positions k % N == I), e.g. 0/4; `auto` (or
    /// `auto/N`) takes it from a Slurm array task or a Kubernetes Indexed Job.
    #[arg(long)]
    pub shard: Option<String>,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The deepest folder every image is in (lexically; `.` for plain file names).
fn common_folder(images: &[PathBuf]) -> PathBuf {
    let parents: Vec<Vec<Component<'_>>> =
        images.iter().map(|p| p.parent().map(|d| d.components().collect()).unwrap_or_default()).collect();
    let Some(first) = parents.first() else { return PathBuf::new() };
    let n = (0..first.len()).take_while(|&i| parents.iter().all(|p| p.get(i) == first.get(i))).count();
    first[..n].iter().collect()
}

/// An image to extract.
struct Input {
    path: PathBuf,
    /// Its name relative to the folder the images share (or the dataset root).
    name: String,
    /// Its sha256 in the dataset's manifest (dataset inputs only).
    sha256: Option<String>,
}

/// Every image to extract, in order (before sharding).
fn inputs(a: &ExtractArgs) -> anyhow::Result<Vec<Input>> {
    if let Some(root) = &a.dataset {
        let ds =
            ref_dataset_format::Dataset::open(root).with_context(|| format!("{}: cannot extract", root.display()))?;
        ds.verify().context("the dataset does not match its manifest")?;
        return ds
            .trajectories
            .iter()
            .flat_map(|t| &t.views)
            .map(|v| {
                Ok(Input {
                    path: root.join(&v.image),
                    name: v.image.clone(),
                    sha256: Some(ds.sha256(&v.image)?.to_owned()),
                })
            })
            .collect();
    }
    let common = common_folder(&a.images);
    a.images
        .iter()
        .map(|p| {
            let rel = p.strip_prefix(&common).unwrap_or(p);
            if rel.as_os_str().is_empty() || p.file_name().is_none() {
                bail!("{}: not a file", p.display());
            }
            let name = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
            Ok(Input { path: p.clone(), name, sha256: None })
        })
        .collect()
}

fn is_h5(p: &std::path::Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("h5") || e.eq_ignore_ascii_case("hdf5"))
}

/// `--out features.h5`: every image's features into one hloc features file.
fn run_h5(a: &ExtractArgs, out: &std::path::Path) -> anyhow::Result<()> {
    if a.shard.is_some() {
        usage!("--out {}: an hloc file is written whole; --shard writes feature files (give a folder)", out.display());
    }
    let extractor = a.extractor.build()?;
    let method = extractor.method().to_string();
    let inputs = inputs(a)?;
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = inputs.iter().find(|i| !seen.insert(i.name.as_str())) {
        bail!("two images are both named {} in {}", dup.name, out.display());
    }
    // A list is read whole first, so that a bad image is reported before any work is done.
    let preloaded = match a.dataset {
        None => Some(inputs.iter().map(|i| read_image(&i.path)).collect::<Result<Vec<_>, _>>()?),
        Some(_) => None,
    };
    let mut writer = ref_hloc::FeaturesWriter::create(out)?;
    let bar = Bar::new("{msg:>8} [{bar:30}] {pos}/{len} images  {rate}  ETA {eta_precise}");
    bar.begin(inputs.len() as u64, &method);
    let mut total = 0usize;
    for (k, input) in inputs.iter().enumerate() {
        let image = match &preloaded {
            Some(images) => images[k].clone(),
            None => read_image(&input.path)?,
        };
        let f = extractor.extract(&image).with_context(|| format!("{}: extraction failed", input.path.display()))?;
        total += f.len();
        writer.write(&input.name, &f)?;
        bar.0.inc(1);
    }
    let written = writer.finish()?;
    bar.0.finish_and_clear();
    if a.json {
        let report = serde_json::json!({
            "method": method,
            "fingerprint": extractor.fingerprint(),
            "images": inputs.len(),
            "extracted": inputs.len(),
            "keypoints": total,
            "file": written,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{method}: {} images, {total} keypoints, written to {} (hloc features)",
            inputs.len(),
            written.display()
        );
    }
    Ok(())
}

pub fn run(a: &ExtractArgs) -> anyhow::Result<()> {
    if let Some(out) = a.out.as_deref().filter(|o| is_h5(o)) {
        return run_h5(a, out);
    }
    let shard = a.shard.as_deref().map(ref_dataset_format::Shard::resolve).transpose()?;
    let extractor = match &a.cache {
        Some(_) => a.extractor.eval_config()?.build()?,
        None => a.extractor.build()?,
    };
    let method = extractor.method().to_string();
    let fingerprint = extractor.fingerprint();
    let mut inputs = inputs(a)?;
    let listed = inputs.len();
    if let Some(s) = shard {
        inputs = inputs.into_iter().enumerate().filter(|(k, _)| s.owns(*k)).map(|(_, i)| i).collect();
    }
    let cache = a.cache.as_ref().map(ref_eval::cache::FeatureCache::new);
    let folder = match (&cache, &a.out) {
        (Some(c), _) => c.root.clone(),
        (None, Some(out)) => out.clone(),
        (None, None) => usage!("give --out (or --cache with --dataset)"),
    };
    let mut seen = std::collections::BTreeMap::new();
    let mut outputs = Vec::new();
    for input in &inputs {
        let out = match (&cache, &input.sha256) {
            (Some(c), Some(sha)) => c.entry(extractor.as_ref(), sha),
            _ => folder.join(format!("{}.{method}.safetensors", input.name)),
        };
        if let Some(prev) = seen.insert(out.clone(), input.path.clone())
            && cache.is_none()
        {
            bail!("{} and {} would both write {}", prev.display(), input.path.display(), out.display());
        }
        outputs.push(out);
    }
    // A list is read whole first, so that a bad image is reported before any work is done; a
    // dataset's images were just checked against its manifest and are read one at a time.
    let preloaded = match a.dataset {
        None => Some(inputs.iter().map(|i| read_image(&i.path)).collect::<Result<Vec<_>, _>>()?),
        Some(_) => None,
    };
    let part = shard.map(|s| format!("extract.{method}.{}", s.tag()));
    let _lock = crate::args::lock(&folder, part.as_deref(), "ref-dataset extract")?;
    let bar = Bar::new("{msg:>8} [{bar:30}] {pos}/{len} images  {rate}  ETA {eta_precise}");
    bar.begin(inputs.len() as u64, &method);
    let (mut total, mut kept) = (0usize, 0usize);
    for (k, (input, out)) in inputs.iter().zip(&outputs).enumerate() {
        let done = ref_features::read_features(out)
            .ok()
            .filter(|f| f.header.method == method && f.header.fingerprint == fingerprint);
        if let Some(f) = done {
            total += f.features.len();
            kept += 1;
            bar.0.inc(1);
            continue;
        }
        let image = match &preloaded {
            Some(images) => images[k].clone(),
            None => read_image(&input.path)?,
        };
        let f = extractor.extract(&image).with_context(|| format!("{}: extraction failed", input.path.display()))?;
        total += f.len();
        // Cache entries record the image by its dataset path, as `eval` writes them.
        let source = if cache.is_some() { input.name.clone() } else { input.path.to_string_lossy().into_owned() };
        let bytes = ref_features::to_bytes(&method, &fingerprint, &source, &f)?;
        ref_dataset_format::write_atomic(out, &bytes)?;
        bar.0.inc(1);
    }
    bar.0.finish_and_clear();
    let shard_text = shard.map(|s| format!(" (shard {s} of {listed} images)")).unwrap_or_default();
    if a.json {
        let report = serde_json::json!({
            "method": method,
            "fingerprint": fingerprint,
            "shard": shard,
            "images": inputs.len(),
            "extracted": inputs.len() - kept,
            "kept": kept,
            "keypoints": total,
            "folder": folder,
            "files": outputs,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{method}: {} images{shard_text} ({} extracted, {kept} already there), {total} keypoints, written to {}{}",
            inputs.len(),
            inputs.len() - kept,
            folder.display(),
            if cache.is_some() { " (evaluation cache)" } else { "" }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_are_named_relative_to_the_folder_they_share() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(common_folder(&[p("ds/yellow/cam0_yaw0/00005.png"), p("ds/brown/cam3_yaw45/00005.png")]), p("ds"));
        assert_eq!(common_folder(&[p("a/b/x.png"), p("a/b/y.png")]), p("a/b"));
        assert_eq!(common_folder(&[p("x.png")]), p(""));
        assert_eq!(common_folder(&[p("/abs/x.png"), p("rel/y.png")]), p(""));
    }
}
