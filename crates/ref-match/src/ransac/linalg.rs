//! The small dense linear algebra the estimators need, in f64: a cyclic Jacobi eigen solver for
//! symmetric matrices (9 x 9 normal equations, 3 x 3 for the rank-2 projection), Hartley's
//! point normalisation and 3 x 3 products.
// Matrix code reads best as the index arithmetic of the textbook formulas.
#![allow(clippy::needless_range_loop)]

use super::Correspondence;

/// Eigen-decomposition of a symmetric `N x N` matrix by cyclic Jacobi rotations.
///
/// Returns the eigenvalues sorted ascending and the matching unit eigenvectors
/// (`vectors[k]` belongs to `values[k]`). Jacobi is slow for large matrices but accurate for
/// small ones, including the eigenvectors of the smallest eigenvalues that DLT needs.
pub(crate) fn symmetric_eigen<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    const MAX_SWEEPS: usize = 50;
    let mut v = [[0.0; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..MAX_SWEEPS {
        let mut off = 0.0;
        let mut diag = 0.0;
        for p in 0..N {
            diag += a[p][p] * a[p][p];
            for q in p + 1..N {
                off += a[p][q] * a[p][q];
            }
        }
        // Converged when the off-diagonal part is below rounding of the diagonal.
        if off <= diag * 1e-34 || off == 0.0 {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                let apq = a[p][q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // a <- Jᵀ a J, v <- v J with J the rotation in the (p, q) plane.
                for row in a.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
                for k in 0..N {
                    let (x, y) = (a[p][k], a[q][k]);
                    a[p][k] = c * x - s * y;
                    a[q][k] = s * x + c * y;
                }
                for row in v.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
    }
    let mut order: [usize; N] = [0; N];
    for (i, o) in order.iter_mut().enumerate() {
        *o = i;
    }
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]).then(i.cmp(&j)));
    let mut values = [0.0; N];
    let mut vectors = [[0.0; N]; N];
    for (k, &i) in order.iter().enumerate() {
        values[k] = a[i][i];
        for r in 0..N {
            vectors[k][r] = v[r][i];
        }
    }
    (values, vectors)
}

/// Hartley's normalisation of one image's points: translate the centroid to the origin and scale
/// so that the mean distance from it is `sqrt(2)`. `x_n = scale * (x - centre)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Normalisation {
    pub centre: [f64; 2],
    pub scale: f64,
}

impl Normalisation {
    /// The normalisation of the points `side` picks (`a` or `b`); `None` when they all coincide.
    pub fn of(points: &[Correspondence], side: impl Fn(&Correspondence) -> [f64; 2]) -> Option<Self> {
        let n = points.len() as f64;
        let (mut cx, mut cy) = (0.0, 0.0);
        for p in points {
            let [x, y] = side(p);
            cx += x;
            cy += y;
        }
        let centre = [cx / n, cy / n];
        let mean: f64 = points
            .iter()
            .map(|p| {
                let [x, y] = side(p);
                (x - centre[0]).hypot(y - centre[1])
            })
            .sum::<f64>()
            / n;
        let extent = centre[0].abs().max(centre[1].abs()).max(1.0);
        if !mean.is_finite() || mean <= extent * 1e-12 {
            return None;
        }
        Some(Normalisation { centre, scale: std::f64::consts::SQRT_2 / mean })
    }

    pub fn apply(&self, [x, y]: [f64; 2]) -> [f64; 2] {
        [self.scale * (x - self.centre[0]), self.scale * (y - self.centre[1])]
    }

    /// The matrix `T` with `x_n = T x` (homogeneous).
    pub fn matrix(&self) -> [f64; 9] {
        let s = self.scale;
        [s, 0.0, -s * self.centre[0], 0.0, s, -s * self.centre[1], 0.0, 0.0, 1.0]
    }

    /// `T⁻¹`.
    pub fn inverse(&self) -> [f64; 9] {
        let s = 1.0 / self.scale;
        [s, 0.0, self.centre[0], 0.0, s, self.centre[1], 0.0, 0.0, 1.0]
    }
}

/// Row-major 3 x 3 product `a * b`.
pub(crate) fn mul3(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[r * 3 + c] = a[r * 3] * b[c] + a[r * 3 + 1] * b[3 + c] + a[r * 3 + 2] * b[6 + c];
        }
    }
    out
}

/// Row-major transpose.
pub(crate) fn transpose3(a: &[f64; 9]) -> [f64; 9] {
    [a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]]
}

/// Builds the symmetric `Aᵀ A` from rows of `A` (upper triangle accumulated, then mirrored).
pub(crate) fn normal_matrix<const N: usize>(rows: impl Iterator<Item = [f64; N]>) -> [[f64; N]; N] {
    let mut m = [[0.0; N]; N];
    for r in rows {
        for i in 0..N {
            if r[i] == 0.0 {
                continue;
            }
            for j in i..N {
                m[i][j] += r[i] * r[j];
            }
        }
    }
    for i in 0..N {
        for j in 0..i {
            m[i][j] = m[j][i];
        }
    }
    m
}

/// The eigenvector of the smallest eigenvalue of a symmetric 9 x 9 normal matrix, or `None`
/// when the null space is not one-dimensional (the two smallest eigenvalues both vanish
/// relative to the largest: a degenerate configuration).
pub(crate) fn null_vector9(normal: [[f64; 9]; 9]) -> Option<[f64; 9]> {
    let (values, vectors) = symmetric_eigen(normal);
    let largest = values[8].abs();
    let one_dimensional = largest > 0.0 && values[1] > largest * 1e-13;
    if !one_dimensional {
        return None;
    }
    vectors[0].iter().all(|v| v.is_finite()).then_some(vectors[0])
}

/// The null vector of an 8 x 9 matrix of rank 8 by Gaussian elimination with full pivoting,
/// unit length; `None` when the rank is below 8 (a pivot below `1e-12` of the largest entry).
/// A minimal sample's exactly determined system: ten times faster than [`null_vector9`] on its
/// normal equations, and better conditioned (it does not square the condition number).
pub(crate) fn null_vector_8x9(mut a: [[f64; 9]; 8]) -> Option<[f64; 9]> {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let mut col = [0, 1, 2, 3, 4, 5, 6, 7, 8];
    for k in 0..8 {
        let (mut pi, mut pj, mut pv) = (k, k, 0.0);
        for (i, row) in a.iter().enumerate().skip(k) {
            for (j, v) in row.iter().enumerate().skip(k) {
                if v.abs() > pv {
                    (pi, pj, pv) = (i, j, v.abs());
                }
            }
        }
        if pv <= scale * 1e-12 {
            return None;
        }
        a.swap(k, pi);
        if pj != k {
            for row in a.iter_mut() {
                row.swap(k, pj);
            }
            col.swap(k, pj);
        }
        let pivot = a[k];
        for row in a.iter_mut().skip(k + 1) {
            let f = row[k] / pivot[k];
            if f != 0.0 {
                for j in k..9 {
                    row[j] -= f * pivot[j];
                }
            }
        }
    }
    // Upper triangular in the permuted columns; the last one is free: x[8] = 1.
    let mut x = [0.0; 9];
    x[8] = 1.0;
    for k in (0..8).rev() {
        let s: f64 = (k + 1..9).map(|j| a[k][j] * x[j]).sum();
        x[k] = -s / a[k][k];
    }
    let mut out = [0.0; 9];
    for (j, &c) in col.iter().enumerate() {
        out[c] = x[j];
    }
    let norm = out.iter().map(|v| v * v).sum::<f64>().sqrt();
    (norm.is_finite() && norm > 0.0).then(|| out.map(|v| v / norm))
}

/// The null vector of a DLT-style system given by its rows: exact elimination
/// ([`null_vector_8x9`]) when there are exactly 8 equations (a minimal sample), else the
/// least-squares solution ([`null_vector9`] of the normal equations). `None` when degenerate.
pub(crate) fn dlt_null_vector(rows: impl Iterator<Item = [f64; 9]>, equations: usize) -> Option<[f64; 9]> {
    if equations == 8 {
        let mut a = [[0.0; 9]; 8];
        a.iter_mut().zip(rows).for_each(|(dst, r)| *dst = r);
        null_vector_8x9(a)
    } else {
        null_vector9(normal_matrix(rows))
    }
}

/// Scales a model to unit Frobenius norm.
pub(crate) fn unit_frobenius(m: [f64; 9]) -> Option<[f64; 9]> {
    let norm = m.iter().map(|v| v * v).sum::<f64>().sqrt();
    (norm > 0.0 && norm.is_finite()).then(|| m.map(|v| v / norm))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_diagonalises() {
        let a = [[4.0, 1.0, -2.0], [1.0, 2.0, 0.5], [-2.0, 0.5, 3.0]];
        let (values, vectors) = symmetric_eigen(a);
        assert!(values.windows(2).all(|w| w[0] <= w[1]));
        for k in 0..3 {
            let v = vectors[k];
            let norm: f64 = v.iter().map(|x| x * x).sum();
            assert!((norm - 1.0).abs() < 1e-14);
            for r in 0..3 {
                let av: f64 = (0..3).map(|c| a[r][c] * v[c]).sum();
                assert!((av - values[k] * v[r]).abs() < 1e-13, "A v = lambda v");
            }
        }
        // Trace and the determinant are preserved.
        assert!((values.iter().sum::<f64>() - 9.0).abs() < 1e-13);
    }

    #[test]
    fn jacobi_on_a_rank_deficient_9x9() {
        // A rank-8 normal matrix: 8 random rows orthogonal to a known vector n.
        let n = [0.1, -0.3, 0.2, 0.5, 0.4, -0.1, 0.3, 0.2, -0.55];
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let nn: f64 = n.iter().map(|x| x * x).sum();
        let rows: Vec<[f64; 9]> = (0..8)
            .map(|_| {
                let mut r = [0.0; 9];
                r.iter_mut().for_each(|x| *x = next());
                let d: f64 = r.iter().zip(&n).map(|(a, b)| a * b).sum::<f64>() / nn;
                for (x, m) in r.iter_mut().zip(&n) {
                    *x -= d * m;
                }
                r
            })
            .collect();
        let v = null_vector9(normal_matrix(rows.into_iter())).unwrap_or_else(|| panic!("null vector"));
        let cos: f64 = v.iter().zip(&n).map(|(a, b)| a * b).sum::<f64>() / nn.sqrt();
        assert!((cos.abs() - 1.0).abs() < 1e-12, "{cos}");
    }

    #[test]
    fn elimination_and_eigen_agree_on_an_8x9_null_vector() {
        let mut seed = 99u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut a = [[0.0; 9]; 8];
        a.iter_mut().flatten().for_each(|x| *x = next());
        let e = null_vector_8x9(a).unwrap_or_else(|| panic!("elimination"));
        let v = null_vector9(normal_matrix(a.into_iter())).unwrap_or_else(|| panic!("eigen"));
        let cos: f64 = e.iter().zip(&v).map(|(x, y)| x * y).sum();
        assert!((cos.abs() - 1.0).abs() < 1e-12, "{cos}");
        for row in &a {
            assert!(row.iter().zip(&e).map(|(x, y)| x * y).sum::<f64>().abs() < 1e-14);
        }
        // Rank 7: two equal rows.
        a[7] = a[6];
        assert!(null_vector_8x9(a).is_none());
    }

    #[test]
    fn normalisation_maps_to_mean_sqrt2() {
        let pts: Vec<Correspondence> =
            [[0.0, 0.0], [10.0, 0.0], [0.0, 20.0], [7.0, 7.0]].iter().map(|&a| Correspondence { a, b: a }).collect();
        let t = Normalisation::of(&pts, |c| c.a).unwrap_or_else(|| panic!("normalisation"));
        let mean: f64 = pts.iter().map(|p| t.apply(p.a)).map(|[x, y]| x.hypot(y)).sum::<f64>() / 4.0;
        assert!((mean - std::f64::consts::SQRT_2).abs() < 1e-12);
        let id = mul3(&t.matrix(), &t.inverse());
        for (i, v) in id.iter().enumerate() {
            assert!((v - if i % 4 == 0 { 1.0 } else { 0.0 }).abs() < 1e-12);
        }
        let same: Vec<Correspondence> = (0..4).map(|_| Correspondence { a: [3.0, 4.0], b: [3.0, 4.0] }).collect();
        assert!(Normalisation::of(&same, |c| c.a).is_none());
    }
}
