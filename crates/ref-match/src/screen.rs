//! Exact mutual nearest neighbours through a bf16 screen: the similarity product in bf16 with
//! fp32 accumulation (AVX-512 BF16, twice the multiply-adds per instruction of fp32 FMA), then
//! the few candidates that could be a row's or a column's best rescored exactly in fp32.
//!
//! **Why the result is the fp32 path's, bit for bit.** Let `s` be the fp32 similarity the plain
//! path computes (`gemm`'s value, which is the sequential fused multiply-add chain over the
//! descriptor, `dot_fma`; `tests::gemm_is_the_fma_chain` holds the two equal) and `t` the
//! screened one. Both are within a bound of the exact product: rounding each input to bf16
//! moves a product by at most `(2^-7 + 2^-16) |a_k b_k|`, and each chain of `d` fp32 roundings
//! adds at most `gamma_d = d 2^-24 / (1 - d 2^-24)` times `sum |a_k b_k|`; so
//! `|t - s| <= E = c_d ||a|| ||b||` with `c_d = 1.001 (2^-7 + 2^-16 + 2.1 gamma_d)`
//! (Cauchy-Schwarz), plus `1e-30` for the flushed subnormals. If `j*` is a row's best under
//! `s` and `T` the row's largest `t`, then `t_j* >= s_j* - E >= s_j - E >= T - 2E` for the `j` that attains `T`: every
//! best (every tie included) has `t >= T - 2E`. Those candidates are rescored with `dot_fma`,
//! which gives `s` exactly, and the best is taken with ties to the lower index, as the plain
//! path takes it. The same holds for columns. A row or column with more than
//! [`MAX_CANDIDATES`] candidates (a descriptor close to many others) is rescored against every
//! index instead. The screen gives up, and the caller runs the plain path, when more than
//! [`MAX_FULL`] rows and columns need that, or when the first tile already shows similarities
//! crowded within the bound ([`DENSE`]), as the benchmark's ReF descriptors are.
//!
//! **Determinism.** Tiles do not depend on the thread count; a column's candidates from the
//! threads' row blocks are merged, filtered with the global screened maximum and sorted by row,
//! so the rescored set is the same for any number of threads.
// The kernel is AVX-512 BF16 intrinsics behind runtime detection, over raw pointers into
// slices whose lengths are checked on entry.
#![allow(unsafe_code)]

use rayon::prelude::*;

/// Query rows per block (one parallel task), as the plain path's tiles.
const ROW_BLOCK: usize = crate::mnn::ROW_BLOCK;
/// Reference columns per tile.
const COL_TILE: usize = crate::mnn::COL_TILE;
/// Rows and columns of one kernel call.
const KR: usize = 8;
const KC: usize = 32;
/// Candidates kept per row or column; a list that would hold more is rescored against every
/// index instead.
const MAX_CANDIDATES: usize = 32;
/// Candidates per row and column of the first tile above which the screen gives up (see
/// [`screen_block`]).
const DENSE: usize = 2;
/// Rows and columns rescored against every index (their lists overflowed) above which the
/// screen gives up: each costs about `1 / min(n, m)` of the plain product.
const MAX_FULL: usize = 8;

/// The descriptor dimensions the screen is exact for: where `gemm`'s element is the fused
/// multiply-add chain (`tests::gemm_is_the_fma_chain`, every dimension from 3 to 512; at 2
/// `gemm` sums differently).
pub(crate) const DIMS: std::ops::RangeInclusive<usize> = 3..=512;
/// The smallest dimension the screen is used for. Below it the fp32 product is cheap next to
/// the screen's scans, and ReF's 32-D descriptors (non-negative, their similarities crowded
/// near the top) leave dozens of candidates within the bound, so the screen gives up and the
/// plain product runs after it: measured on the benchmark's ReF features 1.3-1.6x the plain path's time, and
/// 0.74-0.79x on SIFT's 128-D (`examples/mnn_bench.rs --features`, 2026-12-24).
pub(crate) const MIN_DIM: usize = 64;

/// Whether this CPU runs the screen (AVX-512F and AVX-512 BF16).
pub(crate) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `a · b` as one fused multiply-add chain in index order: the value `gemm` computes for one
/// element of a similarity tile (for the descriptor dimensions in [`DIMS`]; tested), and the
/// one [`exact_dots`] computes eight at a time (tested).
#[cfg(test)]
pub(crate) fn dot_fma(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).fold(0.0f32, |s, (x, y)| x.mul_add(*y, s))
}

/// `x` rounded to bf16 (nearest, ties to even) in the upper half of an f32's bits.
fn bf16_bits(x: f32) -> u32 {
    let bits = x.to_bits();
    let round = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(round)) >> 16
}

/// Rows of `dim` values as bf16 pairs: `u32` `k2` of a row holds elements `2 k2` (low half)
/// and `2 k2 + 1` (high half; zero past the end), the layout `vdpbf16ps` multiplies.
fn pack_rows(src: &[f32], dim: usize, rows_padded: usize) -> Vec<u32> {
    let d2 = dim.div_ceil(2);
    let mut out = vec![0u32; rows_padded * d2];
    for (row, dst) in src.chunks_exact(dim).zip(out.chunks_exact_mut(d2)) {
        for (k2, slot) in dst.iter_mut().enumerate() {
            let lo = bf16_bits(row[2 * k2]);
            let hi = row.get(2 * k2 + 1).map_or(0, |&x| bf16_bits(x));
            *slot = lo | (hi << 16);
        }
    }
    out
}

/// The reference descriptors per column tile, `[tile][k2][COL_TILE]`, zero-padded.
fn pack_columns(b: &[f32], dim: usize) -> Vec<u32> {
    let d2 = dim.div_ceil(2);
    let m = b.len() / dim;
    let tiles = m.div_ceil(COL_TILE);
    let rows = pack_rows(b, dim, m);
    let mut out = vec![0u32; tiles * d2 * COL_TILE];
    for (j, row) in rows.chunks_exact(d2).enumerate() {
        let (t, c) = (j / COL_TILE, j % COL_TILE);
        for (k2, &v) in row.iter().enumerate() {
            out[(t * d2 + k2) * COL_TILE + c] = v;
        }
    }
    out
}

/// Rows packed as [`pack_rows`] does, regrouped for the kernel: 8 rows at a time, pair `k2`
/// of the group's row `r` at `(group * d2 + k2) * 8 + r`.
fn group_rows(packed: &[u32], d2: usize) -> Vec<u32> {
    let mut out = vec![0u32; packed.len()];
    for (src, dst) in packed.chunks_exact(KR * d2).zip(out.chunks_exact_mut(KR * d2)) {
        for r in 0..KR {
            for k2 in 0..d2 {
                dst[k2 * KR + r] = src[r * d2 + k2];
            }
        }
    }
    out
}

/// `out[r][c] = a_r · b_c` in bf16 with fp32 accumulation for an 8 x 32 block: `a` holds one
/// group of 8 rows as [`group_rows`] lays it out, `b` the tile's packed columns from the
/// block's first column (row stride [`COL_TILE`]), `out` the f32 tile from the block's first
/// row and column (row stride [`COL_TILE`]).
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512 BF16; `a` must hold `8 * d2` values, `b` at least
/// `(d2 - 1) * COL_TILE + 32`, and `out` at least `7 * COL_TILE + 32`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn kernel(a: &[u32], b: &[u32], d2: usize, out: &mut [f32]) {
    use std::arch::x86_64::*;
    debug_assert!(a.len() >= KR * d2 && b.len() >= (d2 - 1) * COL_TILE + KC && out.len() >= 7 * COL_TILE + KC);
    let mut acc = [[_mm512_setzero_ps(); 2]; KR];
    let (ap, bp) = (a.as_ptr(), b.as_ptr());
    for k2 in 0..d2 {
        // SAFETY: k2 * COL_TILE + 32 <= b.len() (see # Safety); unaligned loads.
        let (b0, b1) = unsafe {
            let p = bp.add(k2 * COL_TILE);
            (
                std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(p.cast())),
                std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(p.add(16).cast())),
            )
        };
        // SAFETY: k2 * 8 + 8 <= 8 * d2 <= a.len().
        let ak = unsafe { ap.add(k2 * KR) };
        for (r, row) in acc.iter_mut().enumerate() {
            // SAFETY: as above; the pair is read as one i32 and broadcast.
            let x = unsafe { std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(*ak.add(r) as i32)) };
            row[0] = _mm512_dpbf16_ps(row[0], x, b0);
            row[1] = _mm512_dpbf16_ps(row[1], x, b1);
        }
    }
    let op = out.as_mut_ptr();
    for (r, row) in acc.iter().enumerate() {
        // SAFETY: r * COL_TILE + 32 <= out.len() (see # Safety).
        unsafe {
            _mm512_storeu_ps(op.add(r * COL_TILE), row[0]);
            _mm512_storeu_ps(op.add(r * COL_TILE + 16), row[1]);
        }
    }
}

/// Candidates of one row or column: screened maximum and up to [`MAX_CANDIDATES`] indices
/// with their screened values, in the order they were seen.
#[derive(Clone)]
struct Candidates {
    max: f32,
    /// More candidates than the list holds: rescore against every index instead.
    overflow: bool,
    len: usize,
    index: [u32; MAX_CANDIDATES],
    value: [f32; MAX_CANDIDATES],
}

impl Candidates {
    const EMPTY: Candidates = Candidates {
        max: f32::NEG_INFINITY,
        overflow: false,
        len: 0,
        index: [0; MAX_CANDIDATES],
        value: [0.0; MAX_CANDIDATES],
    };

    /// Drops the candidates below `threshold`, keeping the order.
    fn prune(&mut self, threshold: f32) {
        let mut k = 0;
        for i in 0..self.len {
            if self.value[i] >= threshold {
                self.index[k] = self.index[i];
                self.value[k] = self.value[i];
                k += 1;
            }
        }
        self.len = k;
    }

    /// Adds a candidate, or marks the list overflowed when it is full even after pruning with
    /// `threshold`; `true` when this call overflowed it.
    fn push(&mut self, index: u32, value: f32, threshold: f32) -> bool {
        if self.overflow {
            return false;
        }
        if self.len == MAX_CANDIDATES {
            self.prune(threshold);
            if self.len == MAX_CANDIDATES {
                self.overflow = true;
                return true;
            }
        }
        self.index[self.len] = index;
        self.value[self.len] = value;
        self.len += 1;
        false
    }
}

/// `max - margin`, rounded down to f32 (so that a value at the bound is kept).
fn threshold(max: f32, margin: f64) -> f32 {
    let t = f64::from(max) - margin;
    let f = t as f32;
    if f64::from(f) > t { f.next_down() } else { f }
}

/// The screen's bound factor `c_d` (module docs).
fn bound_factor(dim: usize) -> f64 {
    let u = (dim as f64) * 2f64.powi(-24);
    let gamma = u / (1.0 - u);
    1.001 * (2f64.powi(-7) + 2f64.powi(-16) + 2.1 * gamma)
}

fn norms(x: &[f32], dim: usize) -> Vec<f64> {
    x.chunks_exact(dim)
        .map(|r| r.iter().map(|&v| f64::from(v) * f64::from(v)).sum::<f64>().sqrt() * (1.0 + 1e-9))
        .collect()
}

/// A row's or column's best: exact similarity and index.
pub(crate) type Top = (f32, u32);

/// One worker's column candidates.
struct ColumnScan {
    cols: Vec<Candidates>,
    /// The screen gave up in this worker.
    given_up: bool,
}

/// Each row's and each column's best (exact fp32 similarity, index; ties to the lower index),
/// or `None` when the screen gives up (module docs). `query` is `n x dim`, `reference` `m x dim`,
/// finite, `n, m > 0`; the caller checks [`available`].
pub(crate) fn best_pairs(query: &[f32], reference: &[f32], dim: usize) -> Option<(Vec<Top>, Vec<Top>)> {
    let (n, m) = (query.len() / dim, reference.len() / dim);
    let d2 = dim.div_ceil(2);
    let c = bound_factor(dim);
    let (na, nb) = (norms(query, dim), norms(reference, dim));
    let (na_max, nb_max) = (na.iter().copied().fold(0.0, f64::max), nb.iter().copied().fold(0.0, f64::max));
    const ABS: f64 = 1e-30;
    // Twice the bound E, for each row (against any column) and each column (against any row).
    let row_margin: Vec<f64> = na.iter().map(|&x| 2.0 * (c * x * nb_max + ABS)).collect();
    let col_margin: Vec<f64> = nb.iter().map(|&x| 2.0 * (c * x * na_max + ABS)).collect();
    let packed_b = pack_columns(reference, dim);

    let mut rows = vec![Candidates::EMPTY; n];
    // As few workers as there are threads: each holds a candidate list for every column.
    let per_worker = n.div_ceil(ROW_BLOCK).div_ceil(rayon::current_num_threads()).max(1);
    let scans = query
        .par_chunks(ROW_BLOCK * dim)
        .zip(rows.par_chunks_mut(ROW_BLOCK))
        .enumerate()
        .with_min_len(per_worker)
        .fold(
            || ColumnScan { cols: vec![Candidates::EMPTY; m], given_up: false },
            |mut scan, (block, (a, row_cands))| {
                let row0 = block * ROW_BLOCK;
                if !scan.given_up {
                    // SAFETY: the caller checked `available()`.
                    scan.given_up = !unsafe {
                        screen_block(
                            a,
                            dim,
                            d2,
                            &packed_b,
                            m,
                            row0,
                            &row_margin,
                            &col_margin,
                            row_cands,
                            &mut scan.cols,
                        )
                    };
                }
                scan
            },
        )
        .collect::<Vec<_>>();
    if scans.iter().any(|s| s.given_up) {
        return None;
    }
    // Rows: the candidates at the final threshold, in column order, rescored; an overflowed
    // row against every column.
    let mut full = 0usize;
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    let mut starts = Vec::with_capacity(n + 1);
    for (i, cand) in rows.iter().enumerate() {
        starts.push(pairs.len());
        // i < n and j < m fit u32 (checked by the caller).
        if cand.overflow {
            full += 1;
            pairs.extend((0..m).map(|j| (i as u32, j as u32)));
            continue;
        }
        let t = threshold(cand.max, row_margin[i]);
        pairs.extend((0..cand.len).filter(|&k| cand.value[k] >= t).map(|k| (i as u32, cand.index[k])));
    }
    starts.push(pairs.len());
    if full > MAX_FULL {
        return None;
    }
    let exact = exact_dots(&pairs, query, reference, dim);
    let row_best = best_of(&pairs, &exact, &starts, |&(_, j)| j);
    // Columns: the workers' lists merged with the global screened maximum, by row index; a
    // column whose list overflowed in any worker, or whose merged list is long, against every
    // row.
    pairs.clear();
    starts.clear();
    for (j, &margin) in col_margin.iter().enumerate() {
        starts.push(pairs.len());
        let from = pairs.len();
        if !scans.iter().any(|s| s.cols[j].overflow) {
            let max = scans.iter().map(|s| s.cols[j].max).fold(f32::NEG_INFINITY, crate::mnn::max);
            let t = threshold(max, margin);
            for s in &scans {
                let l = &s.cols[j];
                pairs.extend((0..l.len).filter(|&k| l.value[k] >= t).map(|k| (l.index[k], j as u32)));
            }
            if pairs.len() - from <= MAX_CANDIDATES * 4 {
                pairs[from..].sort_unstable();
                continue;
            }
        }
        pairs.truncate(from);
        full += 1;
        pairs.extend((0..n).map(|i| (i as u32, j as u32)));
    }
    // Beyond a few full rescorings the plain product is cheaper.
    if full > MAX_FULL {
        return None;
    }
    starts.push(pairs.len());
    let exact = exact_dots(&pairs, query, reference, dim);
    let col_best = best_of(&pairs, &exact, &starts, |&(i, _)| i);
    Some((row_best, col_best))
}

/// For each group `starts[g]..starts[g + 1]` of `pairs` (in ascending order of the index
/// `other` gives), the largest exact value and that index; ties to the first.
fn best_of(pairs: &[(u32, u32)], exact: &[f32], starts: &[usize], other: impl Fn(&(u32, u32)) -> u32) -> Vec<Top> {
    starts
        .windows(2)
        .map(|w| {
            let mut best = (f32::NEG_INFINITY, u32::MAX);
            for k in w[0]..w[1] {
                if exact[k] > best.0 {
                    best = (exact[k], other(&pairs[k]));
                }
            }
            best
        })
        .collect()
}

/// `dot_fma(query_i, reference_j)` for every pair `(i, j)`: the same chains, eight at a time
/// so that they overlap in the pipeline (one chain alone waits on each FMA's latency).
fn exact_dots(pairs: &[(u32, u32)], query: &[f32], reference: &[f32], dim: usize) -> Vec<f32> {
    const LANES: usize = 8;
    let mut out = vec![0.0f32; pairs.len()];
    out.par_chunks_mut(256).zip(pairs.par_chunks(256)).for_each(|(out, pairs)| {
        for (o, p) in out.chunks_mut(LANES).zip(pairs.chunks(LANES)) {
            let row = |l: usize| {
                let (i, j) = p[l.min(p.len() - 1)];
                (&query[i as usize * dim..][..dim], &reference[j as usize * dim..][..dim])
            };
            let v: [(&[f32], &[f32]); LANES] = std::array::from_fn(row);
            let mut acc = [0.0f32; LANES];
            for k in 0..dim {
                for l in 0..LANES {
                    acc[l] = v[l].0[k].mul_add(v[l].1[k], acc[l]);
                }
            }
            o.copy_from_slice(&acc[..o.len()]);
        }
    });
    out
}

/// Screens query rows `row0..` (descriptors `a`) against every reference column tile: updates
/// the rows' candidates and the worker's column candidates. `false` when the first tile shows
/// the similarities crowded within the bound ([`DENSE`]), or more than [`MAX_FULL`] lists
/// overflowed.
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512 BF16.
#[allow(clippy::too_many_arguments)]
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn screen_block(
    a: &[f32],
    dim: usize,
    d2: usize,
    packed_b: &[u32],
    m: usize,
    row0: usize,
    row_margin: &[f64],
    col_margin: &[f64],
    row_cands: &mut [Candidates],
    cols: &mut [Candidates],
) -> bool {
    let rows = a.len() / dim;
    let rows_padded = rows.div_ceil(KR) * KR;
    let packed_a = group_rows(&pack_rows(a, dim, rows_padded), d2);
    let mut tile = vec![0.0f32; rows_padded * COL_TILE];
    let mut col_max = [f32::NEG_INFINITY; COL_TILE];
    let mut col_thr = [0.0f32; COL_TILE];
    let (mut pushed, mut overflowed) = (0usize, 0usize);
    for (t, j0) in (0..m).step_by(COL_TILE).enumerate() {
        // After the first tile: descriptors whose similarities crowd within the bound (more
        // than DENSE candidates per row and column on average) would cost more to rescore
        // than the plain product; give up while little is spent.
        if t == 1 && pushed > DENSE * (rows + COL_TILE.min(m)) {
            return false;
        }
        let width = COL_TILE.min(m - j0);
        let bt = &packed_b[t * d2 * COL_TILE..(t + 1) * d2 * COL_TILE];
        for r0 in (0..rows_padded).step_by(KR) {
            for c0 in (0..width.div_ceil(KC) * KC).step_by(KC) {
                // SAFETY: the CPU has the features (this function's # Safety); `packed_a`
                // holds `rows_padded * d2` values, so rows r0..r0 + 8 exist; `bt` holds
                // `d2 * COL_TILE` values and c0 + 32 <= COL_TILE; the tile holds
                // `rows_padded * COL_TILE` values and r0 + 8 <= rows_padded.
                unsafe {
                    kernel(&packed_a[r0 * d2..(r0 + KR) * d2], &bt[c0..], d2, &mut tile[r0 * COL_TILE + c0..]);
                }
            }
        }
        // Column maxima of this tile first, so that the thresholds are tight from the start.
        col_max[..width].copy_from_slice(&tile[..width]);
        for r in 1..rows {
            for (cm, &v) in col_max[..width].iter_mut().zip(&tile[r * COL_TILE..r * COL_TILE + width]) {
                *cm = crate::mnn::max(*cm, v);
            }
        }
        for k in 0..width {
            let col = &mut cols[j0 + k];
            if col_max[k] > col.max {
                col.max = col_max[k];
            }
            col_thr[k] = threshold(col.max, col_margin[j0 + k]);
        }
        for (r, cand) in row_cands.iter_mut().enumerate().take(rows) {
            let values = &tile[r * COL_TILE..r * COL_TILE + width];
            let tmax = crate::mnn::lane_max(values);
            if tmax > cand.max {
                cand.max = tmax;
            }
            let rt = threshold(cand.max, row_margin[row0 + r]);
            for (k0, (chunk, thr)) in values.chunks(16).zip(col_thr[..width].chunks(16)).enumerate() {
                let hit = chunk.iter().zip(thr).fold(false, |h, (&v, &ct)| h | (v >= rt) | (v >= ct));
                if !hit {
                    continue;
                }
                for (l, (&v, &ct)) in chunk.iter().zip(thr).enumerate() {
                    let j = j0 + k0 * 16 + l;
                    // j < m and row0 + r < n fit u32 (checked by the caller).
                    if v >= rt {
                        pushed += 1;
                        overflowed += usize::from(cand.push(j as u32, v, rt));
                    }
                    if v >= ct {
                        pushed += 1;
                        overflowed += usize::from(cols[j].push((row0 + r) as u32, v, ct));
                    }
                    if overflowed > MAX_FULL {
                        return false;
                    }
                }
            }
        }
    }
    true
}

#[cfg(not(target_arch = "x86_64"))]
#[allow(clippy::too_many_arguments)]
unsafe fn screen_block(
    _: &[f32],
    _: usize,
    _: usize,
    _: &[u32],
    _: usize,
    _: usize,
    _: &[f64],
    _: &[f64],
    _: &mut [Candidates],
    _: &mut [Candidates],
) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mnn::tests::unit_rows;
    use rand::SeedableRng;

    /// The premise of the exact rescoring: `gemm`'s tile element is the fused multiply-add
    /// chain, bit for bit, for every dimension the screen takes ([`DIMS`]); the negative
    /// control is dimension 2, where `gemm` sums otherwise.
    #[test]
    fn gemm_is_the_fma_chain() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let mut bad = Vec::new();
        for dim in 2usize..=*DIMS.end() {
            let (rows, cols) = (37, 45);
            let a = unit_rows(&mut rng, rows, dim);
            let b = unit_rows(&mut rng, cols, dim);
            let mut tile = vec![0.0; rows * cols];
            crate::similarity::tile(&a, rows, &b, cols, dim, &mut tile);
            for r in 0..rows {
                for c in 0..cols {
                    let want = dot_fma(&a[r * dim..(r + 1) * dim], &b[c * dim..(c + 1) * dim]);
                    if tile[r * cols + c].to_bits() != want.to_bits() && bad.last() != Some(&dim) {
                        bad.push(dim);
                    }
                }
            }
        }
        assert_eq!(bad, vec![2], "dimensions where gemm's element is not the chain");
    }

    #[test]
    fn exact_dots_are_the_fma_chains() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
        let dim = 128;
        let (a, b) = (unit_rows(&mut rng, 30, dim), unit_rows(&mut rng, 20, dim));
        let pairs: Vec<(u32, u32)> = (0..43u32).map(|k| ((k * 7) % 30, (k * 11) % 20)).collect();
        let got = exact_dots(&pairs, &a, &b, dim);
        for (&(i, j), g) in pairs.iter().zip(&got) {
            let (i, j) = (i as usize, j as usize);
            assert_eq!(g.to_bits(), dot_fma(&a[i * dim..(i + 1) * dim], &b[j * dim..(j + 1) * dim]).to_bits());
        }
    }

    #[test]
    fn bf16_rounds_to_nearest_even() {
        assert_eq!(bf16_bits(1.0), 0x3f80);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: to even (1.0).
        assert_eq!(bf16_bits(1.0 + 2f32.powi(-8)), 0x3f80);
        assert_eq!(bf16_bits(1.0 + 3.0 * 2f32.powi(-8)), 0x3f82);
        assert_eq!(bf16_bits(-2.0), 0xc000);
    }

    /// The kernel's products against f64 within the stated bound, on ragged shapes.
    #[test]
    fn screened_products_are_within_the_bound() {
        if !available() {
            ref_testkit::skip("no AVX-512 BF16 on this CPU");
            return;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        for dim in [7usize, 32, 128] {
            let (rows, cols) = (KR, 40);
            let a = unit_rows(&mut rng, rows, dim);
            let b = unit_rows(&mut rng, cols, dim);
            let pa = group_rows(&pack_rows(&a, dim, rows), dim.div_ceil(2));
            let pb = pack_columns(&b, dim);
            let mut tile = vec![0.0f32; KR * COL_TILE];
            let d2 = dim.div_ceil(2);
            for c0 in [0, KC] {
                // SAFETY: checked `available()`; shapes as `kernel` requires.
                unsafe { kernel(&pa, &pb[c0..], d2, &mut tile[c0..]) };
            }
            let c = bound_factor(dim);
            for r in 0..rows {
                for j in 0..cols {
                    let exact: f64 = (0..dim).map(|k| f64::from(a[r * dim + k]) * f64::from(b[j * dim + k])).sum();
                    let err = (f64::from(tile[r * COL_TILE + j]) - exact).abs();
                    assert!(err <= c, "dim {dim} ({r}, {j}): error {err} above {c}");
                }
            }
        }
    }
}
