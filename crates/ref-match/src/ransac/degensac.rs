//! The homography verifier of pydegensac 0.3.0 (`pydegensac.findHomography` with its default
//! `error_type="sampson"` and `symmetric_error_check=True`), the one RoRD's evaluation runs,
//! written from its published algorithm and checked against the library itself
//! (`tests/pydegensac.rs`).
//!
//! What makes it differ from [`super::consensus`]:
//! - **Error**: the Sampson error of the homography (first-order geometric error in both
//!   images), in pixels², against `threshold²`; and a **symmetric check**: a model's inliers
//!   whose larger one-way transfer error (`max(|H a - b|, |H⁻¹ b - a|)`) exceeds 3 x threshold
//!   do not count, neither for accepting a model nor in the final inlier set.
//! - **Score**: MSAC, `Σ max(0, 1 - e / (2.25 th²))`; a model replaces the best one only when
//!   it scores strictly more and keeps at least as many symmetric-check inliers.
//! - **Samples**: 4 indices from a swap pool that persists across draws, driven by the 4.3BSD
//!   `random()` (TYPE_3 additive generator) seeded once with the seed's low 32 bits, as the
//!   library seeds it; rejected when the orientations of the four points disagree between
//!   the images, when the 8 x 9 system in raw pixel coordinates is not of rank 8, or when the
//!   model is close to singular (`|det H| < 0.01 H₃₃³`). No collinearity test.
//! - **Local optimisation** (LO-RANSAC, from the 50th sample on, for each new best sample, and
//!   once at the end if none ran): a least-squares fit on the points within 8 x th² of the best
//!   sample, then 10 inner RANSAC rounds on subsets of `min(n / 2, 12)` of its inliers, each
//!   refined by 4 least-squares fits at shrinking thresholds (8, 6.5, 5, 3.5 x th²); an inner
//!   run that reaches an inlier set another run already produced stops.
//! - **Stopping**: `ceil(log(1 - conf) / log(1 - Π (I + 1 - i) / (N - i)))` over the best
//!   model's inlier count `I`, lowered only when a new best model is accepted.
//! - **No final refit**: the model is the best one found.
//!
//! The query image is pydegensac's first image (`pts1`), the reference its second.
//!
//! Two behaviours of pydegensac's C code are reproduced because they change results: its
//! least squares on exactly four points returns a dead model (see [`DEAD_FOUR_POINT_FIT`]), and
//! the symmetric check of a locally optimised model counts over the inliers of whatever the
//! error buffer the LO step started in holds by then (a pointer rotation; modelled by
//! [`Run`]'s buffers). Minimal samples use its Gauss-Jordan elimination with partial
//! pivoting, so the same samples are rejected as rank-deficient.
//!
//! Known differences, at rounding level: least-squares fits on more than four points solve
//! the same normalised system with our Jacobi eigensolver (pydegensac: LAPACK `dsyev`). Where
//! that system is rank-deficient (SIFT's duplicate keypoints), the two pick different vectors
//! of the null space, and the local optimisation can go elsewhere: on 240 real benchmark pairs
//! the inlier sets are identical on 238 (`docs/benchmarks.md`).

use super::Correspondence;
use super::homography::scale_like_dlt;
use super::linalg::{Normalisation, mul3, normal_matrix, symmetric_eigen, transpose3};
use std::collections::HashMap;

/// pydegensac's constants: LO starts at sample 50, 10 inner rounds, 4 refinement fits.
const LO_START: u32 = 50;
const INNER_ROUNDS: usize = 10;
const REFINEMENTS: usize = 4;
/// The refinement's widest threshold, `TC x th`, and the factor of its least-squares sets.
const TC: f64 = 4.0;
const LSQ_WIDEN: f64 = 2.0;
/// The symmetric check's threshold, in multiples of the pixel threshold.
const SYMMETRIC_FACTOR: f64 = 3.0;
const MAX_SAMPLES: u32 = 1_000_000;

/// The 4.3BSD `random()`: TYPE_3, 31 words, separation 3, 310 warm-up draws.
pub(crate) struct BsdRandom {
    table: [u32; 31],
    front: usize,
    rear: usize,
}

impl BsdRandom {
    pub(crate) fn new(seed: u32) -> Self {
        // Park-Miller by Schrage's method on 32-bit signed words; 4.3BSD substitutes a
        // constant for a zero word so the sequence cannot stick at zero.
        let step = |x: i32| -> i32 {
            let x = if x == 0 { 123_459_876 } else { x };
            let (hi, lo) = (x / 127_773, x % 127_773);
            let x = 16_807 * lo - 2_836 * hi;
            if x < 0 { x + 0x7fff_ffff } else { x }
        };
        let mut table = [0u32; 31];
        table[0] = seed;
        for i in 1..31 {
            table[i] = step(table[i - 1] as i32) as u32;
        }
        let mut r = BsdRandom { table, front: 3, rear: 0 };
        for _ in 0..310 {
            r.next();
        }
        r
    }

    /// The next value in `[0, 2³¹)`.
    pub(crate) fn next(&mut self) -> u32 {
        self.table[self.front] = self.table[self.front].wrapping_add(self.table[self.rear]);
        let v = self.table[self.front] >> 1;
        self.front = (self.front + 1) % 31;
        self.rear = (self.rear + 1) % 31;
        v
    }

    /// Moves `size` random elements of `pool` to its end (a partial Fisher-Yates shuffle from
    /// the back, as pydegensac's `randsubset`) and returns them.
    fn subset<'a>(&mut self, pool: &'a mut [u32], size: usize) -> &'a [u32] {
        let n = pool.len();
        for i in 0..size {
            let s = self.next() as usize % (n - i);
            pool.swap(s, n - i - 1);
        }
        &pool[n - size..]
    }
}

/// An inlier count and MSAC score.
#[derive(Debug, Clone, Copy, Default)]
struct Score {
    inliers: usize,
    msac: f64,
    /// Inliers that pass the symmetric check (set only where it is evaluated).
    symmetric: usize,
}

/// Score of errors `e` at threshold `th` (pixels²): the count of `e <= th` and the MSAC gain,
/// summed in pydegensac's order (four partial sums).
fn score(e: &[f64], th: f64) -> Score {
    let inv = 1.0 / (th * 9.0 / 4.0);
    let gain = |v: f64| (1.0 - v * inv).max(0.0);
    let mut j = [0.0f64; 4];
    let mut inliers = 0;
    let n4 = e.len() & !3;
    for (i, &v) in e.iter().enumerate() {
        j[if i < n4 { i % 4 } else { 0 }] += gain(v);
        inliers += usize::from(v <= th);
    }
    Score { inliers, msac: (j[0] + j[1]) + (j[2] + j[3]), symmetric: 0 }
}

fn within(e: &[f64], th: f64) -> Vec<u32> {
    e.iter().enumerate().filter(|(_, v)| **v <= th).map(|(i, _)| i as u32).collect()
}

/// A homography in pydegensac's layout: `h` (row-major) with `a ~ hᵀ b` (`a`: first image).
type H = [f64; 9];

/// The Sampson error of `h` for each correspondence, pixels².
fn sampson(h: &H, points: &[Correspondence], out: &mut Vec<f64>) {
    out.clear();
    out.extend(points.iter().map(|c| {
        let ([x1, y1], [x2, y2]) = (c.a, c.b);
        let w = h[2] * x2 + h[5] * y2 + h[8];
        let r1 = h[0] * x2 + h[3] * y2 + h[6] - x1 * w;
        let r2 = h[1] * x2 + h[4] * y2 + h[7] - y1 * w;
        let (a, b, cc) = (h[0] - h[2] * x1, h[3] - h[5] * x1, -w);
        let (d, e) = (h[1] - h[2] * y1, h[4] - h[5] * y1);
        // rᵀ (J Jᵀ)⁻¹ r with J = [[a, b, c, 0], [d, e, 0, c]].
        let (s11, s22, s12) = (a * a + b * b + cc * cc, cc * cc + d * d + e * e, a * d + b * e);
        let v = (r1 * r1 * s22 - 2.0 * r1 * r2 * s12 + r2 * r2 * s11) / (s11 * s22 - s12 * s12);
        if v.is_nan() { f64::INFINITY } else { v }
    }));
}

/// The two maps of the symmetric check for model `h`: `G = hᵀ` (maps `b` to `a`) and `G⁻¹`;
/// `None` when `G` is singular (every correspondence then fails the check).
fn transfer_maps(h: &H) -> Option<([f64; 9], [f64; 9])> {
    let g = transpose3(h);
    inverse3(&g).map(|gi| (g, gi))
}

/// `max(|G⁻¹ a - b|, |G b - a|)` in pixels for the maps of [`transfer_maps`], with
/// pydegensac's `1e-10` added to each projective denominator.
fn symmetric_error(maps: &Option<([f64; 9], [f64; 9])>, c: &Correspondence) -> f64 {
    let Some((g, gi)) = maps else { return f64::INFINITY };
    let project = |m: &[f64; 9], [x, y]: [f64; 2]| {
        let w = m[6] * x + m[7] * y + m[8] + 1e-10;
        [(m[0] * x + m[1] * y + m[2]) / w, (m[3] * x + m[4] * y + m[5]) / w]
    };
    let (fa, bb) = (project(gi, c.a), project(g, c.b));
    let d1 = (c.b[0] - fa[0]).powi(2) + (c.b[1] - fa[1]).powi(2);
    let d2 = (c.a[0] - bb[0]).powi(2) + (c.a[1] - bb[1]).powi(2);
    let v = d1.max(d2).sqrt();
    if v.is_nan() { f64::INFINITY } else { v }
}

fn inverse3(m: &[f64; 9]) -> Option<[f64; 9]> {
    let c = [
        m[4] * m[8] - m[5] * m[7],
        m[5] * m[6] - m[3] * m[8],
        m[3] * m[7] - m[4] * m[6],
        m[2] * m[7] - m[1] * m[8],
        m[0] * m[8] - m[2] * m[6],
        m[1] * m[6] - m[0] * m[7],
        m[1] * m[5] - m[2] * m[4],
        m[2] * m[3] - m[0] * m[5],
        m[0] * m[4] - m[1] * m[3],
    ];
    let det = m[0] * c[0] + m[1] * c[1] + m[2] * c[2];
    (det != 0.0 && det.is_finite()).then(|| [c[0], c[3], c[6], c[1], c[4], c[7], c[2], c[5], c[8]].map(|v| v / det))
}

fn det3(m: &[f64; 9]) -> f64 {
    m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6])
}

/// pydegensac's `HcloseToSingular`: `|det h / t³| < 0.01`, `t = h₃₃` (or a thousandth of the
/// Frobenius norm where `h₃₃ = 0`).
fn close_to_singular(h: &H) -> bool {
    let mut t = h[8];
    if t == 0.0 {
        t = 0.001 * h.iter().map(|v| v * v).sum::<f64>().sqrt();
    }
    (det3(h) / (t * t * t)).abs() < 1e-2
}

/// Whether the sample's orientations agree between the images: for each pair of its points,
/// the other two lie on the same sides of the line through the pair in both images.
fn orientations_agree(s: &[Correspondence; 4]) -> bool {
    let cross = |p: [f64; 2], q: [f64; 2]| [p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]];
    let side = |l: [f64; 3], p: [f64; 2]| l[0] * p[0] + l[1] * p[1] + l[2];
    for (i, j, k, m) in [(0, 1, 2, 3), (2, 3, 0, 1)] {
        let la = cross(s[i].a, s[j].a);
        let lb = cross(s[i].b, s[j].b);
        if side(la, s[k].a) * side(lb, s[k].b) < 0.0 || side(la, s[m].a) * side(lb, s[m].b) < 0.0 {
            return false;
        }
    }
    true
}

/// The two rows of the linear system `a x hᵀ b = 0` of one correspondence, in pydegensac's
/// raw pixel coordinates (`h` in its layout).
fn rows_of(c: &Correspondence) -> [[f64; 9]; 2] {
    let ([x1, y1], [x2, y2]) = (c.a, c.b);
    [[x2, 0.0, -x1 * x2, y2, 0.0, -x1 * y2, 1.0, 0.0, -x1], [0.0, x2, -y1 * x2, 0.0, y2, -y1 * y2, 0.0, 1.0, -y1]]
}

/// The null space of the 8 x 9 system of four correspondences as pydegensac's `nullspace`
/// computes it: Gauss-Jordan elimination with partial pivoting, a column whose pivot is below
/// `1e-12` (absolute) free. Returns the first null vector (the first free variable set to 1,
/// the others 0) and the null space's dimension, which a minimal sample needs to be 1.
fn null_space(four: &[Correspondence; 4]) -> ([f64; 9], usize) {
    let mut m = [[0.0f64; 9]; 9]; // eight equations and a zero row
    for (k, c) in four.iter().enumerate() {
        let [r0, r1] = rows_of(c);
        m[2 * k] = r0;
        m[2 * k + 1] = r1;
    }
    let (mut pivots, mut free) = (Vec::with_capacity(9), Vec::with_capacity(9));
    let mut i = 0;
    for j in 0..9 {
        let mut max = i;
        let mut pivot = if i < 9 { m[i][j].abs() } else { 0.0 };
        for (k, row) in m.iter().enumerate().skip(i + 1) {
            if pivot < row[j].abs() {
                (pivot, max) = (row[j].abs(), k);
            }
        }
        if i >= 9 || pivot < 1e-12 {
            free.push(j);
            for row in m.iter_mut().skip(i) {
                row[j] = 0.0;
            }
            continue;
        }
        pivots.push(j);
        m.swap(i, max);
        let p = m[i][j];
        for v in &mut m[i][j..] {
            *v /= p;
        }
        let prow = m[i];
        for (k, row) in m.iter_mut().enumerate() {
            if k != i {
                let f = row[j];
                for l in j..9 {
                    row[l] -= f * prow[l];
                }
            }
        }
        i += 1;
    }
    let mut x = [0.0; 9];
    if let Some(&j) = free.first() {
        for (l, &pc) in pivots.iter().enumerate() {
            x[pc] = -m[l][j];
        }
        x[j] = 1.0;
    }
    (x, free.len())
}

/// The minimal solution in raw pixel coordinates, `None` when the system's rank is not 8.
fn minimal(s: &[Correspondence; 4]) -> Option<H> {
    let (h, nullity) = null_space(s);
    (nullity == 1).then_some(h)
}

/// What pydegensac 0.3.0's `u2h` returns for exactly four points: its four-point branch
/// transposes the 8 x 9 system as if it were 9 x 9 (reading past the 72 values it wrote), and
/// the null space of that matrix is, measured through ctypes on 175 random four-point subsets
/// of real benchmark pairs, `h = (0, ..., 0, 1)` to within 3e-308 relative: the model that maps
/// every point to the origin, with no inliers. Its local optimisation therefore never gains
/// from a four-point fit (inner rounds on 8 or 9 inliers, refinements down to 4), and this
/// verifier does the same.
const DEAD_FOUR_POINT_FIT: H = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

/// Least squares on the correspondences `idx` (pydegensac's `u2h`): for exactly 4
/// [`DEAD_FOUR_POINT_FIT`], as pydegensac returns; for more, the Hartley-normalised algebraic
/// least squares (the eigenvector of the smallest eigenvalue of the normal equations). `None`
/// for fewer than 4 points or when every point of an image coincides.
fn least_squares(points: &[Correspondence], idx: &[u32]) -> Option<H> {
    match idx.len() {
        0..4 => return None,
        4 => return Some(DEAD_FOUR_POINT_FIT),
        _ => {}
    }
    let owned: Vec<Correspondence> = idx.iter().map(|&i| points[i as usize]).collect();
    let na = Normalisation::of(&owned, |c| c.a)?;
    let nb = Normalisation::of(&owned, |c| c.b)?;
    let normalised = owned.iter().map(|c| Correspondence { a: na.apply(c.a), b: nb.apply(c.b) });
    let (_, vectors) = symmetric_eigen(normal_matrix(normalised.flat_map(|c| rows_of(&c))));
    // `a ~ G b` with G = hᵀ: G = T_a⁻¹ G_n T_b.
    let gn = transpose3(&vectors[0]);
    let g = mul3(&mul3(&na.inverse(), &gn), &nb.matrix());
    g.iter().all(|v| v.is_finite()).then(|| transpose3(&g))
}

fn nsamples(inliers: usize, n: usize, conf: f64) -> u32 {
    let mut a = 1.0;
    for i in 0..4 {
        a *= (inliers as f64 - i as f64) / (n as f64 - i as f64);
    }
    if a < f64::EPSILON {
        return MAX_SAMPLES;
    }
    let a = 1.0 - a;
    if a < f64::EPSILON {
        return 1;
    }
    let b = (1.0 - conf).ln() / a.ln();
    if b > f64::from(MAX_SAMPLES) { MAX_SAMPLES } else { b.ceil() as u32 }
}

/// A model with its errors and score.
#[derive(Clone)]
struct Model {
    h: H,
    errors: Vec<f64>,
    score: Score,
}

struct Run<'a> {
    points: &'a [Correspondence],
    th: f64,
    sym_th: f64,
    rng: BsdRandom,
    /// Inlier sets the refinements reached, with the refinement run that reached each first.
    seen: HashMap<Vec<u32>, u32>,
    run_id: u32,
    /// pydegensac's four error buffers and its five pointers into them (`errs[0..5]`), kept
    /// for one effect on results: a locally optimised model's symmetric check counts over the
    /// inliers of whatever the buffer the LO step started in holds by then (see the module
    /// docs). Everything else is computed from the models themselves.
    buffers: [Vec<f64>; 4],
    slot: [usize; 5],
}

impl Run<'_> {
    fn model(&self, h: H) -> Model {
        let mut errors = Vec::with_capacity(self.points.len());
        sampson(&h, self.points, &mut errors);
        let score = score(&errors, self.th);
        Model { h, errors, score }
    }

    /// Records that pydegensac's error buffer `buffer` now holds `errors`.
    fn put(&mut self, buffer: usize, errors: &[f64]) {
        self.buffers[buffer].clear();
        self.buffers[buffer].extend_from_slice(errors);
    }

    /// Inliers (at `th`, by `errors`) whose symmetric error under `h` passes the check.
    fn symmetric_inliers(&self, h: &H, errors: &[f64]) -> usize {
        let maps = transfer_maps(h);
        errors
            .iter()
            .zip(self.points)
            .filter(|(e, c)| **e <= self.th && symmetric_error(&maps, c) <= self.sym_th)
            .count()
    }

    /// Iterated least squares from `start` (pydegensac's `exp_iterHcustom`): `None` when it
    /// reaches an inlier set another run reached first, or has under 4 inliers.
    fn refine(&mut self, start: Model) -> Option<Model> {
        self.run_id += 1;
        let id = self.run_id;
        let th = self.th;
        if start.score.inliers < 4 {
            return None;
        }
        let mut scratch = self.slot[1];
        let mut ths = TC * th;
        let step = (ths - th) / REFINEMENTS as f64;
        let mut h = least_squares(self.points, &within(&start.errors, th * LSQ_WIDEN)).unwrap_or(start.h);
        let mut best = start;
        for k in 0..=REFINEMENTS {
            let m = self.model(h);
            self.put(scratch, &m.errors);
            if k == REFINEMENTS {
                if best.score.msac < m.score.msac {
                    best = m;
                    (self.slot[1], self.slot[0]) = (self.slot[0], scratch);
                }
                break;
            }
            let set = within(&m.errors, th);
            match self.seen.get(&set) {
                Some(&other) if other != id => return None,
                Some(_) => {}
                None => {
                    self.seen.insert(set, id);
                }
            }
            let wide = within(&m.errors, ths * LSQ_WIDEN);
            if best.score.msac < m.score.msac {
                best = m;
                (self.slot[1], self.slot[0]) = (self.slot[0], scratch);
                scratch = self.slot[1];
            }
            if wide.len() < 4 {
                return Some(best);
            }
            h = least_squares(self.points, &wide).unwrap_or(h);
            ths -= step;
        }
        Some(best)
    }

    /// Local optimisation from the errors of the best sample (pydegensac's LO step with its
    /// inner RANSAC `exp_inHranicustom`), and whether its model replaces `best`: it scores
    /// more, is not close to singular and keeps at least as many symmetric-check inliers.
    /// `current`: the model of this iteration's sample, which pydegensac's least-squares step
    /// leaves in place when it has under 4 points.
    fn local_optimisation(&mut self, current: &H, best: &Option<Model>) -> Option<Model> {
        let th = self.th;
        let started_in = self.slot[0];
        let h =
            least_squares(self.points, &within(&self.buffers[self.slot[4]], TC * th * LSQ_WIDEN)).unwrap_or(*current);
        let first = self.model(h);
        self.put(started_in, &first.errors);
        let mut inliers = within(&first.errors, th);
        let found = self.inner_ransac(&mut inliers);
        let mut lo = found?;
        let floor = best.as_ref().map_or(0.0, |b| b.score.msac);
        if floor >= lo.score.msac || close_to_singular(&lo.h) {
            return None;
        }
        lo.score.symmetric = self.symmetric_inliers(&lo.h, &self.buffers[started_in]);
        if lo.score.symmetric < best.as_ref().map_or(0, |b| b.score.symmetric) {
            return None;
        }
        self.slot.swap(0, 3);
        Some(lo)
    }

    /// pydegensac's `exp_inHranicustom`: 10 rounds of least squares on random subsets of
    /// `inliers` (shuffled in place), each refined; the best refined model.
    fn inner_ransac(&mut self, inliers: &mut [u32]) -> Option<Model> {
        if inliers.len() < 8 {
            return None;
        }
        let size = (inliers.len() / 2).min(12);
        self.slot.swap(2, 0);
        let mut best: Option<Model> = None;
        for _ in 0..INNER_ROUNDS {
            let subset = self.rng.subset(inliers, size).to_vec();
            let Some(h) = least_squares(self.points, &subset) else { continue };
            let start = self.model(h);
            self.put(self.slot[0], &start.errors);
            self.slot[4] = self.slot[0];
            if let Some(m) = self.refine(start)
                && best.as_ref().map_or(0.0, |b| b.score.msac) < m.score.msac
            {
                best = Some(m);
                self.slot.swap(2, 0);
            }
        }
        self.slot.swap(2, 0);
        best
    }
}

/// The result of [`verify`]: the homography mapping query to reference points (pydegensac's
/// returned `H`), the inliers, and the samples drawn.
pub(crate) struct Outcome {
    pub h: [f64; 9],
    pub inliers: Vec<u32>,
    pub samples: u32,
}

/// pydegensac 0.3.0's `findHomography(a, b, threshold_px, confidence, max_iterations,
/// seed=seed)` with its defaults otherwise. `None` when no sample gives a model.
pub(crate) fn verify(
    points: &[Correspondence],
    threshold_px: f64,
    confidence: f64,
    max_iterations: u32,
    seed: u32,
) -> Option<Outcome> {
    let n = points.len();
    if n < 4 {
        return None;
    }
    let mut run = Run {
        points,
        th: threshold_px * threshold_px,
        sym_th: SYMMETRIC_FACTOR * threshold_px,
        rng: BsdRandom::new(seed),
        seen: HashMap::new(),
        run_id: 0,
        buffers: std::array::from_fn(|_| vec![f64::INFINITY; n]),
        slot: [0, 1, 2, 3, 3],
    };
    let mut pool: Vec<u32> = (0..n as u32).collect();
    let mut best: Option<Model> = None;
    let mut best_sample = 0.0f64; // the best sample's MSAC score (its errors: buffer `slot[4]`)
    let mut best_sample_inliers = 0usize;
    let (mut samples, mut max_samples, mut lo_runs) = (0u32, max_iterations, 0u32);
    let mut last: Option<H> = None;
    while samples < max_samples {
        samples += 1;
        let idx = run.rng.subset(&mut pool, 4);
        let s = [points[idx[3] as usize], points[idx[2] as usize], points[idx[1] as usize], points[idx[0] as usize]];
        if !orientations_agree(&s) {
            continue;
        }
        let Some(h) = minimal(&s) else { continue };
        if close_to_singular(&h) {
            continue;
        }
        last = Some(h);
        let mut m = run.model(h);
        let score = m.score; // its count and MSAC score, for the LO bookkeeping below
        let d = run.slot[0];
        run.put(d, &m.errors);
        let mut new_best = false;
        if best.as_ref().map_or(0.0, |b| b.score.msac) < m.score.msac {
            m.score.symmetric = run.symmetric_inliers(&m.h, &m.errors);
            if m.score.symmetric < best.as_ref().map_or(0, |b| b.score.symmetric) {
                continue;
            }
            run.slot.swap(0, 3);
            best = Some(m);
            new_best = true;
        }
        let mut optimise = false;
        if best_sample < score.msac {
            optimise = samples > LO_START;
            (best_sample, best_sample_inliers) = (score.msac, score.inliers);
            run.slot[4] = d;
        }
        if samples >= LO_START && lo_runs == 0 && best_sample_inliers > 4 {
            optimise = true;
        }
        if optimise {
            lo_runs += 1;
            if let Some(lo) = run.local_optimisation(&h, &best) {
                best = Some(lo);
                new_best = true;
            }
        }
        if new_best && let Some(b) = &best {
            max_samples = max_samples.min(nsamples(b.score.inliers + 1, n, confidence));
        }
    }
    if lo_runs == 0
        && best_sample > 0.0
        && let Some(h) = last
        && let Some(lo) = run.local_optimisation(&h, &best)
    {
        best = Some(lo);
    }
    let best = best?;
    let errors = &run.buffers[run.slot[3]];
    let maps = transfer_maps(&best.h);
    let inliers: Vec<u32> = (0..n as u32)
        .filter(|&i| errors[i as usize] <= run.th && symmetric_error(&maps, &points[i as usize]) <= run.sym_th)
        .collect();
    let h = scale_like_dlt(maps?.1)?;
    Some(Outcome { h, inliers, samples })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bsd_random_matches_glibc_random_for_a_nonzero_seed() {
        // glibc's random() after srandom(42) (the same TYPE_3 generator; they differ only for
        // seed 0): the first values, from `python3 -c "import ctypes; l=ctypes.CDLL(None);
        // l.srandom(42); print([l.random() for _ in range(4)])"`.
        let mut r = BsdRandom::new(42);
        let got: Vec<u32> = (0..4).map(|_| r.next()).collect();
        assert_eq!(got, [71_876_166, 708_592_740, 1_483_128_881, 907_283_241]);
    }

    #[test]
    fn the_sampson_error_is_zero_on_the_model_and_scale_free() {
        let g = [1.1, 0.05, 12.0, -0.08, 0.95, -7.0, 2e-4, -1e-4, 1.0]; // b -> a
        let h = transpose3(&g);
        let b = [100.0, 200.0];
        let w = g[6] * b[0] + g[7] * b[1] + g[8];
        let a = [(g[0] * b[0] + g[1] * b[1] + g[2]) / w, (g[3] * b[0] + g[4] * b[1] + g[5]) / w];
        let mut e = Vec::new();
        sampson(&h, &[Correspondence { a, b }], &mut e);
        assert!(e[0] < 1e-18, "{e:?}");
        // One pixel off in the first image: about a pixel² (the error is first-order geometric).
        let off = Correspondence { a: [a[0] + 1.0, a[1]], b };
        sampson(&h, &[off], &mut e);
        let once = e[0];
        assert!((0.2..1.5).contains(&once), "{once}");
        sampson(&h.map(|v| v * -3.7), &[off], &mut e);
        assert!((e[0] - once).abs() < 1e-12 * once.max(1.0), "{} vs {once}", e[0]);
        assert!(symmetric_error(&transfer_maps(&h), &Correspondence { a, b }) < 1e-6);
    }

    #[test]
    fn the_null_space_of_four_points_is_the_homography_and_a_duplicate_makes_it_two_dimensional() {
        let g = [1.1, 0.05, 12.0, -0.08, 0.95, -7.0, 2e-4, -1e-4, 1.0]; // b -> a
        let to_a = |b: [f64; 2]| {
            let w = g[6] * b[0] + g[7] * b[1] + g[8];
            [(g[0] * b[0] + g[1] * b[1] + g[2]) / w, (g[3] * b[0] + g[4] * b[1] + g[5]) / w]
        };
        let c: Vec<Correspondence> = [[10.0, 20.0], [600.0, 15.0], [580.0, 470.0], [30.0, 450.0]]
            .map(|b| Correspondence { a: to_a(b), b })
            .to_vec();
        let (h, nullity) = null_space(&[c[0], c[1], c[2], c[3]]);
        assert_eq!(nullity, 1);
        for (got, want) in transpose3(&h).iter().zip(&g) {
            assert!((got / h[8] - want).abs() < 1e-9 * want.abs().max(1.0), "{h:?}");
        }
        assert!(minimal(&[c[0], c[1], c[2], c[3]]).is_some());
        // SIFT's duplicate keypoints: two identical correspondences leave 6 equations.
        let (_, nullity) = null_space(&[c[0], c[1], c[2], c[2]]);
        assert_eq!(nullity, 3);
        assert!(minimal(&[c[0], c[1], c[2], c[2]]).is_none());
        // pydegensac's four-point least squares gives the dead model whatever the points.
        assert_eq!(least_squares(&c, &[0, 1, 2, 3]), Some(DEAD_FOUR_POINT_FIT));
        assert!(close_to_singular(&DEAD_FOUR_POINT_FIT));
    }

    #[test]
    fn nsamples_follows_the_confidence_bound() {
        assert_eq!(nsamples(4, 4, 0.99), 1);
        assert_eq!(nsamples(3, 100, 0.99), MAX_SAMPLES);
        // w = 0.5: 1 - w⁴ per sample (about): log(0.01) / log(1 - 0.0587) = 76.
        let k = nsamples(51, 100, 0.99);
        assert!((70..80).contains(&k), "{k}");
    }
}
