//! Local features: what every extractor returns, the [`FeatureExtractor`] interface they all
//! implement, and the feature file format that evaluation reads.
//!
//! Data flow: an [`RgbImage`] goes into a [`FeatureExtractor`] (R2D2, ReF and RoRD in
//! `ref-nets`, classical detectors elsewhere), which returns [`Features`]: keypoints, scores and
//! L2-normalised descriptors. [`file::to_bytes`] encodes them as safetensors (written atomically
//! by `ref_dataset_format::write_atomic`), so that
//! matching and evaluation read stored features and never depend on network code.
//!
//! **Keypoint pixel convention.** Keypoint coordinates are in pixel-index units with the centre of
//! the top-left pixel at (0, 0), x to the right and y down: the convention of OpenCV, R2D2 and
//! D2-Net, so keypoints compare directly with theirs. A camera matrix K from `intrinsics.json`
//! puts pixel centres at integer + 0.5; a keypoint `(x, y)` is at `(x + 0.5, y + 0.5)` there.

pub mod drift;
pub mod file;
pub mod image;

pub use drift::FeatureDrift;
pub use file::{FeatureFile, FeatureHeader, read_features, read_header, to_bytes, to_bytes_of};
pub use image::RgbImage;

/// One detected keypoint.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keypoint {
    /// Column, in pixels; 0 is the centre of the first column.
    pub x: f32,
    /// Row, in pixels; 0 is the centre of the first row.
    pub y: f32,
    /// Size of the support region in pixels, as the method defines it (R2D2: 32 / pyramid
    /// scale; D2-Net: 1 / pyramid scale; SIFT: the OpenCV `size`).
    pub scale: f32,
}

/// The output of one extractor on one image.
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    /// Image width and height in pixels.
    pub image_size: [u32; 2],
    pub keypoints: Vec<Keypoint>,
    /// One score per keypoint (higher is better).
    pub scores: Vec<f32>,
    /// Row-major `keypoints.len() x dim` descriptors, each row of unit L2 norm.
    pub descriptors: Vec<f32>,
    /// Descriptor length.
    pub dim: usize,
    /// Per keypoint, where the method has one: its dominant orientation in degrees, [0, 360),
    /// from +x towards +y (image coordinates, y down; SIFT's `angle`). Empty otherwise.
    pub orientations_deg: Vec<f32>,
    /// Per keypoint, where the method has one: OpenCV's packed `octave` (octave in bits 0..8,
    /// signed, layer in bits 8..16; SIFT). Empty otherwise.
    pub octaves: Vec<i32>,
}

impl Features {
    /// An empty feature set for an image of the given size.
    pub fn empty(image_size: [u32; 2], dim: usize) -> Self {
        Features {
            image_size,
            keypoints: Vec::new(),
            scores: Vec::new(),
            descriptors: Vec::new(),
            dim,
            orientations_deg: Vec::new(),
            octaves: Vec::new(),
        }
    }

    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Descriptor of keypoint `i`.
    pub fn descriptor(&self, i: usize) -> &[f32] {
        &self.descriptors[i * self.dim..(i + 1) * self.dim]
    }

    /// Checks the invariants: equal lengths, finite values, unit descriptors (within `1e-3`).
    pub fn validate(&self) -> Result<(), Error> {
        let n = self.keypoints.len();
        if self.scores.len() != n || self.descriptors.len() != n * self.dim {
            return Err(Error::Shape(format!(
                "{} keypoints, {} scores, {} descriptor values for dimension {}",
                n,
                self.scores.len(),
                self.descriptors.len(),
                self.dim
            )));
        }
        for (name, len) in [("orientations", self.orientations_deg.len()), ("octaves", self.octaves.len())] {
            if len != 0 && len != n {
                return Err(Error::Shape(format!("{n} keypoints, {len} {name} (give one per keypoint or none)")));
            }
        }
        if let Some(i) = self.orientations_deg.iter().position(|a| !(a.is_finite() && (0.0..360.0).contains(a))) {
            return Err(Error::Shape(format!("orientation {i} is {}, not in [0, 360)", self.orientations_deg[i])));
        }
        for i in 0..n {
            let k = self.keypoints[i];
            if !(k.x.is_finite() && k.y.is_finite() && k.scale.is_finite() && self.scores[i].is_finite()) {
                return Err(Error::Shape(format!("keypoint {i} has a non-finite value")));
            }
            let norm: f32 = self.descriptor(i).iter().map(|v| v * v).sum::<f32>().sqrt();
            if (norm - 1.0).abs() > 1e-3 {
                return Err(Error::Shape(format!("descriptor {i} has norm {norm}, not 1")));
            }
        }
        Ok(())
    }

    /// Keeps the `k` best-scoring keypoints (ties broken by the lower index), in their original
    /// order. `None` keeps everything.
    pub fn top_k(self, k: Option<usize>) -> Self {
        let Some(k) = k else { return self };
        if self.len() <= k {
            return self;
        }
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by(|&a, &b| self.scores[b].total_cmp(&self.scores[a]).then(a.cmp(&b)));
        let mut keep = order[..k].to_vec();
        keep.sort_unstable();
        self.select(&keep)
    }

    /// The keypoints at `keep` (indices, in the order given) with everything they carry.
    pub fn select(mut self, keep: &[usize]) -> Self {
        let dim = self.dim;
        if !self.orientations_deg.is_empty() {
            self.orientations_deg = keep.iter().map(|&i| self.orientations_deg[i]).collect();
        }
        if !self.octaves.is_empty() {
            self.octaves = keep.iter().map(|&i| self.octaves[i]).collect();
        }
        self.keypoints = keep.iter().map(|&i| self.keypoints[i]).collect();
        self.scores = keep.iter().map(|&i| self.scores[i]).collect();
        self.descriptors = keep.iter().flat_map(|&i| self.descriptors[i * dim..(i + 1) * dim].to_vec()).collect();
        self
    }
}

/// An image feature extractor. Every method (learned or classical) implements this, so matching
/// and evaluation do not care which one runs.
pub trait FeatureExtractor: Send + Sync {
    /// Short method name (`r2d2`, `ref`, `rord`, `sift`, ...), stored in feature files.
    fn method(&self) -> &str;

    /// A string that identifies the weights and every setting that changes the output; feature
    /// caches are keyed by its hash together with the image's.
    fn fingerprint(&self) -> String;

    /// Descriptor length.
    fn descriptor_dim(&self) -> usize;

    /// For descriptors made of orientation channels of the cyclic group C_N (`N * f + r` holds
    /// field `f` at orientation `r`, as ReF's unpooled map), N; `None` for every other
    /// descriptor. Rotation-prior matching shifts those channels.
    fn orientation_group(&self) -> Option<usize> {
        None
    }

    /// Detects and describes.
    fn extract(&self, image: &RgbImage) -> Result<Features, Error>;
}

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io { path: std::path::PathBuf, source: std::io::Error },
    #[error("{path}: not a feature file: {reason}")]
    Format { path: std::path::PathBuf, reason: String },
    #[error("inconsistent features: {0}")]
    Shape(String),
    #[error("{0}")]
    Extract(String),
}

/// The identity hash of features: hex SHA-256 over `parts`, each preceded by its length as 8
/// little-endian bytes (so `["ab", "c"]` and `["a", "bc"]` differ). Extractor fingerprints and
/// feature-cache keys are made with it; file checksums are `ref_dataset_format::hash`'s.
pub fn fingerprint_hash(parts: &[&[u8]]) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Features {
        Features {
            image_size: [10, 8],
            keypoints: (0..4).map(|i| Keypoint { x: i as f32, y: 1.0, scale: 32.0 }).collect(),
            scores: vec![0.5, 0.9, 0.1, 0.9],
            descriptors: vec![1.0, 0.0, 0.0, 1.0, 0.6, 0.8, 0.8, 0.6],
            dim: 2,
            orientations_deg: vec![10.0, 20.0, 30.0, 40.0],
            octaves: vec![0, 1, 2, 3],
        }
    }

    #[test]
    fn top_k_keeps_best_in_order() {
        let f = sample().top_k(Some(2));
        assert_eq!(f.scores, vec![0.9, 0.9]);
        assert_eq!(
            (f.orientations_deg.clone(), f.octaves.clone()),
            (vec![20.0, 40.0], vec![1, 3]),
            "kept with their keypoints"
        );
        assert_eq!(f.keypoints[0].x, 1.0);
        assert_eq!(f.descriptor(1), &[0.8, 0.6]);
        assert!(f.validate().is_ok());
    }

    #[test]
    fn validate_rejects_bad_norm() {
        let mut f = sample();
        f.descriptors[0] = 2.0;
        assert!(f.validate().is_err());
        f.descriptors.pop();
        assert!(f.validate().is_err());
    }
}
