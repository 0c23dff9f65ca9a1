//! The layer types the networks are built from, out of loaded checkpoint tensors: convolution
//! blocks with inference-mode BatchNorm, ReLU and pooling (run by [`crate::conv`]) and 1x1 heads
//! (run by [`crate::heads`]). Plain `f32` buffers throughout: inference needs no tensor library.

use crate::Error;
use crate::conv::{BnParams, Conv2d, Padded, avg_pool, max_pool};
use crate::dense::Dense;
use crate::heads::Head;

/// A loaded `O x I x KH x KW` weight tensor, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Weight {
    pub dims: [usize; 4],
    pub data: Vec<f32>,
}

/// Inference-mode BatchNorm: `(x - mean) / sqrt(var + eps) * gamma + beta` per channel.
pub type BatchNorm = BnParams;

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

impl ConvBlock {
    /// A block from loaded tensors: `weight` is `cout x cin x k x k`.
    ///
    /// # Errors
    /// When the tensors do not fit together.
    pub fn new(
        weight: Weight,
        bias: Option<Vec<f32>>,
        padding: usize,
        dilation: usize,
        bn: Option<BatchNorm>,
        relu: bool,
        pool: Option<Pool>,
    ) -> Result<Self, Error> {
        let conv = Conv2d::new(weight.data, weight.dims, bias, padding, dilation, bn, relu)?;
        Ok(ConvBlock { conv, pool })
    }
}

/// Runs every block's convolution in `precision` from now on.
///
/// # Errors
/// bf16 on a CPU without AVX-512 BF16.
pub fn set_precision(blocks: &mut [ConvBlock], precision: crate::conv::Precision) -> Result<(), Error> {
    blocks.iter_mut().try_for_each(|b| b.conv.set_precision(precision))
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
pub fn head(weight: Weight, bias: Vec<f32>) -> Result<Head, Error> {
    let [outputs, channels, kh, kw] = weight.dims;
    if (kh, kw) != (1, 1) || bias.len() != outputs {
        return Err(Error::Layer(format!("a head needs a 1x1 kernel and {outputs} biases")));
    }
    Ok(Head { outputs, channels, weight: weight.data, bias })
}
