//! Keypoint detection (OpenCV's `findScaleSpaceExtrema` and `adjustLocalExtrema`): pixels of
//! the DoG layers 1..=layers that are not below (or not above) any of their 26 neighbours,
//! refined to sub-pixel and sub-layer position by Newton steps on the quadratic fit, rejected for
//! low contrast or an edge-like Hessian, and given their orientations.

use crate::SiftKeypoint;
use crate::math::cv_round;
use crate::orientation;
use crate::pyramid::Pyramid;
use rayon::prelude::*;

/// Width of the border in which no keypoint is detected (`SIFT_IMG_BORDER`).
const IMG_BORDER: usize = 5;
/// Newton steps before a candidate is given up (`SIFT_MAX_INTERP_STEPS`).
const MAX_INTERP_STEPS: usize = 5;
/// DoG rows per rayon task.
const ROWS_PER_TASK: usize = 8;

/// The detector settings, in the precisions OpenCV uses them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Params {
    pub layers: usize,
    pub contrast_threshold: f64,
    pub edge_threshold: f32,
    pub sigma: f32,
}

/// A keypoint as OpenCV holds it before the final rescaling: position and size in the pixels
/// of pyramid octave 0 (the upsampled image when upsampling), plus where it was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Detection {
    pub kp: SiftKeypoint,
    /// Pyramid octave (0 = the base image).
    pub octave: usize,
    /// Gaussian layer within the octave, 1..=layers.
    pub layer: usize,
}

/// All keypoints of all octaves and layers (unordered, duplicates included).
pub(crate) fn detect(pyr: &Pyramid, p: &Params) -> Vec<Detection> {
    let mut tasks = Vec::new();
    for o in 0..pyr.octaves {
        let rows = pyr.size(o).1;
        let mut r = IMG_BORDER;
        while r + IMG_BORDER < rows {
            let end = (r + ROWS_PER_TASK).min(rows - IMG_BORDER);
            tasks.push((o, r, end));
            r = end;
        }
    }
    tasks.into_par_iter().flat_map_iter(|(o, r0, r1)| scan_rows(pyr, p, o, r0..r1)).collect()
}

/// Candidates of all layers of octave `o` in the given rows. The DoG rows `r - 1..=r + 1` of
/// every DoG layer are kept in a three-row ring, one new row per step.
fn scan_rows(pyr: &Pyramid, p: &Params, o: usize, rows: std::ops::Range<usize>) -> Vec<Detection> {
    // cvFloor(0.5 * contrastThreshold / nOctaveLayers * 255 * SIFT_FIXPT_SCALE), an int.
    let threshold = (0.5 * p.contrast_threshold / p.layers as f64 * 255.0).floor() as f32;
    let (w, _) = pyr.size(o);
    let mut out = Vec::new();
    if w <= 2 * IMG_BORDER || rows.is_empty() {
        return out;
    }
    let dog_layers = p.layers + 2;
    let mut ring = vec![0.0f32; 3 * dog_layers * w];
    let at = |row: usize, layer: usize| ((row % 3) * dog_layers + layer) * w;
    for row in rows.start - 1..=rows.start {
        for layer in 0..dog_layers {
            let k = at(row, layer);
            pyr.dog_row(o, layer, row, &mut ring[k..k + w]);
        }
    }
    let mut hist = [0.0f32; orientation::BINS];
    let mut scratch = orientation::Scratch::default();
    let mut candidates = vec![false; w];
    for r in rows {
        for layer in 0..dog_layers {
            let k = at(r + 1, layer);
            pyr.dog_row(o, layer, r + 1, &mut ring[k..k + w]);
        }
        let rows3 = |layer: usize| [r - 1, r, r + 1].map(|row| &ring[at(row, layer)..at(row, layer) + w]);
        for i in 1..=p.layers {
            let cur = rows3(i);
            layer_candidates(cur, threshold, &mut candidates);
            for c in IMG_BORDER..w - IMG_BORDER {
                if !candidates[c] || !beats_layers(cur[1][c], rows3(i - 1), rows3(i + 1), c) {
                    continue;
                }
                let Some(fit) = refine(pyr, p, o, i, r, c) else { continue };
                assign_orientations(pyr, p, o, &fit, &mut hist, &mut scratch, &mut out);
            }
        }
    }
    out
}

/// The keypoint of a fit, once per orientation peak.
fn assign_orientations(
    pyr: &Pyramid,
    p: &Params,
    o: usize,
    fit: &Fit,
    hist: &mut [f32; orientation::BINS],
    scratch: &mut orientation::Scratch,
    out: &mut Vec<Detection>,
) {
    let scale = (1u32 << o) as f32;
    let kp = SiftKeypoint {
        x: (fit.c as f32 + fit.xc) * scale,
        y: (fit.r as f32 + fit.xr) * scale,
        size: p.sigma * 2f32.powf((fit.layer as f32 + fit.xi) / p.layers as f32) * scale * 2.0,
        angle_deg: 0.0,
        response: fit.contrast.abs(),
        octave: o as i32
            + ((fit.layer as i32) << 8)
            + ((((fit.xi as f64 + 0.5) * 255.0).round_ties_even() as i32) << 16),
    };
    let scl_octv = kp.size * 0.5 / scale;
    let max = orientation::histogram(
        pyr.gauss(o, fit.layer),
        fit.c,
        fit.r,
        cv_round(orientation::RADIUS * scl_octv),
        orientation::SIG_FCTR * scl_octv,
        hist,
        scratch,
    );
    orientation::peaks(hist, max, |angle_deg| {
        out.push(Detection { kp: SiftKeypoint { angle_deg, ..kp }, octave: o, layer: fit.layer });
    });
}

/// The rest of the 26-neighbour test: `val` (>= or <= its own layer's 8 neighbours, see
/// [`layer_candidates`]) is also >= (positive) or <= (negative) the 9 values around column `c`
/// in the DoG layers below and above.
#[inline]
fn beats_layers(val: f32, below: [&[f32]; 3], above: [&[f32]; 3], c: usize) -> bool {
    let rows = below.into_iter().chain(above);
    if val > 0.0 {
        rows.flat_map(|row| &row[c - 1..=c + 1]).all(|&v| val >= v)
    } else {
        rows.flat_map(|row| &row[c - 1..=c + 1]).all(|&v| val <= v)
    }
}

/// The first, vectorised filter of the extremum test on one row: `flags[c]` (for `c` in
/// `1..w - 1`) is whether the value at column `c` of the middle row exceeds the threshold in
/// magnitude and is >= (positive) or <= (negative) its 8 neighbours in the same layer.
#[allow(clippy::needless_range_loop)] // indexing nine equal-length slices is what vectorises
fn layer_candidates(rows: [&[f32]; 3], threshold: f32, flags: &mut [bool]) {
    let [up, mid, dn] = rows;
    let w = mid.len();
    if w < 3 {
        return;
    }
    let n = w - 2;
    let (u0, u1, u2) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
    let (m0, m1, m2) = (&mid[..n], &mid[1..n + 1], &mid[2..n + 2]);
    let (d0, d1, d2) = (&dn[..n], &dn[1..n + 1], &dn[2..n + 2]);
    let out = &mut flags[1..n + 1];
    for i in 0..n {
        let v = m1[i];
        let hi = u0[i].max(u1[i]).max(u2[i]).max(m0[i]).max(m2[i]).max(d0[i]).max(d1[i]).max(d2[i]);
        let lo = u0[i].min(u1[i]).min(u2[i]).min(m0[i]).min(m2[i]).min(d0[i]).min(d1[i]).min(d2[i]);
        out[i] = (v.abs() > threshold) & (((v > 0.0) & (v >= hi)) | ((v < 0.0) & (v <= lo)));
    }
}

/// A converged sub-pixel fit.
#[derive(Debug, Clone, Copy)]
struct Fit {
    r: usize,
    c: usize,
    layer: usize,
    xr: f32,
    xc: f32,
    xi: f32,
    contrast: f32,
}

/// OpenCV's `adjustLocalExtrema`: up to 5 Newton steps moving to the neighbouring pixel or layer
/// while the offset exceeds half a sample; then the contrast test `|D(x^)| * layers >= c` and
/// the edge test `tr^2 / det < (e + 1)^2 / e`.
fn refine(pyr: &Pyramid, p: &Params, o: usize, layer: usize, r: usize, c: usize) -> Option<Fit> {
    const IMG_SCALE: f32 = 1.0 / 255.0;
    const DERIV_SCALE: f32 = IMG_SCALE * 0.5;
    const SECOND_DERIV_SCALE: f32 = IMG_SCALE;
    const CROSS_DERIV_SCALE: f32 = IMG_SCALE * 0.25;
    let (mut layer, mut r, mut c) = (layer as i64, r as i64, c as i64);
    let (mut xi, mut xr, mut xc) = (0.0f32, 0.0f32, 0.0f32);
    let (width, height) = pyr.size(o);
    let (width, height) = (width as i64, height as i64);
    let border = IMG_BORDER as i64;
    let mut step = 0;
    while step < MAX_INTERP_STEPS {
        let (l, ru, cu) = (layer as usize, r as usize, c as usize);
        let at = |dl: usize, dr: isize, dc: isize| {
            pyr.dog_at(o, l + dl - 1, ru.wrapping_add_signed(dr), cu.wrapping_add_signed(dc))
        };
        let (img, prev, next) = (1, 0, 2);
        let d_d = [
            (at(img, 0, 1) - at(img, 0, -1)) * DERIV_SCALE,
            (at(img, 1, 0) - at(img, -1, 0)) * DERIV_SCALE,
            (at(next, 0, 0) - at(prev, 0, 0)) * DERIV_SCALE,
        ];
        let v2 = at(img, 0, 0) * 2.0;
        let dxx = (at(img, 0, 1) + at(img, 0, -1) - v2) * SECOND_DERIV_SCALE;
        let dyy = (at(img, 1, 0) + at(img, -1, 0) - v2) * SECOND_DERIV_SCALE;
        let dss = (at(next, 0, 0) + at(prev, 0, 0) - v2) * SECOND_DERIV_SCALE;
        let dxy = (at(img, 1, 1) - at(img, 1, -1) - at(img, -1, 1) + at(img, -1, -1)) * CROSS_DERIV_SCALE;
        let dxs = (at(next, 0, 1) - at(next, 0, -1) - at(prev, 0, 1) + at(prev, 0, -1)) * CROSS_DERIV_SCALE;
        let dys = (at(next, 1, 0) - at(next, -1, 0) - at(prev, 1, 0) + at(prev, -1, 0)) * CROSS_DERIV_SCALE;
        let h = [[dxx, dxy, dxs], [dxy, dyy, dys], [dxs, dys, dss]];
        let x = solve3(&h, &d_d);
        (xi, xr, xc) = (-x[2], -x[1], -x[0]);
        if !(xi.is_finite() && xr.is_finite() && xc.is_finite()) {
            return None;
        }
        if xi.abs() < 0.5 && xr.abs() < 0.5 && xc.abs() < 0.5 {
            break;
        }
        let huge = (i32::MAX / 3) as f32;
        if xi.abs() > huge || xr.abs() > huge || xc.abs() > huge {
            return None;
        }
        c += cv_round(xc) as i64;
        r += cv_round(xr) as i64;
        layer += cv_round(xi) as i64;
        if layer < 1
            || layer > p.layers as i64
            || c < border
            || c >= width - border
            || r < border
            || r >= height - border
        {
            return None;
        }
        step += 1;
    }
    if step >= MAX_INTERP_STEPS {
        return None;
    }

    let (l, ru, cu) = (layer as usize, r as usize, c as usize);
    let at = |dl: usize, dr: isize, dc: isize| {
        pyr.dog_at(o, l + dl - 1, ru.wrapping_add_signed(dr), cu.wrapping_add_signed(dc))
    };
    let (img, prev, next) = (1, 0, 2);
    let d_d = [
        (at(img, 0, 1) - at(img, 0, -1)) * DERIV_SCALE,
        (at(img, 1, 0) - at(img, -1, 0)) * DERIV_SCALE,
        (at(next, 0, 0) - at(prev, 0, 0)) * DERIV_SCALE,
    ];
    let mut t = 0.0f32;
    for (d, x) in d_d.iter().zip([xc, xr, xi]) {
        t += d * x;
    }
    let contrast = at(img, 0, 0) * IMG_SCALE + t * 0.5;
    if contrast.abs() * (p.layers as f32) < p.contrast_threshold as f32 {
        return None;
    }
    let v2 = at(img, 0, 0) * 2.0;
    let dxx = (at(img, 0, 1) + at(img, 0, -1) - v2) * SECOND_DERIV_SCALE;
    let dyy = (at(img, 1, 0) + at(img, -1, 0) - v2) * SECOND_DERIV_SCALE;
    let dxy = (at(img, 1, 1) - at(img, 1, -1) - at(img, -1, 1) + at(img, -1, -1)) * CROSS_DERIV_SCALE;
    let tr = dxx + dyy;
    let det = dxx * dyy - dxy * dxy;
    let e = p.edge_threshold;
    if det <= 0.0 || tr * tr * e >= (e + 1.0) * (e + 1.0) * det {
        return None;
    }
    Some(Fit { r: ru, c: cu, layer: l, xr, xc, xi, contrast })
}

/// `Matx33f::solve(b, DECOMP_LU)` as OpenCV specialises it for 3x3: Cramer's rule in single
/// precision; a singular matrix gives the zero vector (OpenCV returns `Matx::zeros()`).
fn solve3(a: &[[f32; 3]; 3], b: &[f32; 3]) -> [f32; 3] {
    let det = a[0][0] * (a[1][1] * a[2][2] - a[2][1] * a[1][2]) - a[0][1] * (a[1][0] * a[2][2] - a[2][0] * a[1][2])
        + a[0][2] * (a[1][0] * a[2][1] - a[2][0] * a[1][1]);
    if det == 0.0 {
        return [0.0; 3];
    }
    let d = 1.0 / det;
    [
        d * (b[0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (b[1] * a[2][2] - a[1][2] * b[2])
            + a[0][2] * (b[1] * a[2][1] - a[1][1] * b[2])),
        d * (a[0][0] * (b[1] * a[2][2] - a[1][2] * b[2]) - b[0] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * b[2] - b[1] * a[2][0])),
        d * (a[0][0] * (a[1][1] * b[2] - b[1] * a[2][1]) - a[0][1] * (a[1][0] * b[2] - b[1] * a[2][0])
            + b[0] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gray::GrayImage;
    use crate::pyramid;

    #[test]
    fn solve3_solves_and_returns_zero_when_singular() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.25], [0.5, 0.25, 2.0]];
        let want = [1.0f32, -2.0, 0.5];
        let b: Vec<f32> = a.iter().map(|row| row.iter().zip(&want).map(|(x, y)| x * y).sum()).collect();
        let x = solve3(&a, &[b[0], b[1], b[2]]);
        for k in 0..3 {
            assert!((x[k] - want[k]).abs() < 1e-5, "{x:?}");
        }
        assert_eq!(solve3(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]], &[1.0, 1.0, 1.0]), [0.0; 3]);
    }

    #[test]
    fn extremum_test_uses_all_26_neighbours() {
        let flat = [1.0f32; 3];
        let mut peak = flat;
        peak[1] = 2.0;
        let mut flags = [false; 3];
        layer_candidates([&flat, &peak, &flat], 1.0, &mut flags);
        assert_eq!(flags, [false, true, false]);
        assert!(beats_layers(2.0, [&flat; 3], [&flat; 3], 1));
        let high = [1.0f32, 1.0, 2.5];
        assert!(!beats_layers(2.0, [&flat, &flat, &high], [&flat; 3], 1));
        assert!(!beats_layers(2.0, [&flat; 3], [&high, &flat, &flat], 1));
        // Ties count as extrema (>=), as in OpenCV.
        assert!(beats_layers(2.0, [&flat, &peak, &flat], [&flat; 3], 1));
        // A neighbour in the same layer above the value, or a value under the threshold: none.
        layer_candidates([&flat, &peak, &high], 1.0, &mut flags);
        assert!(!flags[1]);
        layer_candidates([&flat, &peak, &flat], 2.0, &mut flags);
        assert!(!flags[1]);
        // Minima.
        let (nflat, npeak) = (flat.map(|v| -v), peak.map(|v| -v));
        layer_candidates([&nflat, &npeak, &nflat], 1.0, &mut flags);
        assert!(flags[1]);
        assert!(beats_layers(-2.0, [&nflat; 3], [&nflat; 3], 1));
        assert!(!beats_layers(-2.0, [&nflat; 3], [&flat, &[-3.0, -3.0, -3.0], &flat], 1));
    }

    #[test]
    fn a_gaussian_blob_is_found_at_its_centre_with_its_scale() {
        // A dark disc-like blob of sigma 4 px centred at (40.3, 37.6) on a 96x80 image.
        let (w, h, s) = (96usize, 80usize, 4.0f32);
        let data = (0..w * h)
            .map(|i| {
                let (dx, dy) = ((i % w) as f32 - 40.3, (i / w) as f32 - 37.6);
                (200.0 - 150.0 * (-(dx * dx + dy * dy) / (2.0 * s * s)).exp()).round() as u8
            })
            .collect();
        let gray = GrayImage::new(w as u32, h as u32, data).unwrap_or_else(|| unreachable!());
        let base = pyramid::initial_image(&gray, true, 1.6);
        let n = pyramid::octave_count(&base, -1);
        let pyr = pyramid::build(base, n, 3, 1.6);
        let p = Params { layers: 3, contrast_threshold: 0.04, edge_threshold: 10.0, sigma: 1.6 };
        let found = detect(&pyr, &p);
        let best = found
            .iter()
            .max_by(|a, b| a.kp.response.total_cmp(&b.kp.response))
            .unwrap_or_else(|| panic!("no keypoint on a blob"));
        // Coordinates are in the upsampled image (OpenCV's kpt.pt before the final halving,
        // with its 2x resize mapping input pixel x to 2x + 0.5).
        let (x, y) = (best.kp.x / 2.0 - 0.25, best.kp.y / 2.0 - 0.25);
        assert!((x - 40.3).abs() < 0.3 && (y - 37.6).abs() < 0.3, "{:?}", best.kp);
        // The scale-normalised Laplacian of a Gaussian blob of sigma s peaks at scale s; OpenCV's
        // size is twice the scale (and the upsampled image doubles both).
        let scale = best.kp.size / 2.0 / 2.0;
        assert!((scale / s - 1.0).abs() < 0.25, "scale {scale}");
    }
}
