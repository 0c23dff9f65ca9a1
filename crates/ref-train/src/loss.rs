//! R2D2's training losses (Revaud et al. 2019, naver/r2d2 `nets/ap_loss.py`,
//! `nets/reliability_loss.py`, `nets/repeatability_loss.py`, `nets/sampler.py`), on burn tensors
//! so that they differentiate:
//!
//! - [`reliability_loss`]: `ReliabilityLoss(NghSampler2(...), base=0.5, nq=20)`, the
//!   differentiable average precision of each query pixel's descriptor among its positives and
//!   negatives in the other image (He et al.'s quantised AP), weighted by the reliability map:
//!   `1 - AP * rel - (1 - rel) * base`;
//! - [`cosim_loss`]: `CosimLoss(N=16)`, one minus the mean cosine similarity of 16x16 patches
//!   (stride 8) of image 1's repeatability map and image 2's map warped onto image 1;
//! - [`peaky_loss`]: `PeakyLoss(N=16)`, one minus the mean gap between the local max and the
//!   local mean (17x17 windows) of each repeatability map, smoothed by a 3x3 mean first.
//!
//! The sampler ([`Sampler`]) draws the query pixels and builds every index on the host, from a
//! seeded generator: the tensors only gather, multiply and reduce. Two details follow R2D2
//! exactly: the ground-truth position in image 2 is `(flow + 0.5)` truncated toward zero, and
//! an invalid (NaN) flow makes the query invalid in the AP loss and samples the bottom-right
//! pixel (border padding of `9e9`) in the cosim loss. The flow is R2D2's `aflow` in pixel
//! coordinates, so the warp samples bilinearly at the flow itself (`grid_sample` with
//! `align_corners=True` after R2D2's `2 / (W - 1)` normalisation).

use burn::tensor::activation::relu;
use burn::tensor::module::{avg_pool2d, max_pool2d};
use burn::tensor::ops::{AvgPoolOptions, MaxPoolOptions};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

/// `NghSampler2`'s settings (R2D2's training defaults: `ngh=7, subq=-8, subd=1, pos_d=3,
/// neg_d=5, border=16, subd_neg=-8, maxpool_pos=True`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerConfig {
    /// Radius of the neighbourhood the negatives come from, pixels.
    pub ngh: i64,
    /// Query spacing: positive = regular grid with this step, negative = `(H-2b)(W-2b)/step^2`
    /// random positions (shared by the images of a batch).
    pub subq: i64,
    /// Spacing of the neighbourhood grid.
    pub subd: i64,
    /// Positives lie within this distance of the ground truth.
    pub pos_d: i64,
    /// Negatives lie at least this far (and at most `ngh`).
    pub neg_d: i64,
    /// Queries keep this far from the image border.
    pub border: i64,
    /// Distractors from the whole batch: same convention as `subq`; 0 = none.
    pub subd_neg: i64,
    /// Keep only the best positive (and average the reliability with the other image's there).
    pub maxpool_pos: bool,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        SamplerConfig { ngh: 7, subq: -8, subd: 1, pos_d: 3, neg_d: 5, border: 16, subd_neg: -8, maxpool_pos: true }
    }
}

/// The loss settings: R2D2's `MultiLoss(1, ReliabilityLoss(sampler, base=0.5, nq=20), 1,
/// CosimLoss(N=16), 1, PeakyLoss(N=16))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossConfig {
    pub sampler: SamplerConfig,
    /// AP loss quantisation bins.
    pub nq: usize,
    /// Reliability loss base.
    pub base: f64,
    /// Patch size of the cosim and peaky losses.
    pub patch: usize,
    /// Weights of the reliability, cosim and peaky terms.
    pub weights: [f64; 3],
}

impl Default for LossConfig {
    fn default() -> Self {
        LossConfig { sampler: SamplerConfig::default(), nq: 20, base: 0.5, patch: 16, weights: [1.0, 1.0, 1.0] }
    }
}

/// A network's outputs for a batch of `B` images: `descriptors` `B x C x H x W`
/// (L2-normalised), `reliability` and `repeatability` `B x 1 x H x W`.
#[derive(Debug, Clone)]
pub struct Outputs {
    pub descriptors: Tensor<4>,
    pub reliability: Tensor<4>,
    pub repeatability: Tensor<4>,
}

/// The pair's flow fields: `flows[b][y * w + x]` is R2D2's `aflow` (NaN = no correspondence).
pub type Flows<'a> = &'a [&'a [[f32; 2]]];

/// The three terms and their weighted sum.
#[derive(Debug, Clone)]
pub struct LossTerms {
    pub total: Tensor<1>,
    pub reliability: Tensor<1>,
    pub cosim: Tensor<1>,
    pub peaky: Tensor<1>,
    /// Diagnostics of the reliability term (not part of the loss).
    pub ap: ApStats,
}

/// What the reliability term saw, averaged over its valid queries (detached, 0 when there were
/// none): the descriptors' AP and the confidence (the reliability) that weighted it. The
/// term's gradient reaches the descriptors only through `confidence`, so a confidence that
/// falls to 0 while `ap` is below `base` means the descriptors have stopped learning.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ApStats {
    pub ap: f32,
    pub confidence: f32,
}

/// The full R2D2 loss of a batch of pairs: `out1` are image 1's outputs, `out2` image 2's.
pub fn r2d2_loss(
    out1: &Outputs,
    out2: &Outputs,
    flows: Flows<'_>,
    config: &LossConfig,
    rng: &mut Pcg64Mcg,
) -> LossTerms {
    let (reliability, ap) = reliability_loss_with_stats(out1, out2, flows, config, rng);
    let cosim = cosim_loss(&out1.repeatability, &out2.repeatability, flows, config.patch);
    let peaky = peaky_loss(&out1.repeatability, &out2.repeatability, config.patch);
    let [a, b, c] = config.weights;
    let total = reliability.clone().mul_scalar(a) + cosim.clone().mul_scalar(b) + peaky.clone().mul_scalar(c);
    LossTerms { total, reliability, cosim, peaky, ap }
}

fn ints(v: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

fn floats<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// `B x C x H x W` as `(B H W) x C` rows, one per pixel.
fn pixel_rows(x: &Tensor<4>) -> Tensor<2> {
    let [b, c, h, w] = x.dims();
    x.clone().permute([0, 2, 3, 1]).reshape([b * h * w, c])
}

/// The index sets of one batch, all on the host.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampled {
    /// Row (`b * H * W + y * W + x`) of each query pixel in image 1.
    pub queries: Vec<i64>,
    /// Whether the query's ground truth lies inside image 2.
    pub valid: Vec<bool>,
    /// Rows of each query's positives in image 2 (`queries.len() x positives`).
    pub positives: Vec<i64>,
    /// Rows of each query's negatives in image 2 (`queries.len() x negatives`).
    pub negatives: Vec<i64>,
    /// Rows of the distractors in image 2.
    pub distractors: Vec<i64>,
    /// 1 where a distractor counts for the query, 0 where it is too close (`queries x distractors`).
    pub distractor_keep: Vec<f32>,
    pub n_pos: usize,
    pub n_neg: usize,
}

/// `NghSampler2` on the host.
#[derive(Debug, Clone)]
pub struct Sampler {
    pub config: SamplerConfig,
    pos_offsets: Vec<(i64, i64)>,
    neg_offsets: Vec<(i64, i64)>,
}

impl Sampler {
    pub fn new(config: SamplerConfig) -> Sampler {
        let (pos_d2, neg_d2, rad2) = (config.pos_d.pow(2), config.neg_d.pow(2), config.ngh.pow(2));
        let rad = (config.ngh / config.subd) * config.ngh;
        let (mut pos, mut neg) = (Vec::new(), Vec::new());
        let mut j = -rad;
        while j <= rad {
            let mut i = -rad;
            while i <= rad {
                let d2 = i * i + j * j;
                if d2 <= pos_d2 {
                    pos.push((i, j));
                } else if neg_d2 <= d2 && d2 <= rad2 {
                    neg.push((i, j));
                }
                i += config.subd;
            }
            j += config.subd;
        }
        Sampler { config, pos_offsets: pos, neg_offsets: neg }
    }

    pub fn positive_offsets(&self) -> &[(i64, i64)] {
        &self.pos_offsets
    }

    /// `gen_grid`: positions `(b, y, x)` in a `b x h x w` batch.
    pub fn grid(&self, step: i64, b: usize, h: usize, w: usize, rng: &mut Pcg64Mcg) -> Vec<(i64, i64, i64)> {
        let border = self.config.border;
        let (h, w) = (h as i64, w as i64);
        let mut out = Vec::new();
        if step > 0 {
            for bi in 0..b as i64 {
                let mut y = border;
                while y < h - border {
                    let mut x = border;
                    while x < w - border {
                        out.push((bi, y, x));
                        x += step;
                    }
                    y += step;
                }
            }
        } else {
            let n = ((h - 2 * border) * (w - 2 * border) / (step * step)).max(0) as usize;
            let xs: Vec<i64> = (0..n).map(|_| rng.random_range(border..w - border)).collect();
            let ys: Vec<i64> = (0..n).map(|_| rng.random_range(border..h - border)).collect();
            for bi in 0..b as i64 {
                for k in 0..n {
                    out.push((bi, ys[k], xs[k]));
                }
            }
        }
        out
    }

    /// Samples queries from `grid` (or the configured grid) and builds every index.
    pub fn sample(&self, flows: Flows<'_>, h: usize, w: usize, rng: &mut Pcg64Mcg) -> Sampled {
        let b = flows.len();
        let queries = self.grid(self.config.subq, b, h, w, rng);
        let distractors =
            if self.config.subd_neg != 0 { self.grid(self.config.subd_neg, b, h, w, rng) } else { Vec::new() };
        self.build(flows, h, w, &queries, &distractors)
    }

    /// Builds the index sets for given query and distractor positions.
    pub fn build(
        &self,
        flows: Flows<'_>,
        h: usize,
        w: usize,
        queries: &[(i64, i64, i64)],
        distractors: &[(i64, i64, i64)],
    ) -> Sampled {
        let (hi, wi) = (h as i64, w as i64);
        let row = |b: i64, y: i64, x: i64| b * hi * wi + y * wi + x;
        let clamp = |x: i64, y: i64| (x.clamp(0, wi - 1), y.clamp(0, hi - 1));
        let mut s = Sampled {
            queries: Vec::with_capacity(queries.len()),
            valid: Vec::with_capacity(queries.len()),
            positives: Vec::new(),
            negatives: Vec::new(),
            distractors: distractors.iter().map(|&(b, y, x)| row(b, y, x)).collect(),
            distractor_keep: Vec::new(),
            n_pos: self.pos_offsets.len(),
            n_neg: self.neg_offsets.len(),
        };
        let neg_d2 = self.config.neg_d.pow(2);
        for &(b, y, x) in queries {
            s.queries.push(row(b, y, x));
            let f = flows[b as usize][(y * wi + x) as usize];
            // `(aflow + 0.5).long()`: truncation toward zero; NaN never lands inside.
            let (gx, gy) = if f[0].is_finite() && f[1].is_finite() {
                ((f[0] + 0.5) as i64, (f[1] + 0.5) as i64)
            } else {
                (i64::MIN / 4, i64::MIN / 4)
            };
            s.valid.push(0 <= gx && 0 <= gy && gx < wi && gy < hi);
            for &(ox, oy) in &self.pos_offsets {
                let (cx, cy) = clamp(gx.saturating_add(ox), gy.saturating_add(oy));
                s.positives.push(row(b, cy, cx));
            }
            for &(ox, oy) in &self.neg_offsets {
                let (cx, cy) = clamp(gx.saturating_add(ox), gy.saturating_add(oy));
                s.negatives.push(row(b, cy, cx));
            }
            for &(b3, y3, x3) in distractors {
                let dx = x3.saturating_sub(gx) as i128;
                let dy = y3.saturating_sub(gy) as i128;
                let mut d2 = dx * dx + dy * dy;
                if b3 != b {
                    d2 += neg_d2 as i128;
                }
                s.distractor_keep.push(if d2 < neg_d2 as i128 { 0.0 } else { 1.0 });
            }
        }
        s
    }
}

/// R2D2's fixed quantiser: each score's share of `nq` triangular bins over `[0, 1]`,
/// `Q x nq x M` (`APLoss`'s 1x1 convolution, then the min of its two halves, clamped at 0).
fn quantise(x: &Tensor<2>, nq: usize) -> Tensor<3> {
    let [q, m] = x.dims();
    let device = x.device();
    let a = (nq - 1) as f32;
    // First half: weight -a, bias nq - k; second half: weight a, bias 2 - nq + k; the first
    // and last lines are horizontal at 1.
    let mut w1: Vec<f32> = vec![-a; nq];
    let mut b1: Vec<f32> = (0..nq).map(|k| (nq - k) as f32).collect();
    let mut w2: Vec<f32> = vec![a; nq];
    let mut b2: Vec<f32> = (0..nq).map(|k| (2 + k) as f32 - nq as f32).collect();
    w1[0] = 0.0;
    b1[0] = 1.0;
    w2[nq - 1] = 0.0;
    b2[nq - 1] = 1.0;
    let line = |w: Vec<f32>, b: Vec<f32>| {
        x.clone().reshape([q, 1, m]).mul(floats(w, [1, nq, 1], &device)).add(floats(b, [1, nq, 1], &device))
    };
    relu(line(w1, b1).min_pair(line(w2, b2)))
}

/// AP from the quantised scores and the positives' share of each bin (`Q x nq x 1`).
fn ap_from_bins(quant: Tensor<3>, rec: Tensor<3>) -> Tensor<1> {
    let q = quant.dims()[0];
    let nbs = quant.sum_dim(2); // Q x nq x 1
    let prec = rec.clone().cumsum(1) / nbs.cumsum(1).add_scalar(1e-16);
    let rec = rec.clone() / rec.sum_dim(1);
    (prec * rec).sum_dim(1).reshape([q])
}

/// Per-query AP of score rows `x` (`Q x M`, in [0, 1]) whose only positive is column 0, with
/// R2D2's fixed quantiser of `nq` triangular bins.
pub fn ap_first_positive(x: Tensor<2>, nq: usize) -> Tensor<1> {
    let quant = quantise(&x, nq);
    let rec = quant.clone().narrow(2, 0, 1);
    ap_from_bins(quant, rec)
}

/// The reliability-weighted AP loss (`ReliabilityLoss`), averaged over valid queries.
pub fn reliability_loss(
    out1: &Outputs,
    out2: &Outputs,
    flows: Flows<'_>,
    config: &LossConfig,
    rng: &mut Pcg64Mcg,
) -> Tensor<1> {
    reliability_loss_with_stats(out1, out2, flows, config, rng).0
}

/// [`reliability_loss`] and what it saw.
pub fn reliability_loss_with_stats(
    out1: &Outputs,
    out2: &Outputs,
    flows: Flows<'_>,
    config: &LossConfig,
    rng: &mut Pcg64Mcg,
) -> (Tensor<1>, ApStats) {
    let [_, _, h, w] = out1.descriptors.dims();
    let sampler = Sampler::new(config.sampler.clone());
    let s = sampler.sample(flows, h, w, rng);
    reliability_loss_sampled_with_stats(out1, out2, &s, config)
}

/// [`reliability_loss`] on given samples.
pub fn reliability_loss_sampled(out1: &Outputs, out2: &Outputs, s: &Sampled, config: &LossConfig) -> Tensor<1> {
    reliability_loss_sampled_with_stats(out1, out2, s, config).0
}

/// [`reliability_loss_sampled`] and what it saw.
pub fn reliability_loss_sampled_with_stats(
    out1: &Outputs,
    out2: &Outputs,
    s: &Sampled,
    config: &LossConfig,
) -> (Tensor<1>, ApStats) {
    let device = out1.descriptors.device();
    let nquery = s.queries.len();
    let n_valid = s.valid.iter().filter(|&&v| v).count();
    if nquery == 0 || n_valid == 0 {
        return (Tensor::zeros([1], &device), ApStats::default());
    }
    let f1 = pixel_rows(&out1.descriptors).select(0, ints(s.queries.clone(), &device)); // Q x C
    let c = f1.dims()[1];
    let rows2 = pixel_rows(&out2.descriptors);
    let rel1 = out1.reliability.clone().reshape([-1]);
    let rel2 = out2.reliability.clone().reshape([-1]);
    let mut qconf = rel1.select(0, ints(s.queries.clone(), &device));
    let scores_of = |idx: &[i64], n: usize| -> Tensor<2> {
        let g = rows2.clone().select(0, ints(idx.to_vec(), &device)).reshape([nquery, n, c]);
        (g * f1.clone().reshape([nquery, 1, c])).sum_dim(2).reshape([nquery, n])
    };
    let mut pscores = scores_of(&s.positives, s.n_pos);
    if config.sampler.maxpool_pos {
        let (best, arg) = pscores.max_dim_with_indices(1);
        pscores = best;
        let arg: Vec<i64> = arg.into_data().try_into_vec_as::<i64>().unwrap_or_default();
        let sel: Vec<i64> = arg.iter().enumerate().map(|(q, &k)| s.positives[q * s.n_pos + k as usize]).collect();
        qconf = (qconf + rel2.select(0, ints(sel, &device))).div_scalar(2.0);
    }
    let mut parts = vec![pscores, scores_of(&s.negatives, s.n_neg)];
    if !s.distractors.is_empty() {
        let d = rows2.select(0, ints(s.distractors.clone(), &device)); // D x C
        let nd = s.distractors.len();
        let keep = floats(s.distractor_keep.clone(), [nquery, nd], &device);
        parts.push(f1.clone().matmul(d.transpose()) * keep);
    }
    let scores = Tensor::cat(parts, 1);
    let ap = if config.sampler.maxpool_pos {
        ap_first_positive(scores, config.nq)
    } else {
        ap_many_positives(scores, s.n_pos, config.nq)
    };
    let base = config.base as f32;
    // 1 - ap * rel - (1 - rel) * base
    let mask: Vec<f32> = s.valid.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect();
    let mask = floats(mask, [nquery], &device);
    let mean = |t: &Tensor<1>| {
        let v = (t.clone().detach() * mask.clone()).sum().div_scalar(n_valid as f32);
        v.into_data().try_into_vec_as::<f32>().ok().and_then(|v| v.first().copied()).unwrap_or(f32::NAN)
    };
    let stats = ApStats { ap: mean(&ap), confidence: mean(&qconf) };
    let pixel = ap.mul(qconf.clone()).neg().add(qconf.mul_scalar(base)).add_scalar(1.0 - base);
    ((pixel * mask).sum().div_scalar(n_valid as f32), stats)
}

/// AP with the first `n_pos` columns positive (`maxpool_pos = False`).
fn ap_many_positives(x: Tensor<2>, n_pos: usize, nq: usize) -> Tensor<1> {
    let quant = quantise(&x, nq);
    let rec = quant.clone().narrow(2, 0, n_pos).sum_dim(2);
    ap_from_bins(quant, rec)
}

/// Bilinear gather weights of `map` (`B x 1 x H x W`) at each flow target, R2D2's warp.
fn warp_indices(flows: Flows<'_>, h: usize, w: usize) -> ([Vec<i64>; 4], [Vec<f32>; 4]) {
    let n = flows.len() * h * w;
    let mut idx: [Vec<i64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut wts: [Vec<f32>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let (wf, hf) = ((w - 1) as f64, (h - 1) as f64);
    for (b, flow) in flows.iter().enumerate() {
        for f in flow.iter() {
            // NaN becomes 9e9 in the normalised grid, which border padding clamps to the last pixel.
            let (x, y) = if f[0].is_nan() || f[1].is_nan() { (wf, hf) } else { (f64::from(f[0]), f64::from(f[1])) };
            let (x, y) = (x.clamp(0.0, wf), y.clamp(0.0, hf));
            let (x0, y0) = (x.floor(), y.floor());
            let (fx, fy) = (x - x0, y - y0);
            let (x0, y0) = (x0 as usize, y0 as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let base = (b * h * w) as i64;
            let at = |yy: usize, xx: usize| base + (yy * w + xx) as i64;
            let corners = [
                (at(y0, x0), (1.0 - fx) * (1.0 - fy)),
                (at(y0, x1), fx * (1.0 - fy)),
                (at(y1, x0), (1.0 - fx) * fy),
                (at(y1, x1), fx * fy),
            ];
            for (k, (i, wt)) in corners.into_iter().enumerate() {
                idx[k].push(i);
                wts[k].push(wt as f32);
            }
        }
    }
    (idx, wts)
}

/// `map` (`B x 1 x H x W`) sampled at the flow of each pixel of image 1.
pub fn warp(map: &Tensor<4>, flows: Flows<'_>) -> Tensor<4> {
    let [b, _, h, w] = map.dims();
    let device = map.device();
    let flat = map.clone().reshape([b * h * w]);
    let (idx, wts) = warp_indices(flows, h, w);
    let mut acc: Option<Tensor<1>> = None;
    for (i, wt) in idx.into_iter().zip(wts) {
        let term = flat.clone().select(0, ints(i, &device)) * floats(wt, [b * h * w], &device);
        acc = Some(match acc {
            None => term,
            Some(a) => a + term,
        });
    }
    acc.map_or_else(|| Tensor::zeros([b, 1, h, w], &device), |a| a.reshape([b, 1, h, w]))
}

/// `nn.Unfold(n, stride=n/2)` then L2 normalisation: `(B L) x n^2` rows.
fn patches(map: &Tensor<4>, n: usize) -> Tensor<2> {
    let [b, _, h, w] = map.dims();
    let device = map.device();
    let stride = n / 2;
    let mut idx = Vec::new();
    let mut count = 0;
    for bi in 0..b {
        let mut y = 0;
        while y + n <= h {
            let mut x = 0;
            while x + n <= w {
                for dy in 0..n {
                    for dx in 0..n {
                        idx.push((bi * h * w + (y + dy) * w + x + dx) as i64);
                    }
                }
                count += 1;
                x += stride;
            }
            y += stride;
        }
    }
    let p = map.clone().reshape([b * h * w]).select(0, ints(idx, &device)).reshape([count, n * n]);
    let norm = p.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12);
    p / norm
}

/// `CosimLoss(N)`: `1 - mean cos(patches(rep1), patches(warp(rep2)))`.
pub fn cosim_loss(rep1: &Tensor<4>, rep2: &Tensor<4>, flows: Flows<'_>, n: usize) -> Tensor<1> {
    let p1 = patches(rep1, n);
    let p2 = patches(&warp(rep2, flows), n);
    (p1 * p2).sum_dim(1).mean().neg().add_scalar(1.0)
}

/// `PeakyLoss(N)` of both maps, averaged.
pub fn peaky_loss(rep1: &Tensor<4>, rep2: &Tensor<4>, n: usize) -> Tensor<1> {
    let one = |s: &Tensor<4>| {
        let s = avg_pool2d(s.clone(), AvgPoolOptions::new([3, 3]).with_stride([1, 1]).with_padding([1, 1]));
        let half = n / 2;
        let mx =
            max_pool2d(s.clone(), MaxPoolOptions::new([n + 1, n + 1]).with_stride([1, 1]).with_padding([half, half]));
        let av = avg_pool2d(s, AvgPoolOptions::new([n + 1, n + 1]).with_stride([1, 1]).with_padding([half, half]));
        (mx - av).mean().neg().add_scalar(1.0)
    };
    (one(rep1) + one(rep2)).div_scalar(2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(t: Tensor<1>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap_or_else(|e| panic!("{e:?}"))
    }

    #[test]
    fn many_positives_with_one_equals_the_first_positive_form() {
        let device = Device::flex();
        let x = floats(vec![0.9, 0.2, 0.95, 0.4, 0.3, 0.7, 0.1, 0.8], [2, 4], &device);
        let (a, b) = (values(ap_first_positive(x.clone(), 20)), values(ap_many_positives(x.clone(), 1, 20)));
        assert!(a.iter().zip(&b).all(|(u, v)| (u - v).abs() < 1e-6), "{a:?} vs {b:?}");
        // Two positives ranked first and third: AP = (1 + 2/3) / 2.
        let two = values(ap_many_positives(floats(vec![0.9, 0.5, 0.2, 0.7, 0.1], [1, 5], &device), 2, 20));
        assert!((two[0] - (1.0 + 2.0 / 3.0) / 2.0).abs() < 0.02, "{two:?}");
    }
}
