//! RoRD / D2-Net (Dusmanu et al. 2019; Parihar et al. 2021): VGG16 up to conv4_3 with the
//! test-time changes (pool3 as a 2x2 average with stride 1, conv4 dilated by 2), caffe
//! preprocessing, hard detection (channel-wise and 3x3 spatial maxima passing the edge test),
//! one Newton step of sub-pixel refinement and bilinearly sampled descriptors, as RoRD's
//! `lib/model_test.py` and `lib/pyramid.py` compute them.

use ref_features::{Features, Keypoint, RgbImage};
use ref_weights::Checkpoint;

use crate::Error;
use crate::dense::Dense;
use crate::layers::{ConvBlock, Pool, run_blocks};
use crate::load::Loader;
use crate::resize::bilinear;

/// Caffe means (B, G, R).
pub const CAFFE_MEAN_BGR: [f64; 3] = [103.939, 116.779, 123.68];

/// Settings of D2-Net's extraction; the defaults are RoRD's evaluation settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct D2NetConfig {
    /// Pyramid scales (`[1]` single-scale, D2-Net's multi-scale is `[0.5, 1, 2]`).
    pub scales: Vec<f64>,
    /// Edge test: `tr^2 / det <= (t + 1)^2 / t`.
    pub edge_threshold: f32,
    /// Images whose longer side exceeds this are downscaled first (D2-Net `--max_edge`).
    pub max_edge: usize,
    /// Images whose sides sum to more than this are downscaled first (`--max_sum_edges`).
    pub max_sum_edges: usize,
    /// Keep the best-scoring keypoints (`None`: all).
    pub top_k: Option<usize>,
}

impl Default for D2NetConfig {
    fn default() -> Self {
        D2NetConfig { scales: vec![1.0], edge_threshold: 5.0, max_edge: 1600, max_sum_edges: 2800, top_k: None }
    }
}

/// The network.
#[derive(Debug)]
pub struct D2Net {
    blocks: Vec<ConvBlock>,
}

/// `(state-dict index, in, out, dilation, pool after)`.
const VGG: [(usize, usize, usize, usize, Option<Pool>); 10] = [
    (0, 3, 64, 1, None),
    (2, 64, 64, 1, Some(Pool::Max(2))),
    (5, 64, 128, 1, None),
    (7, 128, 128, 1, Some(Pool::Max(2))),
    (10, 128, 256, 1, None),
    (12, 256, 256, 1, None),
    (14, 256, 256, 1, Some(Pool::Avg { kernel: 2, stride: 1 })),
    (17, 256, 512, 2, None),
    (19, 512, 512, 2, None),
    (21, 512, 512, 2, None),
];

/// Caffe preprocessing: RGB to BGR, mean subtraction in float64, then float32. No scaling.
pub fn caffe_input(image: &RgbImage) -> Dense {
    let (h, w) = (image.height as usize, image.width as usize);
    let mut d = Dense::zeros(3, h, w);
    for (i, p) in image.data.chunks_exact(3).enumerate() {
        for (c, mean) in CAFFE_MEAN_BGR.iter().enumerate() {
            d.data[c * h * w + i] = (p[2 - c] as f64 - mean) as f32;
        }
    }
    d
}

impl D2Net {
    /// Runs the convolutions in `precision` (the 1x1 heads stay fp32).
    ///
    /// # Errors
    /// bf16 on a CPU without AVX-512 BF16.
    pub fn set_precision(&mut self, precision: crate::conv::Precision) -> Result<(), Error> {
        crate::layers::set_precision(&mut self.blocks, precision)?;
        Ok(())
    }

    /// Loads a RoRD / D2-Net checkpoint (`{'model': state_dict}`, keys
    /// `dense_feature_extraction.model.N.*`; also accepts the bare `model.N.*` keys).
    pub fn from_checkpoint(ck: &Checkpoint) -> Result<Self, Error> {
        let l = Loader::new(ck, "rord");
        let prefix = if l.has("dense_feature_extraction.model.0.weight") {
            "dense_feature_extraction.model"
        } else if l.has("model.0.weight") {
            "model"
        } else {
            return Err(l.wrong("no `dense_feature_extraction.model.0.weight` tensor (VGG16 conv1_1)"));
        };
        let mut blocks = Vec::new();
        for (idx, cin, cout, d, pool) in VGG {
            let weight = l.tensor4(&format!("{prefix}.{idx}.weight"), Some([cout, cin, 3, 3]))?;
            let bias = Some(l.vector(&format!("{prefix}.{idx}.bias"), cout)?);
            blocks.push(ConvBlock::new(weight, bias, d, d, None, true, pool)?);
        }
        Ok(D2Net { blocks })
    }

    /// Dense features (`512 x H' x W'`, after the final ReLU) of a preprocessed input.
    pub fn dense(&self, input: &Dense) -> Result<Dense, Error> {
        run_blocks(&self.blocks, input)
    }
}

/// One hard detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    pub c: usize,
    pub i: usize,
    pub j: usize,
}

/// Second derivatives at (i, j) of channel `ch` with zero padding: (dii, dij, djj).
fn hessian(ch: &[f32], h: usize, w: usize, i: usize, j: usize) -> (f32, f32, f32) {
    let at = |y: isize, x: isize| -> f32 {
        if y < 0 || x < 0 || y >= h as isize || x >= w as isize { 0.0 } else { ch[y as usize * w + x as usize] }
    };
    let (y, x) = (i as isize, j as isize);
    let c = at(y, x);
    let dii = at(y - 1, x) - 2.0 * c + at(y + 1, x);
    let djj = at(y, x - 1) - 2.0 * c + at(y, x + 1);
    let dij = 0.25 * (at(y - 1, x - 1) - at(y - 1, x + 1) - at(y + 1, x - 1) + at(y + 1, x + 1));
    (dii, dij, djj)
}

/// `HardDetectionModule`: channel-wise maxima (ties all count) that are 3x3 spatial maxima of
/// their channel and pass the edge test, in lexicographic (c, i, j) order. `banned` (same size
/// as `dense`) removes positions found at a previous scale.
pub fn hard_detections(dense: &Dense, edge_threshold: f32, banned: Option<&[bool]>) -> Vec<Detection> {
    let (cn, h, w) = (dense.c, dense.h, dense.w);
    let hw = h * w;
    let mut depth_max = vec![f32::NEG_INFINITY; hw];
    for c in 0..cn {
        for (m, &v) in depth_max.iter_mut().zip(dense.channel(c)) {
            *m = m.max(v);
        }
    }
    let limit = (edge_threshold + 1.0).powi(2) / edge_threshold;
    let mut out = Vec::new();
    for c in 0..cn {
        let ch = dense.channel(c);
        for i in 0..h {
            for j in 0..w {
                let v = ch[i * w + j];
                if v != depth_max[i * w + j] || banned.is_some_and(|b| b[c * hw + i * w + j]) {
                    continue;
                }
                let mut local = true;
                'n: for y in i.saturating_sub(1)..(i + 2).min(h) {
                    for x in j.saturating_sub(1)..(j + 2).min(w) {
                        if ch[y * w + x] > v {
                            local = false;
                            break 'n;
                        }
                    }
                }
                if !local {
                    continue;
                }
                let (dii, dij, djj) = hessian(ch, h, w, i, j);
                let det = dii * djj - dij * dij;
                let tr = dii + djj;
                if tr * tr / det <= limit && det > 0.0 {
                    out.push(Detection { c, i, j });
                }
            }
        }
    }
    out
}

/// `HandcraftedLocalizationModule` at one detection: the Newton step `-H^-1 grad`.
pub fn refinement(dense: &Dense, d: Detection) -> (f32, f32) {
    let (h, w) = (dense.h, dense.w);
    let ch = dense.channel(d.c);
    let at = |y: isize, x: isize| -> f32 {
        if y < 0 || x < 0 || y >= h as isize || x >= w as isize { 0.0 } else { ch[y as usize * w + x as usize] }
    };
    let (y, x) = (d.i as isize, d.j as isize);
    let (dii, dij, djj) = hessian(ch, h, w, d.i, d.j);
    let det = dii * djj - dij * dij;
    let (inv00, inv01, inv11) = (djj / det, -dij / det, dii / det);
    let di = 0.5 * (at(y + 1, x) - at(y - 1, x));
    let dj = 0.5 * (at(y, x + 1) - at(y, x - 1));
    (-(inv00 * di + inv01 * dj), -(inv01 * di + inv11 * dj))
}

/// Bilinear descriptor at fractional feature-map position (i, j), or `None` when a corner is
/// outside the map (`interpolate_dense_features`).
pub fn sample_descriptor(dense: &Dense, i: f32, j: f32) -> Option<Vec<f32>> {
    let (it, jl, ib, jr) = (i.floor(), j.floor(), i.ceil(), j.ceil());
    if it < 0.0 || jl < 0.0 || ib >= dense.h as f32 || jr >= dense.w as f32 {
        return None;
    }
    let (di, dj) = (i - it, j - jl);
    let (wtl, wtr, wbl, wbr) = ((1.0 - di) * (1.0 - dj), (1.0 - di) * dj, di * (1.0 - dj), di * dj);
    let (it, jl, ib, jr) = (it as usize, jl as usize, ib as usize, jr as usize);
    Some(
        (0..dense.c)
            .map(|c| {
                wtl * dense.at(c, it, jl)
                    + wtr * dense.at(c, it, jr)
                    + wbl * dense.at(c, ib, jl)
                    + wbr * dense.at(c, ib, jr)
            })
            .collect(),
    )
}

fn normalize(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
    v.iter_mut().for_each(|x| *x /= n);
}

/// Nearest-neighbour resize of a per-channel mask (`F.interpolate(mode='nearest')`).
fn resize_mask(mask: &[bool], c: usize, h: usize, w: usize, oh: usize, ow: usize) -> Vec<bool> {
    let (sy, sx) = (h as f32 / oh as f32, w as f32 / ow as f32);
    let mut out = Vec::with_capacity(c * oh * ow);
    for ch in 0..c {
        for y in 0..oh {
            let yy = ((y as f32 * sy).floor() as usize).min(h - 1);
            for x in 0..ow {
                let xx = ((x as f32 * sx).floor() as usize).min(w - 1);
                out.push(mask[(ch * h + yy) * w + xx]);
            }
        }
    }
    out
}

impl D2Net {
    /// `process_multiscale` for a preprocessed input: keypoints `[x, y, 1/scale]` in the
    /// input's pixel-index coordinates, scores and descriptors, in detection order.
    pub fn process_multiscale(&self, input: &Dense, cfg: &D2NetConfig) -> Result<Features, Error> {
        let (h_init, w_init) = (input.h, input.w);
        let mut f = Features::empty([w_init as u32, h_init as u32], 512);
        let mut previous: Option<Dense> = None;
        let mut banned: Option<(Vec<bool>, usize, usize)> = None;
        for (idx, &scale) in cfg.scales.iter().enumerate() {
            let (lh, lw) = ((h_init as f64 * scale).floor() as usize, (w_init as f64 * scale).floor() as usize);
            if lh < 8 || lw < 8 {
                continue;
            }
            let level = bilinear(input, lh, lw, true);
            let mut dense = self.dense(&level)?;
            f.dim = dense.c;
            if let Some(prev) = &previous {
                let up = bilinear(prev, dense.h, dense.w, true);
                dense.data.iter_mut().zip(&up.data).for_each(|(a, b)| *a += b);
            }
            let (c, h, w) = (dense.c, dense.h, dense.w);
            let ban = banned.as_ref().map(|(m, bh, bw)| resize_mask(m, c, *bh, *bw, h, w));
            let detections = hard_detections(&dense, cfg.edge_threshold, ban.as_deref());
            // Positions within 3x3 of a detection are banned at the next scales.
            let mut next_ban = ban.unwrap_or_else(|| vec![false; c * h * w]);
            for d in &detections {
                for y in d.i.saturating_sub(1)..(d.i + 2).min(h) {
                    for x in d.j.saturating_sub(1)..(d.j + 2).min(w) {
                        next_ban[(d.c * h + y) * w + x] = true;
                    }
                }
            }
            for d in detections {
                let (si, sj) = refinement(&dense, d);
                if !(si.abs() < 0.5 && sj.abs() < 0.5) {
                    continue;
                }
                let (fi, fj) = (d.i as f32 + si, d.j as f32 + sj);
                let Some(mut desc) = sample_descriptor(&dense, fi, fj) else { continue };
                normalize(&mut desc);
                let (mut y, mut x) = (fi, fj);
                for _ in 0..2 {
                    y = y * 2.0 + 0.5;
                    x = x * 2.0 + 0.5;
                }
                y *= (h_init as f64 / lh as f64) as f32;
                x *= (w_init as f64 / lw as f64) as f32;
                f.keypoints.push(Keypoint { x, y, scale: (1.0 / scale) as f32 });
                f.scores.push(dense.at(d.c, d.i, d.j) / (idx + 1) as f32);
                f.descriptors.extend_from_slice(&desc);
            }
            banned = Some((next_ban, h, w));
            previous = Some(dense);
        }
        Ok(f)
    }

    /// D2-Net's `extract_features`: downscale large images, caffe preprocessing,
    /// `process_multiscale`, keypoints in the original image's pixel coordinates, top-k.
    pub fn extract(&self, image: &RgbImage, cfg: &D2NetConfig) -> Result<Features, Error> {
        let (h, w) = (image.height as usize, image.width as usize);
        if h < 16 || w < 16 {
            return Err(Error::Image {
                width: image.width,
                height: image.height,
                reason: "too small for D2-Net (under 16 px)".into(),
            });
        }
        let mut input = caffe_input(image);
        let mut factor = 1.0f64;
        if h.max(w) > cfg.max_edge {
            factor = factor.min(cfg.max_edge as f64 / h.max(w) as f64);
        }
        if h + w > cfg.max_sum_edges {
            factor = factor.min(cfg.max_sum_edges as f64 / (h + w) as f64);
        }
        if factor < 1.0 {
            input = bilinear(&input, (h as f64 * factor) as usize, (w as f64 * factor) as usize, false);
        }
        let (fi, fj) = ((h as f64 / input.h as f64) as f32, (w as f64 / input.w as f64) as f32);
        let mut f = self.process_multiscale(&input, cfg)?;
        for k in &mut f.keypoints {
            k.x *= fj;
            k.y *= fi;
        }
        f.image_size = [image.width, image.height];
        Ok(f.top_k(cfg.top_k))
    }
}
