//! R2D2's keypoint detection (`extract.py` of naver/r2d2), shared by R2D2 and ReF: 3x3
//! non-maximum suppression on the repeatability map, reliability and repeatability thresholds,
//! and the multi-scale image pyramid.

use ref_features::{Features, Keypoint, RgbImage};

use crate::Error;
use crate::dense::Dense;
use crate::resize::{bilinear, py_round};

/// The dense outputs of a network with R2D2-style heads, at the input's resolution.
#[derive(Debug, Clone)]
pub struct DenseOutput {
    /// `D x H x W`, unit length over the channels.
    pub descriptors: Dense,
    /// `1 x H x W`, in [0, 1].
    pub reliability: Dense,
    /// `1 x H x W`, in [0, 1].
    pub repeatability: Dense,
}

/// A network with reliability and repeatability heads.
pub trait ConfidenceNet: Send + Sync {
    /// The network input for an image (normalised `3 x H x W`).
    fn preprocess(&self, image: &RgbImage) -> Dense;
    /// Dense outputs for a preprocessed input (which may be a pyramid level).
    fn forward(&self, input: &Dense) -> Result<DenseOutput, Error>;
}

/// R2D2's `extract.py` thresholds on both maps, tuned to its own training.
pub const R2D2_THRESHOLD: f32 = 0.7;

/// Settings of the multi-scale extraction; the defaults are those of R2D2's `extract.py`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PyramidConfig {
    /// Ratio between successive pyramid levels.
    pub scale_f: f64,
    /// Smallest scale factor processed.
    pub min_scale: f64,
    /// Largest scale factor processed (at most 1).
    pub max_scale: f64,
    /// Levels whose longer side would be below this many pixels are not processed.
    pub min_size: f64,
    /// Levels whose longer side would be above this many pixels are skipped.
    pub max_size: f64,
    /// Keypoints need at least this reliability. `None` (the default): the threshold the
    /// checkpoint records (`ref-dataset train` records 0, detection by score rank), else
    /// R2D2's [`R2D2_THRESHOLD`]. [`crate::NetExtractor::load`] resolves it.
    pub reliability_thr: Option<f32>,
    /// Keypoints need at least this repeatability; `None` as for `reliability_thr`.
    pub repeatability_thr: Option<f32>,
    /// Keep this many best-scoring keypoints over all levels (`None`: all).
    pub top_k: Option<usize>,
}

impl Default for PyramidConfig {
    fn default() -> Self {
        PyramidConfig {
            scale_f: 2f64.powf(0.25),
            min_scale: 0.0,
            max_scale: 1.0,
            min_size: 256.0,
            max_size: 1024.0,
            reliability_thr: None,
            repeatability_thr: None,
            top_k: Some(5000),
        }
    }
}

impl PyramidConfig {
    /// One level only, at full resolution.
    pub fn single_scale() -> Self {
        PyramidConfig { min_scale: 1.0, max_scale: 1.0, min_size: 0.0, max_size: f64::INFINITY, ..Self::default() }
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), String> {
        if self.scale_f.partial_cmp(&1.0) != Some(std::cmp::Ordering::Greater) {
            return Err(format!("scale_f must be above 1, got {}", self.scale_f));
        }
        if !(self.max_scale <= 1.0 && self.max_scale > 0.0) {
            return Err(format!("max_scale must be in (0, 1], got {}", self.max_scale));
        }
        for (name, t) in [("reliability_thr", self.reliability_thr), ("repeatability_thr", self.repeatability_thr)] {
            if let Some(t) = t.filter(|t| !t.is_finite()) {
                return Err(format!("{name} must be a number, got {t}"));
            }
        }
        Ok(())
    }
}

/// Peaks of one level: `(y, x)` in row-major order where the repeatability equals its 3x3
/// maximum (the border counts as -inf) and both maps reach their thresholds (unset ones:
/// [`R2D2_THRESHOLD`]).
pub fn peaks(out: &DenseOutput, cfg: &PyramidConfig) -> Vec<(usize, usize)> {
    let rel_thr = cfg.reliability_thr.unwrap_or(R2D2_THRESHOLD);
    let rep_thr = cfg.repeatability_thr.unwrap_or(R2D2_THRESHOLD);
    let (h, w) = (out.repeatability.h, out.repeatability.w);
    let rep = out.repeatability.channel(0);
    let rel = out.reliability.channel(0);
    let mut found = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let v = rep[y * w + x];
            if v < rep_thr || rel[y * w + x] < rel_thr {
                continue;
            }
            let mut is_max = true;
            'n: for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    if rep[yy * w + xx] > v {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max {
                found.push((y, x));
            }
        }
    }
    found
}

/// The pyramid scales R2D2 processes for an image of `h x w` pixels: `(scale, level h, level w)`
/// in processing order, and whether each level is used (levels above `max_scale` or `max_size`
/// are still computed, because each level is resized from the previous one).
pub fn pyramid_levels(h: usize, w: usize, cfg: &PyramidConfig) -> Vec<(f64, usize, usize, bool)> {
    let longer = h.max(w) as f64;
    let mut levels = Vec::new();
    let mut s = 1.0f64;
    let (mut nh, mut nw) = (h, w);
    while s + 0.001 >= cfg.min_scale.max(cfg.min_size / longer) && nh > 0 && nw > 0 {
        let used = s - 0.001 <= cfg.max_scale.min(cfg.max_size / longer);
        levels.push((s, nh, nw, used));
        s /= cfg.scale_f;
        nh = py_round(h as f64 * s);
        nw = py_round(w as f64 * s);
    }
    levels
}

/// R2D2's `extract_multiscale` followed by the top-k selection of `extract.py`. Keypoints come
/// in detection order (level, then row-major position); top-k keeps the best in that order.
pub fn extract_multiscale(net: &dyn ConfidenceNet, image: &RgbImage, cfg: &PyramidConfig) -> Result<Features, Error> {
    cfg.validate().map_err(|reason| Error::Image { width: image.width, height: image.height, reason })?;
    let (h, w) = (image.height as usize, image.width as usize);
    if h < 4 || w < 4 {
        return Err(Error::Image { width: image.width, height: image.height, reason: "too small (under 4 px)".into() });
    }
    let mut found: Vec<(f32, Keypoint, Vec<f32>)> = Vec::new();
    let mut dim = 0;
    let levels = pyramid_levels(h, w, cfg);
    if !levels.iter().any(|l| l.3) {
        return Err(Error::Image {
            width: image.width,
            height: image.height,
            reason: format!(
                "no pyramid level is processed (min_size {} px, max_size {} px, scales {}..{} against a longer side \
                 of {} px); render larger images or lower the method's pyramid min_size",
                cfg.min_size,
                cfg.max_size,
                cfg.min_scale,
                cfg.max_scale,
                h.max(w)
            ),
        });
    }
    let mut level_input = net.preprocess(image);
    for (i, &(s, nh, nw, used)) in levels.iter().enumerate() {
        if i > 0 {
            level_input = bilinear(&level_input, nh, nw, false);
        }
        if !used {
            continue;
        }
        let out = net.forward(&level_input)?;
        dim = out.descriptors.c;
        let (ow, oh) = (out.repeatability.w, out.repeatability.h);
        for (y, x) in peaks(&out, cfg) {
            let c = out.reliability.channel(0)[y * ow + x];
            let q = out.repeatability.channel(0)[y * ow + x];
            let d: Vec<f32> = (0..dim).map(|k| out.descriptors.data[(k * oh + y) * ow + x]).collect();
            if is_zero(&d) {
                continue;
            }
            let kp = Keypoint {
                x: x as f32 * w as f32 / nw as f32,
                y: y as f32 * h as f32 / nh as f32,
                scale: (32.0 / s) as f32,
            };
            found.push((c * q, kp, d));
        }
    }
    let mut f = Features::empty([image.width, image.height], dim);
    for (score, kp, d) in found {
        f.keypoints.push(kp);
        f.scores.push(score);
        f.descriptors.extend_from_slice(&d);
    }
    Ok(f.top_k(cfg.top_k))
}

/// Whether a descriptor is zero: where every channel of a network with a ReLU before its
/// descriptor (ReF) is zero, L2 normalisation (PyTorch's, and ours) leaves a zero vector,
/// which has no direction to match by and would only pair by ties. Such peaks are skipped
/// before the top-k, so they never take the place of a keypoint that can match: a network
/// trained under flight conditions put its highest confidences exactly there (a constant
/// reliability and repeatability where the descriptor is zero) and, filtered after the
/// top-k, kept no keypoint at all.
fn is_zero(d: &[f32]) -> bool {
    d.iter().map(|v| v * v).sum::<f32>() <= 0.25
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_below_the_pyramids_min_size_is_refused_not_given_no_keypoints() {
        struct Never;
        impl ConfidenceNet for Never {
            fn preprocess(&self, _: &RgbImage) -> Dense {
                panic!("no level should be computed")
            }
            fn forward(&self, _: &Dense) -> Result<DenseOutput, Error> {
                panic!("no level should be computed")
            }
        }
        let image = RgbImage::new(160, 120, vec![0; 160 * 120 * 3]).unwrap_or_else(|| panic!("image"));
        let e = extract_multiscale(&Never, &image, &PyramidConfig::default()).err().map(|e| e.to_string());
        let e = e.unwrap_or_default();
        assert!(e.contains("160x120") && e.contains("min_size 256") && e.contains("longer side of 160"), "{e}");
    }

    #[test]
    fn pyramid_matches_the_golden_readme() {
        // README: 256x192 at ms03 settings gives 7 levels 256x192 ... 91x68.
        let cfg = PyramidConfig { min_size: 0.0, max_size: 9999.0, min_scale: 0.3, ..PyramidConfig::default() };
        let l: Vec<(usize, usize)> = pyramid_levels(192, 256, &cfg).iter().map(|l| (l.2, l.1)).collect();
        assert_eq!(l, vec![(256, 192), (215, 161), (181, 136), (152, 114), (128, 96), (108, 81), (91, 68)]);
        // Default settings on the same image: one level only.
        assert_eq!(pyramid_levels(192, 256, &PyramidConfig::default()).len(), 1);
    }

    #[test]
    fn keypoints_without_a_descriptor_are_skipped_before_the_top_k() {
        // Two peaks: the stronger one has a zero descriptor (every channel zero there).
        struct TwoPeaks;
        impl ConfidenceNet for TwoPeaks {
            fn preprocess(&self, _: &RgbImage) -> Dense {
                Dense::zeros(3, 8, 8)
            }
            fn forward(&self, _: &Dense) -> Result<DenseOutput, Error> {
                let mut rep = Dense::zeros(1, 8, 8);
                rep.data[2 * 8 + 2] = 0.9;
                rep.data[5 * 8 + 5] = 0.8;
                let mut d = Dense::zeros(2, 8, 8);
                d.data[5 * 8 + 5] = 1.0; // channel 0 at (5, 5); (2, 2) stays zero
                Ok(DenseOutput {
                    descriptors: d,
                    reliability: Dense { c: 1, h: 8, w: 8, data: vec![1.0; 64] },
                    repeatability: rep,
                })
            }
        }
        let image = RgbImage::new(8, 8, vec![0; 8 * 8 * 3]).unwrap_or_else(|| panic!("image"));
        let cfg = |k| PyramidConfig { min_size: 0.0, top_k: k, ..PyramidConfig::single_scale() };
        let all = extract_multiscale(&TwoPeaks, &image, &cfg(None)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(all.len(), 1, "the zero-descriptor peak is dropped");
        assert_eq!((all.keypoints[0].x, all.keypoints[0].y), (5.0, 5.0));
        all.validate().unwrap_or_else(|e| panic!("{e}"));
        // Before the top-k: with k = 1 the stronger, descriptor-less peak does not take the
        // place of the one that can match (filtered after the top-k, none was left).
        let one = extract_multiscale(&TwoPeaks, &image, &cfg(Some(1))).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(one.len(), 1);
        assert_eq!((one.keypoints[0].x, one.keypoints[0].y), (5.0, 5.0));
    }

    #[test]
    fn peaks_need_both_thresholds_and_a_strict_neighbourhood() {
        let rep = Dense { c: 1, h: 3, w: 3, data: vec![0.8, 0.1, 0.1, 0.1, 0.9, 0.1, 0.1, 0.1, 0.75] };
        let mut rel = Dense { c: 1, h: 3, w: 3, data: vec![0.9; 9] };
        let out = |rel: &Dense| DenseOutput {
            descriptors: Dense::zeros(1, 3, 3),
            reliability: rel.clone(),
            repeatability: rep.clone(),
        };
        assert_eq!(peaks(&out(&rel), &PyramidConfig::default()), vec![(1, 1)]);
        rel.data[4] = 0.5;
        assert!(peaks(&out(&rel), &PyramidConfig::default()).is_empty());
    }
}
