//! `ref-dataset extract`: local features for images, one feature file per image.
//!
//! Methods: `r2d2`, `ref` and `rord` (networks, `--weights` required until the project ships
//! its own), and `sift` (no weights). Each image gives `<out>/<image file name>.<method>.safetensors`
//! in the format of `ref_features::file` (keypoints N x 3 `[x, y, scale]`, scores N,
//! descriptors N x D, and a JSON header), readable with Python's `safetensors` package.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use ref_features::{FeatureExtractor, RgbImage};
use ref_nets::{Method, NetConfig, NetExtractor};
use ref_sift::{Sift, SiftConfig};

/// Extractor names on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// R2D2 (naver/r2d2 checkpoints, e.g. r2d2_WASF_N16.pt).
    R2d2,
    /// ReF, the C8-steerable network (e2cnn state dict, exported filters or safetensors).
    Ref,
    /// RoRD / D2-Net (`{'model': state_dict}` checkpoints such as rord.pth or d2_tf.pth), or
    /// the shipped RoRD-style network (R2D2 architecture, reported as `rord-style`).
    Rord,
    /// SIFT, as OpenCV computes it (no weights).
    Sift,
}

impl MethodArg {
    pub fn name(self) -> &'static str {
        match self {
            MethodArg::R2d2 => "r2d2",
            MethodArg::Ref => "ref",
            MethodArg::Rord => "rord",
            MethodArg::Sift => "sift",
        }
    }
}

/// Settings shared by `extract` and the evaluation.
#[derive(Debug, Args, Clone)]
pub struct ExtractorArgs {
    /// Feature method.
    #[arg(long, value_enum)]
    pub method: MethodArg,
    /// Network weights (required for r2d2; ref and rord default to the shipped
    /// weights/ref.safetensors and weights/rord-style.safetensors).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Keep at most this many keypoints per image (best scores).
    #[arg(long)]
    pub top_k: Option<usize>,
    /// R2D2 / ReF: one full-resolution level instead of the official pyramid.
    #[arg(long)]
    pub single_scale: bool,
    /// ReF: unpooled descriptors (8 orientation channels per field, 512-D for the published
    /// architecture) instead of the rotation-invariant pooled ones.
    #[arg(long)]
    pub unpooled: bool,
    /// A JSON file with the method's full settings (`NetConfig` or `SiftConfig`); the flags
    /// above override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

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
}

/// A JSON settings file, or the defaults without one.
pub(crate) fn read_config<T: serde::de::DeserializeOwned + Default>(path: Option<&Path>) -> anyhow::Result<T> {
    let Some(p) = path else { return Ok(T::default()) };
    let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a valid settings file", p.display()))
}

/// Builds the extractor the arguments describe.
pub fn build_extractor(a: &ExtractorArgs) -> anyhow::Result<Box<dyn FeatureExtractor>> {
    if a.method == MethodArg::Sift {
        if a.weights.is_some() {
            bail!("sift takes no --weights");
        }
        let mut cfg: SiftConfig = read_config(a.config.as_deref())?;
        if a.top_k.is_some() {
            cfg.n_features = a.top_k;
        }
        return Ok(Box::new(Sift::new(cfg).map_err(|e| anyhow::anyhow!("sift settings: {e}"))?));
    }
    let method = Method::parse(a.method.name()).context("unknown method")?;
    let default = match &a.weights {
        Some(_) => None,
        None => default_weights(a.method)?,
    };
    let Some(weights) = a.weights.as_ref().or(default.as_ref()) else {
        bail!(
            "--weights is required for {}: {}",
            a.method.name(),
            match a.method {
                MethodArg::R2d2 =>
                    "the official checkpoints are r2d2_WASF_N16.pt etc. from github.com/naver/r2d2 (models/)",
                MethodArg::Ref => "an e2cnn state dict, a folder of exported filters or a safetensors file",
                _ => "a RoRD or D2-Net checkpoint ({'model': state_dict})",
            }
        );
    };
    let mut cfg: NetConfig = read_config(a.config.as_deref())?;
    if a.single_scale {
        let keep = cfg.pyramid.clone();
        cfg.pyramid = ref_nets::detect::PyramidConfig {
            reliability_thr: keep.reliability_thr,
            repeatability_thr: keep.repeatability_thr,
            top_k: keep.top_k,
            ..ref_nets::detect::PyramidConfig::single_scale()
        };
    }
    if a.top_k.is_some() {
        cfg.pyramid.top_k = a.top_k;
        cfg.d2net.top_k = a.top_k;
    }
    if a.unpooled {
        if a.method != MethodArg::Ref {
            bail!("--unpooled applies to ref only");
        }
        cfg.ref_descriptors = ref_nets::refnet::RefDescriptors::Unpooled;
    }
    let e = NetExtractor::load(method, weights, cfg).with_context(|| format!("loading {} weights", a.method.name()))?;
    Ok(Box::new(e))
}

/// The weights the project ships (trained by `ref-dataset train`), used when `--weights` is not
/// given: `weights/ref.safetensors` for `ref` and `weights/rord-style.safetensors` for `rord`
/// (an R2D2-architecture network trained with rotation augmentation, reported as
/// `rord-style`). They are looked up in `$REF_WEIGHTS_DIR`, then `./weights`, then the
/// source tree this binary was built from. R2D2 has no shipped default: its official
/// checkpoints are loaded with `--weights`.
pub fn default_weights(method: MethodArg) -> anyhow::Result<Option<PathBuf>> {
    let file = match method {
        MethodArg::Ref => "ref.safetensors",
        MethodArg::Rord => "rord-style.safetensors",
        _ => return Ok(None),
    };
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("REF_WEIGHTS_DIR") {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("weights"));
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights"));
    for d in &dirs {
        let p = d.join(file);
        if p.is_file() {
            return Ok(Some(p));
        }
    }
    bail!(
        "no {} weights given and the shipped {file} is in none of {}; pass --weights PATH",
        method.name(),
        dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
    )
}

/// Reads an image for feature extraction (the evaluation's reader: PNG or JPEG to RGB, errors
/// naming the file).
pub fn read_image(path: &Path) -> anyhow::Result<RgbImage> {
    Ok(ref_eval::cache::read_image(path)?)
}

pub fn run(a: &ExtractArgs) -> anyhow::Result<()> {
    let extractor = build_extractor(&a.extractor)?;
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
    let images: Vec<RgbImage> = a.images.iter().map(|p| read_image(p)).collect::<anyhow::Result<_>>()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let bar = ProgressBar::new(images.len() as u64).with_style(
        ProgressStyle::with_template("{msg:>8} [{bar:30}] {pos}/{len} images  {per_sec}  ETA {eta_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(method.clone());
    let fingerprint = extractor.fingerprint();
    let mut total = 0usize;
    for ((out, path), image) in outputs.iter().zip(&a.images).zip(&images) {
        let f = extractor.extract(image).with_context(|| format!("{}: extraction failed", path.display()))?;
        total += f.len();
        ref_features::write_features(out, &method, &fingerprint, &path.to_string_lossy(), &f)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!("{method}: {} images, {total} keypoints, written to {}", images.len(), a.out.display());
    Ok(())
}
