//! burn at inference: the CPU device, conversions between [`Dense`] maps and burn tensors (the
//! loaders hand over burn tensors, which `ref-train` shares), and the layer types the networks are built from: convolution blocks with inference-mode
//! BatchNorm, ReLU and pooling (run by [`crate::conv`]) and 1x1 heads (run by
//! [`crate::heads`]).

use burn::tensor::{Device, Tensor, TensorData};

use crate::Error;
use crate::conv::{BnParams, Conv2d, Padded, avg_pool, max_pool};
use crate::dense::Dense;
use crate::heads::Head;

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

/// A 2-D convolution with optional bias, BatchNorm, ReLU and a following pooling step, run by
/// [`crate::conv`] on [`Dense`] maps (burn's own `conv2d` is slower on the CPU; see that module).
#[derive(Debug, Clone)]
pub struct ConvBlock {
    pub conv: Conv2d,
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

/// The values of a loaded tensor.
fn values<const D: usize>(t: &Tensor<D>) -> Result<Vec<f32>, Error> {
    t.clone().into_data().try_into_vec::<f32>().map_err(|e| Error::Backend(format!("{e:?}")))
}

impl ConvBlock {
    /// A block from loaded tensors: `weight` is `cout x cin x k x k`.
    ///
    /// # Errors
    /// When the tensors do not fit together.
    pub fn new(
        weight: &T4,
        bias: Option<&T1>,
        padding: usize,
        dilation: usize,
        bn: Option<&BatchNorm>,
        relu: bool,
        pool: Option<Pool>,
    ) -> Result<Self, Error> {
        let bias = bias.map(values).transpose()?;
        let bn = match bn {
            None => None,
            Some(b) => Some(BnParams {
                gamma: values(&b.gamma)?,
                beta: values(&b.beta)?,
                mean: values(&b.mean)?,
                var: values(&b.var)?,
                eps: b.eps,
            }),
        };
        let conv = Conv2d::new(values(weight)?, weight.dims(), bias, padding, dilation, bn, relu)?;
        Ok(ConvBlock { conv, pool })
    }
}

/// Runs `blocks` in order. Each convolution writes straight into the zero-bordered layout the
/// next one reads, and the two largest buffers are reused from layer to layer.
pub fn run_blocks(blocks: &[ConvBlock], input: &Dense) -> Result<Dense, Error> {
    let Some(first) = blocks.first() else {
        return Ok(input.clone());
    };
    let border = |i: usize| blocks.get(i).map_or((0, 0), |b| (b.conv.padding, b.conv.span()));
    let mut x = Padded::from_dense(input, first.conv.padding, first.conv.span(), Vec::new());
    let mut spare = Vec::new();
    for (i, b) in blocks.iter().enumerate() {
        let (pad, slack) = border(i + 1);
        let y = match b.pool {
            None => b.conv.run(&x, pad, slack, spare)?,
            Some(pool) => {
                let y = b.conv.run(&x, 0, 0, spare)?.into_dense();
                let pooled = match pool {
                    Pool::Max(k) => max_pool(&y, k),
                    Pool::Avg { kernel, stride } => avg_pool(&y, kernel, stride),
                };
                Padded::from_dense(&pooled, pad, slack, y.data)
            }
        };
        spare = std::mem::replace(&mut x, y).data;
    }
    Ok(x.into_dense())
}

/// A 1x1 head from loaded tensors (`outputs x channels x 1 x 1` and `outputs`).
///
/// # Errors
/// When the shapes do not fit together.
pub fn head(weight: &T4, bias: &T1) -> Result<Head, Error> {
    let [outputs, channels, kh, kw] = weight.dims();
    let (weight, bias) = (values(weight)?, values(bias)?);
    if (kh, kw) != (1, 1) || bias.len() != outputs {
        return Err(Error::Backend(format!("a head needs a 1x1 kernel and {outputs} biases")));
    }
    Ok(Head { outputs, channels, weight, bias })
}
