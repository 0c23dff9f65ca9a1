//! Torch storages and the tensor views into them: which storage type holds which dtype, and how
//! a view (`storage_offset`, `size`, `stride`) becomes a contiguous [`Tensor`].
//!
//! Several tensors may be views into one storage (the D2-Net/RoRD golden checkpoint stores all ten
//! conv weights in one), so views are resolved against the storage bytes, never assumed to start at 0.

use std::path::Path;

use crate::error::Error;
use crate::tensor::{DType, Tensor};

/// A storage as a persistent id names it: `('storage', torch.FloatStorage, key, location, numel[, view])`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StorageRef {
    /// Key of the root storage: the zip member `data/<key>`, or the legacy stream's storage key.
    pub key: String,
    /// `module.name` of the storage type global, e.g. `torch.FloatStorage`.
    pub type_name: String,
    /// Element type and size of the storage type.
    pub kind: StorageKind,
    /// `cpu`, `cuda:0`, ...: ignored, the bytes are the same.
    pub location: String,
    /// Elements in the root storage, as the pickle declares.
    pub numel: u64,
    /// Legacy (pre-1.6) storage views: `(offset, size)` in elements of the root storage.
    pub view: Option<(u64, u64)>,
}

/// What a storage type global holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StorageKind {
    /// The element type, when this crate can represent it.
    pub dtype: Option<DType>,
    /// Bytes per element (known also for types this crate cannot represent, to skip them).
    pub elem_size: usize,
}

/// The storage type for a global `module.name`, e.g. `torch.HalfStorage`; `None` for anything else.
pub(crate) fn storage_kind(module: &str, name: &str) -> Option<StorageKind> {
    if !matches!(module, "torch" | "torch.cuda" | "torch.storage") {
        return None;
    }
    let (dtype, elem_size) = match name {
        "FloatStorage" => (Some(DType::F32), 4),
        "DoubleStorage" => (Some(DType::F64), 8),
        "HalfStorage" => (Some(DType::F16), 2),
        "BFloat16Storage" => (Some(DType::BF16), 2),
        "LongStorage" => (Some(DType::I64), 8),
        "IntStorage" => (Some(DType::I32), 4),
        "ShortStorage" => (Some(DType::I16), 2),
        "CharStorage" => (Some(DType::I8), 1),
        "ByteStorage" | "UntypedStorage" => (Some(DType::U8), 1),
        "BoolStorage" => (Some(DType::Bool), 1),
        "ComplexFloatStorage" => (None, 8),
        "ComplexDoubleStorage" => (None, 16),
        "QInt8Storage" | "QUInt8Storage" | "QUInt4x2Storage" | "QUInt2x4Storage" => (None, 1),
        "QInt32Storage" => (None, 4),
        _ => return None,
    };
    Some(StorageKind { dtype, elem_size })
}

/// The dtype for a torch dtype global, e.g. `torch.float32` (newer files name dtypes this way).
pub(crate) fn torch_dtype(module: &str, name: &str) -> Option<DType> {
    if module != "torch" {
        return None;
    }
    Some(match name {
        "float32" | "float" => DType::F32,
        "float64" | "double" => DType::F64,
        "float16" | "half" => DType::F16,
        "bfloat16" => DType::BF16,
        "int64" | "long" => DType::I64,
        "int32" | "int" => DType::I32,
        "int16" | "short" => DType::I16,
        "int8" => DType::I8,
        "uint8" => DType::U8,
        "bool" => DType::Bool,
        _ => return None,
    })
}

/// A tensor as `torch._utils._rebuild_tensor_v2` describes it: a strided view into a storage.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TensorRef {
    pub storage: StorageRef,
    /// Offset of element 0, in elements of `dtype`.
    pub offset: u64,
    pub shape: Vec<usize>,
    pub stride: Vec<usize>,
    /// Set by `_rebuild_tensor_v3`, which names the dtype apart from the (untyped) storage.
    pub dtype_override: Option<DType>,
}

/// Copies the view `t` out of its root storage's bytes into a C-contiguous tensor.
pub(crate) fn materialize(path: &Path, name: &str, t: &TensorRef, storage: &[u8]) -> Result<Tensor, Error> {
    let s = &t.storage;
    let dtype = match (t.dtype_override, s.kind.dtype) {
        (Some(d), _) | (None, Some(d)) => d,
        (None, None) => return Err(Error::dtype(path, name, format!("storage type {} is not supported", s.type_name))),
    };
    if t.shape.len() != t.stride.len() {
        return Err(Error::shape(path, name, format!("size {:?} and stride {:?} differ in rank", t.shape, t.stride)));
    }
    let es = dtype.size_bytes() as u64;
    let overflow = || Error::shape(path, name, "offset or extent overflows");
    // The byte range the view may touch: the whole root storage, or a legacy view's slice of it.
    let (base, limit) = match s.view {
        None => (0u64, storage.len() as u64),
        Some((off, size)) => {
            let b = off.checked_mul(s.kind.elem_size as u64).ok_or_else(overflow)?;
            let l = size.checked_mul(s.kind.elem_size as u64).and_then(|l| l.checked_add(b)).ok_or_else(overflow)?;
            (b, l.min(storage.len() as u64))
        }
    };
    let numel = t.shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(overflow)?;
    if numel == 0 {
        return Tensor::new(dtype, t.shape.clone(), Vec::new());
    }
    // Last element reached by the view, in elements.
    let last = t
        .shape
        .iter()
        .zip(&t.stride)
        .try_fold(t.offset, |acc, (&d, &st)| ((d - 1) as u64).checked_mul(st as u64).and_then(|x| acc.checked_add(x)))
        .ok_or_else(overflow)?;
    let end =
        last.checked_add(1).and_then(|n| n.checked_mul(es)).and_then(|n| n.checked_add(base)).ok_or_else(overflow)?;
    if end > limit {
        return Err(Error::shape(
            path,
            name,
            format!(
                "view (offset {}, size {:?}, stride {:?}) reaches byte {end} of storage '{}', which has {} bytes",
                t.offset,
                t.shape,
                t.stride,
                s.key,
                limit - base
            ),
        ));
    }
    let es = es as usize;
    let start = base as usize + t.offset as usize * es;
    let bytes = if is_contiguous(&t.shape, &t.stride) {
        storage[start..start + numel * es].to_vec()
    } else {
        gather(&storage[start..], &t.shape, &t.stride, es, numel)
    };
    Tensor::new(dtype, t.shape.clone(), bytes)
}

/// Whether `stride` is the C-contiguous stride for `shape` (strides of size-1 dimensions do not matter).
fn is_contiguous(shape: &[usize], stride: &[usize]) -> bool {
    let mut expected = 1;
    for (&d, &s) in shape.iter().zip(stride).rev() {
        if d != 1 && s != expected {
            return false;
        }
        expected *= d;
    }
    true
}

/// Copies a strided view element by element, in C order. `src` starts at the view's element 0.
fn gather(src: &[u8], shape: &[usize], stride: &[usize], es: usize, numel: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(numel * es);
    let mut index = vec![0usize; shape.len()];
    let mut at = 0usize; // current element offset from the view's origin
    for _ in 0..numel {
        out.extend_from_slice(&src[at * es..at * es + es]);
        // Advance the multi-index like an odometer, innermost dimension first.
        for dim in (0..shape.len()).rev() {
            index[dim] += 1;
            at += stride[dim];
            if index[dim] < shape[dim] {
                break;
            }
            at -= stride[dim] * shape[dim];
            index[dim] = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn storage(values: &[f32]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn view(offset: u64, shape: &[usize], stride: &[usize]) -> TensorRef {
        TensorRef {
            storage: StorageRef {
                key: "0".into(),
                type_name: "torch.FloatStorage".into(),
                kind: StorageKind { dtype: Some(DType::F32), elem_size: 4 },
                location: "cpu".into(),
                numel: 12,
                view: None,
            },
            offset,
            shape: shape.to_vec(),
            stride: stride.to_vec(),
            dtype_override: None,
        }
    }

    #[test]
    fn offsets_and_strides_are_honoured() -> Result<(), Error> {
        let data = storage(&(0..12).map(|v| v as f32).collect::<Vec<_>>());
        let p = Path::new("x.pth");
        // Contiguous 2x3 block starting at element 4.
        assert_eq!(materialize(p, "a", &view(4, &[2, 3], &[3, 1]), &data)?.to_f32()?, [4., 5., 6., 7., 8., 9.]);
        // The transpose of a 3x4 matrix: shape 4x3, stride (1, 4).
        let t = materialize(p, "t", &view(0, &[4, 3], &[1, 4]), &data)?;
        assert_eq!(t.to_f32()?, [0., 4., 8., 1., 5., 9., 2., 6., 10., 3., 7., 11.]);
        // A broadcast (stride 0) and a 0-d tensor at an offset.
        assert_eq!(materialize(p, "b", &view(2, &[2, 2], &[0, 1]), &data)?.to_f32()?, [2., 3., 2., 3.]);
        assert_eq!(materialize(p, "s", &view(11, &[], &[]), &data)?.to_f32()?, [11.]);
        // Every other column (a non-contiguous slice).
        assert_eq!(materialize(p, "c", &view(1, &[3, 2], &[4, 2]), &data)?.to_f32()?, [1., 3., 5., 7., 9., 11.]);
        // Size-1 dimensions may carry any stride and still be contiguous.
        assert!(is_contiguous(&[1, 3], &[99, 1]));
        Ok(())
    }

    #[test]
    fn views_outside_the_storage_are_refused() {
        let data = storage(&[0.0; 12]);
        let err = materialize(Path::new("x.pth"), "w", &view(10, &[3], &[1]), &data);
        assert!(matches!(err, Err(Error::Shape { ref name, .. }) if name == "w"), "{err:?}");
        let err = materialize(Path::new("x.pth"), "w", &view(0, &[2, 2], &[1]), &data);
        assert!(matches!(err, Err(Error::Shape { .. })));
        let err = materialize(Path::new("x.pth"), "w", &view(u64::MAX, &[2], &[1]), &data);
        assert!(matches!(err, Err(Error::Shape { .. })));
    }

    #[test]
    fn legacy_views_start_inside_the_root_storage() -> Result<(), Error> {
        let data = storage(&(0..12).map(|v| v as f32).collect::<Vec<_>>());
        let mut t = view(1, &[2], &[1]);
        t.storage.view = Some((6, 4));
        assert_eq!(materialize(Path::new("x.pth"), "v", &t, &data)?.to_f32()?, [7., 8.]);
        t.offset = 3;
        assert!(materialize(Path::new("x.pth"), "v", &t, &data).is_err());
        Ok(())
    }
}
