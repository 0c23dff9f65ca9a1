//! SIFT (Lowe 2004) as OpenCV 4.x implements it (`modules/features2d/src/sift.dispatch.cpp`
//! and `sift.simd.hpp`, float pyramid): the classical rotation-invariant baseline of the
//! benchmark, a [`FeatureExtractor`] without learned weights.
//!
//! Data flow, one module per stage:
//!
//! ```text
//! RgbImage -> gray (OpenCV's fixed-point RGB2GRAY) -> pyramid (2x linear upsampling, blur to
//! sigma, Gaussian octaves; DoG on demand) -> extrema (26-neighbour extrema, sub-pixel fit, contrast and
//! edge tests) -> orientation (36-bin histogram, peaks within 80%) -> filter (OpenCV's duplicate
//! removal, response order, feature budget) -> descriptor (4x4x8 histograms) -> Features
//! ```
//!
//! `blur` holds the image operations (Gaussian blur with reflect-101 borders, resizing) and
//! `math` OpenCV's `cvRound`, `fastAtan2` and `exp`.
//!
//! Keypoints are OpenCV's `KeyPoint::pt` (pixel-index coordinates, centre of the top-left pixel
//! at (0, 0)): exactly what `cv2.SIFT` reports, including OpenCV's quarter-pixel shift of the
//! upsampled octave (its 2x resize maps input pixel `x` to `2x + 0.5`, and the keypoints are
//! halved back without undoing that; OpenCV's `enable_precise_upscale` removes it and is off by
//! default). `scale` is OpenCV's `size` and the score is its `response`.
//!
//! Every stage is parallel over rows, layers or keypoints with rayon and collects in a fixed
//! order, and the keypoints are sorted into a total order before description, so the output is
//! bit-identical for any thread count.
//!
//! Where this differs from OpenCV, on purpose:
//! * Descriptors stay float unit vectors: OpenCV's last step (scale by 512 / norm, round and
//!   saturate to 0..=255, also for its float output) is skipped, which changes a descriptor by
//!   about 2e-5 in cosine. With `root_sift` they are mapped to RootSIFT.
//! * Output order: strongest response first (ties in OpenCV's `KeyPoint12_LessThan` order), where
//!   OpenCV returns its duplicate-removal order (x, then y) or, with `nfeatures`, the unspecified
//!   order of `std::nth_element`. Which keypoints are kept is OpenCV's: its duplicate removal,
//!   and its `retainBest`, which also keeps keypoints tied with the last one.
//! * Floating-point details: the blur's two passes run vertical first and sum the folded
//!   symmetric kernel, `exp` is Cephes' polynomial, and a few sums use fused multiply-adds; OpenCV
//!   runs IPP or CPU-specific SIMD code for these, so neither is bit-reproducible across the two.
//!   Measured on real images the keypoints agree to 0.003 px (see `tests/opencv.rs`).
//! * A descriptor window without any gradient gives the uniform unit vector instead of zeros,
//!   and masks and caller-provided keypoints (OpenCV's `useProvidedKeypoints`) are not supported.
//!
//! ```
//! use ref_features::{FeatureExtractor, RgbImage};
//! use ref_sift::{Sift, SiftConfig};
//!
//! let data = (0..96 * 64).flat_map(|i| {
//!     let (x, y) = ((i % 96) as f32, (i / 96) as f32);
//!     let v = (128.0 + 60.0 * (x * 0.31).sin() * (y * 0.23).cos()) as u8;
//!     [v, v, v]
//! });
//! let image = RgbImage::new(96, 64, data.collect()).unwrap_or_else(|| unreachable!());
//! let sift = Sift::new(SiftConfig { n_features: Some(50), ..SiftConfig::default() })?;
//! let features = sift.extract(&image)?;
//! assert!(features.len() <= 60 && features.validate().is_ok());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod blur;
mod descriptor;
mod extrema;
mod filter;
mod gray;
mod math;
mod orientation;
mod pyramid;

pub use gray::GrayImage;

use rayon::prelude::*;
use ref_features::{FeatureExtractor, Features, Keypoint, RgbImage};

/// Descriptor length: 4 x 4 cells x 8 orientation bins.
pub const DESCRIPTOR_DIM: usize = descriptor::DIM;

/// Identifies this implementation in [`Sift::fingerprint`]; bump it whenever the output changes.
pub const ALGORITHM_VERSION: &str = "ref-sift/1 (OpenCV 4.12 SIFT, float pyramid, unquantised descriptors)";

/// SIFT settings: OpenCV's `SIFT_create` parameters, with OpenCV's defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SiftConfig {
    /// Keep the strongest this many keypoints by response (plus any tied with the last, as
    /// OpenCV's `retainBest` does); `None` or `Some(0)` keeps all. OpenCV's `nfeatures`.
    pub n_features: Option<usize>,
    /// Layers per octave in which extrema are searched (`nOctaveLayers`, 3; 1..=16).
    pub n_octave_layers: usize,
    /// Contrast threshold on the DoG (image range 0..1), divided by `n_octave_layers` before
    /// use (`contrastThreshold`, 0.04).
    pub contrast_threshold: f64,
    /// Edge threshold on the ratio of principal curvatures (`edgeThreshold`, 10).
    pub edge_threshold: f64,
    /// Gaussian sigma of the base layer, in pixels of the first octave (`sigma`, 1.6).
    pub sigma: f64,
    /// Start with the image upsampled 2x (OpenCV's first octave -1; on in OpenCV, with
    /// `enable_precise_upscale = false`).
    pub upsample: bool,
    /// Hellinger normalisation (RootSIFT, Arandjelovic and Zisserman 2012): L1-normalise, square
    /// root, L2-normalise. Off in OpenCV.
    pub root_sift: bool,
}

impl Default for SiftConfig {
    fn default() -> Self {
        SiftConfig {
            n_features: None,
            n_octave_layers: 3,
            contrast_threshold: 0.04,
            edge_threshold: 10.0,
            sigma: 1.6,
            upsample: true,
            root_sift: false,
        }
    }
}

impl SiftConfig {
    /// Checks the ranges OpenCV's algorithm needs.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason: &str| Err(Error::Config { field, reason: reason.to_string() });
        if !(1..=16).contains(&self.n_octave_layers) {
            return bad("n_octave_layers", "must be in 1..=16");
        }
        if !(self.contrast_threshold.is_finite() && self.contrast_threshold >= 0.0) {
            return bad("contrast_threshold", "must be finite and >= 0");
        }
        if !(self.edge_threshold.is_finite() && self.edge_threshold > 0.0) {
            return bad("edge_threshold", "must be finite and > 0");
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0 && self.sigma <= 32.0) {
            return bad("sigma", "must be in (0, 32] pixels");
        }
        Ok(())
    }
}

/// One SIFT keypoint with all of OpenCV's `KeyPoint` fields.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SiftKeypoint {
    /// Column in pixels (centre of the first column = 0).
    pub x: f32,
    /// Row in pixels (centre of the first row = 0).
    pub y: f32,
    /// OpenCV's `size`: twice the keypoint's Gaussian scale, in pixels.
    pub size: f32,
    /// OpenCV's `angle`: the dominant gradient direction in degrees, [0, 360), measured from +x
    /// towards +y (image coordinates, y down).
    pub angle_deg: f32,
    /// OpenCV's `response`: |DoG| at the refined extremum (image range 0..1).
    pub response: f32,
    /// OpenCV's packed `octave`: octave (signed, -1 for the upsampled one) in bits 0..8, layer in
    /// bits 8..16, sub-layer offset `round((xi + 0.5) * 255)` in bits 16..24.
    pub octave: i32,
}

/// Keypoints and descriptors of one image, strongest first.
#[derive(Debug, Clone, PartialEq)]
pub struct SiftFeatures {
    pub keypoints: Vec<SiftKeypoint>,
    /// Row-major `keypoints.len() x 128`, each row of unit L2 norm.
    pub descriptors: Vec<f32>,
}

impl SiftFeatures {
    /// Descriptor of keypoint `i`.
    pub fn descriptor(&self, i: usize) -> &[f32] {
        &self.descriptors[i * DESCRIPTOR_DIM..(i + 1) * DESCRIPTOR_DIM]
    }
}

/// The SIFT extractor.
#[derive(Debug, Clone)]
pub struct Sift {
    config: SiftConfig,
}

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("invalid SIFT setting {field}: {reason}")]
    Config { field: &'static str, reason: String },
    #[error("image is {width}x{height}: SIFT needs at least one pixel")]
    EmptyImage { width: u32, height: u32 },
}

impl Sift {
    /// An extractor with validated settings.
    pub fn new(config: SiftConfig) -> Result<Self, Error> {
        config.validate()?;
        Ok(Sift { config })
    }

    pub fn config(&self) -> &SiftConfig {
        &self.config
    }

    /// Detects and describes on an 8-bit gray image, as `cv2.SIFT.detectAndCompute` does.
    /// Images too small for one octave give no keypoints.
    pub fn detect_and_compute(&self, gray: &GrayImage) -> Result<SiftFeatures, Error> {
        let cfg = &self.config;
        if gray.width == 0 || gray.height == 0 {
            return Err(Error::EmptyImage { width: gray.width, height: gray.height });
        }
        let first_octave: i32 = if cfg.upsample { -1 } else { 0 };
        let base = pyramid::initial_image(gray, cfg.upsample, cfg.sigma as f32);
        let octaves = pyramid::octave_count(&base, first_octave);
        if octaves == 0 {
            return Ok(SiftFeatures { keypoints: Vec::new(), descriptors: Vec::new() });
        }
        let pyr = pyramid::build(base, octaves, cfg.n_octave_layers, cfg.sigma);
        let params = extrema::Params {
            layers: cfg.n_octave_layers,
            contrast_threshold: cfg.contrast_threshold,
            edge_threshold: cfg.edge_threshold as f32,
            sigma: cfg.sigma as f32,
        };
        let mut found = filter::dedup_and_order(extrema::detect(&pyr, &params));
        filter::retain_best(&mut found, cfg.n_features.unwrap_or(0));

        let descriptors = describe_all(&pyr, &found, cfg.root_sift);
        // Back to input-image pixels (OpenCV: pt and size times 2^firstOctave, octave shifted).
        let to_image = 2f32.powi(first_octave);
        let keypoints = found
            .iter()
            .map(|d| {
                let k = d.kp;
                SiftKeypoint {
                    x: k.x * to_image,
                    y: k.y * to_image,
                    size: k.size * to_image,
                    octave: (k.octave & !255) | ((k.octave + first_octave) & 255),
                    ..k
                }
            })
            .collect();
        Ok(SiftFeatures { keypoints, descriptors })
    }
}

/// Descriptors of all detections, in their order. They are computed in the order of
/// (octave, layer, row) so that neighbouring windows share cache lines (the response order jumps
/// around the image), each independently, so the order changes no value.
fn describe_all(pyr: &pyramid::Pyramid, found: &[extrema::Detection], root: bool) -> Vec<f32> {
    let mut order: Vec<usize> = (0..found.len()).collect();
    order.sort_by_key(|&i| (found[i].octave, found[i].layer, found[i].kp.y as i64, found[i].kp.x as i64, i));
    let mut computed = vec![0.0f32; found.len() * DESCRIPTOR_DIM];
    computed.par_chunks_mut(DESCRIPTOR_DIM * 16).zip(order.par_chunks(16)).for_each_init(
        descriptor::Scratch::default,
        |scratch, (out, indices)| {
            for (row, &i) in out.chunks_exact_mut(DESCRIPTOR_DIM).zip(indices) {
                let mut d = [0.0f32; DESCRIPTOR_DIM];
                describe(pyr, &found[i], &mut d, scratch);
                if root {
                    root_sift(&mut d);
                }
                row.copy_from_slice(&d);
            }
        },
    );
    let mut descriptors = vec![0.0f32; found.len() * DESCRIPTOR_DIM];
    for (row, &i) in computed.chunks_exact(DESCRIPTOR_DIM).zip(&order) {
        descriptors[i * DESCRIPTOR_DIM..(i + 1) * DESCRIPTOR_DIM].copy_from_slice(row);
    }
    descriptors
}

/// The descriptor of one detection, from its Gaussian layer (OpenCV's `calcDescriptors`).
fn describe(
    pyr: &pyramid::Pyramid,
    det: &extrema::Detection,
    out: &mut [f32; DESCRIPTOR_DIM],
    s: &mut descriptor::Scratch,
) {
    // Detection coordinates are in octave-0 pixels; the octave's are 2^octave times coarser
    // (exact power-of-two scaling, so equal to OpenCV's round trip through the image scale).
    let to_octave = 1.0 / (1u32 << det.octave) as f32;
    let pt = (det.kp.x * to_octave, det.kp.y * to_octave);
    let size = det.kp.size * to_octave;
    let mut ori = 360.0 - det.kp.angle_deg;
    if (ori - 360.0).abs() < f32::EPSILON {
        ori = 0.0;
    }
    descriptor::describe(pyr.gauss(det.octave, det.layer), pt, ori, size * 0.5, out, s);
}

/// RootSIFT: L1-normalise, square root (the entries are non-negative), L2-normalise.
fn root_sift(d: &mut [f32; DESCRIPTOR_DIM]) {
    let l1: f32 = d.iter().sum();
    let inv = 1.0 / l1.max(f32::MIN_POSITIVE);
    d.iter_mut().for_each(|v| *v = (*v * inv).sqrt());
    let l2 = d.iter().map(|v| v * v).sum::<f32>().sqrt();
    let inv = 1.0 / l2.max(f32::MIN_POSITIVE);
    d.iter_mut().for_each(|v| *v *= inv);
}

impl FeatureExtractor for Sift {
    fn method(&self) -> &str {
        "sift"
    }

    fn fingerprint(&self) -> String {
        let config = serde_json::to_string(&self.config).unwrap_or_else(|e| format!("unserialisable config: {e}"));
        format!("{ALGORITHM_VERSION} {config}")
    }

    fn descriptor_dim(&self) -> usize {
        DESCRIPTOR_DIM
    }

    fn extract(&self, image: &RgbImage) -> Result<Features, ref_features::Error> {
        let out = self
            .detect_and_compute(&GrayImage::from_rgb(image))
            .map_err(|e| ref_features::Error::Extract(e.to_string()))?;
        Ok(Features {
            image_size: [image.width, image.height],
            keypoints: out.keypoints.iter().map(|k| Keypoint { x: k.x, y: k.y, scale: k.size }).collect(),
            scores: out.keypoints.iter().map(|k| k.response).collect(),
            descriptors: out.descriptors,
            dim: DESCRIPTOR_DIM,
            orientations_deg: out.keypoints.iter().map(|k| k.angle_deg).collect(),
            octaves: out.keypoints.iter().map(|k| k.octave).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trips_and_rejects_unknown_fields() {
        let c = SiftConfig { n_features: Some(500), root_sift: true, ..SiftConfig::default() };
        let s = serde_json::to_string(&c).unwrap_or_else(|e| panic!("{e}"));
        let back: SiftConfig = serde_json::from_str(&s).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, c);
        let partial: SiftConfig = serde_json::from_str(r#"{"n_features": 10}"#).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(partial, SiftConfig { n_features: Some(10), ..SiftConfig::default() });
        assert!(serde_json::from_str::<SiftConfig>(r#"{"nfeatures": 10}"#).is_err());
    }

    #[test]
    fn invalid_configs_and_images_are_errors() {
        assert!(Sift::new(SiftConfig { n_octave_layers: 0, ..SiftConfig::default() }).is_err());
        assert!(Sift::new(SiftConfig { sigma: f64::NAN, ..SiftConfig::default() }).is_err());
        assert!(Sift::new(SiftConfig { edge_threshold: 0.0, ..SiftConfig::default() }).is_err());
        let sift = Sift::new(SiftConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let empty = GrayImage::new(0, 4, Vec::new()).unwrap_or_else(|| unreachable!());
        assert!(matches!(sift.detect_and_compute(&empty), Err(Error::EmptyImage { .. })));
        let tiny = GrayImage::new(3, 2, vec![7; 6]).unwrap_or_else(|| unreachable!());
        let out = sift.detect_and_compute(&tiny).unwrap_or_else(|e| panic!("{e}"));
        assert!(out.keypoints.is_empty());
    }

    #[test]
    fn fingerprint_names_version_and_every_setting() {
        let a = Sift::new(SiftConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let b = Sift::new(SiftConfig { root_sift: true, ..SiftConfig::default() }).unwrap_or_else(|e| panic!("{e}"));
        assert!(a.fingerprint().starts_with(ALGORITHM_VERSION));
        assert_ne!(a.fingerprint(), b.fingerprint());
        assert_eq!(a.method(), "sift");
        assert_eq!(a.descriptor_dim(), 128);
    }

    #[test]
    fn root_sift_is_unit_and_hellinger() {
        let mut d = [0.0f32; DESCRIPTOR_DIM];
        d[0] = 0.6;
        d[1] = 0.8;
        root_sift(&mut d);
        let want = [(0.6f32 / 1.4).sqrt(), (0.8f32 / 1.4).sqrt()];
        assert!((d[0] - want[0]).abs() < 1e-6 && (d[1] - want[1]).abs() < 1e-6);
        assert!((d.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-6);
    }
}
