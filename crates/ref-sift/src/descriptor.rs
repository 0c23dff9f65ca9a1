//! The descriptor (OpenCV's `calcSIFTDescriptor`): gradients in a rotated square window of
//! 4x4 cells, each `SIFT_DESCR_SCL_FCTR` (3) keypoint scales wide, weighted by a Gaussian of
//! half the window width, spread by trilinear interpolation over the cells and 8 orientation
//! bins; then normalised, clamped at 0.2 and normalised again.
//!
//! OpenCV then scales by 512 and rounds to 0..=255 (`SIFT_INT_DESCR_FCTR`), even for its float
//! output; here the vector stays a float unit vector (that quantisation changes a descriptor by
//! about 2e-5 in cosine).

use crate::blur::Plane;
use crate::math;

/// Cells per side (`SIFT_DESCR_WIDTH`).
pub(crate) const WIDTH: usize = 4;
/// Orientation bins per cell (`SIFT_DESCR_HIST_BINS`).
pub(crate) const BINS: usize = 8;
/// Descriptor length.
pub(crate) const DIM: usize = WIDTH * WIDTH * BINS;
/// Cell width in keypoint scales (`SIFT_DESCR_SCL_FCTR`).
const SCL_FCTR: f32 = 3.0;
/// Clamp of the normalised entries (`SIFT_DESCR_MAG_THR`).
const MAG_THR: f32 = 0.2;

/// Reusable sample buffers (one per rayon task).
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    x: Vec<f32>,
    y: Vec<f32>,
    w: Vec<f32>,
    rbin: Vec<f32>,
    cbin: Vec<f32>,
    ori: Vec<f32>,
    mag: Vec<f32>,
}

/// Writes the unit descriptor of the keypoint at `pt` (octave pixels) with orientation `ori`
/// (degrees, OpenCV's `360 - KeyPoint::angle`) and scale `scl` (octave pixels, half the
/// OpenCV size) into `out`.
pub(crate) fn describe(img: &Plane, pt: (f32, f32), ori: f32, scl: f32, out: &mut [f32; DIM], s: &mut Scratch) {
    let (d, n) = (WIDTH as i32, BINS as i32);
    let (ptx, pty) = (math::cv_round(pt.0), math::cv_round(pt.1));
    let mut cos_t = (ori * (std::f64::consts::PI / 180.0) as f32).cos();
    let mut sin_t = (ori * (std::f64::consts::PI / 180.0) as f32).sin();
    let bins_per_rad = n as f32 / 360.0;
    let exp_scale = -1.0 / (d as f32 * d as f32 * 0.5);
    let hist_width = SCL_FCTR * scl;
    let mut radius = math::cv_round(hist_width * std::f32::consts::SQRT_2 * (d + 1) as f32 * 0.5);
    // OpenCV clips the radius to the image diagonal.
    let diag = ((img.width as f64).powi(2) + (img.height as f64).powi(2)).sqrt() as i32;
    radius = radius.min(diag);
    cos_t /= hist_width;
    sin_t /= hist_width;
    let (rows, cols) = (img.height as i32, img.width as i32);
    if rows < 3 || cols < 3 {
        // No interior pixel has a gradient (keypoints never come from such octaves).
        out.fill((1.0 / DIM as f32).sqrt());
        return;
    }

    // Sample buffers sized for the whole square, written by index (as OpenCV's are).
    let cap = ((2 * radius + 1) * (2 * radius + 1)) as usize;
    for v in [&mut s.x, &mut s.y, &mut s.w, &mut s.rbin, &mut s.cbin, &mut s.ori, &mut s.mag] {
        if v.len() < cap {
            v.resize(cap, 0.0);
        }
    }
    let Scratch { x: xs, y: ys, w: ws, rbin: rbins, cbin: cbins, ori: oris, mag: mags } = s;
    let half_d = (d / 2) as f32;
    let mut k = 0;
    for i in -radius..=radius {
        let r = pty + i;
        if !(r > 0 && r < rows - 1) {
            continue;
        }
        let ru = r as usize;
        let (above, row, below) = (img.row(ru - 1), img.row(ru), img.row(ru + 1));
        // The samples of this row inside the rotated window form one run of j; search only a
        // slightly wider range of it (the exact test below decides).
        let (j0, j1) = window_columns(i, cos_t, sin_t, half_d, d as f32, radius);
        for j in j0..=j1 {
            // Rotated histogram coordinates; the -0.5 centres cell k on k + 0.5.
            let c_rot = j as f32 * cos_t - i as f32 * sin_t;
            let r_rot = j as f32 * sin_t + i as f32 * cos_t;
            let rbin = r_rot + half_d - 0.5;
            let cbin = c_rot + half_d - 0.5;
            let c = ptx + j;
            let inside =
                (rbin > -1.0) & (rbin < d as f32) & (cbin > -1.0) & (cbin < d as f32) & (c > 0) & (c < cols - 1);
            // Written unconditionally and kept only when inside (no unpredictable branch); the
            // clamped column keeps the discarded reads in bounds.
            let cu = c.clamp(1, cols - 2) as usize;
            xs[k] = row[cu + 1] - row[cu - 1];
            ys[k] = above[cu] - below[cu];
            rbins[k] = rbin;
            cbins[k] = cbin;
            ws[k] = (c_rot * c_rot + r_rot * r_rot) * exp_scale;
            k += inside as usize;
        }
    }
    let len = k;
    let (xs, ys, ws, oris, mags) = (&xs[..len], &ys[..len], &mut ws[..len], &mut oris[..len], &mut mags[..len]);
    math::atan2_deg_slice(ys, xs, oris);
    math::magnitude_slice(xs, ys, mags);
    math::exp_slice(ws);

    // (d + 2) x (d + 2) cells of n + 2 bins: a margin cell on each side, two wrap bins.
    const HD: usize = WIDTH + 2;
    const HN: usize = BINS + 2;
    let mut hist = [0.0f32; HD * HD * HN];
    // Blocks of samples: first the cell, bin and eight trilinear weights of each (straight-line
    // arithmetic that vectorises, as OpenCV's SIMD path computes them), then the scattered adds
    // in sample order.
    const B: usize = 64;
    let mut start = 0;
    while start < len {
        let nb = (len - start).min(B);
        let mut idx = [0i32; B];
        let mut wt = [[0.0f32; B]; 8];
        let block = start..start + nb;
        let (rb, cb, ob) = (&rbins[block.clone()], &cbins[block.clone()], &oris[block.clone()]);
        let (mg, wg) = (&mags[block.clone()], &ws[block]);
        #[allow(clippy::needless_range_loop)] // index loops over equal-length slices vectorise
        for l in 0..nb {
            let (mut rbin, mut cbin) = (rb[l], cb[l]);
            let mut obin = (ob[l] - ori) * bins_per_rad;
            let mag = mg[l] * wg[l];
            let (r0, c0, mut o0) = (rbin.floor() as i32, cbin.floor() as i32, obin.floor() as i32);
            rbin -= r0 as f32;
            cbin -= c0 as f32;
            obin -= o0 as f32;
            o0 = if o0 < 0 { o0 + n } else { o0 };
            o0 = if o0 >= n { o0 - n } else { o0 };
            // Trilinear interpolation.
            let v_r1 = mag * rbin;
            let v_r0 = mag - v_r1;
            let v_rc11 = v_r1 * cbin;
            let v_rc10 = v_r1 - v_rc11;
            let v_rc01 = v_r0 * cbin;
            let v_rc00 = v_r0 - v_rc01;
            let v_rco111 = v_rc11 * obin;
            let v_rco110 = v_rc11 - v_rco111;
            let v_rco101 = v_rc10 * obin;
            let v_rco100 = v_rc10 - v_rco101;
            let v_rco011 = v_rc01 * obin;
            let v_rco010 = v_rc01 - v_rco011;
            let v_rco001 = v_rc00 * obin;
            let v_rco000 = v_rc00 - v_rco001;
            idx[l] = ((r0 + 1) * HD as i32 + c0 + 1) * HN as i32 + o0;
            wt[0][l] = v_rco000;
            wt[1][l] = v_rco001;
            wt[2][l] = v_rco010;
            wt[3][l] = v_rco011;
            wt[4][l] = v_rco100;
            wt[5][l] = v_rco101;
            wt[6][l] = v_rco110;
            wt[7][l] = v_rco111;
        }
        for (l, &i) in idx[..nb].iter().enumerate() {
            let i = i as usize;
            hist[i] += wt[0][l];
            hist[i + 1] += wt[1][l];
            hist[i + HN] += wt[2][l];
            hist[i + HN + 1] += wt[3][l];
            hist[i + HD * HN] += wt[4][l];
            hist[i + HD * HN + 1] += wt[5][l];
            hist[i + (HD + 1) * HN] += wt[6][l];
            hist[i + (HD + 1) * HN + 1] += wt[7][l];
        }
        start += nb;
    }

    // Fold the circular bins and copy the inner cells.
    for i in 0..WIDTH {
        for j in 0..WIDTH {
            let idx = ((i + 1) * HD + (j + 1)) * HN;
            hist[idx] += hist[idx + BINS];
            hist[idx + 1] += hist[idx + BINS + 1];
            out[(i * WIDTH + j) * BINS..][..BINS].copy_from_slice(&hist[idx..idx + BINS]);
        }
    }
    let nrm2: f32 = out.iter().map(|v| v * v).sum();
    let thr = nrm2.sqrt() * MAG_THR;
    let mut nrm2 = 0.0f32;
    for v in out.iter_mut() {
        *v = v.min(thr);
        nrm2 += *v * *v;
    }
    let norm = nrm2.sqrt();
    if norm > f32::EPSILON {
        let inv = 1.0 / norm;
        out.iter_mut().for_each(|v| *v *= inv);
    } else {
        // No gradient at all (OpenCV would return zeros): a uniform unit vector instead, so that
        // every descriptor has unit norm.
        out.fill((1.0 / DIM as f32).sqrt());
    }
}

/// A range of column offsets `j` in `-radius..=radius` that contains every `j` of row offset `i`
/// whose rotated bins `rbin = j sin + i cos + h - 0.5` and `cbin = j cos - i sin + h - 0.5`
/// lie in (-1, d), widened by one column for rounding.
fn window_columns(i: i32, cos_t: f32, sin_t: f32, half_d: f32, d: f32, radius: i32) -> (i32, i32) {
    let (mut lo, mut hi) = (-radius as f64, radius as f64);
    let (i, h) = (i as f64, half_d as f64 - 0.5);
    for (a, b) in [(sin_t as f64, i * cos_t as f64 + h), (cos_t as f64, -i * sin_t as f64 + h)] {
        // -1 < a j + b < d
        if a.abs() < 1e-6 {
            continue;
        }
        let (p, q) = ((-1.0 - b) / a, (d as f64 - b) / a);
        lo = lo.max(p.min(q).floor() - 1.0);
        hi = hi.min(p.max(q).ceil() + 1.0);
    }
    if lo > hi { (1, 0) } else { (lo as i32, hi as i32) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: usize, h: usize, f: impl Fn(f32, f32) -> f32) -> Plane {
        Plane { width: w, height: h, data: (0..w * h).map(|i| f((i % w) as f32, (i / w) as f32)).collect() }
    }

    fn descriptor(img: &Plane, pt: (f32, f32), ori: f32, scl: f32) -> [f32; DIM] {
        let mut out = [0.0; DIM];
        describe(img, pt, ori, scl, &mut out, &mut Scratch::default());
        out
    }

    #[test]
    fn window_columns_cover_every_sample_of_the_rotated_window() {
        for ori in [0.0f32, 1e-4, 17.0, 45.0, 90.0, 133.3, 180.0, 271.0, 359.9] {
            let hist_width = 3.0 * 2.3f32;
            let (cos_t, sin_t) = ((ori.to_radians()).cos() / hist_width, (ori.to_radians()).sin() / hist_width);
            let radius = 25;
            for i in -radius..=radius {
                let (j0, j1) = window_columns(i, cos_t, sin_t, 2.0, 4.0, radius);
                for j in -radius..=radius {
                    let rbin = j as f32 * sin_t + i as f32 * cos_t + 2.0 - 0.5;
                    let cbin = j as f32 * cos_t - i as f32 * sin_t + 2.0 - 0.5;
                    if rbin > -1.0 && rbin < 4.0 && cbin > -1.0 && cbin < 4.0 {
                        assert!((j0..=j1).contains(&j), "ori {ori} i {i} j {j} outside {j0}..={j1}");
                    }
                }
            }
        }
    }

    #[test]
    fn unit_norm_and_clamped() {
        let img = image(64, 64, |x, y| ((x * 0.3).sin() + (y * 0.17).cos() * 2.0 + x * y * 0.001) * 40.0);
        let d = descriptor(&img, (31.3, 30.8), 25.0, 3.0);
        let norm: f32 = d.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5);
        assert!(d.iter().all(|&v| (0.0..=0.5).contains(&v)));
        let flat = descriptor(&image(32, 32, |_, _| 5.0), (15.0, 15.0), 0.0, 2.0);
        assert!((flat.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn rotating_image_and_orientation_together_keeps_the_descriptor() {
        // A pattern and its 90-degree rotation (x, y) -> (y, 63 - x) about the centre; the
        // orientation in OpenCV's descriptor convention turns by +90 with it (360 - angle).
        let f =
            |x: f32, y: f32| ((x - 31.5) * 0.21).sin() * 50.0 + ((y - 31.5) * 0.13 + (x - 31.5) * 0.05).cos() * 70.0;
        let img = image(64, 64, f);
        let rot = image(64, 64, |x, y| f(63.0 - y, x));
        // Pixel (27, 33) of img is pixel (33, 63 - 27) of rot; an image angle of -10 turns to
        // -10 - 90 degrees, i.e. OpenCV's descriptor orientation 10 to 10 + 90.
        let a = descriptor(&img, (27.0, 33.0), 10.0, 3.0);
        let b = descriptor(&rot, (33.0, 36.0), 100.0, 3.0);
        let cos: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!(cos > 0.99, "cosine {cos}");
        // And the wrong orientation does not.
        let c = descriptor(&rot, (33.0, 36.0), 10.0, 3.0);
        let cos_wrong: f32 = a.iter().zip(&c).map(|(x, y)| x * y).sum();
        assert!(cos_wrong < 0.9, "cosine {cos_wrong}");
    }
}
