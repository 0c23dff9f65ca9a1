//! The homography estimator: a closed-form 4-point solver for minimal samples (the
//! Hartley-normalised DLT where a sample is close to degenerate), the DLT for least squares,
//! OpenCV's sample checks, and the forward reprojection error with a vectorised inlier count.

use super::linalg::{Normalisation, dlt_null_vector, mul3, unit_frobenius};
use super::points::Points;
use super::{Correspondence, Estimator, simd};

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
        let [c0, c1, c2, c3] = s else { return true };
        let (a, b) = ([c0.a, c1.a, c2.a, c3.a], [c0.b, c1.b, c2.b, c3.b]);
        let triangle = |p: &[[f64; 2]; 4], [i, j, k]: [usize; 3]| [p[i], p[j], p[k]];
        // The answer is "any triple collinear, or the triples disagree on flipping"; the
        // orientation test comes first because it rejects most random samples (those of a
        // wrong image pair: several draws per iteration) for half the arithmetic. Each test is
        // branch-free, since a random sample's outcome is unpredictable.
        let mut flipped = 0u32;
        for t in TRIPLES {
            flipped += u32::from(orientation(triangle(&a, t)) * orientation(triangle(&b, t)) < 0.0);
        }
        if flipped != 0 && flipped != 4 {
            return true;
        }
        let mut degenerate = false;
        for t in TRIPLES {
            degenerate |= collinear(triangle(&a, t)) | collinear(triangle(&b, t));
        }
        degenerate
    }

    fn fit(&self, points: &[Correspondence]) -> Option<[f64; 9]> {
        dlt(points)
    }

    fn fit_minimal(&self, sample: &[Correspondence]) -> Option<[f64; 9]> {
        four_point(sample).or_else(|| dlt(sample))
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

    /// The count of `residual_sq(h, c) <= thr_sq`, decision for decision, without its two
    /// divisions per correspondence where [`DivisionFree`] applies (always, in practice).
    fn count_inliers(&self, h: &[f64; 9], points: &Points, thr_sq: f64) -> usize {
        let exact = |i: usize| self.residual_sq(h, &points.get(i)) <= thr_sq;
        let Some(test) = DivisionFree::new(h, points, thr_sq) else {
            return (0..points.len()).filter(|&i| exact(i)).count();
        };
        let [ax, ay, bx, by] = points.columns();
        // `inliers` <= the exact count <= `maybe`; equal unless a point is undecided.
        let (inliers, maybe) = simd::widest(|| test.tally(points));
        if inliers == maybe {
            return inliers;
        }
        inliers
            + (0..ax.len())
                .filter(|&i| test.decide([ax[i], ay[i]], [bx[i], by[i]]) == (false, false) && exact(i))
                .count()
    }
}

/// The inlier test `residual_sq <= t²` multiplied through by `w² = (H a)₂²`, which needs no
/// division, with a margin on how far that can disagree with the divided form as computed.
///
/// - `U, V, w = H a` are the same floating-point operations in the same order as in
///   [`Homography::residual_sq`], so the same values. With `m = b.x w`, `du = U - m` (and `n`,
///   `dv` for y) this side computes `e' = du² + dv²` (with [`fma`] where the target has it,
///   which only removes roundings from the bound below); in exact arithmetic `e' = w² e*` with `e*`
///   the exact squared error, so for `w ≠ 0` the exact decision is the sign of `e' - t² w²`.
/// - Rounding (unit roundoff `u = 2⁻⁵³`, first order): `e'` is within
///   `4u e' + 2u (|du| |m| + |dv| |n|)` of `w² e*`, `t² w²` within `3u t² w²`, and `w²` times the
///   divided form's `e` (division, subtraction, squares, sum) within
///   `4u e' + 2u (|du| |U| + |dv| |V|)` of `w² e*`. As `|U| <= |du| (1 + u) + |m|` and
///   `2 |du| |m| <= du² + m²`, all this is below `12u e' + 3u t² w² + 2u w² (b.x² + b.y²)`, and
///   the second-order terms below `u² (e' + 8 w² |b|²)`.
/// - `margin = 2⁻⁴⁴ (e' + t² w² + w² max |b|²)` is over 40 times that. A point is a sure
///   inlier when `e' + margin < t² w²`, a sure outlier when `e' - margin > t² w²`: rearranged,
///   `e' (1 + r) < w² k_in` and `e' (1 - r) > w² k_out` with the constants of [`Self::new`],
///   whose own roundings the factor 40 covers. Otherwise the caller applies `residual_sq`.
/// - Ranges: [`Self::new`] declines (the caller then uses `residual_sq` throughout) unless
///   `t²`, `max |b|²` and the bound `max |w|` over the points are moderate, so that `w²`, `t² w²`
///   and `w² max |b|²` neither overflow nor lose precision; `FLOOR` on both sides puts `e'`
///   near underflow (or `w²` rounded to 0) on the undecided side, except that `w = 0` with `U`
///   or `V` nonzero is a sure outlier (the divided form gives `inf` or NaN: never an inlier).
///   Any NaN is undecided; `e' = inf` is a sure outlier (`e* >= 1e108`).
///
/// The undecided band is some `2⁻⁴⁴ max |b|²`, `4e-8` px² wide for 640 x 480 images: a random
/// point lands in it about once in `10¹²` tests. So the count is exactly the divided form's
/// (ties at the threshold included) and deterministic; `division_free_count_is_exact` checks
/// it on points placed at the threshold to within a few ulps.
#[derive(Debug, Clone, Copy)]
struct DivisionFree {
    h: [f64; 9],
    k_in: f64,
    k_out: f64,
}

impl DivisionFree {
    const R: f64 = 1.0 / (1u64 << 44) as f64;
    const FLOOR: f64 = 1e-250;

    fn new(h: &[f64; 9], points: &Points, thr_sq: f64) -> Option<Self> {
        let (b_sq, [x, y]) = (points.b_norm_sq_max(), points.a_abs_max());
        let w_max = h[6].abs() * x + h[7].abs() * y + h[8].abs();
        let moderate = (1e-20..=1e6).contains(&thr_sq) && b_sq <= 1e100 && w_max * w_max <= 1e200;
        moderate.then_some(DivisionFree {
            h: *h,
            k_in: thr_sq * (1.0 - Self::R) - Self::R * b_sq,
            k_out: thr_sq * (1.0 + Self::R) + Self::R * b_sq,
        })
    }

    /// `(sure inliers, all but the sure outliers)`.
    #[inline(always)]
    fn tally(&self, points: &Points) -> (usize, usize) {
        let [ax, ay, bx, by] = points.columns();
        let (mut inliers, mut maybe) = (0usize, 0usize);
        for i in 0..ax.len() {
            let (inlier, outlier) = self.decide([ax[i], ay[i]], [bx[i], by[i]]);
            inliers += usize::from(inlier);
            maybe += usize::from(!outlier);
        }
        (inliers, maybe)
    }

    /// `(sure inlier, sure outlier)`.
    #[inline(always)]
    fn decide(&self, [x, y]: [f64; 2], [bx, by]: [f64; 2]) -> (bool, bool) {
        let h = &self.h;
        let w = h[6] * x + h[7] * y + h[8];
        let u = h[0] * x + h[1] * y + h[2];
        let v = h[3] * x + h[4] * y + h[5];
        let (du, dv) = (fma(-bx, w, u), fma(-by, w, v));
        let e = fma(du, du, dv * dv);
        let w2 = w * w;
        let inlier = fma(e, 1.0 + Self::R, Self::FLOOR) < w2 * self.k_in;
        let outlier = e * (1.0 - Self::R) > fma(w2, self.k_out, Self::FLOOR);
        (inlier, outlier)
    }
}

/// `a b + c`, fused where the target has FMA (x86-64-v3, as `.cargo/config.toml` builds), else
/// rounded twice. Only for [`DivisionFree`]'s side of the test, whose error bound holds either
/// way (fusing removes a rounding); `H a` itself is never fused, as `residual_sq` is not.
#[inline(always)]
fn fma(a: f64, b: f64, c: f64) -> f64 {
    if cfg!(target_feature = "fma") { a.mul_add(b, c) } else { a * b + c }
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

/// The homography of a minimal sample in closed form, or `None` when one of its eight
/// triangles (four per image) is too thin for it, where the caller falls back to [`dlt`].
///
/// With the points centred per image (`p - c`, translation only), homogeneous `p₀..p₃` and
/// `M = [p₀ p₁ p₂]`, the projective basis map `P = M diag(λ)` with `M λ = p₃` sends the
/// canonical basis and `(1, 1, 1)` to the four points, so `H = P_b P_a⁻¹`. By Cramer's rule
/// `λ ∝ l = (det[p₃ p₁ p₂], det[p₀ p₃ p₂], det[p₀ p₁ p₃])`, twice the signed areas of three of
/// the sample's triangles, and `P_a⁻¹ ∝ diag(1 / l_a) adj(M_a)`, so that up to scale
/// `H ∝ M_b diag(l_b,i l_a,j l_a,k) adj(M_a)` ({i, j, k} = {0, 1, 2}): no division, no square
/// root, about 100 flops where the DLT's elimination takes some 700 and two `hypot` loops.
/// Then the centring is undone and `H` scaled as [`dlt`] scales it.
///
/// It is exact for exact points; with rounding it agrees with [`dlt`] to about `1e-13`
/// relative on well-spread samples (tested), which moves a correspondence across the
/// threshold only when its error is within some `1e-11` px of it. Its error grows as the
/// inverse of the smallest triangle's relative area; below `1e-5` of the squared spread the
/// full-pivoting DLT takes over (OpenCV's collinearity check has already rejected the
/// degenerate samples by then).
pub(crate) fn four_point(s: &[Correspondence]) -> Option<[f64; 9]> {
    const THIN: f64 = 1e-5;
    let [s0, s1, s2, s3] = s else { return None };
    let s = [s0, s1, s2, s3];
    let centred = |side: fn(&Correspondence) -> [f64; 2]| {
        let p = s.map(side);
        let c = [(p[0][0] + p[1][0] + p[2][0] + p[3][0]) * 0.25, (p[0][1] + p[1][1] + p[2][1] + p[3][1]) * 0.25];
        (c, p.map(|[x, y]| [x - c[0], y - c[1]]))
    };
    let (ca, pa) = centred(|c| c.a);
    let (cb, pb) = centred(|c| c.b);
    let areas = |p: &[[f64; 2]; 4]| {
        [orientation([p[3], p[1], p[2]]), orientation([p[0], p[3], p[2]]), orientation([p[0], p[1], p[3]])]
    };
    let (la, lb) = (areas(&pa), areas(&pb));
    // The fourth triangle, det[p₀ p₁ p₂], is l₀ + l₁ + l₂ (as λ₀ + λ₁ + λ₂ = 1).
    let thin = |p: &[[f64; 2]; 4], l: &[f64; 3]| {
        let spread = p.iter().map(|[x, y]| x * x + y * y).fold(0.0, f64::max);
        let smallest = l.iter().map(|v| v.abs()).fold((l[0] + l[1] + l[2]).abs(), f64::min);
        // Also true for NaN.
        smallest.partial_cmp(&(THIN * spread)) != Some(std::cmp::Ordering::Greater)
    };
    if thin(&pa, &la) || thin(&pb, &lb) {
        return None;
    }
    let d = [lb[0] * la[1] * la[2], lb[1] * la[0] * la[2], lb[2] * la[0] * la[1]];
    // adj(M_a): row i gives det of M_a with column i replaced by the argument.
    let adj = |[x1, y1]: [f64; 2], [x2, y2]: [f64; 2]| [y1 - y2, x2 - x1, x1 * y2 - x2 * y1];
    let rows = [adj(pa[1], pa[2]), adj(pa[2], pa[0]), adj(pa[0], pa[1])];
    let g = [0, 1, 2].map(|i| rows[i].map(|v| d[i] * v));
    let mut h = [0.0; 9];
    for c in 0..3 {
        let r0 = pb[0][0] * g[0][c] + pb[1][0] * g[1][c] + pb[2][0] * g[2][c];
        let r1 = pb[0][1] * g[0][c] + pb[1][1] * g[1][c] + pb[2][1] * g[2][c];
        let r2 = g[0][c] + g[1][c] + g[2][c];
        // Undo the centring of b: H <- T_b⁻¹ H.
        h[c] = r0 + cb[0] * r2;
        h[3 + c] = r1 + cb[1] * r2;
        h[6 + c] = r2;
    }
    // Undo the centring of a: H <- H T_a.
    for r in 0..3 {
        h[r * 3 + 2] -= ca[0] * h[r * 3] + ca[1] * h[r * 3 + 1];
    }
    // Scaled as `scale_like_dlt` scales, with one division and no square root in the usual
    // case: `|H[8]| > 1e-9 |H|` compared squared.
    let norm_sq: f64 = h.iter().map(|v| v * v).sum();
    if !(norm_sq > 0.0 && norm_sq.is_finite()) {
        return None;
    }
    if h[8] * h[8] > 1e-18 * norm_sq {
        let r = 1.0 / h[8];
        let mut h = h.map(|v| v * r);
        h[8] = 1.0;
        Some(h)
    } else {
        scale_like_dlt(h)
    }
}

/// `H[8] = 1` unless `H[8]` is negligible (below `1e-9` of the Frobenius norm), then unit
/// Frobenius norm; `None` for a zero or non-finite matrix.
pub(crate) fn scale_like_dlt(h: [f64; 9]) -> Option<[f64; 9]> {
    let h = unit_frobenius(h)?;
    if h[8].abs() > 1e-9 { Some(h.map(|v| v / h[8])) } else { Some(h) }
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
    let hn = dlt_null_vector(rows, 2 * points.len())?;
    scale_like_dlt(mul3(&mul3(&tb.inverse(), &hn), &ta.matrix()))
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

    /// Uniform points in 640 x 480 from a 64-bit LCG (no dependency on the sampler).
    fn lcg_points(seed: u64) -> impl FnMut() -> [f64; 2] {
        let mut state = seed;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        move || [640.0 * next(), 480.0 * next()]
    }

    #[test]
    fn four_point_gives_the_homography() {
        let a = [[10.0, 20.0], [600.0, 15.0], [580.0, 470.0], [30.0, 450.0]];
        let pts: Vec<Correspondence> = a.iter().map(|&a| Correspondence { a, b: apply(&H, a) }).collect();
        let h = four_point(&pts).unwrap_or_else(|| panic!("no model"));
        for (got, want) in h.iter().zip(&H) {
            assert!((got - want).abs() < 1e-10 * 12.0, "{h:?}");
        }
        for p in &pts {
            assert!(Homography.residual_sq(&h, p) < 1e-18);
        }
    }

    #[test]
    fn four_point_agrees_with_dlt_on_random_samples() {
        // Wrong-pair samples: both sides random, so the homographies are wild (w changes sign
        // inside the image), the hardest case for agreement.
        let mut point = lcg_points(7);
        let (mut compared, mut thin, mut worst) = (0, 0, 0.0f64);
        while compared < 20_000 {
            let s: Vec<Correspondence> = (0..4).map(|_| Correspondence { a: point(), b: point() }).collect();
            if Homography.reject_sample(&s) {
                continue;
            }
            let Some(d) = dlt(&s) else { continue };
            let Some(f) = four_point(&s) else {
                thin += 1;
                continue;
            };
            // Both are scaled alike (H[8] = 1 or unit norm); compare directions.
            let norm = |h: &[f64; 9]| h.iter().map(|v| v * v).sum::<f64>().sqrt();
            let (nd, nf) = (norm(&d), norm(&f));
            let diff = d.iter().zip(&f).map(|(x, y)| (x / nd - y / nf).powi(2)).sum::<f64>().sqrt();
            worst = worst.max(diff);
            compared += 1;
        }
        // The DLT fallback takes over for under 1 % of them.
        assert!(thin * 100 < compared, "{thin} thin samples");
        assert!(worst < 1e-9, "worst relative difference {worst:e}");
    }

    #[test]
    fn division_free_count_is_exact() {
        let mut point = lcg_points(11);
        let t = 8.0f64;
        let mut models = vec![H, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]];
        // A model whose line w = 0 crosses the image (x = 320).
        models.push([1.0, 0.2, 3.0, -0.1, 1.0, 5.0, 1.0 / 320.0, 0.0, -1.0]);
        while models.len() < 40 {
            let s: Vec<Correspondence> = (0..4).map(|_| Correspondence { a: point(), b: point() }).collect();
            if !Homography.reject_sample(&s) {
                models.extend(Homography.fit_minimal(&s));
            }
        }
        let (mut undecided_near, mut undecided_random) = (0, 0);
        for h in &models {
            // Points at the threshold to within a few ulps (some exactly at it after
            // rounding), random points, points on the w = 0 line and points mapped exactly.
            let mut data = Vec::new();
            let mut random = Vec::new();
            for k in 0..600 {
                let a = point();
                let angle = k as f64 * 0.37;
                let r = t * (1.0 + ((k % 17) as f64 - 8.0) * f64::EPSILON);
                let p = apply(h, a);
                data.push(Correspondence { a, b: [p[0] + r * angle.cos(), p[1] + r * angle.sin()] });
                data.push(Correspondence { a, b: point() });
                random.extend([false, true]);
                if k % 50 == 0 {
                    data.push(Correspondence { a, b: p });
                    random.push(false);
                }
            }
            data.push(Correspondence { a: [320.0, 100.0], b: [1.0, 2.0] });
            data.push(Correspondence { a: [0.0, 0.0], b: [0.0, 0.0] });
            let points = Points::new(&data);
            let exact = data.iter().filter(|c| Homography.residual_sq(h, c) <= t * t).count();
            assert_eq!(Homography.count_inliers(h, &points, t * t), exact, "{h:?}");
            let test = DivisionFree::new(h, &points, t * t).unwrap_or_else(|| panic!("declined {h:?}"));
            for (c, &random) in data.iter().zip(&random) {
                let (inlier, outlier) = test.decide(c.a, c.b);
                let truth = Homography.residual_sq(h, c) <= t * t;
                assert!(!(inlier && outlier));
                assert!(!inlier || truth, "sure inlier that is not: {c:?}");
                assert!(!outlier || !truth, "sure outlier that is not: {c:?}");
                let undecided = usize::from(!inlier && !outlier);
                (undecided_near, undecided_random) = if random {
                    (undecided_near, undecided_random + undecided)
                } else {
                    (undecided_near + undecided, undecided_random)
                };
            }
            // The AVX-512 build of the loop (where the CPU has it) and the baseline agree.
            assert_eq!(test.tally(&points), simd::widest(|| test.tally(&points)));
        }
        // The fallback is exercised by the points within ulps of the threshold, and never
        // needed for random ones.
        assert!(undecided_near > 0 && undecided_random == 0, "{undecided_near}, {undecided_random} undecided");
        // Out of range (a huge threshold): declined, and the count is still exact.
        let data: Vec<Correspondence> = (0..50).map(|_| Correspondence { a: point(), b: point() }).collect();
        let points = Points::new(&data);
        assert!(DivisionFree::new(&H, &points, 1e12).is_none());
        assert_eq!(Homography.count_inliers(&H, &points, 1e12), 50);
    }

    #[test]
    fn sample_checks_equal_the_reference_formulation() {
        // OpenCV's order: collinearity of each triple first, then the orientation count.
        let reference = |s: &[Correspondence]| {
            let mut flipped = 0;
            for t in [[0, 1, 2], [1, 2, 3], [0, 2, 3], [0, 1, 3]] {
                let (pa, pb) = (t.map(|i: usize| s[i].a), t.map(|i: usize| s[i].b));
                if collinear(pa) || collinear(pb) {
                    return true;
                }
                flipped += usize::from(orientation(pa) * orientation(pb) < 0.0);
            }
            flipped != 0 && flipped != 4
        };
        let mut point = lcg_points(3);
        let mut rejected = 0;
        for k in 0..20_000 {
            let mut s: Vec<Correspondence> = (0..4).map(|_| Correspondence { a: point(), b: point() }).collect();
            // Some with a repeated or collinear point.
            if k % 7 == 0 {
                s[3].a = s[1].a;
            }
            if k % 11 == 0 {
                s[2].b = [0.5 * (s[0].b[0] + s[1].b[0]), 0.5 * (s[0].b[1] + s[1].b[1])];
            }
            assert_eq!(Homography.reject_sample(&s), reference(&s), "{s:?}");
            rejected += usize::from(reference(&s));
        }
        assert!(rejected > 10_000 && rejected < 20_000, "{rejected}");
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
