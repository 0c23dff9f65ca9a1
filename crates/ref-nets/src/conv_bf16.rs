//! The convolution's products in bfloat16 with fp32 accumulation (AVX-512 BF16's
//! `vdpbf16ps`: two multiply-adds per 32-bit lane, twice the fp32 FMA rate on this machine),
//! for `--precision bf16`.
//!
//! Weights and activations are rounded to bf16 (nearest, ties to even: 8 significant bits);
//! the products of two bf16 values are exact in fp32 and are summed in fp32, per output
//! element over taps, then input-channel pairs, in a fixed order. So the result does not
//! depend on the thread count, and differs from the fp32 path by the inputs' rounding: a
//! relative error of about `2^-8` per term, which averages down over a layer's sum (tested
//! against an f64 reference of the rounded inputs and against the fp32 path).
//!
//! Layout: a band's input positions `q0 .. q0 + n + max_offset` of every channel pair
//! `(2p, 2p + 1)` are packed as one `u32` per position (channel `2p` in the low half), so that
//! each tap's window is a contiguous run, as in the fp32 path. Weights are `[tap][pair][cout]`
//! `u32`s, broadcast one output channel at a time. The kernel computes 8 output channels x 32
//! positions (16 accumulators) per block.
#![allow(unsafe_code)]

/// Output channels per kernel block.
const ROWS: usize = 8;
/// Positions per kernel block (two 16-lane vectors).
const COLS: usize = 32;

/// Whether this CPU has what the bf16 path needs (AVX-512F and AVX-512 BF16).
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `x` rounded to bf16 (nearest, ties to even), as the 16 upper bits of its f32 form. Inputs
/// are finite (weights are checked when loaded, activations are sums of finite products).
#[inline]
fn bf16(x: f32) -> u32 {
    let bits = x.to_bits();
    bits.wrapping_add(0x7fff + ((bits >> 16) & 1)) >> 16
}

/// The value of a bf16 (its 16 bits in the low half).
#[cfg(test)]
fn bf16_value(b: u32) -> f32 {
    f32::from_bits(b << 16)
}

/// A layer's weights for the kernel.
#[derive(Debug, Clone)]
pub(crate) struct PackedTaps {
    taps: usize,
    pairs: usize,
    cout: usize,
    /// `[tap][pair][cout]`: channel `2 pair` in the low half, `2 pair + 1` (or 0) in the high.
    data: Vec<u32>,
}

impl PackedTaps {
    /// Packs per-tap weights laid out `[tap][cout][cin]`.
    pub(crate) fn new(taps_f32: &[f32], taps: usize, cout: usize, cin: usize) -> PackedTaps {
        let pairs = cin.div_ceil(2);
        let mut data = vec![0u32; taps * pairs * cout];
        for t in 0..taps {
            for co in 0..cout {
                let w = &taps_f32[(t * cout + co) * cin..][..cin];
                for p in 0..pairs {
                    let lo = bf16(w[2 * p]);
                    let hi = w.get(2 * p + 1).map_or(0, |&v| bf16(v));
                    data[(t * pairs + p) * cout + co] = lo | (hi << 16);
                }
            }
        }
        PackedTaps { taps, pairs, cout, data }
    }
}

/// `acc (cout x n, row stride n) = sum over taps t of W_t (cout x cin) . X_t`, where row `ci`
/// of `X_t` is `x[ci * plane + q0 + offsets[t] ..][..n]`: the per-tap products of
/// [`crate::conv::Conv2d::run`] in bf16. `scratch` holds the packed band between calls.
///
/// # Panics
/// When the CPU lacks the instructions ([`available`]; callers check it when the precision is
/// chosen), or when `x` is shorter than the band's reads (a bug in the caller).
#[allow(clippy::too_many_arguments)]
pub(crate) fn product_taps(
    w: &PackedTaps,
    x: &[f32],
    cin: usize,
    plane: usize,
    q0: usize,
    n: usize,
    offsets: &[usize],
    acc: &mut [f32],
    scratch: &mut Vec<u32>,
) {
    assert!(available(), "the bf16 convolution needs AVX-512 BF16");
    assert_eq!(offsets.len(), w.taps, "bf16 product: one offset per tap");
    assert_eq!(cin.div_ceil(2), w.pairs, "bf16 product: channel count");
    assert!(acc.len() >= w.cout * n, "bf16 product: accumulator too short");
    let max_off = offsets.iter().copied().max().unwrap_or(0);
    let reach = n + max_off;
    assert!(cin == 0 || (cin - 1) * plane + q0 + reach <= x.len(), "bf16 product: input too short");
    // Every kernel block reads COLS positions from its window start: pad the packed rows so
    // the last block's reads stay inside, with zeros.
    let stride = n.div_ceil(COLS) * COLS + max_off;
    scratch.clear();
    scratch.resize(w.pairs * stride, 0);
    for p in 0..w.pairs {
        let row = &mut scratch[p * stride..][..reach];
        let lo = &x[2 * p * plane + q0..][..reach];
        if 2 * p + 1 < cin {
            let hi = &x[(2 * p + 1) * plane + q0..][..reach];
            for ((d, &a), &b) in row.iter_mut().zip(lo).zip(hi) {
                *d = bf16(a) | (bf16(b) << 16);
            }
        } else {
            for (d, &a) in row.iter_mut().zip(lo) {
                *d = bf16(a);
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    {
        let band = Band { w, packed: scratch, stride, n, offsets };
        for c0 in (0..n).step_by(COLS) {
            for r0 in (0..w.cout).step_by(ROWS) {
                // SAFETY: `available()` was asserted above; `block` reads packed rows
                // `p * stride + offsets[t] + c0 .. + COLS`, and c0 + COLS <= stride - max_off
                // by the construction of `stride`; weights `(t * pairs + p) * cout + r0 + r`
                // for r < rows <= cout - r0; it writes `acc` rows r0..r0 + rows, columns c0..
                // min(c0 + COLS, n), inside `cout * n`, asserted above.
                unsafe {
                    match (w.cout - r0).min(ROWS) {
                        8 => block::<8>(&band, r0, c0, acc),
                        7 => block::<7>(&band, r0, c0, acc),
                        6 => block::<6>(&band, r0, c0, acc),
                        5 => block::<5>(&band, r0, c0, acc),
                        4 => block::<4>(&band, r0, c0, acc),
                        3 => block::<3>(&band, r0, c0, acc),
                        2 => block::<2>(&band, r0, c0, acc),
                        _ => block::<1>(&band, r0, c0, acc),
                    }
                }
            }
        }
    }
}

/// What every block of one band reads.
#[cfg(target_arch = "x86_64")]
struct Band<'a> {
    w: &'a PackedTaps,
    packed: &'a [u32],
    stride: usize,
    n: usize,
    offsets: &'a [usize],
}

/// Output channels `r0 .. r0 + R`, positions `c0 .. c0 + 32` (stored up to `n`).
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512 BF16, `r0 + R <= cout`, `c0 < n`, and the band's
/// packed rows must hold `stride >= ceil(n / 32) * 32 + max(offsets)` values each.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn block<const R: usize>(band: &Band<'_>, r0: usize, c0: usize, acc: &mut [f32]) {
    use std::arch::x86_64::*;
    let w = band.w;
    let mut sums = [[_mm512_setzero_ps(); 2]; R];
    let (wp, xp) = (w.data.as_ptr(), band.packed.as_ptr());
    for (t, &off) in band.offsets.iter().enumerate() {
        for p in 0..w.pairs {
            // SAFETY: p * stride + off + c0 + 32 <= (p + 1) * stride (# Safety), so both
            // 16-lane loads are inside `packed`; unaligned loads.
            let (b0, b1) = unsafe {
                let q = xp.add(p * band.stride + off + c0);
                (
                    std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(q.cast())),
                    std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(q.add(16).cast())),
                )
            };
            // SAFETY: (t * pairs + p) * cout + r0 + R <= taps * pairs * cout = data.len().
            let wk = unsafe { wp.add((t * w.pairs + p) * w.cout + r0) };
            for (r, s) in sums.iter_mut().enumerate() {
                // SAFETY: r < R, inside the run above; the pair is broadcast as one i32.
                let a = unsafe { std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(*wk.add(r) as i32)) };
                s[0] = _mm512_dpbf16_ps(s[0], a, b0);
                s[1] = _mm512_dpbf16_ps(s[1], a, b1);
            }
        }
    }
    let valid = band.n - c0;
    let mask = |k: usize| -> __mmask16 {
        let lanes = valid.saturating_sub(16 * k).min(16);
        if lanes == 16 { 0xffff } else { ((1u32 << lanes) - 1) as __mmask16 }
    };
    let (m0, m1) = (mask(0), mask(1));
    let out = acc.as_mut_ptr();
    for (r, s) in sums.iter().enumerate() {
        // SAFETY: row r0 + r < cout, columns c0 .. c0 + 32 masked to n: inside `cout * n`.
        unsafe {
            let o = out.add((r0 + r) * band.n + c0);
            _mm512_mask_storeu_ps(o, m0, s[0]);
            if m1 != 0 {
                _mm512_mask_storeu_ps(o.add(16), m1, s[1]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn rounding_is_to_nearest_even_and_keeps_eight_bits() {
        assert_eq!(bf16_value(bf16(1.0)), 1.0);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties go to the even one, 1.
        assert_eq!(bf16_value(bf16(1.0 + 1.0 / 256.0)), 1.0);
        assert_eq!(bf16_value(bf16(1.0 + 3.0 / 256.0)), 1.0 + 4.0 / 256.0);
        for &v in &values(1000, 3) {
            let r = bf16_value(bf16(v));
            assert!((r - v).abs() <= v.abs() / 256.0, "{v} -> {r}");
        }
    }

    /// Against the definition in f64 on the bf16-rounded inputs: every output within the fp32
    /// accumulation's error of the exact sum; odd channel counts, output channel counts that
    /// are not multiples of 8 and position counts that are not multiples of 32 included.
    #[test]
    fn equals_the_rounded_definition_up_to_fp32_accumulation() {
        if !available() {
            println!("skipped: this CPU has no AVX-512 BF16");
            return;
        }
        for &(cin, cout, taps, n, plane) in
            &[(3, 8, 9, 100, 160), (32, 32, 9, 64, 120), (5, 13, 4, 37, 60), (64, 9, 1, 33, 40)]
        {
            let offsets: Vec<usize> = (0..taps).map(|t| (t / 3) * 7 + t % 3).collect();
            let max_off = offsets.iter().copied().max().unwrap_or(0);
            let x = values(cin * plane + 64, 11);
            let q0 = 2;
            assert!(q0 + n + max_off <= plane);
            let wt = values(taps * cout * cin, 7);
            let packed = PackedTaps::new(&wt, taps, cout, cin);
            let mut acc = vec![f32::NAN; cout * n];
            let mut scratch = Vec::new();
            product_taps(&packed, &x, cin, plane, q0, n, &offsets, &mut acc, &mut scratch);
            let r = |v: f32| f64::from(bf16_value(bf16(v)));
            for co in 0..cout {
                for q in 0..n {
                    let (mut exact, mut magnitude) = (0.0f64, 0.0f64);
                    for (t, off) in offsets.iter().enumerate() {
                        for ci in 0..cin {
                            let term = r(wt[(t * cout + co) * cin + ci]) * r(x[ci * plane + q0 + off + q]);
                            exact += term;
                            magnitude += term.abs();
                        }
                    }
                    let got = f64::from(acc[co * n + q]);
                    let bound = magnitude * f64::from(f32::EPSILON) * (taps * cin) as f64 / 2.0 + 1e-30;
                    assert!(
                        (got - exact).abs() <= bound,
                        "cin {cin} cout {cout} taps {taps}: ({co}, {q}) {got} vs {exact} (bound {bound})"
                    );
                }
            }
        }
    }
}
