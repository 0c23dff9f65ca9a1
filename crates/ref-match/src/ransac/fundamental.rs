//! The fundamental-matrix estimator: Hartley's normalised 8-point algorithm with rank-2
//! enforcement, and the Sampson distance.

use super::linalg::{Normalisation, dlt_null_vector, mul3, symmetric_eigen, transpose3, unit_frobenius};
use super::points::Points;
use super::{Correspondence, Estimator, simd};

/// `bᵀ F a = 0`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fundamental;

impl Estimator for Fundamental {
    const SAMPLE_SIZE: usize = 8;

    /// Rejects samples with two coincident points in either image (a degenerate configuration
    /// the fit would also catch, more expensively).
    fn reject_sample(&self, s: &[Correspondence]) -> bool {
        for i in 0..s.len() {
            for j in 0..i {
                if s[i].a == s[j].a || s[i].b == s[j].b {
                    return true;
                }
            }
        }
        false
    }

    fn fit(&self, points: &[Correspondence]) -> Option<[f64; 9]> {
        eight_point(points)
    }

    /// Squared Sampson distance in pixels²: `(bᵀFa)² / ((Fa)₀² + (Fa)₁² + (Fᵀb)₀² + (Fᵀb)₁²)`,
    /// the first-order approximation of the squared geometric distance to the epipolar geometry.
    #[inline]
    fn residual_sq(&self, f: &[f64; 9], c: &Correspondence) -> f64 {
        let d = sampson_sq(f, c.a, c.b);
        if d.is_nan() { f64::INFINITY } else { d }
    }

    /// The same test over the columns, in a loop the compiler vectorises (`d <= t²` is false
    /// for NaN, as for the infinity `residual_sq` makes of it): the same decisions.
    fn count_inliers(&self, f: &[f64; 9], points: &Points, thr_sq: f64) -> usize {
        let [ax, ay, bx, by] = points.columns();
        simd::widest(|| {
            let mut count = 0usize;
            for i in 0..ax.len() {
                count += usize::from(sampson_sq(f, [ax[i], ay[i]], [bx[i], by[i]]) <= thr_sq);
            }
            count
        })
    }
}

/// The squared Sampson distance of [`Fundamental::residual_sq`], NaN where it is undefined.
#[inline(always)]
fn sampson_sq(f: &[f64; 9], [x, y]: [f64; 2], [u, v]: [f64; 2]) -> f64 {
    let fa = [f[0] * x + f[1] * y + f[2], f[3] * x + f[4] * y + f[5], f[6] * x + f[7] * y + f[8]];
    let ftb0 = f[0] * u + f[3] * v + f[6];
    let ftb1 = f[1] * u + f[4] * v + f[7];
    let e = u * fa[0] + v * fa[1] + fa[2];
    e * e / (fa[0] * fa[0] + fa[1] * fa[1] + ftb0 * ftb0 + ftb1 * ftb1)
}

/// Normalised 8-point estimate (elimination for exactly 8 points, least squares on the normal
/// equations for more), rank 2, unit Frobenius norm. `None` for fewer than 8 points or a degenerate configuration.
pub(crate) fn eight_point(points: &[Correspondence]) -> Option<[f64; 9]> {
    if points.len() < 8 {
        return None;
    }
    let ta = Normalisation::of(points, |c| c.a)?;
    let tb = Normalisation::of(points, |c| c.b)?;
    let rows = points.iter().map(|c| {
        let [x, y] = ta.apply(c.a);
        let [u, v] = tb.apply(c.b);
        [u * x, u * y, u, v * x, v * y, v, x, y, 1.0]
    });
    let f = dlt_null_vector(rows, points.len())?;
    let fn_ = rank2(f);
    unit_frobenius(mul3(&mul3(&transpose3(&tb.matrix()), &fn_), &ta.matrix()))
}

/// The closest rank-2 matrix in Frobenius norm: the SVD `F = Σ σᵢ uᵢ vᵢᵀ` truncated to its two
/// largest singular values, which is `F (I - v₃ v₃ᵀ)` with `v₃` the right singular vector of
/// the smallest singular value, the eigenvector of `FᵀF` (Jacobi) for its smallest eigenvalue.
fn rank2(f: [f64; 9]) -> [f64; 9] {
    let mut ftf = [[0.0; 3]; 3];
    for (i, row) in ftf.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| f[k * 3 + i] * f[k * 3 + j]).sum();
        }
    }
    let (_, vectors) = symmetric_eigen(ftf);
    let v3 = vectors[0];
    let mut p = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            p[i * 3 + j] = f64::from(u8::from(i == j)) - v3[i] * v3[j];
        }
    }
    mul3(&f, &p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det3(m: &[f64; 9]) -> f64 {
        m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6])
    }

    #[test]
    fn rank2_projection_keeps_the_two_largest_singular_values() {
        let f = [1.0, 2.0, 3.0, -1.0, 0.5, 2.0, 0.3, -0.7, 1.5];
        let g = rank2(f);
        let scale: f64 = f.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(det3(&g).abs() < 1e-12 * scale.powi(3));
        // Projecting twice changes nothing.
        let h = rank2(g);
        assert!(g.iter().zip(&h).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn exact_two_view_points_satisfy_the_epipolar_constraint() {
        // Camera a at the origin, camera b rotated about y and translated; K with f = 500.
        let (c, s) = (0.2f64.cos(), 0.2f64.sin());
        let r = [c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c];
        let t = [-1.0, 0.1, 0.2];
        let project = |p: [f64; 3]| [500.0 * p[0] / p[2] + 320.0, 500.0 * p[1] / p[2] + 240.0];
        let pts: Vec<Correspondence> = (0..12)
            .map(|i| {
                let i = i as f64;
                let p = [(i * 0.37).sin() * 2.0, (i * 0.71).cos() * 1.5, 5.0 + (i * 1.3).sin()];
                let q = [
                    r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + t[0],
                    r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + t[1],
                    r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + t[2],
                ];
                Correspondence { a: project(p), b: project(q) }
            })
            .collect();
        let f = eight_point(&pts).unwrap_or_else(|| panic!("no model"));
        assert!(det3(&f).abs() < 1e-12);
        for p in &pts {
            assert!(Fundamental.residual_sq(&f, p) < 1e-16, "{}", Fundamental.residual_sq(&f, p));
        }
    }
}
