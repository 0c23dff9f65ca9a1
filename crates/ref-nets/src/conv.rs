//! Stride-1 (dilated) 2-D convolution on [`Dense`] maps, the networks' hot loop.
//!
//! burn 0.22's CPU backend lowers `conv2d` through a 3-D convolution with image-sized temporary
//! buffers, which made R2D2 1.5x slower than PyTorch (docs/benchmarks.md). Here the convolution
//! is a sum of `k * k` matrix products over a zero-padded copy of the input, one per filter tap,
//! with no im2col matrix: in the padded plane of width `Wp`, the input pixel under tap
//! `(ky, kx)` of output position `q = y * Wp + x` is `q + ky * d * Wp + kx * d`, so each tap
//! reads a contiguous, shifted window of every input channel. Output positions are computed in
//! the padded row width and the `Wp - W'` columns past the right edge are dropped. Layers with
//! few input channels (the first one: 3) gather their taps into one deeper product instead.
//!
//! Work is split into bands of whole output rows, each computed by single-threaded `gemm` calls
//! in a fixed order, so the result does not depend on the thread count. Bias, inference-mode
//! BatchNorm (as PyTorch applies it: `x * (gamma / sqrt(var + eps)) + (beta - mean * that)`)
//! and ReLU are applied to each band while it is in cache.
#![allow(unsafe_code)]

use rayon::prelude::*;

use crate::Error;
use crate::dense::Dense;

/// Output positions (in padded-row units) per band: 128 channels x 2048 floats = 1 MiB, which
/// stays in a 2 MiB L2 cache with the packed operands.
const BAND_POSITIONS: usize = 2048;

/// Layers whose `cin * k * k` is at most this gather their taps into one product.
const GATHER_MAX_DEPTH: usize = 288;

/// A stride-1 convolution with fused bias, per-channel affine (BatchNorm) and ReLU.
#[derive(Debug, Clone)]
pub struct Conv2d {
    pub cin: usize,
    pub cout: usize,
    pub kernel: usize,
    pub dilation: usize,
    pub padding: usize,
    /// PyTorch layout `[cout][cin][ky][kx]`.
    weight: Vec<f32>,
    /// Per tap `[ky * k + kx][cout][cin]`.
    taps: Vec<f32>,
    bias: Vec<f32>,
    /// `(scale, shift)` per output channel, applied after the bias.
    affine: Option<(Vec<f32>, Vec<f32>)>,
    relu: bool,
    /// The taps packed for the bf16 products, when the layer runs in bf16.
    bf16: Option<crate::conv_bf16::PackedTaps>,
}

/// The arithmetic of the networks' convolutions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// fp32 products and sums (the reference implementations' arithmetic; the default).
    #[default]
    Fp32,
    /// Weights and activations rounded to bfloat16, products summed in fp32
    /// (AVX-512 BF16 only; see [`crate::conv_bf16`]).
    Bf16,
}

impl Precision {
    /// Whether this is the default, fp32.
    pub fn is_fp32(&self) -> bool {
        *self == Precision::Fp32
    }

    /// The name on the command line (`fp32`, `bf16`).
    pub fn name(self) -> &'static str {
        match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
        }
    }

    /// Checks that this CPU can run it.
    ///
    /// # Errors
    /// bf16 on a CPU without AVX-512 BF16.
    pub fn check(self) -> Result<(), Error> {
        if self == Precision::Bf16 && !crate::conv_bf16::available() {
            return Err(Error::Layer(
                "bf16 convolutions need a CPU with AVX-512 BF16 (avx512_bf16); use fp32 here".into(),
            ));
        }
        Ok(())
    }
}

/// Inference-mode BatchNorm statistics for [`Conv2d::new`].
#[derive(Debug, Clone)]
pub struct BnParams {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
    pub mean: Vec<f32>,
    pub var: Vec<f32>,
    pub eps: f64,
}

impl Conv2d {
    /// A convolution from a PyTorch-layout weight (`cout x cin x k x k`, row-major).
    ///
    /// # Errors
    /// When a length disagrees with the shape.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        weight: Vec<f32>,
        shape: [usize; 4],
        bias: Option<Vec<f32>>,
        padding: usize,
        dilation: usize,
        bn: Option<BnParams>,
        relu: bool,
    ) -> Result<Self, Error> {
        let [cout, cin, kh, kw] = shape;
        if kh != kw || kh == 0 || weight.len() != cout * cin * kh * kw || dilation == 0 {
            return Err(Error::Layer(format!(
                "convolution weight of {} values does not fit shape {shape:?} (square kernels only)",
                weight.len()
            )));
        }
        let k = kh;
        let bias = bias.unwrap_or_else(|| vec![0.0; cout]);
        if bias.len() != cout {
            return Err(Error::Layer(format!("bias has {} values for {cout} channels", bias.len())));
        }
        let affine = match bn {
            None => None,
            Some(bn) => {
                if [&bn.gamma, &bn.beta, &bn.mean, &bn.var].iter().any(|v| v.len() != cout) {
                    return Err(Error::Layer(format!("BatchNorm statistics are not {cout} long")));
                }
                // ATen's batch_norm_cpu_transform_input: invstd = 1 / sqrt(var + eps) in the
                // input's type, alpha = invstd * weight, beta = bias - mean * alpha.
                let eps = bn.eps as f32;
                let scale: Vec<f32> = bn.var.iter().zip(&bn.gamma).map(|(v, g)| (1.0 / (v + eps).sqrt()) * g).collect();
                let shift = bn.beta.iter().zip(&bn.mean).zip(&scale).map(|((b, m), s)| b - m * s).collect();
                Some((scale, shift))
            }
        };
        let mut taps = vec![0.0; weight.len()];
        for co in 0..cout {
            for ci in 0..cin {
                for t in 0..k * k {
                    taps[(t * cout + co) * cin + ci] = weight[(co * cin + ci) * k * k + t];
                }
            }
        }
        Ok(Conv2d { cin, cout, kernel: k, dilation, padding, weight, taps, bias, affine, relu, bf16: None })
    }

    /// Runs the layer's products in `precision` from now on.
    ///
    /// # Errors
    /// bf16 on a CPU without AVX-512 BF16 ([`Precision::check`]).
    pub fn set_precision(&mut self, precision: Precision) -> Result<(), Error> {
        precision.check()?;
        self.bf16 = match precision {
            Precision::Fp32 => None,
            Precision::Bf16 => {
                Some(crate::conv_bf16::PackedTaps::new(&self.taps, self.kernel * self.kernel, self.cout, self.cin))
            }
        };
        Ok(())
    }

    /// The layer's precision.
    pub fn precision(&self) -> Precision {
        if self.bf16.is_some() { Precision::Bf16 } else { Precision::Fp32 }
    }

    /// `dilation * (kernel - 1)`: how far the kernel reaches beyond its first tap.
    pub fn span(&self) -> usize {
        self.dilation * (self.kernel - 1)
    }

    /// `relu(bn(conv(x) + bias))` with the layer's padding and dilation.
    ///
    /// # Errors
    /// When `x` has the wrong channel count or is smaller than the dilated kernel.
    pub fn forward(&self, x: &Dense) -> Result<Dense, Error> {
        let input = Padded::from_dense(x, self.padding, self.span(), Vec::new());
        Ok(self.run(&input, 0, 0, Vec::new())?.into_dense())
    }

    /// The convolution of `x`, written inside a zero border of `out_pad` pixels with
    /// `out_slack` spare values after the last plane (what the next layer reads), into
    /// `recycle`'s memory when it is large enough (fresh pages cost more than the arithmetic of
    /// the small layers). `x` is re-padded first if its border or slack do not fit this layer.
    ///
    /// # Errors
    /// When `x` has the wrong channel count or is smaller than the dilated kernel.
    pub fn run(&self, x: &Padded, out_pad: usize, out_slack: usize, recycle: Vec<f32>) -> Result<Padded, Error> {
        let (k, d, p, span) = (self.kernel, self.dilation, self.padding, self.span());
        if x.c != self.cin {
            return Err(Error::Layer(format!("convolution expects {} channels, got {}", self.cin, x.c)));
        }
        let (hp, wp) = (x.h + 2 * p, x.w + 2 * p);
        if x.h == 0 || x.w == 0 || hp <= span || wp <= span {
            return Err(Error::Layer(format!(
                "a {}x{} input is smaller than a {k}x{k} kernel with dilation {d}",
                x.h, x.w
            )));
        }
        if x.pad != p || x.data.len() < x.c * x.plane() + span {
            let x = Padded::from_dense(&x.to_dense(), p, span, Vec::new());
            return self.run(&x, out_pad, out_slack, recycle);
        }
        let (oh, ow) = (hp - span, wp - span);
        let plane = hp * wp;
        let mut y = Padded::zeroed_border(self.cout, oh, ow, out_pad, out_slack, recycle);
        let (wpo, plane_o) = (ow + 2 * out_pad, y.plane());
        let offsets: Vec<usize> = (0..k * k).map(|t| (t / k) * d * wp + (t % k) * d).collect();
        let rows_per_band = (BAND_POSITIONS / wp).clamp(1, oh);
        let bands: Vec<(usize, usize)> =
            (0..oh).step_by(rows_per_band).map(|r0| (r0, rows_per_band.min(oh - r0))).collect();
        // Each band's rows of every output plane, as disjoint mutable slices.
        let mut targets: Vec<Vec<&mut [f32]>> = bands.iter().map(|_| Vec::with_capacity(self.cout)).collect();
        for channel in y.data[..self.cout * plane_o].chunks_exact_mut(plane_o) {
            let (_, mut rest) = channel.split_at_mut(out_pad * wpo);
            for (t, &(_, rows)) in targets.iter_mut().zip(&bands) {
                let (band, tail) = rest.split_at_mut(rows * wpo);
                t.push(band);
                rest = tail;
            }
        }
        let gather = self.cin * k * k <= GATHER_MAX_DEPTH;
        let padded = &x.data;
        targets.into_par_iter().zip(&bands).for_each_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(acc, cols, packed): &mut (Vec<f32>, Vec<f32>, Vec<u32>), (mut target, &(r0, rows))| {
                let n = rows * wp;
                let q0 = r0 * wp;
                acc.resize(self.cout * n, 0.0);
                if let Some(w) = &self.bf16 {
                    crate::conv_bf16::product_taps(w, padded, self.cin, plane, q0, n, &offsets, acc, packed);
                } else if gather {
                    let depth = self.cin * k * k;
                    cols.resize(depth * n, 0.0);
                    for ci in 0..self.cin {
                        for (t, off) in offsets.iter().enumerate() {
                            let src = ci * plane + q0 + off;
                            cols[(ci * k * k + t) * n..][..n].copy_from_slice(&padded[src..src + n]);
                        }
                    }
                    product(self.cout, n, depth, acc, false, &self.weight, depth, cols, n);
                } else {
                    for (t, off) in offsets.iter().enumerate() {
                        let lhs = &self.taps[t * self.cout * self.cin..(t + 1) * self.cout * self.cin];
                        product(self.cout, n, self.cin, acc, t > 0, lhs, self.cin, &padded[q0 + off..], plane);
                    }
                }
                for (co, dst_rows) in target.iter_mut().enumerate() {
                    let b = self.bias[co];
                    let (scale, shift) = self.affine.as_ref().map_or((1.0, 0.0), |(s, t)| (s[co], t[co]));
                    for r in 0..rows {
                        let src = &acc[co * n + r * wp..][..ow];
                        let dst = &mut dst_rows[r * wpo + out_pad..][..ow];
                        for (o, &v) in dst.iter_mut().zip(src) {
                            let mut y = v + b;
                            if self.affine.is_some() {
                                y = y * scale + shift;
                            }
                            *o = if self.relu { y.max(0.0) } else { y };
                        }
                    }
                }
            },
        );
        Ok(y)
    }
}

/// A `C x H x W` map stored inside a zero border of `pad` pixels on every side, each channel a
/// `(H + 2 pad) x (W + 2 pad)` plane, followed by `slack` zeros: the layout [`Conv2d::run`]
/// reads without copying and writes for the next layer.
#[derive(Clone)]
pub struct Padded {
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub pad: usize,
    pub data: Vec<f32>,
}

impl std::fmt::Debug for Padded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Padded({}x{}x{}, pad {})", self.c, self.h, self.w, self.pad)
    }
}

impl Padded {
    /// Values per channel plane.
    pub fn plane(&self) -> usize {
        (self.h + 2 * self.pad) * (self.w + 2 * self.pad)
    }

    /// A map whose border and slack are zero and whose interior is unspecified, in `recycle`'s
    /// memory when it is large enough.
    fn zeroed_border(c: usize, h: usize, w: usize, pad: usize, slack: usize, recycle: Vec<f32>) -> Padded {
        let mut y = Padded { c, h, w, pad, data: recycle };
        let (wp, plane) = (w + 2 * pad, y.plane());
        let len = c * plane + slack;
        if y.data.len() < len {
            y.data.clear();
            y.data.resize(len, 0.0);
            return y;
        }
        y.data.truncate(len);
        y.data[c * plane..].fill(0.0);
        if pad > 0 {
            y.data[..c * plane].par_chunks_mut(plane).for_each(|p| {
                p[..pad * wp].fill(0.0);
                p[(pad + h) * wp..].fill(0.0);
                for row in p[pad * wp..(pad + h) * wp].chunks_exact_mut(wp) {
                    row[..pad].fill(0.0);
                    row[pad + w..].fill(0.0);
                }
            });
        }
        y
    }

    /// `x` inside a zero border of `pad` pixels with `slack` trailing zeros.
    pub fn from_dense(x: &Dense, pad: usize, slack: usize, recycle: Vec<f32>) -> Padded {
        Padded::from_chw(&x.data, [x.c, x.h, x.w], pad, slack, recycle)
    }

    /// A `C x H x W` row-major map (the first `C * H * W` values of `data`) inside a zero
    /// border of `pad` pixels with `slack` trailing zeros.
    ///
    /// # Panics
    /// When `data` is shorter than the shape (a caller's bug).
    pub fn from_chw(data: &[f32], [c, h, w]: [usize; 3], pad: usize, slack: usize, recycle: Vec<f32>) -> Padded {
        assert!(data.len() >= c * h * w, "from_chw: {} values for a {c}x{h}x{w} map", data.len());
        let mut y = Padded::zeroed_border(c, h, w, pad, slack, recycle);
        let (wp, plane) = (w + 2 * pad, y.plane());
        if h * w > 0 {
            y.data[..c * plane].par_chunks_mut(plane).zip(data[..c * h * w].par_chunks(h * w)).for_each(
                |(dst, src)| {
                    for (r, row) in src.chunks_exact(w).enumerate() {
                        let start = (r + pad) * wp + pad;
                        dst[start..start + w].copy_from_slice(row);
                    }
                },
            );
        }
        y
    }

    /// The interior as a [`Dense`] map (no copy when there is no border).
    pub fn into_dense(self) -> Dense {
        if self.pad == 0 {
            let mut data = self.data;
            data.truncate(self.c * self.h * self.w);
            return Dense { c: self.c, h: self.h, w: self.w, data };
        }
        self.to_dense()
    }

    /// A copy of the interior.
    pub fn to_dense(&self) -> Dense {
        let (wp, plane, pad) = (self.w + 2 * self.pad, self.plane(), self.pad);
        let mut y = Dense::zeros(self.c, self.h, self.w);
        if self.h * self.w > 0 {
            y.data.par_chunks_mut(self.h * self.w).zip(self.data.par_chunks(plane)).for_each(|(dst, src)| {
                for (r, row) in dst.chunks_exact_mut(self.w).enumerate() {
                    row.copy_from_slice(&src[(r + pad) * wp + pad..][..self.w]);
                }
            });
        }
        y
    }
}

/// `dst (m x n, row stride n) [+]= lhs (m x k, row stride lhs_rs) · rhs (k x n, row stride
/// rhs_rs)`, single-threaded.
///
/// # Panics
/// When a slice is shorter than its shape says (a bug in this module, never user input).
#[allow(clippy::too_many_arguments)]
fn product(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    accumulate: bool,
    lhs: &[f32],
    lhs_rs: usize,
    rhs: &[f32],
    rhs_rs: usize,
) {
    assert!(lhs_rs >= k && rhs_rs >= n, "product: row strides shorter than the rows");
    product_strided(m, n, k, dst, accumulate, (lhs, lhs_rs, 1), (rhs, rhs_rs, 1));
}

/// `dst (m x n, row stride n) [+]= lhs (m x k) · rhs (k x n)`, single-threaded, each operand
/// given as `(values, row stride, column stride)`.
///
/// # Panics
/// When a slice is shorter than its shape and strides say (a bug in this module, never user
/// input).
fn product_strided(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    accumulate: bool,
    (lhs, lhs_rs, lhs_cs): (&[f32], usize, usize),
    (rhs, rhs_rs, rhs_cs): (&[f32], usize, usize),
) {
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    let last = |rows: usize, rs: usize, cols: usize, cs: usize| {
        (rows - 1).checked_mul(rs).and_then(|a| (cols - 1).checked_mul(cs).and_then(|b| a.checked_add(b)))
    };
    assert!(dst.len() >= m * n, "product: dst too short");
    assert!(last(m, lhs_rs, k, lhs_cs).is_some_and(|i| i < lhs.len()), "product: lhs too short");
    assert!(last(k, rhs_rs, n, rhs_cs).is_some_and(|i| i < rhs.len()), "product: rhs too short");
    let stride = |v: usize| isize::try_from(v).unwrap_or_else(|_| panic!("product: stride overflows isize"));
    let (n_i, lhs_ri, lhs_ci, rhs_ri, rhs_ci) =
        (stride(n), stride(lhs_rs), stride(lhs_cs), stride(rhs_rs), stride(rhs_cs));
    // SAFETY: the asserts above bound every element gemm addresses: dst (r, c) at r * n + c <
    // m * n; lhs (r, j) at r * lhs_rs + j * lhs_cs <= (m - 1) * lhs_rs + (k - 1) * lhs_cs <
    // lhs.len(); rhs (j, c) likewise below rhs.len() (the products were checked for
    // overflow). `dst` is a unique borrow and cannot alias the shared `lhs`/`rhs`. With
    // `accumulate = false` gemm does not read dst; f32 is a supported type.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n_i,
            accumulate,
            lhs.as_ptr(),
            lhs_ci,
            lhs_ri,
            rhs.as_ptr(),
            rhs_ci,
            rhs_ri,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The shape of a stride-1 convolution over a batch of `N x C x H x W` row-major maps
/// (PyTorch's NCHW): what training hands [`batch_forward`] and the two gradients.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchConv {
    pub n: usize,
    pub cin: usize,
    pub cout: usize,
    pub h: usize,
    pub w: usize,
    pub kernel: usize,
    pub padding: usize,
    pub dilation: usize,
}

impl BatchConv {
    fn span(&self) -> usize {
        self.dilation * (self.kernel.max(1) - 1)
    }

    /// The output's height and width.
    pub fn out_size(&self) -> (usize, usize) {
        let span = self.span();
        ((self.h + 2 * self.padding).saturating_sub(span), (self.w + 2 * self.padding).saturating_sub(span))
    }

    /// Values of the input, the weight and the output.
    pub fn lens(&self) -> [usize; 3] {
        let (oh, ow) = self.out_size();
        let k = self.kernel;
        [self.n * self.cin * self.h * self.w, self.cout * self.cin * k * k, self.n * self.cout * oh * ow]
    }

    fn check(&self, lens: &[(&str, usize, usize)]) -> Result<(), Error> {
        let (oh, ow) = self.out_size();
        if self.kernel == 0 || self.dilation == 0 || self.cin == 0 || self.cout == 0 || oh == 0 || ow == 0 {
            return Err(Error::Layer(format!("unsupported convolution {self:?}")));
        }
        if self.padding > self.span() {
            // The input gradient is a convolution with padding `span - padding`.
            return Err(Error::Layer(format!("padding {} beyond the kernel's reach {}", self.padding, self.span())));
        }
        for &(what, got, want) in lens {
            if got != want {
                return Err(Error::Layer(format!("{what} has {got} values, {want} expected for {self:?}")));
            }
        }
        Ok(())
    }
}

/// `conv(x) + bias` over the batch, image by image, each image's bands in parallel as in
/// [`Conv2d::forward`]: `N x cout x H' x W'`.
///
/// # Errors
/// When a length disagrees with the shape or the shape is unsupported.
pub fn batch_forward(s: &BatchConv, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Result<Vec<f32>, Error> {
    let [lx, lw, ly] = s.lens();
    s.check(&[("input", x.len(), lx), ("weight", weight.len(), lw)])?;
    let conv = Conv2d::new(
        weight.to_vec(),
        [s.cout, s.cin, s.kernel, s.kernel],
        bias.map(<[f32]>::to_vec),
        s.padding,
        s.dilation,
        None,
        false,
    )?;
    batch_run(&conv, x, [s.n, s.cin, s.h, s.w], ly)
}

fn batch_run(conv: &Conv2d, x: &[f32], [n, c, h, w]: [usize; 4], out_len: usize) -> Result<Vec<f32>, Error> {
    let mut out = Vec::with_capacity(out_len);
    let (mut spare_in, mut spare_out) = (Vec::new(), Vec::new());
    for image in x.chunks_exact(c * h * w).take(n) {
        let input = Padded::from_chw(image, [c, h, w], conv.padding, conv.span(), spare_in);
        let y = conv.run(&input, 0, 0, spare_out)?;
        out.extend_from_slice(&y.data[..y.c * y.h * y.w]);
        (spare_in, spare_out) = (input.data, y.data);
    }
    Ok(out)
}

/// The gradient of [`batch_forward`] with respect to its input, given the output's gradient
/// `dy` (`N x cout x H' x W'`): the convolution of `dy` with the transposed, flipped filter
/// and padding `dilation * (kernel - 1) - padding`.
///
/// # Errors
/// When a length disagrees with the shape or the shape is unsupported.
pub fn batch_input_gradient(s: &BatchConv, dy: &[f32], weight: &[f32]) -> Result<Vec<f32>, Error> {
    let [lx, lw, ly] = s.lens();
    s.check(&[("output gradient", dy.len(), ly), ("weight", weight.len(), lw)])?;
    let kk = s.kernel * s.kernel;
    let mut flipped = vec![0.0; weight.len()];
    for co in 0..s.cout {
        for ci in 0..s.cin {
            for t in 0..kk {
                flipped[(ci * s.cout + co) * kk + (kk - 1 - t)] = weight[(co * s.cin + ci) * kk + t];
            }
        }
    }
    let conv =
        Conv2d::new(flipped, [s.cin, s.cout, s.kernel, s.kernel], None, s.span() - s.padding, s.dilation, None, false)?;
    let (oh, ow) = s.out_size();
    batch_run(&conv, dy, [s.n, s.cout, oh, ow], lx)
}

/// The gradients of [`batch_forward`] with respect to its weight (`cout x cin x k x k`) and
/// its bias (`cout`), given its input `x` and the output's gradient `dy`.
///
/// Per image and tap, one product `dy (cout x Q) · window (Q x cin)` over the `Q` output
/// positions in padded-row units (the columns past the right edge carry zero gradient), where
/// `window` is the tap's shifted view of the zero-padded input; the `N * k * k` products run in
/// parallel and are summed in image order, so the result does not depend on the thread count.
///
/// # Errors
/// When a length disagrees with the shape or the shape is unsupported.
pub fn batch_weight_gradient(s: &BatchConv, x: &[f32], dy: &[f32]) -> Result<(Vec<f32>, Vec<f32>), Error> {
    let [lx, lw, ly] = s.lens();
    s.check(&[("input", x.len(), lx), ("output gradient", dy.len(), ly)])?;
    let (k, d, p, span) = (s.kernel, s.dilation, s.padding, s.span());
    let kk = k * k;
    let (oh, ow) = s.out_size();
    let (hp, wp) = (s.h + 2 * p, s.w + 2 * p);
    let (plane, q) = (hp * wp, oh * wp);
    let (chw, ohw) = (s.cin * s.h * s.w, s.cout * oh * ow);
    let padded: Vec<Vec<f32>> = x
        .par_chunks_exact(chw)
        .map(|image| Padded::from_chw(image, [s.cin, s.h, s.w], p, span, Vec::new()).data)
        .collect();
    let grads: Vec<Vec<f32>> = dy
        .par_chunks_exact(ohw)
        .map(|g| {
            let mut wide = vec![0.0; s.cout * q];
            for (dst, src) in wide.chunks_exact_mut(wp).zip(g.chunks_exact(ow)) {
                dst[..ow].copy_from_slice(src);
            }
            wide
        })
        .collect();
    let parts: Vec<Vec<f32>> = (0..s.n * kk)
        .into_par_iter()
        .map(|job| {
            let (image, t) = (job / kk, job % kk);
            let off = (t / k) * d * wp + (t % k) * d;
            let mut part = vec![0.0; s.cout * s.cin];
            let window = &padded[image][off..];
            product_strided(s.cout, s.cin, q, &mut part, false, (&grads[image], q, 1), (window, 1, plane));
            part
        })
        .collect();
    let mut dw = vec![0.0; lw];
    for (job, part) in parts.iter().enumerate() {
        let t = job % kk;
        for (i, v) in part.iter().enumerate() {
            dw[i * kk + t] += v;
        }
    }
    let mut db = vec![0.0f64; s.cout];
    for g in dy.chunks_exact(ohw) {
        for (co, plane) in g.chunks_exact(oh * ow).enumerate() {
            db[co] += plane.iter().map(|&v| f64::from(v)).sum::<f64>();
        }
    }
    Ok((dw, db.into_iter().map(|v| v as f32).collect()))
}

/// `MaxPool2d(k)`: stride `k`, floor division of the size.
pub fn max_pool(x: &Dense, k: usize) -> Dense {
    let (h, w) = (x.h / k, x.w / k);
    let mut y = Dense::zeros(x.c, h, w);
    y.data.par_chunks_mut((h * w).max(1)).enumerate().for_each(|(c, dst)| {
        let src = x.channel(c);
        for i in 0..h {
            for j in 0..w {
                let mut m = f32::NEG_INFINITY;
                for a in 0..k {
                    for b in 0..k {
                        let v = src[(i * k + a) * x.w + j * k + b];
                        // NaN propagates as in PyTorch.
                        if v > m || v.is_nan() {
                            m = v;
                        }
                    }
                }
                dst[i * w + j] = m;
            }
        }
    });
    y
}

/// `AvgPool2d(kernel, stride)` without padding.
pub fn avg_pool(x: &Dense, kernel: usize, stride: usize) -> Dense {
    let out = |n: usize| if n < kernel { 0 } else { (n - kernel) / stride + 1 };
    let (h, w) = (out(x.h), out(x.w));
    let mut y = Dense::zeros(x.c, h, w);
    let inv = 1.0 / (kernel * kernel) as f32;
    y.data.par_chunks_mut((h * w).max(1)).enumerate().for_each(|(c, dst)| {
        let src = x.channel(c);
        for i in 0..h {
            for j in 0..w {
                let mut s = 0.0f32;
                for a in 0..kernel {
                    for b in 0..kernel {
                        s += src[(i * stride + a) * x.w + j * stride + b];
                    }
                }
                dst[i * w + j] = s * inv;
            }
        }
    });
    y
}

#[cfg(test)]
mod tests {
    use ref_testkit::values::pseudo;

    use super::*;

    /// The definition, summed in PyTorch's index order.
    fn reference(x: &Dense, w: &[f32], cout: usize, k: usize, p: usize, d: usize, bias: &[f32]) -> Dense {
        let span = d * (k - 1);
        let (oh, ow) = (x.h + 2 * p - span, x.w + 2 * p - span);
        let mut y = Dense::zeros(cout, oh, ow);
        for co in 0..cout {
            for i in 0..oh {
                for j in 0..ow {
                    let mut s = bias[co] as f64;
                    for ci in 0..x.c {
                        for a in 0..k {
                            for b in 0..k {
                                let (yy, xx) = ((i + a * d) as isize - p as isize, (j + b * d) as isize - p as isize);
                                if yy >= 0 && xx >= 0 && (yy as usize) < x.h && (xx as usize) < x.w {
                                    s += (w[((co * x.c + ci) * k + a) * k + b] * x.at(ci, yy as usize, xx as usize))
                                        as f64;
                                }
                            }
                        }
                    }
                    y.data[(co * oh + i) * ow + j] = s as f32;
                }
            }
        }
        y
    }

    /// `(cin, cout, k, padding, dilation)`: gathered and per-tap paths, R2D2's 2x2 layers,
    /// dilations, no padding, and bands that do not divide the height.
    const SHAPES: [(usize, usize, usize, usize, usize); 5] =
        [(3, 8, 3, 1, 1), (40, 16, 3, 2, 2), (24, 12, 2, 4, 8), (33, 5, 3, 0, 1), (70, 9, 1, 0, 1)];

    /// Input, weight, bias and the fp32 layer of test case `case`.
    fn layer_case(case: usize) -> (Dense, Vec<f32>, Vec<f32>, Conv2d) {
        let (cin, cout, k, p, d) = SHAPES[case];
        let (h, w) = (37, 61 + case);
        let x = Dense { c: cin, h, w, data: pseudo(cin * h * w, case as u32) };
        let weight = pseudo(cout * cin * k * k, 100 + case as u32);
        let bias = pseudo(cout, 200 + case as u32);
        let conv = Conv2d::new(weight.clone(), [cout, cin, k, k], Some(bias.clone()), p, d, None, false)
            .unwrap_or_else(|e| panic!("{e}"));
        (x, weight, bias, conv)
    }

    #[test]
    fn matches_the_definition_for_every_layer_shape() {
        for (case, &(_, cout, k, p, d)) in SHAPES.iter().enumerate() {
            let (x, weight, bias, conv) = layer_case(case);
            let got = conv.forward(&x).unwrap_or_else(|e| panic!("{e}"));
            let want = reference(&x, &weight, cout, k, p, d, &bias);
            assert_eq!((got.c, got.h, got.w), (want.c, want.h, want.w), "case {case}");
            let err = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(err < 1e-4, "case {case}: max error {err}");
        }
    }

    /// bf16 convolutions on every layer shape of the fp32 test: within the bf16 rounding of the
    /// inputs of the exact result (relative to the sum of the terms' magnitudes), clearly not
    /// the fp32 result bit for bit (so the bf16 path really ran), and independent of the
    /// thread count.
    #[test]
    fn bf16_is_within_its_rounding_of_the_definition_on_any_thread_count() {
        if !crate::conv_bf16::available() {
            println!("skipped: this CPU has no AVX-512 BF16");
            assert!(Precision::Bf16.check().is_err(), "bf16 must be refused where it cannot run");
            return;
        }
        for (case, &(_, cout, k, p, d)) in SHAPES.iter().enumerate() {
            let (x, weight, bias, fp32) = layer_case(case);
            let mut bf16 = fp32.clone();
            bf16.set_precision(Precision::Bf16).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(bf16.precision(), Precision::Bf16);
            let run = |conv: &Conv2d, threads: usize| {
                let pool =
                    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
                pool.install(|| conv.forward(&x).unwrap_or_else(|e| panic!("{e}")))
            };
            let got = run(&bf16, 1);
            assert_eq!(got.data, run(&bf16, 3).data, "case {case}: bf16 depends on the thread count");
            let want = reference(&x, &weight, cout, k, p, d, &bias);
            let abs_w: Vec<f32> = weight.iter().map(|v| v.abs()).collect();
            let abs_x = Dense { data: x.data.iter().map(|v| v.abs()).collect(), ..x.clone() };
            let magnitude = reference(&abs_x, &abs_w, cout, k, p, d, &vec![0.0; cout]);
            let mut worst = 0.0f32;
            for ((g, r), m) in got.data.iter().zip(&want.data).zip(&magnitude.data) {
                // Each term's two factors are rounded by at most 2^-9 relative each.
                let bound = m * (2.0 / 512.0 + 1.0 / (512.0 * 512.0)) + 1e-5;
                assert!((g - r).abs() <= bound, "case {case}: {g} vs {r} (bound {bound})");
                worst = worst.max((g - r).abs() / m.max(1e-6));
            }
            assert_ne!(got.data, run(&fp32, 1).data, "case {case}: bf16 gave fp32's values");
            println!("case {case}: bf16 error at most {worst:.2e} of the terms' magnitude");
        }
        let mut back =
            Conv2d::new(pseudo(2 * 3 * 9, 1), [2, 3, 3, 3], None, 1, 1, None, false).unwrap_or_else(|e| panic!("{e}"));
        back.set_precision(Precision::Bf16).unwrap_or_else(|e| panic!("{e}"));
        back.set_precision(Precision::Fp32).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.precision(), Precision::Fp32);
    }

    #[test]
    fn batch_norm_and_relu_follow_pytorch() {
        let x = Dense { c: 2, h: 5, w: 6, data: pseudo(60, 9) };
        let weight = pseudo(3 * 2 * 9, 10);
        let bias = vec![0.1, -0.2, 0.3];
        let bn = BnParams {
            gamma: vec![1.5, 0.5, -1.0],
            beta: vec![0.0, 0.25, 1.0],
            mean: vec![0.2, -0.1, 0.0],
            var: vec![2.0, 0.5, 1.0],
            eps: 1e-5,
        };
        let conv = Conv2d::new(weight.clone(), [3, 2, 3, 3], Some(bias.clone()), 1, 1, Some(bn.clone()), true)
            .unwrap_or_else(|e| panic!("{e}"));
        let got = conv.forward(&x).unwrap_or_else(|e| panic!("{e}"));
        let raw = reference(&x, &weight, 3, 3, 1, 1, &bias);
        for c in 0..3 {
            for (g, r) in got.channel(c).iter().zip(raw.channel(c)) {
                let want = ((r - bn.mean[c]) / (bn.var[c] + 1e-5).sqrt() * bn.gamma[c] + bn.beta[c]).max(0.0);
                assert!((g - want).abs() < 1e-5, "channel {c}: {g} vs {want}");
            }
        }
    }

    #[test]
    fn same_result_on_any_thread_count() {
        let x = Dense { c: 64, h: 50, w: 90, data: pseudo(64 * 50 * 90, 3) };
        let conv = Conv2d::new(pseudo(32 * 64 * 9, 4), [32, 64, 3, 3], None, 2, 2, None, true)
            .unwrap_or_else(|e| panic!("{e}"));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
            pool.install(|| conv.forward(&x).unwrap_or_else(|e| panic!("{e}")))
        };
        let one = run(1);
        assert_eq!(one.data, run(3).data);
    }

    #[test]
    fn chained_runs_in_recycled_memory_equal_separate_layers() {
        let x = Dense { c: 5, h: 23, w: 41, data: pseudo(5 * 23 * 41, 11) };
        let a = Conv2d::new(pseudo(40 * 5 * 9, 12), [40, 5, 3, 3], None, 1, 1, None, true)
            .unwrap_or_else(|e| panic!("{e}"));
        let b = Conv2d::new(pseudo(7 * 40 * 4, 13), [7, 40, 2, 2], Some(pseudo(7, 14)), 2, 4, None, false)
            .unwrap_or_else(|e| panic!("{e}"));
        let want = b.forward(&a.forward(&x).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"));
        // Garbage in the recycled buffers must not leak into borders or slack.
        let input = Padded::from_dense(&x, 1, a.span(), vec![f32::NAN; 100_000]);
        let mid = a.run(&input, b.padding, b.span(), vec![7.0; 200_000]).unwrap_or_else(|e| panic!("{e}"));
        let got = b.run(&mid, 0, 0, input.data).unwrap_or_else(|e| panic!("{e}")).into_dense();
        assert_eq!(got, want);
        // A map with the wrong border is re-padded, not misread.
        let wrong = Padded::from_dense(&x, 0, 0, Vec::new());
        assert_eq!(
            a.run(&wrong, 0, 0, Vec::new()).unwrap_or_else(|e| panic!("{e}")).into_dense().data,
            a.forward(&x).unwrap_or_else(|e| panic!("{e}")).data
        );
    }

    /// The definitions of both gradients of a batch convolution, in f64.
    fn reference_gradients(s: &BatchConv, x: &[f32], w: &[f32], dy: &[f32]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (k, p, d) = (s.kernel, s.padding as isize, s.dilation);
        let (oh, ow) = s.out_size();
        let (mut dx, mut dw, mut db) = (vec![0.0; x.len()], vec![0.0; w.len()], vec![0.0; s.cout]);
        for i in 0..s.n {
            for co in 0..s.cout {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let g = f64::from(dy[((i * s.cout + co) * oh + oy) * ow + ox]);
                        db[co] += g;
                        for ci in 0..s.cin {
                            for a in 0..k {
                                for b in 0..k {
                                    let yy = (oy + a * d) as isize - p;
                                    let xx = (ox + b * d) as isize - p;
                                    if yy < 0 || xx < 0 || yy as usize >= s.h || xx as usize >= s.w {
                                        continue;
                                    }
                                    let xi = ((i * s.cin + ci) * s.h + yy as usize) * s.w + xx as usize;
                                    let wi = ((co * s.cin + ci) * k + a) * k + b;
                                    dx[xi] += f64::from(w[wi]) * g;
                                    dw[wi] += f64::from(x[xi]) * g;
                                }
                            }
                        }
                    }
                }
            }
        }
        (dx, dw, db)
    }

    #[test]
    fn batch_gradients_match_their_definitions() {
        let worst = |got: &[f32], want: &[f64]| {
            let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            got.iter().zip(want).map(|(a, b)| (f64::from(*a) - b).abs() / scale).fold(0.0, f64::max)
        };
        // (cin, cout, k, padding, dilation): the training layers' forms (3x3 "same" with
        // dilation 1, 2, 4; the first layer's 3 channels; 1x1 heads) and a padding below the
        // kernel's reach (the input gradient then pads less than the forward).
        for (case, &(cin, cout, k, p, d)) in
            [(3, 8, 3, 1, 1), (12, 16, 3, 2, 2), (9, 5, 3, 4, 4), (20, 2, 1, 0, 1), (6, 7, 3, 1, 2)].iter().enumerate()
        {
            let s = BatchConv { n: 3, cin, cout, h: 11 + case, w: 17, kernel: k, padding: p, dilation: d };
            let [lx, lw, ly] = s.lens();
            let x = pseudo(lx, 300 + case as u32);
            let w = pseudo(lw, 400 + case as u32);
            let bias = pseudo(cout, 450 + case as u32);
            let dy = pseudo(ly, 500 + case as u32);
            let (dx_want, dw_want, db_want) = reference_gradients(&s, &x, &w, &dy);
            let dx = batch_input_gradient(&s, &dy, &w).unwrap_or_else(|e| panic!("{e}"));
            let (dw, db) = batch_weight_gradient(&s, &x, &dy).unwrap_or_else(|e| panic!("{e}"));
            for (what, err) in
                [("input", worst(&dx, &dx_want)), ("weight", worst(&dw, &dw_want)), ("bias", worst(&db, &db_want))]
            {
                assert!(err < 1e-5, "case {case}: {what} gradient off by {err} (relative to its largest value)");
            }
            // The forward over the batch is the single-image forward, image by image.
            let y = batch_forward(&s, &x, &w, Some(&bias)).unwrap_or_else(|e| panic!("{e}"));
            let conv = Conv2d::new(w.clone(), [cout, cin, k, k], Some(bias.clone()), p, d, None, false)
                .unwrap_or_else(|e| panic!("{e}"));
            let one = |i: usize| Dense { c: cin, h: s.h, w: s.w, data: x[i * lx / 3..(i + 1) * lx / 3].to_vec() };
            let want: Vec<f32> =
                (0..3).flat_map(|i| conv.forward(&one(i)).unwrap_or_else(|e| panic!("{e}")).data).collect();
            assert_eq!(y, want, "case {case}");
        }
        // A negative control: a gradient of the wrong tap order is caught.
        let s = BatchConv { n: 1, cin: 2, cout: 2, h: 6, w: 7, kernel: 3, padding: 1, dilation: 1 };
        let [lx, lw, ly] = s.lens();
        let (x, w, dy) = (pseudo(lx, 1), pseudo(lw, 2), pseudo(ly, 3));
        let (_, dw_want, _) = reference_gradients(&s, &x, &w, &dy);
        let (mut dw, _) = batch_weight_gradient(&s, &x, &dy).unwrap_or_else(|e| panic!("{e}"));
        dw.swap(0, 8);
        assert!(worst(&dw, &dw_want) > 1e-3);
    }

    #[test]
    fn batch_gradients_do_not_depend_on_the_thread_count() {
        let s = BatchConv { n: 4, cin: 16, cout: 24, h: 30, w: 41, kernel: 3, padding: 2, dilation: 2 };
        let [lx, lw, ly] = s.lens();
        let (x, w, dy) = (pseudo(lx, 7), pseudo(lw, 8), pseudo(ly, 9));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
            pool.install(|| {
                (
                    batch_input_gradient(&s, &dy, &w).unwrap_or_else(|e| panic!("{e}")),
                    batch_weight_gradient(&s, &x, &dy).unwrap_or_else(|e| panic!("{e}")),
                )
            })
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn batch_shapes_are_checked() {
        let s = BatchConv { n: 2, cin: 3, cout: 4, h: 8, w: 8, kernel: 3, padding: 1, dilation: 1 };
        let [lx, lw, ly] = s.lens();
        assert!(batch_forward(&s, &vec![0.0; lx - 1], &vec![0.0; lw], None).is_err());
        assert!(batch_input_gradient(&s, &vec![0.0; ly], &vec![0.0; lw + 1]).is_err());
        assert!(batch_weight_gradient(&s, &vec![0.0; lx], &vec![0.0; ly + 2]).is_err());
        let wide = BatchConv { padding: 3, ..s };
        assert!(batch_input_gradient(&wide, &vec![0.0; wide.lens()[2]], &vec![0.0; lw]).is_err());
    }

    #[test]
    fn pools_follow_pytorch() {
        let x = Dense { c: 1, h: 5, w: 5, data: (0..25).map(|v| v as f32).collect() };
        assert_eq!(max_pool(&x, 2).data, vec![6.0, 8.0, 16.0, 18.0]);
        let a = avg_pool(&x, 2, 1);
        assert_eq!((a.h, a.w), (4, 4));
        assert_eq!(a.data[0], 3.0);
        assert_eq!(a.data[15], 21.0);
    }

    #[test]
    fn refuses_mismatched_input() {
        let conv =
            Conv2d::new(vec![0.0; 2 * 3 * 9], [2, 3, 3, 3], None, 0, 4, None, false).unwrap_or_else(|e| panic!("{e}"));
        assert!(conv.forward(&Dense::zeros(2, 20, 20)).is_err());
        assert!(conv.forward(&Dense::zeros(3, 8, 20)).is_err());
        assert!(Conv2d::new(vec![0.0; 5], [2, 3, 3, 3], None, 0, 1, None, false).is_err());
    }
}
