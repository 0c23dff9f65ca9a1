//! Mutual nearest neighbours on cosine similarity.
//!
//! Descriptors are unit length, so the cosine similarity of every pair is one matrix product
//! `S = A · Bᵀ`. `S` is never stored whole: it is computed in tiles of [`ROW_BLOCK`] query rows
//! by [`COL_TILE`] reference columns (one single-threaded GEMM each, small enough to stay in
//! cache) and each tile is scanned once, while it is hot, for both the best reference of every
//! query row and the best query of every reference column. Row blocks run in parallel (rayon);
//! the per-thread column maxima are merged at the end. So there is no second pass over `S` for
//! the columns, and memory stays `O(N + M)` per thread.
//!
//! **Determinism.** The tile grid does not depend on the thread count, so every similarity is
//! computed by the same GEMM call with the same operands whatever runs it; maxima are exact, and
//! ties go to the lower index (rows and columns alike, also across the merge). The result is
//! bit-identical for any number of threads.
//!
//! **Ratio test.** Lowe's test on descriptor distances `d = sqrt(2 - 2 s)`: a match survives when
//! `d_best < ratio * d_second`. It is applied in **both directions** (the query's two best
//! references and the reference's two best queries), as hloc's mutual nearest-neighbour matcher
//! does; that keeps the matcher symmetric (matching B to A gives the same pairs). With a single
//! candidate on a side there is no second neighbour and the test passes on that side.

use crate::Error;
use crate::ransac::Correspondence;
use rayon::prelude::*;
use ref_features::Features;
use serde::{Deserialize, Serialize};

/// Query rows per similarity tile (and per parallel task).
pub const ROW_BLOCK: usize = 256;
/// Reference columns per similarity tile: `ROW_BLOCK x COL_TILE` floats are 256 KiB, which
/// stays in a core's L2 cache between the GEMM that writes the tile and the scan that reads it.
pub const COL_TILE: usize = 256;

/// One mutually best pair of keypoints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Match {
    /// Keypoint index in the query image.
    pub query: u32,
    /// Keypoint index in the reference image.
    pub reference: u32,
    /// Cosine similarity of the two descriptors (their dot product).
    pub similarity: f32,
}

/// Settings of [`mutual_nearest_neighbours`]. The default is plain mutual nearest neighbours, as
/// RoRD and D2-Net evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchConfig {
    /// Lowe's ratio on descriptor distances (`d_best < ratio * d_second`, both directions; see
    /// the module docs). `None`: no ratio test.
    pub ratio: Option<f32>,
    /// Smallest cosine similarity a match may have (`similarity >= min_similarity`). `None`: any.
    pub min_similarity: Option<f32>,
}

impl MatchConfig {
    /// Checks the ranges: `ratio` finite and positive, `min_similarity` finite.
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(r) = self.ratio
            && !(r.is_finite() && r > 0.0)
        {
            return Err(Error::Config { field: "ratio", value: r.to_string(), reason: "must be finite and > 0" });
        }
        if let Some(s) = self.min_similarity
            && !s.is_finite()
        {
            return Err(Error::Config { field: "min_similarity", value: s.to_string(), reason: "must be finite" });
        }
        Ok(())
    }
}

/// Mutual nearest neighbours between the descriptors of two images.
///
/// See [`mutual_nearest_neighbours`]; this checks that both feature sets have the same
/// descriptor dimension and one descriptor per keypoint. An image without keypoints (whatever
/// dimension its empty descriptor array states) matches nothing.
pub fn match_features(query: &Features, reference: &Features, config: &MatchConfig) -> Result<Vec<Match>, Error> {
    if (query.keypoints.is_empty() && query.descriptors.is_empty())
        || (reference.keypoints.is_empty() && reference.descriptors.is_empty())
    {
        config.validate()?;
        return Ok(Vec::new());
    }
    if query.dim != reference.dim {
        return Err(Error::Shape {
            what: format!("query descriptors have dimension {}, reference {}", query.dim, reference.dim),
        });
    }
    for (side, f) in [("query", query), ("reference", reference)] {
        if f.descriptors.len() != f.keypoints.len() * f.dim {
            return Err(Error::Shape {
                what: format!(
                    "{side}: {} descriptor values for {} keypoints of dimension {}",
                    f.descriptors.len(),
                    f.keypoints.len(),
                    f.dim
                ),
            });
        }
    }
    mutual_nearest_neighbours(&query.descriptors, &reference.descriptors, query.dim, config)
}

/// Mutual nearest neighbours between row-major descriptor arrays `query` (`N x dim`) and
/// `reference` (`M x dim`), by dot product (the cosine similarity for unit descriptors; nothing
/// is normalised here).
///
/// Returns one [`Match`] per pair `(i, j)` where `j` is the most similar reference of query `i`
/// and `i` the most similar query of reference `j` (ties to the lower index), that also passes
/// the optional ratio test and minimum similarity; sorted by query index. Bit-identical whatever
/// the size of the rayon pool it runs in.
pub fn mutual_nearest_neighbours(
    query: &[f32],
    reference: &[f32],
    dim: usize,
    config: &MatchConfig,
) -> Result<Vec<Match>, Error> {
    mnn(query, reference, dim, config, true)
}

/// [`mutual_nearest_neighbours`] with the plain fp32 similarity product only (never the bf16
/// screen, which gives the same matches): the reference the screen is tested and benchmarked
/// against.
///
/// # Errors
/// As [`mutual_nearest_neighbours`].
pub fn mutual_nearest_neighbours_fp32(
    query: &[f32],
    reference: &[f32],
    dim: usize,
    config: &MatchConfig,
) -> Result<Vec<Match>, Error> {
    mnn(query, reference, dim, config, false)
}

fn mnn(query: &[f32], reference: &[f32], dim: usize, config: &MatchConfig, screen: bool) -> Result<Vec<Match>, Error> {
    let (n, m) = check(query, reference, dim, config)?;
    if n == 0 || m == 0 {
        return Ok(Vec::new());
    }
    if screen
        && dim >= crate::screen::MIN_DIM
        && let Some(out) = screened(query, reference, dim, config)
    {
        return Ok(out);
    }
    Ok(plain(query, reference, dim, config, n, m))
}

/// The matches through the bf16 screen, the same as [`plain`]'s (see `screen`); `None` when
/// the CPU lacks AVX-512 BF16, the dimension is outside the screen's, a ratio test needs
/// second-best values, or the screen gives up. Arguments checked, `n, m > 0`.
fn screened(query: &[f32], reference: &[f32], dim: usize, config: &MatchConfig) -> Option<Vec<Match>> {
    if config.ratio.is_some() || !crate::screen::DIMS.contains(&dim) || !crate::screen::available() {
        return None;
    }
    let (rows, cols) = crate::screen::best_pairs(query, reference, dim)?;
    let mut out = Vec::new();
    for (i, &(value, j)) in rows.iter().enumerate() {
        let jj = j as usize;
        if jj >= cols.len() || cols[jj].1 as usize != i || config.min_similarity.is_some_and(|s| value < s) {
            continue;
        }
        // i < n fits u32 (checked by the caller).
        out.push(Match { query: i as u32, reference: j, similarity: value });
    }
    Some(out)
}

/// The checks of [`mutual_nearest_neighbours`]'s arguments; the descriptor counts `(n, m)`.
fn check(query: &[f32], reference: &[f32], dim: usize, config: &MatchConfig) -> Result<(usize, usize), Error> {
    config.validate()?;
    if dim == 0 {
        return Err(Error::Shape { what: "descriptor dimension 0".into() });
    }
    for (what, d) in [("query descriptor", query), ("reference descriptor", reference)] {
        if d.len() % dim != 0 {
            return Err(Error::Shape { what: format!("{what}s: {} values is not a multiple of {dim}", d.len()) });
        }
        if let Some(i) = d.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { what, index: i / dim });
        }
    }
    let (n, m) = (query.len() / dim, reference.len() / dim);
    if u32::try_from(n.max(m)).is_err() {
        return Err(Error::Shape { what: format!("{} descriptors do not fit u32 indices", n.max(m)) });
    }
    Ok((n, m))
}

/// Mutual nearest neighbours by the tiled fp32 product (`n, m > 0`, arguments checked).
fn plain(query: &[f32], reference: &[f32], dim: usize, config: &MatchConfig, n: usize, m: usize) -> Vec<Match> {
    let second = config.ratio.is_some();
    let mut rows = vec![Best::NONE; n];
    let cols = query
        .par_chunks(ROW_BLOCK * dim)
        .zip(rows.par_chunks_mut(ROW_BLOCK))
        .enumerate()
        .fold(
            || Scan::new(m, second),
            |mut scan, (block, (a, row_best))| {
                scan.block(block * ROW_BLOCK, a, reference, dim, row_best);
                scan
            },
        )
        .map(|scan| scan.cols)
        .reduce(|| Columns::new(m, second), Columns::merge);

    let ratio_sq = config.ratio.map(|r| f64::from(r) * f64::from(r));
    let passes_ratio = |best: f32, second: f32| match ratio_sq {
        None => true,
        Some(_) if second == f32::NEG_INFINITY => true,
        Some(r2) => distance_sq(best) < r2 * distance_sq(second),
    };
    let mut out = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let j = r.index as usize;
        if j >= m || cols.index[j] as usize != i {
            continue;
        }
        if config.min_similarity.is_some_and(|s| r.value < s) {
            continue;
        }
        let col_second = if second { cols.second[j] } else { f32::NEG_INFINITY };
        if !passes_ratio(r.value, r.second) || !passes_ratio(cols.value[j], col_second) {
            continue;
        }
        // i, j < n, m, which fit u32 (checked above).
        out.push(Match { query: i as u32, reference: r.index, similarity: r.value });
    }
    out
}

/// The keypoint coordinates of each match: `a` in the query image, `b` in the reference image.
pub fn correspondences(
    matches: &[Match],
    query: &Features,
    reference: &Features,
) -> Result<Vec<Correspondence>, Error> {
    matches
        .iter()
        .enumerate()
        .map(|(index, m)| {
            let point = |f: &Features, k: u32, side| {
                f.keypoints.get(k as usize).map(|p| [f64::from(p.x), f64::from(p.y)]).ok_or(Error::MatchIndex {
                    index,
                    side,
                    keypoint: k,
                    count: f.keypoints.len(),
                })
            };
            Ok(Correspondence { a: point(query, m.query, "query")?, b: point(reference, m.reference, "reference")? })
        })
        .collect()
}

/// Squared descriptor distance of unit vectors with similarity `s`.
fn distance_sq(s: f32) -> f64 {
    (2.0 - 2.0 * f64::from(s)).max(0.0)
}

/// The best value of a row (with its column) and the second-best value.
#[derive(Debug, Clone, Copy)]
struct Best {
    value: f32,
    index: u32,
    second: f32,
}

impl Best {
    const NONE: Best = Best { value: f32::NEG_INFINITY, index: u32::MAX, second: f32::NEG_INFINITY };

    /// Folds in the best and second-best values of a later stretch of the same row (higher
    /// indices, so an equal value does not replace the best).
    fn absorb(&mut self, value: f32, index: u32, second: f32) {
        if value > self.value {
            self.second = max(self.value, second);
            self.value = value;
            self.index = index;
        } else {
            self.second = max(self.second, value);
        }
    }
}

pub(crate) fn max(a: f32, b: f32) -> f32 {
    if b > a { b } else { a }
}

/// Per-column best query so far (value, row index) and, with the ratio test, second-best value.
#[derive(Debug)]
struct Columns {
    value: Vec<f32>,
    index: Vec<u32>,
    second: Vec<f32>,
}

impl Columns {
    fn new(m: usize, second: bool) -> Self {
        Columns {
            value: vec![f32::NEG_INFINITY; m],
            index: vec![u32::MAX; m],
            second: if second { vec![f32::NEG_INFINITY; m] } else { Vec::new() },
        }
    }

    /// Merges the maxima of two disjoint sets of rows. Ties go to the lower row index, so the
    /// merge is commutative as well as associative: any reduction tree gives the same result.
    fn merge(mut self, other: Columns) -> Columns {
        let has_second = !self.second.is_empty();
        for j in 0..self.value.len() {
            let (v, i) = (other.value[j], other.index[j]);
            let other_wins = v > self.value[j] || (v == self.value[j] && i < self.index[j]);
            if has_second {
                self.second[j] = if other_wins { max(self.value[j], other.second[j]) } else { max(self.second[j], v) };
            }
            if other_wins {
                self.value[j] = v;
                self.index[j] = i;
            }
        }
        self
    }

    /// Folds row `row` (values for columns `j0..j0 + values.len()`) into the column maxima. Rows
    /// arrive in increasing order, so `>` keeps the lower row on ties. Written as bit-mask
    /// blends over fixed-size chunks, which LLVM vectorises (a plain `if` becomes a scalar
    /// conditional store).
    fn absorb_row(&mut self, row: u32, j0: usize, values: &[f32]) {
        const L: usize = 8;
        let end = j0 + values.len();
        let (cv, ci) = (&mut self.value[j0..end], &mut self.index[j0..end]);
        let blend = |m: u32, a: u32, b: u32| (a & m) | (b & !m);
        let blend_f = |m: u32, a: f32, b: f32| f32::from_bits(blend(m, a.to_bits(), b.to_bits()));
        let mask = |c: bool| 0u32.wrapping_sub(u32::from(c));
        if self.second.is_empty() {
            let mut cv_chunks = cv.chunks_exact_mut(L);
            let mut ci_chunks = ci.chunks_exact_mut(L);
            let mut x_chunks = values.chunks_exact(L);
            for ((c, k), x) in (&mut cv_chunks).zip(&mut ci_chunks).zip(&mut x_chunks) {
                let (Ok(c), Ok(k), Ok(x)) =
                    (<&mut [f32; L]>::try_from(c), <&mut [u32; L]>::try_from(k), <&[f32; L]>::try_from(x))
                else {
                    continue;
                };
                let (oc, ok) = (*c, *k);
                let (mut nc, mut nk) = ([0.0; L], [0; L]);
                for l in 0..L {
                    let m = mask(x[l] > oc[l]);
                    nc[l] = blend_f(m, x[l], oc[l]);
                    nk[l] = blend(m, row, ok[l]);
                }
                *c = nc;
                *k = nk;
            }
            let rest = cv_chunks.into_remainder().iter_mut().zip(ci_chunks.into_remainder()).zip(x_chunks.remainder());
            for ((c, k), &x) in rest {
                if x > *c {
                    *c = x;
                    *k = row;
                }
            }
        } else {
            let cs = &mut self.second[j0..end];
            let mut cv_chunks = cv.chunks_exact_mut(L);
            let mut ci_chunks = ci.chunks_exact_mut(L);
            let mut cs_chunks = cs.chunks_exact_mut(L);
            let mut x_chunks = values.chunks_exact(L);
            for (((c, k), s), x) in (&mut cv_chunks).zip(&mut ci_chunks).zip(&mut cs_chunks).zip(&mut x_chunks) {
                let (Ok(c), Ok(k), Ok(s), Ok(x)) = (
                    <&mut [f32; L]>::try_from(c),
                    <&mut [u32; L]>::try_from(k),
                    <&mut [f32; L]>::try_from(s),
                    <&[f32; L]>::try_from(x),
                ) else {
                    continue;
                };
                let (oc, ok, os) = (*c, *k, *s);
                let (mut nc, mut nk, mut ns) = ([0.0; L], [0; L], [0.0; L]);
                for l in 0..L {
                    let (m1, m2) = (mask(x[l] > oc[l]), mask(x[l] > os[l]));
                    nc[l] = blend_f(m1, x[l], oc[l]);
                    nk[l] = blend(m1, row, ok[l]);
                    ns[l] = blend_f(m1, oc[l], blend_f(m2, x[l], os[l]));
                }
                *c = nc;
                *k = nk;
                *s = ns;
            }
            let rest = cv_chunks
                .into_remainder()
                .iter_mut()
                .zip(ci_chunks.into_remainder())
                .zip(cs_chunks.into_remainder())
                .zip(x_chunks.remainder());
            for (((c, k), s), &x) in rest {
                if x > *c {
                    *s = *c;
                    *c = x;
                    *k = row;
                } else if x > *s {
                    *s = x;
                }
            }
        }
    }
}

/// One worker's state: its column maxima and its similarity tile.
struct Scan {
    cols: Columns,
    tile: Vec<f32>,
}

impl Scan {
    fn new(m: usize, second: bool) -> Self {
        Scan { cols: Columns::new(m, second), tile: Vec::new() }
    }

    /// Scans query rows `row0..` (descriptors `a`) against every reference: writes each row's
    /// best into `row_best` and folds the rows into the column maxima.
    fn block(&mut self, row0: usize, a: &[f32], b: &[f32], dim: usize, row_best: &mut [Best]) {
        let rows = a.len() / dim;
        let m = b.len() / dim;
        let second = !self.cols.second.is_empty();
        self.tile.resize(ROW_BLOCK * COL_TILE, 0.0);
        for j0 in (0..m).step_by(COL_TILE) {
            let cols = COL_TILE.min(m - j0);
            let tile = &mut self.tile[..rows * cols];
            crate::similarity::tile(a, rows, &b[j0 * dim..(j0 + cols) * dim], cols, dim, tile);
            for (r, (values, best)) in tile.chunks_exact(cols).zip(row_best.iter_mut()).enumerate() {
                if let Some((v, k)) = row_max(values) {
                    let s = if second { second_max(values, k) } else { f32::NEG_INFINITY };
                    // j0 + k < m, which fits u32.
                    best.absorb(v, (j0 + k) as u32, s);
                }
                self.cols.absorb_row((row0 + r) as u32, j0, values);
            }
        }
    }
}

/// Largest value of a slice and its first position (`None` when every value is NaN or -inf).
fn row_max(values: &[f32]) -> Option<(f32, usize)> {
    let best = lane_max(values);
    if best == f32::NEG_INFINITY {
        return None;
    }
    first_position(values, best).map(|k| (best, k))
}

/// Largest value of a slice (-inf when empty). Sixteen independent lanes so that the maximum
/// vectorises; the maximum is exact, so the lane split does not change the result.
pub(crate) fn lane_max(values: &[f32]) -> f32 {
    const L: usize = 16;
    let mut lanes = [f32::NEG_INFINITY; L];
    let chunks = values.chunks_exact(L);
    let rest = chunks.remainder();
    for c in chunks {
        let Ok(c) = <&[f32; L]>::try_from(c) else { continue };
        for l in 0..L {
            lanes[l] = if c[l] > lanes[l] { c[l] } else { lanes[l] };
        }
    }
    rest.iter().chain(&lanes).fold(f32::NEG_INFINITY, |a, &b| max(a, b))
}

/// First position of `v` in `values`, comparing sixteen at a time.
fn first_position(values: &[f32], v: f32) -> Option<usize> {
    for (i, c) in values.chunks(16).enumerate() {
        if c.iter().fold(false, |hit, &x| hit | (x == v)) {
            return c.iter().position(|&x| x == v).map(|k| i * 16 + k);
        }
    }
    None
}

/// Largest value of a slice other than the one at `skip`.
fn second_max(values: &[f32], skip: usize) -> f32 {
    max(lane_max(&values[..skip]), lane_max(&values[skip + 1..]))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    pub(crate) fn unit_rows(rng: &mut rand_pcg::Pcg64, n: usize, dim: usize) -> Vec<f32> {
        let mut v: Vec<f32> = (0..n * dim).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        for row in v.chunks_exact_mut(dim) {
            let norm = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            row.iter_mut().for_each(|x| *x /= norm);
        }
        v
    }

    /// Brute force over the full similarity matrix in f64.
    fn brute(a: &[f32], b: &[f32], dim: usize, ratio: Option<f64>) -> Vec<(u32, u32)> {
        let (n, m) = (a.len() / dim, b.len() / dim);
        let s = |i: usize, j: usize| -> f64 {
            a[i * dim..(i + 1) * dim].iter().zip(&b[j * dim..(j + 1) * dim]).map(|(x, y)| f64::from(*x * *y)).sum()
        };
        let top2 = |vals: Vec<f64>| {
            let mut best = (f64::NEG_INFINITY, usize::MAX, f64::NEG_INFINITY);
            for (k, v) in vals.into_iter().enumerate() {
                if v > best.0 {
                    best = (v, k, best.0);
                } else if v > best.2 {
                    best.2 = v;
                }
            }
            best
        };
        let ok = |(b1, _, b2): (f64, usize, f64)| match ratio {
            None => true,
            Some(_) if b2 == f64::NEG_INFINITY => true,
            Some(r) => (2.0 - 2.0 * b1).max(0.0).sqrt() < r * (2.0 - 2.0 * b2).max(0.0).sqrt(),
        };
        let mut out = Vec::new();
        for i in 0..n {
            let row = top2((0..m).map(|j| s(i, j)).collect());
            let col = top2((0..n).map(|k| s(k, row.1)).collect());
            if col.1 == i && ok(row) && ok(col) {
                out.push((i as u32, row.1 as u32));
            }
        }
        out
    }

    #[test]
    fn equals_brute_force_across_tiles() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        // Sizes that cross the row-block and column-tile boundaries.
        for &(n, m, dim) in &[(1, 1, 4), (5, 1, 3), (300, 700, 16), (129, 513, 8)] {
            let a = unit_rows(&mut rng, n, dim);
            let b = unit_rows(&mut rng, m, dim);
            for ratio in [None, Some(0.9f32)] {
                let cfg = MatchConfig { ratio, ..Default::default() };
                let got = mutual_nearest_neighbours(&a, &b, dim, &cfg).unwrap_or_else(|e| panic!("{e}"));
                let pairs: Vec<(u32, u32)> = got.iter().map(|m| (m.query, m.reference)).collect();
                assert_eq!(pairs, brute(&a, &b, dim, ratio.map(f64::from)), "{n}x{m}x{dim} ratio {ratio:?}");
                assert!(got.windows(2).all(|w| w[0].query < w[1].query));
            }
        }
    }

    /// The bf16 screen (taken by `mutual_nearest_neighbours` on CPUs with AVX-512 BF16, from
    /// 64-D descriptors up; here called directly at every size) gives the plain fp32 path's
    /// matches bit for bit: random descriptors, planted near-duplicates
    /// whose similarities differ below bf16's resolution, exact ties, and many equal
    /// descriptors (more candidates than the screen keeps, so it falls back), at 1 and 2
    /// threads.
    #[test]
    fn the_bf16_screen_gives_the_fp32_matches() {
        if !crate::screen::available() {
            ref_testkit::skip("no AVX-512 BF16 on this CPU");
            return;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
        let mut cases: Vec<(String, Vec<f32>, Vec<f32>, usize)> = Vec::new();
        for &(n, m, dim) in &[(1, 1, 4), (7, 300, 3), (300, 700, 16), (513, 257, 32), (2048, 2048, 128), (40, 600, 512)]
        {
            cases.push((
                format!("random {n}x{m}x{dim}"),
                unit_rows(&mut rng, n, dim),
                unit_rows(&mut rng, m, dim),
                dim,
            ));
        }
        // Near-duplicates: every reference a copy of a query moved by 1e-4, so the best and the
        // runner-up differ far below bf16's 2^-8.
        let dim = 64;
        let a = unit_rows(&mut rng, 500, dim);
        let mut b = Vec::new();
        for r in 0..500 {
            for _ in 0..2 {
                let mut v: Vec<f32> =
                    a[r * dim..(r + 1) * dim].iter().map(|x| x + rng.random_range(-1e-4..1e-4)).collect();
                let s = v.iter().map(|x| x * x).sum::<f32>().sqrt();
                v.iter_mut().for_each(|x| *x /= s);
                b.extend(v);
            }
        }
        cases.push(("near-duplicates".into(), a.clone(), b, dim));
        // Exact ties: every reference twice.
        let mut tied = Vec::new();
        for r in 0..100 {
            tied.extend_from_slice(&a[r * dim..(r + 1) * dim]);
            tied.extend_from_slice(&a[r * dim..(r + 1) * dim]);
        }
        cases.push(("ties".into(), a[..200 * dim].to_vec(), tied, dim));
        // Many equal descriptors: every row has hundreds of candidates.
        let same: Vec<f32> = (0..400).flat_map(|_| a[..dim].to_vec()).collect();
        cases.push(("all equal".into(), same.clone(), same, dim));
        for (what, a, b, dim) in &cases {
            let cfg = MatchConfig { min_similarity: Some(0.1), ..MatchConfig::default() };
            let want = mutual_nearest_neighbours_fp32(a, b, *dim, &cfg).unwrap_or_else(|e| panic!("{e}"));
            for threads in [1, 2] {
                let pool =
                    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
                let Some(got) = pool.install(|| screened(a, b, *dim, &cfg)) else {
                    // The screen may give up where similarities crowd within its bound (all
                    // equal; 512-D random vectors, whose similarities spread by about
                    // 1/sqrt(512)), never on the others.
                    assert!(what == "all equal" || what.ends_with("x512"), "the screen gave up on {what}");
                    continue;
                };
                assert_eq!(got.len(), want.len(), "{what}, {threads} threads");
                for (g, w) in got.iter().zip(&want) {
                    assert_eq!(
                        (g.query, g.reference, g.similarity.to_bits()),
                        (w.query, w.reference, w.similarity.to_bits()),
                        "{what}, {threads} threads"
                    );
                }
            }
            eprintln!("{what}: {} matches, equal", want.len());
        }
        // The premise of the near-duplicate case: bf16 alone would pick differently somewhere.
        let (a, b) = (&cases[6].1, &cases[6].2);
        let bf = |x: &[f32]| -> Vec<f32> {
            x.iter()
                .map(|&v| f32::from_bits((v.to_bits() + 0x7fff + ((v.to_bits() >> 16) & 1)) & 0xffff_0000))
                .collect()
        };
        let rounded = mutual_nearest_neighbours_fp32(&bf(a), &bf(b), 64, &MatchConfig::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let exact = mutual_nearest_neighbours_fp32(a, b, 64, &MatchConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let pairs = |v: &[Match]| v.iter().map(|m| (m.query, m.reference)).collect::<Vec<_>>();
        assert_ne!(pairs(&rounded), pairs(&exact), "the near-duplicate case does not need the rescoring");
    }

    #[test]
    fn an_image_without_keypoints_matches_nothing_and_a_real_mismatch_is_refused() {
        let feats = |n: usize, dim: usize| Features {
            image_size: [8, 8],
            keypoints: (0..n).map(|i| ref_features::Keypoint { x: i as f32, y: 0.0, scale: 1.0 }).collect(),
            scores: vec![1.0; n],
            descriptors: vec![1.0 / (dim.max(1) as f32).sqrt(); n * dim],
            dim,
            orientations_deg: Vec::new(),
            octaves: Vec::new(),
        };
        let cfg = MatchConfig::default();
        // A tiny image where a network found no keypoints states dimension 0.
        assert_eq!(match_features(&feats(0, 0), &feats(3, 32), &cfg).ok(), Some(Vec::new()));
        assert_eq!(match_features(&feats(3, 32), &feats(0, 0), &cfg).ok(), Some(Vec::new()));
        // A negative control: two non-empty sets of different dimensions are an error.
        assert!(match_features(&feats(2, 16), &feats(3, 32), &cfg).is_err());
    }

    #[test]
    fn ties_go_to_the_lower_index() {
        // Query 0 equals references 1 and 2; reference 1 equals queries 0 and 1.
        let a = [1.0, 0.0, 1.0, 0.0];
        let b = [0.0, 1.0, 1.0, 0.0, 1.0, 0.0];
        let got = mutual_nearest_neighbours(&a, &b, 2, &MatchConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got, vec![Match { query: 0, reference: 1, similarity: 1.0 }]);
    }

    #[test]
    fn min_similarity_and_ratio() {
        let a = [1.0, 0.0, 0.0, 1.0];
        let b = [0.6, 0.8, 0.8, 0.6];
        let all = mutual_nearest_neighbours(&a, &b, 2, &MatchConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(all.len(), 2);
        let cfg = MatchConfig { min_similarity: Some(0.81), ..Default::default() };
        assert!(mutual_nearest_neighbours(&a, &b, 2, &cfg).unwrap_or_else(|e| panic!("{e}")).is_empty());
        // d_best = sqrt(0.4), d_second = sqrt(0.8): ratio 0.707.
        let strict = MatchConfig { ratio: Some(0.7), ..Default::default() };
        assert!(mutual_nearest_neighbours(&a, &b, 2, &strict).unwrap_or_else(|e| panic!("{e}")).is_empty());
        let loose = MatchConfig { ratio: Some(0.71), ..Default::default() };
        assert_eq!(mutual_nearest_neighbours(&a, &b, 2, &loose).unwrap_or_else(|e| panic!("{e}")).len(), 2);
    }

    #[test]
    fn bad_input_is_an_error() {
        let cfg = MatchConfig::default();
        assert!(mutual_nearest_neighbours(&[1.0, 0.0, 1.0], &[1.0, 0.0], 2, &cfg).is_err());
        assert!(mutual_nearest_neighbours(&[1.0, f32::NAN], &[1.0, 0.0], 2, &cfg).is_err());
        assert!(mutual_nearest_neighbours(&[1.0], &[1.0], 0, &cfg).is_err());
        let bad = MatchConfig { ratio: Some(-1.0), ..Default::default() };
        assert!(mutual_nearest_neighbours(&[1.0], &[1.0], 1, &bad).is_err());
        assert_eq!(mutual_nearest_neighbours(&[], &[1.0], 1, &cfg).map(|v| v.len()).ok(), Some(0));
    }

    #[test]
    fn config_round_trips_and_rejects_unknown_fields() {
        let cfg = MatchConfig { ratio: Some(0.8), min_similarity: None };
        let text = serde_json::to_string(&cfg).unwrap_or_else(|e| panic!("{e}"));
        let back: MatchConfig = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, cfg);
        assert!(serde_json::from_str::<MatchConfig>(r#"{"ratio": 0.8, "typo": 1}"#).is_err());
        assert_eq!(serde_json::from_str::<MatchConfig>("{}").ok(), Some(MatchConfig::default()));
    }
}
