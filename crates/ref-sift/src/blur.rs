//! Image operations of the pyramid, as OpenCV's imgproc does them on `CV_32F` images:
//! separable `GaussianBlur` with `BORDER_REFLECT_101`, 2x `resize(INTER_LINEAR)` and the
//! `INTER_NEAREST` halving between octaves.
//!
//! Every output row is computed independently from the input, in a fixed order of operations,
//! so the rayon split over rows never changes a bit of the result.

use crate::math::cv_round_f64;
use rayon::prelude::*;

/// Rows per rayon task: enough work per task that scheduling is negligible.
const ROWS_PER_TASK: usize = 16;

/// A single-channel `f32` image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Plane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Plane {
    pub fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.width..(y + 1) * self.width]
    }

    #[inline]
    pub fn at(&self, y: usize, x: usize) -> f32 {
        self.data[y * self.width + x]
    }
}

/// OpenCV's `borderInterpolate(p, len, BORDER_REFLECT_101)`: `gfedcb|abcdefgh|gfedcba`,
/// repeated for offsets beyond one image length.
pub(crate) fn reflect101(mut p: isize, len: usize) -> usize {
    let n = len as isize;
    if len == 1 {
        return 0;
    }
    while p < 0 || p >= n {
        p = if p < 0 { -p } else { 2 * n - 2 - p };
    }
    p as usize
}

/// OpenCV's automatic kernel size for float images: `cvRound(sigma * 4 * 2 + 1) | 1`.
pub(crate) fn kernel_size(sigma: f64) -> usize {
    (cv_round_f64(sigma * 4.0 * 2.0 + 1.0) | 1).max(1) as usize
}

/// The centre and right half of OpenCV's `getGaussianKernel(kernel_size(sigma), sigma, CV_32F)`:
/// `k[t]` weighs the samples at offsets `+t` and `-t`. Computed in double like OpenCV's
/// `getGaussianKernelBitExact` (same sums in the same order) and rounded to float.
pub(crate) fn gaussian_half_kernel(sigma: f64) -> Vec<f32> {
    let n = kernel_size(sigma);
    let r = n / 2;
    let scale2x = -0.125 / (sigma * sigma);
    // OpenCV's loop runs x = 1 - n, 3 - n, ..., -2 (twice the offset), outermost tap first.
    let values: Vec<f64> = (1..=r).rev().map(|t| ((2 * t * 2 * t) as f64 * scale2x).exp()).collect();
    let sum = values.iter().sum::<f64>() * 2.0 + 1.0;
    let mul = 1.0 / sum;
    let mut half = vec![mul as f32];
    half.extend(values.iter().rev().map(|v| (v * mul) as f32));
    half
}

/// `GaussianBlur(src, dst, Size(), sigma, sigma)` (BORDER_REFLECT_101) with the symmetric
/// kernel folded, `k0 x0 + sum_t k_t (x_-t + x_t)`. Each output row is the vertical pass over
/// the source rows it needs followed by the horizontal pass of that one row, so no intermediate
/// image is written (OpenCV's FilterEngine runs the horizontal pass first; in exact arithmetic
/// the order does not matter, in floating point it changes the last bits).
pub(crate) fn gaussian_blur(src: &Plane, sigma: f64) -> Plane {
    let half = gaussian_half_kernel(sigma);
    let r = half.len() - 1;
    let (w, h) = (src.width, src.height);
    if w == 0 || h == 0 {
        return src.clone();
    }
    let mut data = vec![0.0f32; w * h];
    data.par_chunks_mut(w * ROWS_PER_TASK).enumerate().for_each_init(
        || (vec![0usize; 2 * r + 1], vec![0.0f32; w + 2 * r]),
        |(offsets, pad), (task, chunk)| {
            for (k, out) in chunk.chunks_mut(w).enumerate() {
                let y = (task * ROWS_PER_TASK + k) as isize;
                // offsets[0] is row y, offsets[2t - 1] and offsets[2t] rows y - t and y + t.
                offsets[0] = y as usize * w;
                for t in 1..=r {
                    offsets[2 * t - 1] = reflect101(y - t as isize, h) * w;
                    offsets[2 * t] = reflect101(y + t as isize, h) * w;
                }
                convolve_column(&src.data, offsets, &half, &mut pad[r..r + w]);
                for t in 1..=r {
                    pad[r - t] = pad[r + reflect101(-(t as isize), w)];
                    pad[r + w - 1 + t] = pad[r + reflect101((w - 1 + t) as isize, w)];
                }
                convolve_row(pad, &half, out);
            }
        },
    );
    Plane { width: w, height: h, data }
}

/// Output columns per register block of the convolution loops.
const BLOCK: usize = 32;

/// One row of the horizontal pass: `pad` is the row with `r` border samples on each side.
/// Each output is `k0 x0 + k1 (x-1 + x1) + k2 (x-2 + x2) + ...`, summed in that order, with
/// `BLOCK` outputs accumulated in registers at a time.
fn convolve_row(pad: &[f32], half: &[f32], out: &mut [f32]) {
    let (w, r) = (out.len(), half.len() - 1);
    let mut x = 0;
    while x + BLOCK <= w {
        let mut acc = [0.0f32; BLOCK];
        let centre = &pad[x + r..x + r + BLOCK];
        for (o, &v) in acc.iter_mut().zip(centre) {
            *o = half[0] * v;
        }
        for (t, &kt) in half.iter().enumerate().skip(1) {
            let (a, b) = (&pad[x + r - t..x + r - t + BLOCK], &pad[x + r + t..x + r + t + BLOCK]);
            for ((o, &u), &v) in acc.iter_mut().zip(a).zip(b) {
                *o += kt * (u + v);
            }
        }
        out[x..x + BLOCK].copy_from_slice(&acc);
        x += BLOCK;
    }
    for (x, o) in out.iter_mut().enumerate().skip(x) {
        let mut acc = half[0] * pad[x + r];
        for (t, &kt) in half.iter().enumerate().skip(1) {
            acc += kt * (pad[x + r - t] + pad[x + r + t]);
        }
        *o = acc;
    }
}

/// One row of the vertical pass: `offsets` holds the start of row y, then of rows y - t and
/// y + t for t = 1..=r (reflected); same sum order as [`convolve_row`].
fn convolve_column(src: &[f32], offsets: &[usize], half: &[f32], out: &mut [f32]) {
    let w = out.len();
    let mut x = 0;
    while x + BLOCK <= w {
        let mut acc = [0.0f32; BLOCK];
        let centre = &src[offsets[0] + x..offsets[0] + x + BLOCK];
        for (o, &v) in acc.iter_mut().zip(centre) {
            *o = half[0] * v;
        }
        for (t, &kt) in half.iter().enumerate().skip(1) {
            let (oa, ob) = (offsets[2 * t - 1] + x, offsets[2 * t] + x);
            let (a, b) = (&src[oa..oa + BLOCK], &src[ob..ob + BLOCK]);
            for ((o, &u), &v) in acc.iter_mut().zip(a).zip(b) {
                *o += kt * (u + v);
            }
        }
        out[x..x + BLOCK].copy_from_slice(&acc);
        x += BLOCK;
    }
    for (x, o) in out.iter_mut().enumerate().skip(x) {
        let mut acc = half[0] * src[offsets[0] + x];
        for (t, &kt) in half.iter().enumerate().skip(1) {
            acc += kt * (src[offsets[2 * t - 1] + x] + src[offsets[2 * t] + x]);
        }
        *o = acc;
    }
}

/// `resize(src, 2w x 2h, INTER_LINEAR)` of an 8-bit image into float: destination pixel `x`
/// samples source position `x / 2 - 0.25` (weights 1/4 and 3/4), clamped at the borders as
/// OpenCV clamps them. All products and sums are exact in `f32`.
pub(crate) fn upsample2x_linear(src: &[u8], w: usize, h: usize) -> Plane {
    let (w2, h2) = (2 * w, 2 * h);
    // Horizontal pass, one source row at a time.
    let mut rows = vec![0.0f32; w2 * h];
    rows.par_chunks_mut(w2).zip(src.par_chunks(w)).for_each(|(out, s)| {
        for i in 0..w {
            let (a, b) = (s[i.saturating_sub(1)] as f32, s[i] as f32);
            out[2 * i] = if i == 0 { b } else { a * 0.25 + b * 0.75 };
            let c = s[(i + 1).min(w - 1)] as f32;
            out[2 * i + 1] = if i + 1 == w { b } else { b * 0.75 + c * 0.25 };
        }
    });
    let mut data = vec![0.0f32; w2 * h2];
    data.par_chunks_mut(w2).enumerate().for_each(|(y, out)| {
        let i = y / 2;
        let row = |k: usize| &rows[k * w2..(k + 1) * w2];
        if y % 2 == 0 && i > 0 {
            for ((o, &a), &b) in out.iter_mut().zip(row(i - 1)).zip(row(i)) {
                *o = a * 0.25 + b * 0.75;
            }
        } else if y % 2 == 1 && i + 1 < h {
            for ((o, &a), &b) in out.iter_mut().zip(row(i)).zip(row(i + 1)) {
                *o = a * 0.75 + b * 0.25;
            }
        } else {
            out.copy_from_slice(row(i));
        }
    });
    Plane { width: w2, height: h2, data }
}

/// An 8-bit image as float, unscaled (OpenCV's `SIFT_FIXPT_SCALE` is 1 for float pyramids).
pub(crate) fn to_float(src: &[u8], w: usize, h: usize) -> Plane {
    Plane { width: w, height: h, data: src.iter().map(|&v| v as f32).collect() }
}

/// `resize(src, Size(w / 2, h / 2), INTER_NEAREST)`: every second pixel of every second row.
pub(crate) fn downsample2x_nearest(src: &Plane) -> Plane {
    let (w, h) = (src.width / 2, src.height / 2);
    let mut data = vec![0.0f32; w * h];
    if w > 0 {
        data.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
            let s = src.row(2 * y);
            for (x, o) in out.iter_mut().enumerate() {
                *o = s[2 * x];
            }
        });
    }
    Plane { width: w, height: h, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Plane {
        Plane { width: w, height: h, data: (0..w * h).map(|i| f(i % w, i / w)).collect() }
    }

    #[test]
    fn reflect101_matches_opencv_border_interpolate() {
        // gfedcb|abcdefgh|gfedcba
        let got: Vec<usize> = (-7..15).map(|p| reflect101(p, 8)).collect();
        assert_eq!(got, vec![7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 6, 5, 4, 3, 2, 1, 0]);
        // Offsets beyond one length bounce again; a length-1 axis is constant.
        assert_eq!(reflect101(-5, 3), 1);
        assert_eq!(reflect101(7, 3), 1);
        assert_eq!(reflect101(-4, 1), 0);
    }

    #[test]
    fn kernel_sizes_follow_opencv_rule_for_sift_sigmas() {
        // sqrt(1.6^2 - 1) for the upsampled base, then the incremental sigmas of 3 layers.
        let k = 2f64.powf(1.0 / 3.0);
        let mut sizes = vec![kernel_size((1.6f32 * 1.6 - 1.0).sqrt() as f64)];
        for i in 1..6 {
            let prev = k.powi(i - 1) * 1.6;
            sizes.push(kernel_size(((prev * k).powi(2) - prev * prev).sqrt()));
        }
        assert_eq!(sizes, vec![11, 11, 13, 17, 21, 27]);
        for sigma in [0.3, 1.2263, 3.09] {
            let half = gaussian_half_kernel(sigma);
            let sum: f32 = half[0] + 2.0 * half[1..].iter().sum::<f32>();
            assert!((sum - 1.0).abs() < 1e-6, "{sum}");
            assert!(half.windows(2).all(|p| p[0] >= p[1]));
        }
    }

    #[test]
    fn blur_equals_direct_2d_convolution_with_reflect101() {
        let src = plane(13, 9, |x, y| ((x * 7 + y * 13) % 17) as f32 * 3.0 + (x * y) as f32);
        let sigma = 1.3;
        let got = gaussian_blur(&src, sigma);
        let half = gaussian_half_kernel(sigma);
        let r = half.len() as isize - 1;
        for y in 0..9 {
            for x in 0..13 {
                let mut want = 0.0f64;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let v = src.at(reflect101(y as isize + dy, 9), reflect101(x as isize + dx, 13)) as f64;
                        want += v * half[dy.unsigned_abs()] as f64 * half[dx.unsigned_abs()] as f64;
                    }
                }
                assert!((got.at(y, x) as f64 - want).abs() < 1e-3, "({x}, {y}): {} vs {want}", got.at(y, x));
            }
        }
        // Kernels wider than the image still reflect (OpenCV loops the reflection).
        let tiny = plane(3, 2, |x, y| (x + 10 * y) as f32);
        let b = gaussian_blur(&tiny, 3.0);
        assert!(b.data.iter().all(|v| v.is_finite() && (0.0..=12.0).contains(v)));
        let flat = gaussian_blur(&plane(40, 30, |_, _| 7.0), 2.0);
        assert!(flat.data.iter().all(|v| (v - 7.0).abs() < 1e-4));
    }

    #[test]
    fn upsample_matches_opencv_linear_resize() {
        // cv2.resize(np.float32([[0, 4, 8], [16, 20, 24]]), (6, 4), interpolation=INTER_LINEAR)
        let up = upsample2x_linear(&[0, 4, 8, 16, 20, 24], 3, 2);
        let want = [
            [0.0, 1.0, 3.0, 5.0, 7.0, 8.0],
            [4.0, 5.0, 7.0, 9.0, 11.0, 12.0],
            [12.0, 13.0, 15.0, 17.0, 19.0, 20.0],
            [16.0, 17.0, 19.0, 21.0, 23.0, 24.0],
        ];
        assert_eq!((up.width, up.height), (6, 4));
        for (y, row) in want.iter().enumerate() {
            assert_eq!(up.row(y), row, "row {y}");
        }
        let one = upsample2x_linear(&[9], 1, 1);
        assert_eq!(one.data, vec![9.0; 4]);
    }

    #[test]
    fn downsample_takes_even_pixels() {
        let src = plane(5, 5, |x, y| (10 * y + x) as f32);
        let d = downsample2x_nearest(&src);
        assert_eq!((d.width, d.height), (2, 2));
        assert_eq!(d.data, vec![0.0, 2.0, 20.0, 22.0]);
    }
}
