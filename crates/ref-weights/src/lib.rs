//! Reading network checkpoints without executing them.
//!
//! This crate owns the file side of network weights: it turns a PyTorch `.pth` / `.pt` file (the
//! zip format and the legacy pre-1.6 format), a safetensors file, an `.npy` file or a directory of
//! `.npy` files into named, C-contiguous [`Tensor`]s. The network crate builds its layers from a
//! [`Checkpoint`]; nothing here knows about layers.
//!
//! Data flow: [`load`] detects the format by content → the torch readers run the pickle through a
//! safe interpreter (`pickle`: a stack machine that builds symbolic objects and never calls
//! anything) → `state_dict` finds the state dict (top level, or under `'state_dict'` / `'model'`)
//! and the plain values beside it ([`Value`], kept in [`Checkpoint::extra`]) → `storage` copies
//! each tensor view (storage offset, size, stride; several views may share one storage) out of its
//! storage bytes (zip members `data/<key>`, or the legacy file's trailing storages).
//!
//! ```no_run
//! # fn main() -> Result<(), ref_weights::Error> {
//! use std::path::Path;
//! let ck = ref_weights::load(Path::new("r2d2_WASF_N16.pt"))?.strip_prefix("module.");
//! let net = ck.extra.get("net").and_then(ref_weights::Value::as_str); // "Quad_L2Net_ConfCFS()"
//! let w = ck.require("ops.0.weight")?; // names the file and similar keys when missing
//! let (shape, values): (&[usize], Vec<f32>) = (&w.shape, w.to_f32()?);
//! # let _ = (net, shape, values);
//! # Ok(())
//! # }
//! ```
//!
//! [`read_npy`] reads, and [`encode_npy`] and [`encode_safetensors`] encode, the formats the golden tests and
//! converters use; written files are deterministic and replaced atomically.

mod checkpoint;
mod error;
mod fsio;
mod npy;
mod npy_dir;
mod pickle;
mod safetensors;
mod state_dict;
mod storage;
mod tensor;
mod torch_legacy;
mod torch_zip;
mod value;

pub use checkpoint::{Checkpoint, Format, load};
pub use error::Error;
pub use npy::{encode_npy, read_npy};
pub use safetensors::encode_safetensors;
pub use tensor::{DType, Tensor};
pub use value::Value;
