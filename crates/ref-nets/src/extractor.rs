//! The networks as [`FeatureExtractor`]s, and loading one by method name and weights file.

use std::path::Path;

use ref_features::{Error as FeatureError, FeatureExtractor, Features, RgbImage, fingerprint_hash};
use ref_weights::{Checkpoint, Value};

use crate::Error;
use crate::d2net::{D2Net, D2NetConfig};
use crate::detect::{PyramidConfig, R2D2_THRESHOLD, extract_multiscale};
use crate::r2d2::R2d2Net;
use crate::refnet::{RefArch, RefDescriptors, RefNet};

/// The learned methods this crate provides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    R2d2,
    Ref,
    Rord,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::R2d2 => "r2d2",
            Method::Ref => "ref",
            Method::Rord => "rord",
        }
    }

    pub fn parse(s: &str) -> Option<Method> {
        match s {
            "r2d2" => Some(Method::R2d2),
            "ref" => Some(Method::Ref),
            "rord" | "d2net" => Some(Method::Rord),
            _ => None,
        }
    }
}

/// Settings of a network extractor (one per method; the others are ignored).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetConfig {
    /// R2D2 and ReF keypoint detection.
    pub pyramid: PyramidConfig,
    /// ReF architecture settings a checkpoint does not record.
    pub ref_arch: RefArch,
    /// Pooled (invariant) or unpooled ReF descriptors.
    pub ref_descriptors: RefDescriptors,
    /// RoRD / D2-Net extraction.
    pub d2net: D2NetConfig,
    /// The convolutions' arithmetic (fp32 unless asked; left out of the fingerprint's
    /// settings when fp32, so fp32 caches are unchanged).
    #[serde(skip_serializing_if = "crate::conv::Precision::is_fp32")]
    pub precision: crate::conv::Precision,
}

enum Net {
    R2d2(R2d2Net),
    Ref(RefNet),
    Rord(D2Net),
}

/// A network with its extraction settings.
pub struct NetExtractor {
    /// The name in feature files and reports: the method's, or `rord-style` for an R2D2
    /// network trained by `ref-dataset train` loaded as `rord`.
    name: &'static str,
    net: Net,
    config: NetConfig,
    fingerprint: String,
}

impl std::fmt::Debug for NetExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "NetExtractor({}, {})", self.name, &self.fingerprint[..12.min(self.fingerprint.len())])
    }
}

impl NetExtractor {
    /// Loads `weights` as a `method` network.
    ///
    /// Checkpoints written by `ref-dataset train` carry their architecture: a ReF file its
    /// `ref_arch` (which then replaces `config.ref_arch`), a RoRD-style file the R2D2 `net`
    /// string, so `rord` loads it as an R2D2 network named `rord-style` (never to be mistaken
    /// for the published RoRD checkpoint, a D2-Net VGG16), and the detection thresholds it was
    /// trained for (`reliability_thr`, `repeatability_thr`), which fill the ones `config`
    /// leaves unset (R2D2's 0.7 for checkpoints that record none). The resolved settings are
    /// what [`NetExtractor::config`] returns and what the fingerprint covers.
    pub fn load(method: Method, weights: &Path, mut config: NetConfig) -> Result<Self, Error> {
        let ck = ref_weights::load(weights)?;
        refuse_non_finite(&ck, weights, method)?;
        let mut name = method.name();
        // Thresholds the settings leave unset come from the checkpoint, else R2D2's.
        for (key, slot) in [
            ("reliability_thr", &mut config.pyramid.reliability_thr),
            ("repeatability_thr", &mut config.pyramid.repeatability_thr),
        ] {
            if slot.is_none() {
                *slot = Some(recorded_threshold(&ck, key, weights)?.unwrap_or(R2D2_THRESHOLD));
            }
        }
        let net = match method {
            Method::R2d2 => Net::R2d2(R2d2Net::from_checkpoint(&ck)?),
            Method::Ref => {
                if let Some(Value::Str(s)) = ck.extra.get("ref_arch") {
                    config.ref_arch = serde_json::from_str(s).map_err(|e| Error::WrongCheckpoint {
                        path: weights.to_path_buf(),
                        method: "ref".into(),
                        reason: format!("metadata `ref_arch` is not a ReF architecture: {e}"),
                    })?;
                }
                if config.ref_arch.post_convs > 0 && config.ref_descriptors == RefDescriptors::Unpooled {
                    return Err(Error::WrongCheckpoint {
                        path: weights.to_path_buf(),
                        method: "ref".into(),
                        reason: "unpooled descriptors need a network without convolutions after group pooling".into(),
                    });
                }
                let mut n = RefNet::from_checkpoint(&ck, config.ref_arch.clone())?;
                n.descriptors = config.ref_descriptors;
                Net::Ref(n)
            }
            Method::Rord if ck.extra.contains_key("net") => {
                name = RORD_STYLE;
                Net::R2d2(R2d2Net::from_checkpoint(&ck)?)
            }
            Method::Rord => Net::Rord(D2Net::from_checkpoint(&ck)?),
        };
        let mut net = net;
        match &mut net {
            Net::R2d2(n) => n.set_precision(config.precision)?,
            Net::Ref(n) => n.set_precision(config.precision)?,
            Net::Rord(n) => n.set_precision(config.precision)?,
        }
        let weights_hash = hash_path(weights)?;
        let cfg = serde_json::to_string(&config).map_err(|e| Error::Layer(e.to_string()))?;
        let mut parts =
            vec![name.as_bytes(), weights_hash.as_bytes(), cfg.as_bytes(), crate::ALGORITHM_VERSION.as_bytes()];
        if matches!(&net, Net::R2d2(n) if n.arch.fast) {
            parts.push(FAST_UPSAMPLING.as_bytes());
        }
        if matches!(&net, Net::Ref(_)) {
            parts.push(ZERO_DESCRIPTORS_BEFORE_TOP_K.as_bytes());
        }
        let fingerprint = fingerprint_hash(&parts);
        Ok(NetExtractor { name, net, config, fingerprint })
    }

    pub fn config(&self) -> &NetConfig {
        &self.config
    }
}

/// Part of the fingerprint of R2D2's `Fast_` networks only: their final 2x upsampling moved
/// from burn's `interpolate` to [`crate::resize::bilinear`] (PyTorch's own formula), which moves
/// values by up to 1 ulp. Other networks' features, and so their caches, are unchanged.
const FAST_UPSAMPLING: &str = "fast-upsampling/ref-nets-bilinear";

/// Part of ReF's fingerprints only: peaks with a zero descriptor are skipped before the top-k
/// instead of dropped after it (`detect::is_zero`), so an image that had such a peak among its
/// best keeps a full top-k. Only ReF's descriptors (a ReLU before the pooling) can be zero;
/// R2D2's are normalised convolution outputs, so their features and caches are unchanged.
const ZERO_DESCRIPTORS_BEFORE_TOP_K: &str = "zero-descriptors/before-top-k";

/// Refuses a checkpoint with a NaN or infinite weight: such a network detects nothing, and
/// silently giving zero keypoints would read as a method failing the benchmark.
fn refuse_non_finite(ck: &Checkpoint, path: &Path, method: Method) -> Result<(), Error> {
    for (name, t) in ck.entries() {
        if !t.dtype.is_float() {
            continue;
        }
        let values = t.to_f32()?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::WrongCheckpoint {
                path: path.to_path_buf(),
                method: method.name().into(),
                reason: format!("tensor `{name}` holds {} at index {i}: the weights are not finite", values[i]),
            });
        }
    }
    Ok(())
}

/// A detection threshold recorded in a checkpoint's metadata (`ref-dataset train` records the
/// thresholds its networks are meant to be detected with).
fn recorded_threshold(ck: &Checkpoint, key: &str, path: &Path) -> Result<Option<f32>, Error> {
    let bad = |v: &dyn std::fmt::Debug| Error::WrongCheckpoint {
        path: path.to_path_buf(),
        method: "detection".into(),
        reason: format!("metadata `{key}` is {v:?}, not a number"),
    };
    let Some(v) = ck.extra.get(key) else { return Ok(None) };
    let number = v.as_float().or_else(|| v.as_str().and_then(|s| s.trim().parse().ok()));
    number.filter(|t| t.is_finite()).map(|t| Some(t as f32)).ok_or_else(|| bad(v))
}

/// The name of an R2D2-architecture network trained with rotation augmentation.
pub const RORD_STYLE: &str = "rord-style";

/// sha256 of a weights file, or of a directory's files in name order.
fn hash_path(path: &Path) -> Result<String, Error> {
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    if path.is_dir() {
        let mut names: Vec<_> = std::fs::read_dir(path).map_err(io)?.filter_map(|e| e.ok().map(|e| e.path())).collect();
        names.sort();
        let mut parts = Vec::new();
        for n in names.iter().filter(|p| p.is_file()) {
            parts.push(n.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
            parts.push(hash_path(n)?);
        }
        let refs: Vec<&[u8]> = parts.iter().map(|s| s.as_bytes()).collect();
        return Ok(fingerprint_hash(&refs));
    }
    let bytes = ref_files::read_regular(path, ref_files::MAX_CHECKPOINT_BYTES).map_err(io)?;
    Ok(fingerprint_hash(&[&bytes]))
}

impl FeatureExtractor for NetExtractor {
    fn method(&self) -> &str {
        self.name
    }

    fn fingerprint(&self) -> String {
        self.fingerprint.clone()
    }

    fn descriptor_dim(&self) -> usize {
        match &self.net {
            Net::R2d2(n) => n.arch.dim,
            Net::Ref(n) => match n.descriptors {
                RefDescriptors::Pooled => n.arch.fields.last().copied().unwrap_or(0),
                RefDescriptors::Unpooled => n.arch.group * n.arch.fields.last().copied().unwrap_or(0),
            },
            Net::Rord(_) => 512,
        }
    }

    fn orientation_group(&self) -> Option<usize> {
        match &self.net {
            Net::Ref(n) if n.descriptors == RefDescriptors::Unpooled => Some(n.arch.group),
            _ => None,
        }
    }

    fn extract(&self, image: &RgbImage) -> Result<Features, FeatureError> {
        let f = match &self.net {
            Net::R2d2(n) => extract_multiscale(n, image, &self.config.pyramid)?,
            Net::Ref(n) => extract_multiscale(n, image, &self.config.pyramid)?,
            Net::Rord(n) => n.extract(image, &self.config.d2net)?,
        };
        Ok(f)
    }
}
