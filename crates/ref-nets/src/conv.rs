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
        Ok(Conv2d { cin, cout, kernel: k, dilation, padding, weight, taps, bias, affine, relu })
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
            || (Vec::new(), Vec::new()),
            |(acc, cols): &mut (Vec<f32>, Vec<f32>), (mut target, &(r0, rows))| {
                let n = rows * wp;
                let q0 = r0 * wp;
                acc.resize(self.cout * n, 0.0);
                if gather {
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
        let mut y = Padded::zeroed_border(x.c, x.h, x.w, pad, slack, recycle);
        let (wp, plane) = (x.w + 2 * pad, y.plane());
        if x.h * x.w > 0 {
            y.data[..x.c * plane].par_chunks_mut(plane).zip(x.data.par_chunks(x.h * x.w)).for_each(|(dst, src)| {
                for (r, row) in src.chunks_exact(x.w).enumerate() {
                    let start = (r + pad) * wp + pad;
                    dst[start..start + x.w].copy_from_slice(row);
                }
            });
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
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    assert!(dst.len() >= m * n, "product: dst too short");
    assert!(lhs_rs >= k && lhs.len() >= (m - 1) * lhs_rs + k, "product: lhs too short");
    assert!(rhs_rs >= n && rhs.len() >= (k - 1) * rhs_rs + n, "product: rhs too short");
    let stride = |v: usize| isize::try_from(v).unwrap_or_else(|_| panic!("product: stride overflows isize"));
    let (n_i, lhs_i, rhs_i) = (stride(n), stride(lhs_rs), stride(rhs_rs));
    // SAFETY: the asserts above bound every element gemm addresses: dst (r, c) at r * n + c <
    // m * n; lhs (r, j) at r * lhs_rs + j <= (m - 1) * lhs_rs + k - 1; rhs (j, c) at j * rhs_rs +
    // c <= (k - 1) * rhs_rs + n - 1. `dst` is a unique borrow and cannot alias the shared
    // `lhs`/`rhs`. With `accumulate = false` gemm does not read dst; f32 is a supported type.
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
            1,
            lhs_i,
            rhs.as_ptr(),
            1,
            rhs_i,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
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

    fn pseudo(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2654435761).wrapping_add(1);
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn matches_the_definition_for_every_layer_shape() {
        // (cin, cout, k, padding, dilation): gathered and per-tap paths, R2D2's 2x2 layers,
        // dilations, no padding, and bands that do not divide the height.
        for (case, &(cin, cout, k, p, d)) in
            [(3, 8, 3, 1, 1), (40, 16, 3, 2, 2), (24, 12, 2, 4, 8), (33, 5, 3, 0, 1), (70, 9, 1, 0, 1)]
                .iter()
                .enumerate()
        {
            let (h, w) = (37, 61 + case);
            let x = Dense { c: cin, h, w, data: pseudo(cin * h * w, case as u32) };
            let weight = pseudo(cout * cin * k * k, 100 + case as u32);
            let bias = pseudo(cout, 200 + case as u32);
            let conv = Conv2d::new(weight.clone(), [cout, cin, k, k], Some(bias.clone()), p, d, None, false)
                .unwrap_or_else(|e| panic!("{e}"));
            let got = conv.forward(&x).unwrap_or_else(|e| panic!("{e}"));
            let want = reference(&x, &weight, cout, k, p, d, &bias);
            assert_eq!((got.c, got.h, got.w), (want.c, want.h, want.w), "case {case}");
            let err = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(err < 1e-4, "case {case}: max error {err}");
        }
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
