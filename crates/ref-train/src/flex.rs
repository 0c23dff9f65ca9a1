//! Moving values between burn's Flex CPU tensors and plain buffers, for the graph operations
//! written by hand (`conv`, `norm`).

use std::borrow::Cow;

use burn::backend::flex::FlexTensor;
use burn::tensor::{DType, Device, Tensor, TensorData};

/// Whether `x` is an f32 tensor on the Flex CPU backend (with or without autodiff): what the
/// hand-written operations take; anything else goes through burn's own operations.
pub(crate) fn on_flex_f32<const D: usize>(x: &Tensor<D>) -> bool {
    x.device().inner() == Device::flex() && x.dtype() == DType::F32
}

/// `x`'s values, contiguous (copied only when `x` is a strided view).
pub(crate) fn values(x: &FlexTensor) -> Cow<'_, [f32]> {
    match x.as_slice::<f32>() {
        Some(v) => Cow::Borrowed(v),
        None => Cow::Owned(x.to_contiguous().as_slice::<f32>().map(<[f32]>::to_vec).unwrap_or_default()),
    }
}

/// A Flex tensor of `shape` holding `v`.
pub(crate) fn tensor(v: Vec<f32>, shape: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, shape.to_vec()))
}

/// What the operations' tests compare.
#[cfg(test)]
pub(crate) mod testing {
    use burn::tensor::Tensor;

    /// A tensor's values, flat.
    pub(crate) fn flat<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap_or_else(|e| panic!("{e:?}"))
    }

    /// The largest difference between `a` and the reference `b`, relative to `b`'s largest value.
    pub(crate) fn worst(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
        a.iter().zip(b).map(|(x, y)| (x - y).abs() / scale).fold(0.0, f32::max)
    }
}
