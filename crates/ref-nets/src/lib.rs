//! Local-feature networks on the CPU: R2D2, ReF (C8 steerable) and RoRD / D2-Net,
//! each reproducing its reference implementation (golden outputs in `../shared/golden/`).
//!
//! Data flow: a checkpoint is read by `ref-weights` (never executing a pickle), a network is
//! built from its tensors ([`r2d2::R2d2Net`], [`refnet::RefNet`], [`d2net::D2Net`]), an image is
//! preprocessed into a [`dense::Dense`] input, the convolutions run in [`conv`] (our own
//! banded matrix products over `gemm`, faster than burn's CPU convolution), the layers are
//! plain `f32` buffers ([`layers`]; inference uses no tensor library, so building the
//! benchmark does not compile burn), the 1x1 heads run in [`heads`], and the keypoint stages
//! ([`detect`] for R2D2 and ReF, [`d2net`]'s hard detection for RoRD) run on the CPU maps.
//! [`extractor::NetExtractor`] wraps each as a `ref_features::FeatureExtractor`.
//!
//! Keypoints are in pixel-index coordinates (centre of the top-left pixel at (0, 0)), as the
//! reference implementations output them.

pub mod conv;
pub mod conv_bf16;
pub mod d2net;
pub mod dense;
pub mod detect;
mod error;
pub mod extractor;
pub mod heads;
pub mod layers;
mod load;
pub mod r2d2;
pub mod refnet;
pub mod resize;
pub mod steerable;

pub use error::Error;
pub use extractor::{Method, NetConfig, NetExtractor};

/// Bumped whenever a change alters extracted features (part of every fingerprint).
pub const ALGORITHM_VERSION: &str = "ref-nets/2";
