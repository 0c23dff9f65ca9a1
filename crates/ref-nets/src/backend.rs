//! The one place that talks to burn: the CPU device, conversions between [`Dense`] maps and
//! burn tensors, and the layer types the networks are built from (convolution, inference-mode
//! BatchNorm, ReLU, pooling).

use burn::tensor::module::{avg_pool2d, batch_norm, conv2d, max_pool2d};
use burn::tensor::ops::{AvgPoolOptions, ConvOptions, MaxPoolOptions};
use burn::tensor::{Device, Tensor, TensorData, activation};

use crate::Error;
use crate::dense::Dense;

pub type T4 = Tensor<4>;
pub type T1 = Tensor<1>;

/// burn's pure-Rust CPU backend ("flex"), multi-threaded with rayon.
pub fn device() -> Device {
    Device::flex()
}

/// A `1 x C x H x W` tensor holding `d`.
pub fn to_tensor(d: &Dense, device: &Device) -> T4 {
    Tensor::from_data(TensorData::new(d.data.clone(), [1, d.c, d.h, d.w]), device)
}

/// A 1-D tensor.
pub fn vector(v: Vec<f32>, device: &Device) -> T1 {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

/// Reads a `1 x C x H x W` tensor back.
pub fn to_dense(t: T4) -> Result<Dense, Error> {
    let [n, c, h, w] = t.dims();
    if n != 1 {
        return Err(Error::Backend(format!("expected a batch of one, got {n}")));
    }
    let data = t.into_data().try_into_vec::<f32>().map_err(|e| Error::Backend(format!("{e:?}")))?;
    Ok(Dense { c, h, w, data })
}

/// Inference-mode BatchNorm: `(x - mean) / sqrt(var + eps) * gamma + beta` per channel.
#[derive(Debug, Clone)]
pub struct BatchNorm {
    pub gamma: T1,
    pub beta: T1,
    pub mean: T1,
    pub var: T1,
    pub eps: f64,
}

/// A 2-D convolution with optional bias, BatchNorm, ReLU and a following pooling step.
#[derive(Debug, Clone)]
pub struct ConvBlock {
    pub weight: T4,
    pub bias: Option<T1>,
    pub padding: usize,
    pub dilation: usize,
    pub bn: Option<BatchNorm>,
    pub relu: bool,
    pub pool: Option<Pool>,
}

/// A pooling step after a block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pool {
    /// `MaxPool2d(k)` (stride k, floor).
    Max(usize),
    /// `AvgPool2d(k, stride)`, no padding.
    Avg { kernel: usize, stride: usize },
}

impl ConvBlock {
    pub fn forward(&self, x: T4) -> T4 {
        let opts = ConvOptions::new([1, 1], [self.padding; 2], [self.dilation; 2], 1);
        let mut y = conv2d(x, self.weight.clone(), self.bias.clone(), opts);
        if let Some(bn) = &self.bn {
            y = batch_norm(y, bn.gamma.clone(), bn.beta.clone(), bn.mean.clone(), bn.var.clone(), bn.eps);
        }
        if self.relu {
            y = activation::relu(y);
        }
        match self.pool {
            None => y,
            Some(Pool::Max(k)) => max_pool2d(y, MaxPoolOptions::new([k, k]).with_stride([k, k])),
            Some(Pool::Avg { kernel, stride }) => {
                avg_pool2d(y, AvgPoolOptions::new([kernel, kernel]).with_stride([stride, stride]))
            }
        }
    }
}

/// 1x1 convolution (a per-pixel linear map), as the networks' heads use.
pub fn conv1x1(x: T4, weight: &T4, bias: &T1) -> T4 {
    conv2d(x, weight.clone(), Some(bias.clone()), ConvOptions::new([1, 1], [0, 0], [1, 1], 1))
}

/// `x / max(||x||_2 over channels, 1e-12)` (`F.normalize(x, p=2, dim=1)`).
pub fn l2_normalize_channels(x: T4) -> T4 {
    let norm = x.clone().square().sum_dim(1).sqrt().clamp_min(1e-12);
    x.div(norm)
}

/// R2D2's confidence maps from head logits: two channels give `softmax(z)[1]`, one channel
/// gives `softplus(z) / (1 + softplus(z))`.
pub fn confidence(logits: T4) -> T4 {
    let [_, c, _, _] = logits.dims();
    if c == 2 {
        activation::softmax(logits, 1).narrow(1, 1, 1)
    } else {
        let sp = activation::softplus(logits, 1.0);
        sp.clone().div(sp.add_scalar(1.0))
    }
}
