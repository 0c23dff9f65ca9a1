//! The homography estimator: Hartley-normalised DLT (minimal 4-point and least squares are the
//! same solver), OpenCV's sample checks, and the forward reprojection error.

use super::linalg::{Normalisation, mul3, normal_matrix, null_vector_8x9, null_vector9, unit_frobenius};
use super::{Correspondence, Estimator};

/// `b ~ H a`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Homography;

impl Estimator for Homography {
    const SAMPLE_SIZE: usize = 4;

    /// Rejects a sample with three (near-)collinear or coincident points in either image, and
    /// one whose four triangles do not all keep or all flip orientation from `a` to `b` (no
    /// homography that keeps the points in front can map it): OpenCV's `haveCollinearPoints`,
    /// applied to every triple, and the orientation test of its homography `checkSubset`.
    fn reject_sample(&self, s: &[Correspondence]) -> bool {
        const TRIPLES: [[usize; 3]; 4] = [[0, 1, 2], [1, 2, 3], [0, 2, 3], [0, 1, 3]];
        let mut flipped = 0;
        for t in TRIPLES {
            let (pa, pb) = (t.map(|i| s[i].a), t.map(|i| s[i].b));
            if collinear(pa) || collinear(pb) {
                return true;
            }
            flipped += usize::from(orientation(pa) * orientation(pb) < 0.0);
        }
        flipped != 0 && flipped != 4
    }

    fn fit(&self, points: &[Correspondence]) -> Option<[f64; 9]> {
        dlt(points)
    }

    /// Squared forward reprojection error `||H a - b||²` in pixels², OpenCV `findHomography`'s
    /// inlier test, so that inlier sets compare with its masks.
    #[inline]
    fn residual_sq(&self, h: &[f64; 9], c: &Correspondence) -> f64 {
        let [x, y] = c.a;
        let w = h[6] * x + h[7] * y + h[8];
        let u = (h[0] * x + h[1] * y + h[2]) / w - c.b[0];
        let v = (h[3] * x + h[4] * y + h[5]) / w - c.b[1];
        let e = u * u + v * v;
        if e.is_nan() { f64::INFINITY } else { e }
    }
}

/// OpenCV's collinearity test for the triangle `p` (also true when two points coincide):
/// `|cross(p0 - p2, p1 - p2)| <= FLT_EPSILON * (sum of the edge components' magnitudes)`.
fn collinear(p: [[f64; 2]; 3]) -> bool {
    let (dx1, dy1) = (p[0][0] - p[2][0], p[0][1] - p[2][1]);
    let (dx2, dy2) = (p[1][0] - p[2][0], p[1][1] - p[2][1]);
    (dx2 * dy1 - dy2 * dx1).abs() <= f64::from(f32::EPSILON) * (dx1.abs() + dy1.abs() + dx2.abs() + dy2.abs())
}

/// Twice the signed area of the triangle `p` (the determinant of its homogeneous points).
fn orientation(p: [[f64; 2]; 3]) -> f64 {
    (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1])
}

/// Normalised DLT: `H = T_b⁻¹ H_n T_a` with `H_n` the null vector of the DLT system of the
/// normalised points: for a minimal sample (4 points, 8 equations) by elimination, for more
/// points the least-squares solution (eigenvector of the normal equations). Scaled so that `H[8] = 1` (as OpenCV returns it) unless `H[8]` is
/// negligible, then to unit Frobenius norm. `None` for fewer than 4 points, coincident points or
/// a degenerate configuration.
pub(crate) fn dlt(points: &[Correspondence]) -> Option<[f64; 9]> {
    if points.len() < 4 {
        return None;
    }
    let ta = Normalisation::of(points, |c| c.a)?;
    let tb = Normalisation::of(points, |c| c.b)?;
    let rows = points.iter().flat_map(|c| {
        let [x, y] = ta.apply(c.a);
        let [u, v] = tb.apply(c.b);
        [[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u], [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v]]
    });
    let hn = if points.len() == 4 {
        let mut a = [[0.0; 9]; 8];
        a.iter_mut().zip(rows).for_each(|(dst, r)| *dst = r);
        null_vector_8x9(a)?
    } else {
        null_vector9(normal_matrix(rows))?
    };
    let h = mul3(&mul3(&tb.inverse(), &hn), &ta.matrix());
    let h = unit_frobenius(h)?;
    if h[8].abs() > 1e-9 { Some(h.map(|v| v / h[8])) } else { Some(h) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(h: &[f64; 9], [x, y]: [f64; 2]) -> [f64; 2] {
        let w = h[6] * x + h[7] * y + h[8];
        [(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w]
    }

    const H: [f64; 9] = [1.1, 0.05, 12.0, -0.08, 0.95, -7.0, 2e-4, -1e-4, 1.0];

    #[test]
    fn four_points_give_the_homography() {
        let a = [[10.0, 20.0], [600.0, 15.0], [580.0, 470.0], [30.0, 450.0]];
        let pts: Vec<Correspondence> = a.iter().map(|&a| Correspondence { a, b: apply(&H, a) }).collect();
        assert!(!Homography.reject_sample(&pts));
        let h = dlt(&pts).unwrap_or_else(|| panic!("no model"));
        for (got, want) in h.iter().zip(&H) {
            assert!((got - want).abs() < 1e-10 * 12.0, "{h:?}");
        }
        for p in &pts {
            assert!(Homography.residual_sq(&h, p) < 1e-18);
        }
    }

    #[test]
    fn sample_checks() {
        let good = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];
        let mk = |a: [[f64; 2]; 4], b: [[f64; 2]; 4]| -> Vec<Correspondence> {
            a.iter().zip(&b).map(|(&a, &b)| Correspondence { a, b }).collect()
        };
        assert!(!Homography.reject_sample(&mk(good, good)));
        // A mirror flips every triangle: consistent, allowed (negative == 4).
        let mirrored = good.map(|[x, y]| [-x, y]);
        assert!(!Homography.reject_sample(&mk(good, mirrored)));
        // Swapping two points flips some triangles only.
        let swapped = [good[1], good[0], good[2], good[3]];
        assert!(Homography.reject_sample(&mk(good, swapped)));
        // Collinear and coincident points.
        let line = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 5.0]];
        assert!(Homography.reject_sample(&mk(good, line)));
        let twice = [[0.0, 0.0], [0.0, 0.0], [2.0, 7.0], [9.0, 5.0]];
        assert!(Homography.reject_sample(&mk(twice, good)));
    }

    #[test]
    fn degenerate_points_give_no_model() {
        let line: Vec<Correspondence> =
            (0..10).map(|i| i as f64).map(|t| Correspondence { a: [t, 2.0 * t], b: [t, t] }).collect();
        assert!(dlt(&line).is_none());
        assert!(dlt(&line[..3]).is_none());
    }
}
