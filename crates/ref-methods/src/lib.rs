//! Methods as named configurations, as hloc names its `confs`.
//!
//! A method is a value ([`MethodConfig`]): the extractors it pools (each an
//! [`ExtractorConfig`]: kind, weights, top-k, scales, descriptor mode, settings file), and
//! optionally its matcher, verifier and ensemble selection (otherwise the benchmark's settings
//! apply). Built-in presets ([`presets`]): `ref`, `rord-style` (alias `rord`), `r2d2`, `sift`
//! and `ensemble` (ReF + RoRD-style, pooled as RoRD does); any `a+b+...` of them is the
//! ensemble of those extractors; a TOML or JSON file is a method of its own.
//!
//! [`MethodSet::build`] resolves a list of methods (the shipped weights where none are given),
//! builds each distinct extractor once and hands them to the benchmark as
//! [`ref_eval::MethodSpec`]s. Results name the full method (`ensemble(ref+rord-style)`) and
//! record the resolved configuration.

pub mod config;
pub mod weights;

pub use config::{Descriptors, ExtractorConfig, Kind, MethodConfig, Scales, parse_method, preset, presets};
pub use ref_nets::conv::Precision;

use std::collections::BTreeMap;
use std::path::PathBuf;

use ref_features::FeatureExtractor;
use ref_nets::{Method as NetMethod, NetConfig, NetExtractor};
use ref_sift::{Sift, SiftConfig};

/// Errors of resolving and building methods.
#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    /// A method name, file or setting that cannot be used.
    #[error("{what}: {problem}")]
    Invalid {
        /// The method, extractor or file.
        what: String,
        /// What is wrong.
        problem: String,
    },
    /// A network could not be loaded.
    #[error("loading {kind} weights: {source}")]
    Weights {
        /// The extractor kind.
        kind: String,
        /// What went wrong.
        source: Box<ref_nets::Error>,
    },
}

impl MethodError {
    pub(crate) fn invalid(what: impl Into<String>, problem: impl Into<String>) -> MethodError {
        MethodError::Invalid { what: what.into(), problem: problem.into() }
    }
}

/// Reads a JSON settings file into `T`, or `T::default()` without one.
pub fn read_settings<T: serde::de::DeserializeOwned + Default>(
    path: Option<&std::path::Path>,
) -> Result<T, MethodError> {
    let Some(p) = path else { return Ok(T::default()) };
    let text = ref_files::read_text(p, ref_files::MAX_TEXT_FILE_BYTES)
        .map_err(|e| MethodError::invalid(p.display().to_string(), format!("cannot read: {e}")))?;
    serde_json::from_str(&text)
        .map_err(|e| MethodError::invalid(p.display().to_string(), format!("not a valid settings file: {e}")))
}

impl ExtractorConfig {
    /// Builds the extractor. Networks without `weights` use the shipped ones
    /// ([`weights::default_weights`]); R2D2 has none and needs them.
    pub fn build(&self) -> Result<Box<dyn FeatureExtractor>, MethodError> {
        let what = self.kind.name();
        if self.kind == Kind::Sift {
            if self.weights.is_some() {
                return Err(MethodError::invalid("sift", "takes no --weights"));
            }
            if self.descriptors == Descriptors::Unpooled {
                return Err(MethodError::invalid("--unpooled", "applies to ref only"));
            }
            if !self.precision.is_fp32() {
                return Err(MethodError::invalid(
                    "precision",
                    "applies to the networks only (sift has no convolutions)",
                ));
            }
            let mut cfg: SiftConfig = read_settings(self.settings.as_deref())?;
            if self.top_k.is_some() {
                cfg.n_features = self.top_k;
            }
            return Ok(Box::new(Sift::new(cfg).map_err(|e| MethodError::invalid("sift settings", e.to_string()))?));
        }
        let weights = self.resolved_weights()?;
        let mut cfg: NetConfig = read_settings(self.settings.as_deref())?;
        if self.scales == Scales::Single {
            let keep = cfg.pyramid.clone();
            cfg.pyramid = ref_nets::detect::PyramidConfig {
                reliability_thr: keep.reliability_thr,
                repeatability_thr: keep.repeatability_thr,
                top_k: keep.top_k,
                ..ref_nets::detect::PyramidConfig::single_scale()
            };
        }
        if self.top_k.is_some() {
            cfg.pyramid.top_k = self.top_k;
            cfg.d2net.top_k = self.top_k;
        }
        if !self.precision.is_fp32() {
            cfg.precision = self.precision;
        }
        if self.descriptors == Descriptors::Unpooled {
            if self.kind != Kind::Ref {
                return Err(MethodError::invalid("--unpooled", "applies to ref only"));
            }
            cfg.ref_descriptors = ref_nets::refnet::RefDescriptors::Unpooled;
        }
        let method = match self.kind {
            Kind::Ref => NetMethod::Ref,
            Kind::Rord => NetMethod::Rord,
            Kind::R2d2 => NetMethod::R2d2,
            Kind::Sift => return Err(MethodError::invalid(what, "not a network")),
        };
        let e = NetExtractor::load(method, &weights, cfg)
            .map_err(|source| MethodError::Weights { kind: what.into(), source: Box::new(source) })?;
        Ok(Box::new(e))
    }

    /// The weights this extractor loads: the given ones, else the shipped default.
    pub fn resolved_weights(&self) -> Result<PathBuf, MethodError> {
        if let Some(w) = &self.weights {
            return Ok(w.clone());
        }
        if let Some(file) = self.shipped {
            return weights::shipped(self.kind, file);
        }
        match weights::default_weights(self.kind)? {
            Some(p) => Ok(p),
            None => Err(MethodError::invalid(
                format!("--weights is required for {}", self.kind.name()),
                match self.kind {
                    Kind::R2d2 => {
                        "the official checkpoints are r2d2_WASF_N16.pt etc. from github.com/naver/r2d2 (models/)"
                    }
                    Kind::Ref => "an e2cnn state dict, a folder of exported filters or a safetensors file",
                    _ => "a RoRD or D2-Net checkpoint ({'model': state_dict})",
                },
            )),
        }
    }
}

/// Settings every method of a run shares, from the command line: weights by extractor kind
/// (`ref`, `rord`, `r2d2`), or one bare path when exactly one network is used; top-k; single
/// scale.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// `--weights NAME=PATH`.
    pub weights: BTreeMap<String, PathBuf>,
    /// `--weights PATH`.
    pub bare_weights: Vec<PathBuf>,
    /// `--top-k`.
    pub top_k: Option<usize>,
    /// `--single-scale`.
    pub single_scale: bool,
    /// `--precision`: the networks' arithmetic (SIFT is unaffected); `None` keeps each
    /// extractor's own.
    pub precision: Option<ref_nets::conv::Precision>,
}

impl Overrides {
    /// Parses `--weights` values (`NAME=PATH` or `PATH`).
    pub fn with_weights(mut self, args: &[String]) -> Overrides {
        for w in args {
            match w.split_once('=') {
                Some((k, v)) => {
                    let k = if k == ref_nets::extractor::RORD_STYLE { "rord" } else { k };
                    self.weights.insert(k.to_owned(), PathBuf::from(v));
                }
                None => self.bare_weights.push(PathBuf::from(w)),
            }
        }
        self
    }
}

/// One method of a set, resolved.
#[derive(Debug, Clone)]
pub struct ResolvedMethod {
    /// The configuration, with the weights it loads filled in.
    pub config: MethodConfig,
    /// The full name results carry: `ensemble(ref+rord-style)`, `rord-style`, `ref+sift`.
    pub label: String,
    /// Its results folder: the method's name with each extractor's resolved name
    /// (`ensemble`, `rord-style`, `ref+sift`).
    pub folder: String,
    /// Indices of its extractors in [`MethodSet::extractors`].
    pub extractors: Vec<usize>,
}

/// Methods with their extractors, each distinct extractor built once.
pub struct MethodSet {
    /// The extractors and their resolved configurations.
    pub extractors: Vec<(ExtractorConfig, Box<dyn FeatureExtractor>)>,
    /// The methods, in the order given.
    pub methods: Vec<ResolvedMethod>,
}

impl std::fmt::Debug for MethodSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.methods.iter().map(|m| m.label.as_str()).collect();
        write!(f, "MethodSet({names:?})")
    }
}

impl MethodSet {
    /// Resolves the methods (`--method` values: presets, `a+b+...`, method files) with the
    /// overrides and builds their extractors.
    pub fn build(methods: &[MethodConfig], overrides: &Overrides) -> Result<MethodSet, MethodError> {
        if methods.is_empty() {
            return Err(MethodError::invalid("--method", "no method given"));
        }
        let mut methods = methods.to_vec();
        let networks: Vec<Kind> = {
            let mut v: Vec<Kind> =
                methods.iter().flat_map(|m| m.extractors.iter().map(|e| e.kind)).filter(|k| *k != Kind::Sift).collect();
            v.sort();
            v.dedup();
            v
        };
        if !overrides.bare_weights.is_empty() && (overrides.bare_weights.len() > 1 || networks.len() != 1) {
            return Err(MethodError::invalid(
                "--weights PATH without a name",
                "needs exactly one network among the methods; use --weights NAME=PATH",
            ));
        }
        for name in overrides.weights.keys() {
            let used =
                methods.iter().flat_map(|m| &m.extractors).any(|e| e.kind.name() == name && e.kind != Kind::Sift);
            if !used {
                return Err(MethodError::invalid(
                    format!("--weights {name}=..."),
                    format!("no network of the methods is `{name}` (give ref, rord or r2d2 of the methods evaluated)"),
                ));
            }
        }
        for m in &mut methods {
            for e in &mut m.extractors {
                if let Some(w) = overrides.weights.get(e.kind.name()) {
                    e.weights = Some(w.clone());
                } else if let Some(w) = overrides.bare_weights.first()
                    && e.kind != Kind::Sift
                {
                    e.weights = Some(w.clone());
                }
                if overrides.top_k.is_some() {
                    e.top_k = overrides.top_k;
                }
                if overrides.single_scale {
                    e.scales = Scales::Single;
                }
                if let Some(p) = overrides.precision
                    && e.kind != Kind::Sift
                {
                    e.precision = p;
                }
                if e.kind != Kind::Sift && e.weights.is_none() {
                    e.weights = Some(e.resolved_weights()?);
                }
            }
        }
        let mut extractors: Vec<(ExtractorConfig, Box<dyn FeatureExtractor>)> = Vec::new();
        let mut resolved = Vec::new();
        for m in methods {
            let mut idx = Vec::new();
            for e in &m.extractors {
                let k = match extractors.iter().position(|(c, _)| c == e) {
                    Some(k) => k,
                    None => {
                        let built = e.build().map_err(|err| match err {
                            MethodError::Invalid { .. } => err,
                            MethodError::Weights { kind, source } => MethodError::Invalid {
                                what: format!("method {}", kind),
                                problem: format!("loading {kind} weights: {source}"),
                            },
                        })?;
                        extractors.push((e.clone(), built));
                        extractors.len() - 1
                    }
                };
                idx.push(k);
            }
            if m.rotation_prior && idx.iter().any(|&k| extractors[k].1.orientation_group().is_none()) {
                return Err(MethodError::Invalid {
                    what: format!("method {}", m.name),
                    problem: "rotation_prior needs descriptors made of orientation channels (ReF's unpooled map)"
                        .into(),
                });
            }
            let names: Vec<&str> = idx.iter().map(|&k| extractors[k].1.method()).collect();
            let joined = names.join("+");
            let (label, folder) = match m.name.as_str() {
                "ensemble" => (format!("ensemble({joined})"), "ensemble".to_owned()),
                // Not `ref`: the same extractor, matched differently, or another network.
                n if m.rotation_prior || m.extractors.iter().any(|e| e.shipped.is_some()) => {
                    (n.to_owned(), n.to_owned())
                }
                n if config::is_composed(n) => (joined.clone(), joined.clone()),
                n => (if m.extractors.len() == 1 { joined.clone() } else { format!("{n}({joined})") }, {
                    if config::is_builtin(n) { joined.clone() } else { n.to_owned() }
                }),
            };
            resolved.push(ResolvedMethod { config: m, label, folder, extractors: idx });
        }
        Ok(MethodSet { extractors, methods: resolved })
    }

    /// The benchmark's view of method `k`, with the benchmark settings `base` it is scored
    /// under (the method's own matcher, verifier and ensemble selection replace them).
    pub fn spec(&self, k: usize, base: &ref_eval::EvalConfig) -> (ref_eval::MethodSpec<'_>, ref_eval::EvalConfig) {
        let m = &self.methods[k];
        let mut cfg = base.clone();
        if let Some(x) = m.config.matching {
            cfg.matching = x;
        }
        if let Some(x) = m.config.verification {
            cfg.ransac = x;
        }
        if let Some(x) = m.config.ensemble_keep_fraction {
            cfg.ensemble_keep_fraction = x;
        }
        let mut config = m.config.clone();
        config.matching = Some(cfg.matching);
        config.verification = Some(cfg.ransac);
        config.ensemble_keep_fraction = Some(cfg.ensemble_keep_fraction);
        let spec = ref_eval::MethodSpec {
            name: m.folder.clone(),
            label: m.label.clone(),
            extractors: m.extractors.iter().map(|&i| self.extractors[i].1.as_ref()).collect(),
            store: None,
            matches: None,
            config: serde_json::to_value(&config).ok(),
            // Checked in `build`: a rotation-prior method's extractor has orientation channels.
            rotation_prior: m.config.rotation_prior.then(|| ref_eval::RotationPrior {
                group: m
                    .extractors
                    .first()
                    .and_then(|&e| self.extractors[e].1.orientation_group())
                    .unwrap_or(ref_nets::refnet::C8),
            }),
        };
        (spec, cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(names: &[&str], overrides: &Overrides) -> Result<MethodSet, MethodError> {
        let configs = names.iter().map(|n| parse_method(n)).collect::<Result<Vec<_>, _>>()?;
        MethodSet::build(&configs, overrides)
    }

    #[test]
    fn results_carry_the_full_name_and_each_extractor_is_built_once() {
        let set =
            build(&["ensemble", "rord", "ref+sift", "sift"], &Overrides::default()).unwrap_or_else(|e| panic!("{e}"));
        let labels: Vec<(&str, &str)> = set.methods.iter().map(|m| (m.label.as_str(), m.folder.as_str())).collect();
        assert_eq!(
            labels,
            [
                ("ensemble(ref+rord-style)", "ensemble"),
                ("rord-style", "rord-style"),
                ("ref+sift", "ref+sift"),
                ("sift", "sift")
            ]
        );
        assert_eq!(set.extractors.len(), 3, "ref, rord-style and sift, each once");
        // The resolved configuration records the weights and the matcher the run used.
        let base = ref_eval::EvalConfig::default();
        let (spec, cfg) = set.spec(0, &base);
        let recorded = spec.config.unwrap_or_default();
        assert!(
            recorded["extractors"][0]["weights"].as_str().is_some_and(|w| w.ends_with("ref.safetensors")),
            "{recorded}"
        );
        assert_eq!(recorded["ensemble_keep_fraction"].as_f64(), Some(cfg.ensemble_keep_fraction));
        // A method's own matcher replaces the benchmark's.
        let mut own = parse_method("sift").unwrap_or_else(|e| panic!("{e}"));
        own.matching = Some(ref_match::MatchConfig { ratio: Some(0.8), ..Default::default() });
        let set = MethodSet::build(&[own], &Overrides::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(set.spec(0, &base).1.matching.ratio, Some(0.8));
    }

    #[test]
    fn the_ablation_presets_load_their_own_shipped_networks() {
        let set = build(
            &["ref", "ref-undilated", "ref-c4-undilated", "ref-c16-undilated", "ref-post3-undilated"],
            &Overrides::default(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let labels: Vec<(&str, &str)> = set.methods.iter().map(|m| (m.label.as_str(), m.folder.as_str())).collect();
        assert_eq!(
            labels,
            [
                ("ref", "ref"),
                ("ref-undilated", "ref-undilated"),
                ("ref-c4-undilated", "ref-c4-undilated"),
                ("ref-c16-undilated", "ref-c16-undilated"),
                ("ref-post3-undilated", "ref-post3-undilated")
            ],
            "each its own results folder, none `ref`'s"
        );
        assert_eq!(set.extractors.len(), 5, "five networks");
        let base = ref_eval::EvalConfig::default();
        for (k, file) in [
            "ref.safetensors",
            "ref-undilated.safetensors",
            "ref-c4-undilated.safetensors",
            "ref-c16-undilated.safetensors",
            "ref-post3-undilated.safetensors",
        ]
        .iter()
        .enumerate()
        {
            let recorded = set.spec(k, &base).0.config.unwrap_or_default();
            let w = recorded["extractors"][0]["weights"].as_str().unwrap_or_default().to_owned();
            assert!(std::path::Path::new(&w).file_name().is_some_and(|f| f == *file), "{k}: {w}");
            assert!(recorded["extractors"][0].get("shipped").is_none(), "not a method-file field: {recorded}");
        }
        // `--weights ref=` replaces a preset's own file, as it does the default.
        let other = Overrides::default().with_weights(&["ref=elsewhere.safetensors".into()]);
        let e = build(&["ref-c4-undilated"], &other).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("elsewhere.safetensors"), "{e}");
        // And the preset composes like the others.
        let c = parse_method("ref-c4-undilated+sift").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.extractors[0].shipped, Some("ref-c4-undilated.safetensors"));
    }

    #[test]
    fn weights_that_no_method_uses_and_ambiguous_bare_weights_are_errors() {
        let named = Overrides::default().with_weights(&["r2d2=x.pt".into()]);
        let e = build(&["sift"], &named).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("--weights r2d2=") && e.contains("no network"), "{e}");
        let bare = Overrides::default().with_weights(&["x.safetensors".into()]);
        let e = build(&["ensemble"], &bare).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("exactly one network"), "{e}");
        let e = build(&["r2d2"], &Overrides::default()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("--weights is required for r2d2"), "{e}");
    }
}
