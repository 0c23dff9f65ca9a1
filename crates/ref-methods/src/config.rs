//! The method value, its presets and method files.

use std::path::{Path, PathBuf};

use ref_match::{MatchConfig, RansacConfig};
use serde::{Deserialize, Serialize};

use crate::MethodError;

/// Which extractor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// ReF, the C8-steerable network (e2cnn state dict, exported filters or safetensors).
    Ref,
    /// RoRD / D2-Net (`{'model': state_dict}` checkpoints such as rord.pth), or the shipped
    /// RoRD-style network (R2D2 architecture, reported as `rord-style`).
    Rord,
    /// R2D2 (naver/r2d2 checkpoints, e.g. r2d2_WASF_N16.pt).
    R2d2,
    /// SIFT, as OpenCV computes it (no weights).
    Sift,
}

impl Kind {
    /// The kind's name (`ref`, `rord`, `r2d2`, `sift`).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Ref => "ref",
            Kind::Rord => "rord",
            Kind::R2d2 => "r2d2",
            Kind::Sift => "sift",
        }
    }
}

/// Detection scales of R2D2 and ReF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scales {
    /// The official multi-scale pyramid.
    #[default]
    Pyramid,
    /// One full-resolution level.
    Single,
}

/// ReF's descriptors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Descriptors {
    /// Group-pooled, rotation invariant.
    #[default]
    Pooled,
    /// Every orientation channel (8 per field).
    Unpooled,
}

/// One extractor of a method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtractorConfig {
    /// Which extractor.
    pub kind: Kind,
    /// Network weights; `None`: the shipped ones (none for R2D2).
    #[serde(default)]
    pub weights: Option<PathBuf>,
    /// Keypoints kept per image (best scores); `None`: the extractor's own limit.
    #[serde(default)]
    pub top_k: Option<usize>,
    /// Detection scales.
    #[serde(default)]
    pub scales: Scales,
    /// ReF descriptors.
    #[serde(default)]
    pub descriptors: Descriptors,
    /// A JSON file with the extractor's full settings (`NetConfig` or `SiftConfig`); the
    /// fields above override it.
    #[serde(default)]
    pub settings: Option<PathBuf>,
    /// Networks: the convolutions' arithmetic, `fp32` (default) or `bf16` (AVX-512 BF16).
    #[serde(default, skip_serializing_if = "ref_nets::conv::Precision::is_fp32")]
    pub precision: ref_nets::conv::Precision,
    /// A preset's own shipped weights file (looked up as the defaults are,
    /// [`crate::weights::shipped`]), used when `weights` is `None`; not part of method files.
    #[serde(skip)]
    pub shipped: Option<&'static str>,
}

impl ExtractorConfig {
    /// An extractor of this kind with the defaults.
    pub fn of(kind: Kind) -> ExtractorConfig {
        ExtractorConfig {
            kind,
            weights: None,
            top_k: None,
            scales: Scales::default(),
            descriptors: Descriptors::default(),
            settings: None,
            precision: ref_nets::conv::Precision::Fp32,
            shipped: None,
        }
    }
}

/// A method: its extractors (several are pooled as RoRD's ensemble does) and, optionally, its
/// own matcher, verifier and ensemble selection (otherwise the benchmark's settings apply).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodConfig {
    /// Its name (results folder of a method file).
    pub name: String,
    /// What it is, in words.
    #[serde(default)]
    pub description: String,
    /// Its extractors.
    pub extractors: Vec<ExtractorConfig>,
    /// Mutual-nearest-neighbour matching.
    #[serde(default)]
    pub matching: Option<MatchConfig>,
    /// RANSAC.
    #[serde(default)]
    pub verification: Option<RansacConfig>,
    /// Fraction of the pooled matches (most similar first) an ensemble keeps.
    #[serde(default)]
    pub ensemble_keep_fraction: Option<f64>,
    /// The paper's rotation prior: the query's unpooled orientation channels are shifted by
    /// the reference camera's yaw, rounded to 45 degrees, before MNN (one ReF extractor with
    /// `descriptors = "unpooled"`; per-angle protocol). Written only when set.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rotation_prior: bool,
}

impl MethodConfig {
    fn single(name: &str, kind: Kind, description: &str) -> MethodConfig {
        MethodConfig {
            name: name.into(),
            description: description.into(),
            extractors: vec![ExtractorConfig::of(kind)],
            matching: None,
            verification: None,
            ensemble_keep_fraction: None,
            rotation_prior: false,
        }
    }

    /// Checks the method: at least one extractor, settings in range.
    pub fn validate(&self) -> Result<(), MethodError> {
        let what = format!("method {}", self.name);
        if self.name.trim().is_empty() {
            return Err(MethodError::invalid("method", "has no name"));
        }
        if self.extractors.is_empty() {
            return Err(MethodError::invalid(what, "has no extractor"));
        }
        if let Some(m) = &self.matching {
            m.validate().map_err(|e| MethodError::invalid(&what, e.to_string()))?;
        }
        if let Some(r) = &self.verification {
            r.validate().map_err(|e| MethodError::invalid(&what, e.to_string()))?;
        }
        if let Some(f) = self.ensemble_keep_fraction
            && !(0.0..=1.0).contains(&f)
        {
            return Err(MethodError::invalid(what, format!("ensemble_keep_fraction must be in [0, 1], got {f}")));
        }
        if self.extractors.iter().any(|e| e.top_k == Some(0)) {
            return Err(MethodError::invalid(what, "top_k must be at least 1"));
        }
        if self.rotation_prior
            && !matches!(self.extractors.as_slice(), [e] if e.kind == Kind::Ref && e.descriptors == Descriptors::Unpooled)
        {
            return Err(MethodError::invalid(
                what,
                "rotation_prior needs exactly one extractor, `ref` with descriptors = \"unpooled\" (orientation channels to shift)",
            ));
        }
        Ok(())
    }
}

/// The built-in presets, in listing order.
pub fn presets() -> Vec<MethodConfig> {
    let mut ensemble = MethodConfig::single(
        "ensemble",
        Kind::Ref,
        "ReF + RoRD-style pooled as RoRD does: MNN matches of each, the most similar half kept, then RANSAC",
    );
    ensemble.extractors.push(ExtractorConfig::of(Kind::Rord));
    let mut prior = MethodConfig::single(
        "ref-rotation-prior",
        Kind::Ref,
        "ReF's unpooled C8 features with the known rotation as prior (the paper's ablation): the query's orientation \
         channels shifted by the reference camera's yaw rounded to 45 degrees, then MNN (per-angle protocol)",
    );
    prior.extractors[0].descriptors = Descriptors::Unpooled;
    prior.rotation_prior = true;
    // The paper's ablations (docs/training.md), each with its own shipped weights: the group
    // order (the recipe's ReF with every layer undilated, as C8 and with the rotation group C4
    // or C16) and three standard convolutions after group pooling.
    let own_network = |name: &str, file: &'static str, description: &str| {
        let mut m = MethodConfig::single(name, Kind::Ref, description);
        m.extractors[0].shipped = Some(file);
        m
    };
    vec![
        MethodConfig::single("ref", Kind::Ref, "ReF, C8-steerable CNN, group-pooled descriptors (shipped weights)"),
        MethodConfig::single(
            "rord-style",
            Kind::Rord,
            "RoRD-style: the R2D2 architecture trained with rotation augmentation (shipped weights); `rord` with \
             --weights loads RoRD / D2-Net checkpoints",
        ),
        MethodConfig::single("r2d2", Kind::R2d2, "R2D2 (naver/r2d2 checkpoints; --weights required)"),
        MethodConfig::single("sift", Kind::Sift, "SIFT as OpenCV 4.12 computes it (no weights)"),
        ensemble,
        prior,
        own_network(
            "ref-undilated",
            "ref-undilated.safetensors",
            "ReF, C8-steerable, every layer undilated (the group-order ablation's C8; shipped weights)",
        ),
        own_network(
            "ref-c4-undilated",
            "ref-c4-undilated.safetensors",
            "ReF with the rotation group C4 instead of C8, undilated (the paper's group-order ablation; shipped weights)",
        ),
        own_network(
            "ref-c16-undilated",
            "ref-c16-undilated.safetensors",
            "ReF with the rotation group C16 instead of C8, undilated (the paper's group-order ablation; shipped weights)",
        ),
        own_network(
            "ref-post3-undilated",
            "ref-post3-undilated.safetensors",
            "ReF, C8 undilated, then three standard convolutions after group pooling (the paper's post-pooling ablation: not equivariant; shipped weights)",
        ),
    ]
}

/// Names that resolve to a single-extractor preset (`rord` is `rord-style`'s kind name).
fn single_preset(name: &str) -> Option<MethodConfig> {
    let name = if name == "rord" { "rord-style" } else { name };
    presets().into_iter().find(|p| p.name == name && p.extractors.len() == 1).map(|mut p| {
        if name == "rord-style" {
            p.name = "rord".into();
        }
        p
    })
}

/// A preset by name (`rord` is `rord-style`).
pub fn preset(name: &str) -> Option<MethodConfig> {
    single_preset(name).or_else(|| presets().into_iter().find(|p| p.name == name))
}

/// Whether a name is a built-in preset.
pub(crate) fn is_builtin(name: &str) -> bool {
    preset(name).is_some()
}

/// Whether a name composes presets (`a+b`).
pub(crate) fn is_composed(name: &str) -> bool {
    name.contains('+')
}

/// One `--method` value: a preset (`ref`, `rord-style`, `rord`, `r2d2`, `sift`, `ensemble`),
/// `a+b+...` of single-extractor presets, or a TOML/JSON method file.
pub fn parse_method(arg: &str) -> Result<MethodConfig, MethodError> {
    let arg = arg.trim();
    let is_file = arg.ends_with(".toml") || arg.ends_with(".json") || arg.contains(['/', '\\']);
    if is_file {
        return load(Path::new(arg));
    }
    if let Some(p) = preset(arg) {
        return Ok(p);
    }
    if is_composed(arg) {
        let mut extractors = Vec::new();
        for part in arg.split('+').map(str::trim) {
            let p = single_preset(part).ok_or_else(|| unknown(part))?;
            if p.rotation_prior {
                return Err(MethodError::invalid(
                    format!("method {arg}"),
                    format!("`{part}` matches with a rotation prior and cannot be part of an ensemble"),
                ));
            }
            extractors.extend(p.extractors);
        }
        return Ok(MethodConfig {
            name: arg.into(),
            description: format!("the ensemble of {arg}"),
            extractors,
            matching: None,
            verification: None,
            ensemble_keep_fraction: None,
            rotation_prior: false,
        });
    }
    Err(unknown(arg))
}

fn unknown(name: &str) -> MethodError {
    let names: Vec<String> = presets().into_iter().map(|p| p.name).collect();
    MethodError::invalid(
        format!("unknown method `{name}`"),
        format!("give one of {}, rord, a+b, or a method file (.toml or .json)", names.join(", ")),
    )
}

/// Reads a method file (TOML when the name ends in `.toml`, else JSON).
pub fn load(path: &Path) -> Result<MethodConfig, MethodError> {
    let what = path.display().to_string();
    let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES)
        .map_err(|e| MethodError::invalid(&what, format!("cannot read: {e}")))?;
    let m: MethodConfig = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) {
        toml::from_str(&text).map_err(|e: toml::de::Error| {
            MethodError::invalid(
                &what,
                format!("not a method file: {}", ref_files::located(&text, e.span(), e.message())),
            )
        })?
    } else {
        serde_json::from_str(&text).map_err(|e| MethodError::invalid(&what, format!("not a method file: {e}")))?
    };
    m.validate().map_err(|e| MethodError::invalid(&what, e.to_string()))?;
    // Relative weights and settings paths are relative to the file.
    let base = path.parent().unwrap_or(Path::new("."));
    let mut m = m;
    for e in &mut m.extractors {
        for p in [&mut e.weights, &mut e.settings].into_iter().flatten() {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_compose_and_files_load() {
        let e = parse_method("ensemble").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(e.extractors.iter().map(|x| x.kind).collect::<Vec<_>>(), vec![Kind::Ref, Kind::Rord]);
        let c = parse_method("ref+sift").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((c.name.as_str(), c.extractors.len()), ("ref+sift", 2));
        assert_eq!(parse_method("rord").map(|m| m.extractors[0].kind).ok(), Some(Kind::Rord));
        let err = parse_method("orb").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("unknown method `orb`") && err.contains("ensemble"), "{err}");
        assert!(parse_method("ref+ensemble").is_err(), "an ensemble is not an extractor");
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let f = dir.path().join("m.toml");
        std::fs::write(
            &f,
            "name = \"sift-1k\"\n[[extractors]]\nkind = \"sift\"\ntop_k = 1000\n[matching]\nratio = 0.8\n",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let m = parse_method(&f.to_string_lossy()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((m.name.as_str(), m.extractors[0].top_k), ("sift-1k", Some(1000)));
        assert_eq!(m.matching.and_then(|x| x.ratio), Some(0.8));
        std::fs::write(&f, "name = \"x\"\nextractors = []\nbogus = 1\n").unwrap_or_else(|e| panic!("{e}"));
        let err = parse_method(&f.to_string_lossy()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("m.toml") && err.contains("bogus"), "{err}");
    }
}
