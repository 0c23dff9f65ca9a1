//! The per-pixel stages after the trunk, on [`Dense`] maps: L2 normalisation over channels,
//! C8 group max pooling, and R2D2's 1x1 confidence heads on squared descriptors. Each is one
//! parallel pass over blocks of pixels (the maps are channel-major, so a block is a run of
//! pixels in every channel plane), following PyTorch's formulas.

use rayon::prelude::*;

use crate::dense::Dense;

/// Pixels per parallel block.
const BLOCK: usize = 4096;

/// A 1x1 convolution head (`outputs x channels` weights, row-major, and a bias per output).
#[derive(Debug, Clone)]
pub struct Head {
    pub outputs: usize,
    pub channels: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// Every channel plane of `d` cut into blocks of `block` pixels: element `b` holds block `b`
/// of each channel, as disjoint mutable slices.
fn pixel_blocks_mut(d: &mut Dense, block: usize) -> Vec<Vec<&mut [f32]>> {
    let hw = d.h * d.w;
    let mut blocks: Vec<Vec<&mut [f32]>> = (0..hw.div_ceil(block)).map(|_| Vec::with_capacity(d.c)).collect();
    if hw == 0 {
        return blocks;
    }
    for plane in d.data.chunks_exact_mut(hw) {
        for (b, part) in blocks.iter_mut().zip(plane.chunks_mut(block)) {
            b.push(part);
        }
    }
    blocks
}

/// `x / max(||x||_2 over channels, 1e-12)` per pixel (`F.normalize(x, p=2, dim=1)`).
pub fn l2_normalize(x: &Dense) -> Dense {
    let hw = x.h * x.w;
    let mut y = Dense::zeros(x.c, x.h, x.w);
    pixel_blocks_mut(&mut y, BLOCK).into_par_iter().enumerate().for_each(|(b, mut out)| {
        let start = b * BLOCK;
        let len = BLOCK.min(hw - start);
        let mut sum = vec![0.0f32; len];
        for c in 0..x.c {
            for (s, v) in sum.iter_mut().zip(&x.data[c * hw + start..][..len]) {
                *s += v * v;
            }
        }
        let norm: Vec<f32> = sum.iter().map(|s| s.sqrt().max(1e-12)).collect();
        for (c, dst) in out.iter_mut().enumerate() {
            for ((o, v), n) in dst.iter_mut().zip(&x.data[c * hw + start..][..len]).zip(&norm) {
                *o = v / n;
            }
        }
    });
    y
}

/// Max over each group of `group` consecutive channels (ReF's group pooling: field `f` owns
/// channels `group * f .. group * f + group - 1`).
pub fn group_max(x: &Dense, group: usize) -> Dense {
    let hw = x.h * x.w;
    let mut y = Dense::zeros(x.c / group, x.h, x.w);
    if hw == 0 {
        return y;
    }
    y.data.par_chunks_mut(hw).enumerate().for_each(|(f, dst)| {
        dst.copy_from_slice(&x.data[f * group * hw..][..hw]);
        for r in 1..group {
            for (o, &v) in dst.iter_mut().zip(&x.data[(f * group + r) * hw..][..hw]) {
                // torch.max propagates NaN.
                if v > *o || v.is_nan() {
                    *o = v;
                }
            }
        }
    });
    y
}

/// R2D2's confidence maps from two heads applied to `x * x`: a two-output head gives
/// `softmax(z)[1]`, a one-output head `softplus(z) / (1 + softplus(z))`.
///
/// # Panics
/// When a head's channel count differs from `x`'s (a loader bug: heads are checked at load).
pub fn confidences(x: &Dense, heads: [&Head; 2]) -> [Dense; 2] {
    assert!(heads.iter().all(|h| h.channels == x.c && (h.outputs == 1 || h.outputs == 2)), "head shapes");
    let hw = x.h * x.w;
    let mut maps = [Dense::zeros(1, x.h, x.w), Dense::zeros(1, x.h, x.w)];
    if hw == 0 {
        return maps;
    }
    let [a, b] = &mut maps;
    a.data.par_chunks_mut(BLOCK).zip(b.data.par_chunks_mut(BLOCK)).enumerate().for_each(|(blk, (oa, ob))| {
        let start = blk * BLOCK;
        let len = oa.len();
        let mut logits: Vec<Vec<f32>> =
            heads.iter().flat_map(|h| h.bias.iter().map(|&b| vec![b; len]).collect::<Vec<_>>()).collect();
        for c in 0..x.c {
            let src = &x.data[c * hw + start..][..len];
            let mut k = 0;
            for h in heads {
                for o in 0..h.outputs {
                    let w = h.weight[o * h.channels + c];
                    for (l, v) in logits[k].iter_mut().zip(src) {
                        *l += w * (v * v);
                    }
                    k += 1;
                }
            }
        }
        let mut k = 0;
        for (h, out) in heads.iter().zip([oa, ob]) {
            if h.outputs == 2 {
                for ((o, z0), z1) in out.iter_mut().zip(&logits[k]).zip(&logits[k + 1]) {
                    let m = z0.max(*z1);
                    let (e0, e1) = ((z0 - m).exp(), (z1 - m).exp());
                    *o = e1 / (e0 + e1);
                }
            } else {
                for (o, z) in out.iter_mut().zip(&logits[k]) {
                    // F.softplus(beta=1, threshold=20).
                    let sp = if *z > 20.0 { *z } else { z.exp().ln_1p() };
                    *o = sp / (1.0 + sp);
                }
            }
            k += h.outputs;
        }
    });
    maps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalise_pool_and_heads_follow_the_formulas() {
        let (c, h, w) = (16, 3, 2000);
        let data: Vec<f32> = (0..c * h * w).map(|i| ((i * 7919 % 1000) as f32 / 500.0) - 1.0).collect();
        let x = Dense { c, h, w, data };
        let n = l2_normalize(&x);
        for p in [0, 4095, 4096, h * w - 1] {
            let norm: f32 = (0..c).map(|k| x.data[k * h * w + p].powi(2)).sum::<f32>().sqrt();
            for k in 0..c {
                assert!((n.data[k * h * w + p] - x.data[k * h * w + p] / norm).abs() < 1e-6);
            }
        }
        let g = group_max(&x, 8);
        assert_eq!(g.c, 2);
        assert_eq!(g.data[5], (0..8).map(|k| x.data[k * h * w + 5]).fold(f32::MIN, f32::max));
        let two = Head {
            outputs: 2,
            channels: c,
            weight: (0..2 * c).map(|i| i as f32 / 40.0).collect(),
            bias: vec![0.1, -0.3],
        };
        let one =
            Head { outputs: 1, channels: c, weight: (0..c).map(|i| -(i as f32) / 30.0).collect(), bias: vec![0.5] };
        let [r, s] = confidences(&x, [&two, &one]);
        for p in [0, 4097, h * w - 1] {
            let z = |hd: &Head, o: usize| {
                hd.bias[o] + (0..c).map(|k| hd.weight[o * c + k] * x.data[k * h * w + p].powi(2)).sum::<f32>()
            };
            let (z0, z1) = (z(&two, 0), z(&two, 1));
            let want_r = z1.exp() / (z0.exp() + z1.exp());
            let sp = z(&one, 0).exp().ln_1p();
            assert!((r.data[p] - want_r).abs() < 1e-6, "{} vs {want_r}", r.data[p]);
            assert!((s.data[p] - sp / (1.0 + sp)).abs() < 1e-6);
        }
    }
}
