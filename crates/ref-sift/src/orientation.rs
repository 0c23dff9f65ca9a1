//! Orientation assignment (OpenCV's `calcOrientationHist` and the peak search after it): a
//! 36-bin histogram of gradient directions around the keypoint, weighted by magnitude and a
//! Gaussian of 1.5 times the keypoint scale, smoothed, and every local peak within 80% of the
//! highest one gives a keypoint with that (parabola-interpolated) orientation.

use crate::blur::Plane;
use crate::math;

/// Bins of the orientation histogram (`SIFT_ORI_HIST_BINS`).
pub(crate) const BINS: usize = 36;
/// Gaussian sigma of the weighting, in units of the keypoint scale (`SIFT_ORI_SIG_FCTR`).
pub(crate) const SIG_FCTR: f32 = 1.5;
/// Radius of the region, in units of the keypoint scale (`SIFT_ORI_RADIUS`, 3 sigma).
pub(crate) const RADIUS: f32 = 3.0 * SIG_FCTR;
/// Peaks at or above this fraction of the maximum make keypoints (`SIFT_ORI_PEAK_RATIO`).
pub(crate) const PEAK_RATIO: f32 = 0.8;

/// Reusable sample buffers (one per rayon task, so no allocation per keypoint).
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    x: Vec<f32>,
    y: Vec<f32>,
    w: Vec<f32>,
    ori: Vec<f32>,
    mag: Vec<f32>,
}

/// The smoothed histogram around pixel (`c`, `r`) of `img`; returns its maximum.
pub(crate) fn histogram(
    img: &Plane,
    c: usize,
    r: usize,
    radius: i32,
    sigma: f32,
    hist: &mut [f32; BINS],
    s: &mut Scratch,
) -> f32 {
    let expf_scale = -1.0 / (2.0 * sigma * sigma);
    let cap = ((2 * radius + 1) * (2 * radius + 1)).max(0) as usize;
    for v in [&mut s.x, &mut s.y, &mut s.w, &mut s.ori, &mut s.mag] {
        if v.len() < cap {
            v.resize(cap, 0.0);
        }
    }
    let Scratch { x: xs, y: ys, w: ws, ori: oris, mag: mags } = s;
    let (rows, cols) = (img.height as i64, img.width as i64);
    let mut k = 0;
    for i in -radius..=radius {
        let y = r as i64 + i as i64;
        if y <= 0 || y >= rows - 1 {
            continue;
        }
        let y = y as usize;
        let (above, row, below) = (img.row(y - 1), img.row(y), img.row(y + 1));
        for j in -radius..=radius {
            let x = c as i64 + j as i64;
            if x <= 0 || x >= cols - 1 {
                continue;
            }
            let x = x as usize;
            xs[k] = row[x + 1] - row[x - 1];
            ys[k] = above[x] - below[x];
            ws[k] = (i * i + j * j) as f32 * expf_scale;
            k += 1;
        }
    }
    let len = k;
    let (xs, ys, ws, oris, mags) = (&xs[..len], &ys[..len], &mut ws[..len], &mut oris[..len], &mut mags[..len]);
    math::exp_slice(ws);
    math::atan2_deg_slice(ys, xs, oris);
    math::magnitude_slice(xs, ys, mags);

    // Two bins of circular padding on each side.
    let mut raw = [0.0f32; BINS + 4];
    for k in 0..len {
        let mut bin = math::cv_round((BINS as f32 / 360.0) * oris[k]);
        if bin >= BINS as i32 {
            bin -= BINS as i32;
        }
        if bin < 0 {
            bin += BINS as i32;
        }
        raw[bin as usize + 2] += ws[k] * mags[k];
    }
    raw[1] = raw[BINS + 1];
    raw[0] = raw[BINS];
    raw[BINS + 2] = raw[2];
    raw[BINS + 3] = raw[3];
    for (i, h) in hist.iter_mut().enumerate() {
        // raw[i + 2] is bin i. OpenCV's SIMD path evaluates this with two fused multiply-adds.
        let t = &raw[i..i + 5];
        *h = (t[0] + t[4]).mul_add(1.0 / 16.0, (t[1] + t[3]).mul_add(4.0 / 16.0, t[2] * (6.0 / 16.0)));
    }
    hist.iter().copied().fold(hist[0], f32::max)
}

/// Calls `emit(angle)` for every histogram peak that is a strict local maximum and at least
/// `PEAK_RATIO` of `max`, with OpenCV's `KeyPoint::angle` in degrees: `360 - 10 * bin` for the
/// interpolated peak `bin`, 0 instead of 360.
pub(crate) fn peaks(hist: &[f32; BINS], max: f32, mut emit: impl FnMut(f32)) {
    let mag_thr = max * PEAK_RATIO;
    let n = BINS;
    for j in 0..n {
        let l = if j > 0 { j - 1 } else { n - 1 };
        let r2 = if j < n - 1 { j + 1 } else { 0 };
        if hist[j] > hist[l] && hist[j] > hist[r2] && hist[j] >= mag_thr {
            let mut bin = j as f32 + 0.5 * (hist[l] - hist[r2]) / (hist[l] - 2.0 * hist[j] + hist[r2]);
            bin = if bin < 0.0 {
                n as f32 + bin
            } else if bin >= n as f32 {
                bin - n as f32
            } else {
                bin
            };
            let mut angle = 360.0 - (360.0 / n as f32) * bin;
            if (angle - 360.0).abs() < f32::EPSILON {
                angle = 0.0;
            }
            emit(angle);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize, gx: f32, gy: f32) -> Plane {
        let data = (0..w * h).map(|i| 100.0 + gx * (i % w) as f32 + gy * (i / w) as f32).collect();
        Plane { width: w, height: h, data }
    }

    fn angles(img: &Plane) -> Vec<f32> {
        let mut hist = [0.0; BINS];
        let max = histogram(img, 20, 20, 8, 3.0, &mut hist, &mut Scratch::default());
        let mut out = Vec::new();
        peaks(&hist, max, |a| out.push(a));
        out
    }

    #[test]
    fn angle_is_the_gradient_direction_in_image_coordinates() {
        // Brighter to the right: gradient along +x, angle 0.
        assert_eq!(angles(&ramp(41, 41, 1.0, 0.0)), vec![0.0]);
        // Brighter downwards (+y in image coordinates): OpenCV reports 90.
        let a = angles(&ramp(41, 41, 0.0, 1.0));
        assert_eq!(a.len(), 1);
        assert!((a[0] - 90.0).abs() < 1e-3, "{a:?}");
        // Brighter up and to the left along 210 degrees (a bin centre: OpenCV rounds each
        // gradient to the nearest 10-degree bin before smoothing).
        let t = 210f32.to_radians();
        let a = angles(&ramp(41, 41, t.cos(), t.sin()));
        assert_eq!(a.len(), 1);
        assert!((a[0] - 210.0).abs() < 1e-3, "{a:?}");
    }

    #[test]
    fn every_peak_within_80_percent_gives_an_orientation() {
        let mut hist = [1.0f32; BINS];
        hist[9] = 10.0; // bin 9 = 90 degrees (y up) -> OpenCV angle 270
        hist[27] = 8.5; // 85% of the maximum: a second orientation
        hist[3] = 7.9; // below 80%: none
        hist[4] = 7.9;
        let mut out = Vec::new();
        peaks(&hist, 10.0, |a| out.push(a));
        assert_eq!(out, vec![270.0, 90.0]);
        // An asymmetric peak is interpolated towards the larger neighbour.
        let mut hist = [0.0f32; BINS];
        hist[0] = 4.0;
        hist[1] = 6.0;
        hist[35] = 2.0;
        let mut out = Vec::new();
        peaks(&hist, 6.0, |a| out.push(a));
        assert_eq!(out.len(), 1);
        // Parabola through (0, 4), (1, 6), (2, 0): vertex at bin 0.75, angle 360 - 7.5.
        assert!((out[0] - 352.5).abs() < 1e-4, "{out:?}");
    }
}
