//! `ref-dataset extract`: local features for images, one feature file per image.
//!
//! Methods: `r2d2` (`--weights` required), `ref` and `rord` (the shipped weights unless
//! `--weights` is given), and `sift` (no weights). Each image gives
//! `<out>/<image file name>.<method>.safetensors` in the format of `ref_features::file`
//! (keypoints N x 3 `[x, y, scale]`, scores N, descriptors N x D, and a JSON header), readable
//! with Python's `safetensors` package.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::Args;
use ref_eval::cache::read_image;
use ref_features::RgbImage;

use crate::args::ExtractorArgs;
use crate::progress::Bar;

#[derive(Debug, Args)]
pub struct ExtractArgs {
    #[command(flatten)]
    pub extractor: ExtractorArgs,
    /// Images (PNG or JPEG).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &ExtractArgs) -> anyhow::Result<()> {
    let extractor = a.extractor.build()?;
    let method = extractor.method().to_string();
    let mut outputs = Vec::new();
    let mut seen = std::collections::BTreeMap::new();
    for img in &a.images {
        let name = img.file_name().with_context(|| format!("{}: not a file", img.display()))?;
        let out = a.out.join(format!("{}.{method}.safetensors", name.to_string_lossy()));
        if let Some(prev) = seen.insert(out.clone(), img.clone()) {
            bail!("{} and {} would both write {}", prev.display(), img.display(), out.display());
        }
        outputs.push(out);
    }
    // Read every image first, so that a bad one is reported before any work is done.
    let images: Vec<RgbImage> = a.images.iter().map(|p| read_image(p)).collect::<Result<_, _>>()?;
    let _lock = crate::args::lock(&a.out, None, "ref-dataset extract")?;
    let bar = Bar::new("{msg:>8} [{bar:30}] {pos}/{len} images  {rate}  ETA {eta_precise}");
    bar.begin(images.len() as u64, &method);
    let fingerprint = extractor.fingerprint();
    let mut total = 0usize;
    for ((out, path), image) in outputs.iter().zip(&a.images).zip(&images) {
        let f = extractor.extract(image).with_context(|| format!("{}: extraction failed", path.display()))?;
        total += f.len();
        ref_features::write_features(out, &method, &fingerprint, &path.to_string_lossy(), &f)?;
        bar.0.inc(1);
    }
    bar.0.finish_and_clear();
    if a.json {
        let report = serde_json::json!({
            "method": method,
            "fingerprint": fingerprint,
            "images": images.len(),
            "keypoints": total,
            "files": outputs,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{method}: {} images, {total} keypoints, written to {}", images.len(), a.out.display());
    }
    Ok(())
}
