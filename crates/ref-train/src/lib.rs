//! Training ReF and the RoRD-style baseline: the data, R2D2's losses, the two networks and the
//! loop (`ref-dataset train`).
//!
//! # What this crate owns
//! - [`loss`]: R2D2's reliability-weighted AP loss, cosim and peaky losses on burn autodiff
//!   tensors (checked against PyTorch in `tests/losses.rs`);
//! - [`model`]: the trainable ReF (e2cnn basis coefficients expanded through the fixed C8
//!   basis, so every filter stays steerable) and R2D2-architecture networks, exported in the
//!   checkpoint forms `ref-nets` loads;
//! - [`train`]: Adam, BatchNorm statistics, checkpoints, the loss log, resume;
//! - [`conv`] and [`norm`]: the convolutions and training-mode BatchNorm (with its ReLU) as burn
//!   graph operations with their own backward passes, where burn's CPU backend was slow;
//!   [`memory`]: the allocator setting training needs;
//! - [`equivariance`]: the 90- and 45-degree measurements of a ReF network;
//! - [`data`]: image pairs with dense ground-truth correspondences, each a pure function of a
//!   [`data::DataConfig`], a seed and an index:
//!   - **rendered pairs**: two views of a procedural city (`ref-synth`, never the evaluation
//!     scene's seed, never an imported mesh) from the drone's downward camera with varied
//!     altitude, heading, small tilts, a horizontal offset and a time-of-day tint; the flow
//!     comes from the first view's depth and both poses, with occlusions checked against the
//!     second view's depth;
//!   - **synthetic pairs** (R2D2's): one rendered view and a copy warped by a random homography
//!     with photometric changes; the flow comes from the homography;
//!   - **rotation augmentation** (the RoRD-style recipe): the second image of any pair rotated by
//!     a uniform angle in `[0, 360)` degrees plus a small shear and perspective, the flow
//!     updated with it.
//!
//! [`data::PairSource`] yields pair `i` on demand; [`data::write_pairs`] writes pairs to a
//! folder (PNG images, flow as `.npy`, a JSON manifest), atomically and resumably.
//!
//! # Data flow
//! ```text
//! seed, index ─> streams (rng) ─> kind, city ─> city (ref-synth -> ref-raster, height map)
//!   rendered:  pose a, pose b (ref-rig body frame) ─> render ─> flow (depth a, poses, depth b)
//!   synthetic: pose a ─> render ─> homography ─> warp ─> flow (homography)
//!   ─> crops ─> tint / photometric ─> [rotation augmentation] ─> Pair ─> PNG + .npy + manifest
//! ```
//!
//! # Conventions
//! Images are 8-bit sRGB RGB rows, top row first. Flow is R2D2's `aflow`: for pixel `(x, y)`
//! of image `a` (pixel-index coordinates: the centre of the top-left pixel is `(0, 0)`, as
//! keypoints in `ref-features`), `flow[y * width + x]` is the position `[x', y']` of the same
//! surface point in image `b`, in the same pixel-index coordinates, or `[NaN, NaN]` where it has
//! no correspondence (sky, outside `b`, occluded in `b`). Everything else follows
//! `docs/conventions.md`; `docs/training.md` describes the data and its parameters.

pub mod conv;
pub mod data;
pub mod equivariance;
mod error;
mod flex;
pub mod loss;
pub mod memory;
pub mod model;
pub mod norm;
pub mod plot;
pub mod train;

pub use error::TrainError;
