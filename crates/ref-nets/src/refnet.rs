//! ReF (Peri et al.): a C8-steerable CNN (any C_N with [`RefArch::group`], for the paper's
//! group-order ablation). Five steerable 3x3 convolutions with 4, 8, 16, 32 and
//! 64 regular fields of C8 (32 ... 512 channels), each followed by BatchNorm and ReLU; group max
//! pooling over each field's 8 orientation channels to 64 rotation-invariant channels, L2
//! normalisation, and R2D2-style reliability and repeatability heads on the squared normalised
//! descriptors.
//!
//! Inference runs on the expanded convolution filters. They come from an e2cnn checkpoint, in
//! either form: the "train form" (basis coefficients `weights` and the `sampled_basis` buffers,
//! expanded here exactly as e2cnn's `BlocksBasisExpansion` does) or the "eval form" with the
//! cached `filter` and `expanded_bias`; or from a directory of exported `.npy` files; or from
//! this project's safetensors (the same keys as e2cnn). Field `f` owns channels `8f .. 8f + 7`,
//! channel `8f + r` being orientation `r` (rotation by `r * 45` degrees); for C_N, `N f + r` and
//! `r * 360 / N` degrees.

use ref_features::RgbImage;
use ref_weights::Checkpoint;

use crate::Error;
use crate::dense::Dense;
use crate::detect::{ConfidenceNet, DenseOutput};
use crate::heads::{Head, confidences, group_max, l2_normalize};
use crate::layers::{BatchNorm, ConvBlock, Weight, head, run_blocks};
use crate::load::Loader;
use crate::r2d2::imagenet_input;
use crate::steerable::Cyclic;

/// ReF's rotation group order (C8), the default of [`RefArch::group`].
pub const C8: usize = 8;

/// The largest group order [`RefArch`] takes (C64: rotations by 5.6 degrees).
pub const MAX_GROUP: usize = 64;

/// The most standard convolutions [`RefArch::post_convs`] takes.
pub const MAX_POST_CONVS: usize = 8;

fn is_c8(order: &usize) -> bool {
    *order == C8
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Architecture settings that a checkpoint does not record.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefArch {
    /// Regular fields per layer.
    pub fields: Vec<usize>,
    /// Dilation per layer; each layer pads `dilation * (kernel - 1) / 2`, keeping the size.
    pub dilations: Vec<usize>,
    /// Side of every layer's square filter, odd (the paper's and e2cnn's default: 3).
    pub kernel: usize,
    /// Order N of the rotation group C_N: every field has N orientation channels (ReF: 8; the
    /// paper's ablation also trains 4 and 16). Left out of the serialised form when 8, so a
    /// C8 network's settings, and so its features' fingerprints, read as before it existed.
    #[serde(skip_serializing_if = "is_c8")]
    pub group: usize,
    /// Standard (not steerable) 3x3 convolutions after group pooling, stride 1, each keeping
    /// the pooled channel count, with BatchNorm and ReLU after all but the last: the paper's
    /// ablation that shows equivariance lost. 0 for ReF itself, and then left out of the
    /// serialised form.
    #[serde(skip_serializing_if = "is_zero")]
    pub post_convs: usize,
}

impl Default for RefArch {
    fn default() -> Self {
        RefArch { fields: vec![4, 8, 16, 32, 64], dilations: vec![1, 1, 2, 2, 4], kernel: 3, group: C8, post_convs: 0 }
    }
}

impl RefArch {
    /// Why these settings do not describe a ReF network, if they do not.
    pub fn problem(&self) -> Option<String> {
        if self.fields.is_empty() || self.fields.len() != self.dilations.len() {
            return Some("fields and dilations must list the same number of layers".into());
        }
        if self.fields.contains(&0) || self.dilations.contains(&0) {
            return Some("field counts and dilations must be positive".into());
        }
        if self.kernel < 3 || self.kernel.is_multiple_of(2) {
            return Some(format!("kernel {} is not an odd size of at least 3", self.kernel));
        }
        if !(2..=MAX_GROUP).contains(&self.group) {
            return Some(format!("group order {} is not between 2 and {MAX_GROUP}", self.group));
        }
        if self.post_convs > MAX_POST_CONVS {
            return Some(format!("{} convolutions after pooling, more than {MAX_POST_CONVS}", self.post_convs));
        }
        None
    }

    /// The rotation group (valid when [`RefArch::problem`] is `None`).
    pub fn cyclic(&self) -> Cyclic {
        Cyclic { order: self.group }
    }

    /// The zero padding of a layer with `dilation`.
    pub fn padding(&self, dilation: usize) -> usize {
        dilation * (self.kernel - 1) / 2
    }
}

/// Which descriptors ReF returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RefDescriptors {
    /// Group-pooled, rotation invariant (one channel per field: 64-D for the paper's ReF).
    #[default]
    Pooled,
    /// The unpooled map (N orientation channels per field: 512-D for the paper's ReF),
    /// L2-normalised, for the paper's rotation-prior mode.
    Unpooled,
}

/// The ReF network.
#[derive(Debug)]
pub struct RefNet {
    pub arch: RefArch,
    pub descriptors: RefDescriptors,
    blocks: Vec<ConvBlock>,
    /// The standard convolutions after group pooling ([`RefArch::post_convs`]).
    post: Vec<ConvBlock>,
    clf: Head,
    sal: Head,
}

/// Expands e2cnn basis coefficients into a plain OIHW filter (one block type per layer):
/// `W[fo*o + a, fi*i + b, p] = sum_d coef[fo*n_in + fi, d] * basis[d, a, b, p]`.
pub fn expand_filter(coef: &[f32], basis: &[f32], dims: [usize; 4], n_out: usize, n_in: usize) -> Vec<f32> {
    let [d_count, o, i, taps] = dims;
    let mut w = vec![0.0f32; n_out * o * n_in * i * taps];
    let cin = n_in * i;
    for fo in 0..n_out {
        for fi in 0..n_in {
            let c = &coef[(fo * n_in + fi) * d_count..(fo * n_in + fi + 1) * d_count];
            for a in 0..o {
                for b in 0..i {
                    let dst = ((fo * o + a) * cin + fi * i + b) * taps;
                    for p in 0..taps {
                        let mut acc = 0.0f32;
                        for (d, cd) in c.iter().enumerate() {
                            acc += cd * basis[((d * o + a) * i + b) * taps + p];
                        }
                        w[dst + p] = acc;
                    }
                }
            }
        }
    }
    w
}

fn repeat_fields(v: &[f32], group: usize) -> Vec<f32> {
    v.iter().flat_map(|&x| std::iter::repeat_n(x, group)).collect()
}

impl RefNet {
    /// Runs the convolutions in `precision` (the 1x1 heads stay fp32).
    ///
    /// # Errors
    /// bf16 on a CPU without AVX-512 BF16.
    pub fn set_precision(&mut self, precision: crate::conv::Precision) -> Result<(), Error> {
        crate::layers::set_precision(&mut self.blocks, precision)?;
        crate::layers::set_precision(&mut self.post, precision)?;
        Ok(())
    }

    /// Builds ReF from a checkpoint in any of the accepted forms.
    pub fn from_checkpoint(ck: &Checkpoint, arch: RefArch) -> Result<Self, Error> {
        let l = Loader::new(ck, "ref");
        if let Some(problem) = arch.problem() {
            return Err(l.wrong(&problem));
        }
        let (k, group) = (arch.kernel, arch.group);
        let exported = l.has("conv1_weight");
        let e2cnn = l.has("body.0.bias") || l.has("body.0.filter");
        if !exported && !e2cnn {
            return Err(l.wrong("no `body.0.*` (e2cnn) or `conv1_weight` (exported) tensors"));
        }
        let mut blocks = Vec::new();
        let mut n_in = 0usize; // fields of the previous layer; 0 = the RGB input
        for (layer, (&n_out, &d)) in arch.fields.iter().zip(&arch.dilations).enumerate() {
            let (cin, cout) = (if n_in == 0 { 3 } else { n_in * group }, n_out * group);
            let (weight, bias, bn) = if exported {
                let n = layer + 1;
                let w = l.tensor4(&format!("conv{n}_weight"), Some([cout, cin, k, k]))?;
                let b = l.vector(&format!("conv{n}_bias"), cout)?;
                let bn = BatchNorm {
                    gamma: l.vector(&format!("bn{n}_weight"), cout)?,
                    beta: l.vector(&format!("bn{n}_bias"), cout)?,
                    mean: l.vector(&format!("bn{n}_running_mean"), cout)?,
                    var: l.vector(&format!("bn{n}_running_var"), cout)?,
                    eps: 1e-5,
                };
                (w, b, bn)
            } else {
                let (conv, norm) = (3 * layer, 3 * layer + 1);
                let (w, b) = self_conv(&l, conv, [n_in, n_out, cin, cout], k, group)?;
                let p = format!("body.{norm}.batch_norm_[{group}]");
                let field = |name: &str| -> Result<Vec<f32>, Error> {
                    Ok(repeat_fields(&l.vector(&format!("{p}.{name}"), n_out)?, group))
                };
                let bn = BatchNorm {
                    gamma: field("weight")?,
                    beta: field("bias")?,
                    mean: field("running_mean")?,
                    var: field("running_var")?,
                    eps: 1e-5,
                };
                (w, b, bn)
            };
            blocks.push(ConvBlock::new(weight, Some(bias), arch.padding(d), d, Some(bn), true, None)?);
            n_in = n_out;
        }
        let dim = n_in;
        let mut post = Vec::new();
        for j in 0..arch.post_convs {
            let last = j + 1 == arch.post_convs;
            let p = format!("post.{j}");
            let weight = l.tensor4(&format!("{p}.conv.weight"), Some([dim, dim, 3, 3]))?;
            let bias = l.vector(&format!("{p}.conv.bias"), dim)?;
            let bn = if last {
                None
            } else {
                Some(BatchNorm {
                    gamma: l.vector(&format!("{p}.bn.weight"), dim)?,
                    beta: l.vector(&format!("{p}.bn.bias"), dim)?,
                    mean: l.vector(&format!("{p}.bn.running_mean"), dim)?,
                    var: l.vector(&format!("{p}.bn.running_var"), dim)?,
                    eps: 1e-5,
                })
            };
            post.push(ConvBlock::new(weight, Some(bias), 1, 1, bn, !last, None)?);
        }
        let head = |w: &str, b: &str, o: usize| -> Result<Head, Error> {
            head(l.tensor4(w, Some([o, dim, 1, 1]))?, l.vector(b, o)?)
        };
        let (clf, sal) = if exported {
            (head("clf_weight", "clf_bias", 2)?, head("sal_weight", "sal_bias", 1)?)
        } else {
            (head("clf.weight", "clf.bias", 2)?, head("sal.weight", "sal.bias", 1)?)
        };
        Ok(RefNet { arch, descriptors: RefDescriptors::Pooled, blocks, post, clf, sal })
    }

    /// The unpooled map after the last block (`group * fields` channels, post-ReLU).
    pub fn unpooled(&self, input: &Dense) -> Result<Dense, Error> {
        run_blocks(&self.blocks, input)
    }

    /// The group-pooled map before normalisation (after the standard convolutions, if any).
    pub fn pooled(&self, input: &Dense) -> Result<Dense, Error> {
        self.after_pooling(group_max(&run_blocks(&self.blocks, input)?, self.arch.group))
    }

    fn after_pooling(&self, pooled: Dense) -> Result<Dense, Error> {
        if self.post.is_empty() { Ok(pooled) } else { run_blocks(&self.post, &pooled) }
    }
}

/// The expanded filter and bias of e2cnn layer `body.{conv}`, from the eval-form buffers when
/// present, else from the basis coefficients.
fn self_conv(
    l: &Loader<'_>,
    conv: usize,
    [n_in, n_out, cin, cout]: [usize; 4],
    k: usize,
    group: usize,
) -> Result<(Weight, Vec<f32>), Error> {
    let p = format!("body.{conv}");
    if l.has(&format!("{p}.filter")) && !l.has(&format!("{p}.weights")) {
        return Ok((
            l.tensor4(&format!("{p}.filter"), Some([cout, cin, k, k]))?,
            l.vector(&format!("{p}.expanded_bias"), cout)?,
        ));
    }
    let in_repr = if n_in == 0 { "irrep_0" } else { "regular" };
    let basis_key = format!("{p}._basisexpansion.block_expansion_('{in_repr}', 'regular').sampled_basis");
    let (basis, bshape) = l.raw(&basis_key, None)?;
    let i = if n_in == 0 { 1 } else { group };
    let fields_in = if n_in == 0 { 3 } else { n_in };
    if bshape.len() != 4 || bshape[1] != group || bshape[2] != i || bshape[3] != k * k {
        return Err(Error::Shape {
            path: l.path().into(),
            method: "ref".into(),
            key: basis_key,
            expected: vec![0, group, i, k * k],
            found: bshape,
        });
    }
    let dims = [bshape[0], bshape[1], bshape[2], bshape[3]];
    let (coef, _) = l.raw(&format!("{p}.weights"), Some(&[n_out * fields_in * dims[0]]))?;
    let w = expand_filter(&coef, &basis, dims, n_out, fields_in);
    let bias = l.vector(&format!("{p}.bias"), n_out)?;
    let (be, _) = l.raw(&format!("{p}.bias_expansion"), Some(&[cout, n_out]))?;
    let expanded: Vec<f32> = (0..cout).map(|c| (0..n_out).map(|f| be[c * n_out + f] * bias[f]).sum()).collect();
    Ok((Weight { dims: [cout, cin, k, k], data: w }, expanded))
}

impl ConfidenceNet for RefNet {
    fn preprocess(&self, image: &RgbImage) -> Dense {
        imagenet_input(image)
    }

    fn forward(&self, input: &Dense) -> Result<DenseOutput, Error> {
        let x = run_blocks(&self.blocks, input)?;
        let desc = l2_normalize(&self.after_pooling(group_max(&x, self.arch.group))?);
        let [reliability, repeatability] = confidences(&desc, [&self.clf, &self.sal]);
        let descriptors = match self.descriptors {
            RefDescriptors::Pooled => desc,
            RefDescriptors::Unpooled => l2_normalize(&x),
        };
        Ok(DenseOutput { descriptors, reliability, repeatability })
    }
}
