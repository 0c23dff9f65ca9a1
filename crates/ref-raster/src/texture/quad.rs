//! Trilinear lookups of four points at once: bilinear at eight (a 2x2 quad's four pixels at the two levels of a
//! trilinear lookup), in AVX2: coordinates, wrapping, texel indices and weights in 8 lanes;
//! the 32 texels and their sRGB decoding by plain loads.
//!
//! Every lane does the IEEE operations of [`super::MipTexture`]'s scalar `sample_level`, in the
//! same order and unfused (explicit multiply, then add), so the results are bit-identical to it;
//! `tests::quad_lookups_equal_the_scalar_ones` checks that over wrap modes, sizes and levels.
//! Where a lane would need what the vector path does not do (a coordinate beyond 2^30 texels,
//! or a wrap other than clamping and power-of-two repeating outside the texture), the whole
//! lookup returns `None` and the caller takes the scalar path.
// Unsafe here: calling the AVX2 function (the build enables AVX2), and moving 8 lanes between
// registers and arrays of 8 (`loadu`/`storeu` take raw pointers).
#![allow(unsafe_code)]

use super::Level;

/// How the vector path wraps one axis of a texture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum AxisWrap {
    /// Repeat on a power-of-two size at every level: `i & (n - 1)`.
    Mask,
    /// Clamp to edge: `i.clamp(0, n - 1)`.
    Clamp,
    /// Anything else: only footprints inside the texture (then wrapping changes nothing).
    Inside,
}

/// Trilinear RGBA (linear colour, linear alpha) of the four points `(u[k], v[k])`: bilinear on
/// `levels[0]` and on `levels[1]`, blended by `t` (`a + (b - a) * t`; the first alone when `t`
/// is 0), as `sample_lod` does; `None` where the scalar path must take over.
/// Without AVX2 in the build it returns `None`: the scalar path does every lookup.
#[inline]
pub(super) fn trilinear4(
    texels: &[[u8; 4]],
    decode: &[f32; 256],
    levels: [&Level; 2],
    wrap: [AxisWrap; 2],
    t: f32,
    u: [f32; 4],
    v: [f32; 4],
) -> Option<[[f32; 4]; 4]> {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    // SAFETY: the build enables AVX2 (this line exists only under that `cfg`), so the CPU
    // running it has AVX2.
    return unsafe { trilinear4_avx2(texels, decode, levels, wrap, t, u, v) };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let _ = (texels, decode, levels, wrap, t, u, v);
        None
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[target_feature(enable = "avx2")]
fn trilinear4_avx2(
    texels: &[[u8; 4]],
    decode: &[f32; 256],
    levels: [&Level; 2],
    wrap: [AxisWrap; 2],
    t: f32,
    u: [f32; 4],
    v: [f32; 4],
) -> Option<[[f32; 4]; 4]> {
    use std::arch::x86_64::*;

    // Lanes 0-3 read levels[0], lanes 4-7 levels[1].
    let split_i = |f: fn(&Level) -> i32| _mm256_set_m128i(_mm_set1_epi32(f(levels[1])), _mm_set1_epi32(f(levels[0])));
    // Sizes below 2^31 convert to f32 as `as f32` does (round to nearest).
    let split_f = |f: fn(&Level) -> i32| _mm256_cvtepi32_ps(split_i(f));
    let us = _mm256_setr_ps(u[0], u[1], u[2], u[3], u[0], u[1], u[2], u[3]);
    let vs = _mm256_setr_ps(v[0], v[1], v[2], v[3], v[0], v[1], v[2], v[3]);
    let half = _mm256_set1_ps(0.5);
    // x = u * width - 0.5, as the scalar path rounds it.
    let x = _mm256_sub_ps(_mm256_mul_ps(us, split_f(|l| l.width as i32)), half);
    let y = _mm256_sub_ps(_mm256_mul_ps(vs, split_f(|l| l.height as i32)), half);
    let limit = _mm256_set1_ps(1_073_741_824.0); // 2^30
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    let near = |a: __m256| _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(a, abs), limit)) == 0xff;
    if !(near(x) && near(y)) {
        return None;
    }
    let (xf, yf) = (_mm256_floor_ps(x), _mm256_floor_ps(y));
    let (fx, fy) = (_mm256_sub_ps(x, xf), _mm256_sub_ps(y, yf));
    let (xi, yi) = (_mm256_cvtps_epi32(xf), _mm256_cvtps_epi32(yf));
    let one = _mm256_set1_epi32(1);
    let zero = _mm256_setzero_si256();
    // Texel i and its right (lower) neighbour, wrapped.
    let pair = |i: __m256i, n: __m256i, mode: AxisWrap| -> Option<(__m256i, __m256i)> {
        let last = _mm256_sub_epi32(n, one);
        let next = _mm256_add_epi32(i, one);
        match mode {
            AxisWrap::Mask => Some((_mm256_and_si256(i, last), _mm256_and_si256(next, last))),
            AxisWrap::Clamp => Some((
                _mm256_min_epi32(_mm256_max_epi32(i, zero), last),
                _mm256_min_epi32(_mm256_max_epi32(next, zero), last),
            )),
            AxisWrap::Inside => {
                let below = _mm256_cmpgt_epi32(zero, i);
                let beyond = _mm256_cmpgt_epi32(next, last);
                (_mm256_testz_si256(_mm256_or_si256(below, beyond), _mm256_or_si256(below, beyond)) == 1)
                    .then_some((i, next))
            }
        }
    };
    let (xa, xb) = pair(xi, split_i(|l| l.width as i32), wrap[0])?;
    let (ya, yb) = pair(yi, split_i(|l| l.height as i32), wrap[1])?;
    let offset = split_i(|l| l.offset as i32);
    let blocks_x = split_i(|l| l.blocks_x as i32);
    let three = _mm256_set1_epi32(3);
    // Index of (x, y): offset + (((y >> 2) * blocks_x + (x >> 2)) << 4 | (y & 3) << 2 | (x & 3)).
    let at = |x: __m256i, y: __m256i| {
        let block =
            _mm256_add_epi32(_mm256_mullo_epi32(_mm256_srli_epi32::<2>(y), blocks_x), _mm256_srli_epi32::<2>(x));
        let within = _mm256_or_si256(_mm256_slli_epi32::<2>(_mm256_and_si256(y, three)), _mm256_and_si256(x, three));
        _mm256_add_epi32(offset, _mm256_or_si256(_mm256_slli_epi32::<4>(block), within))
    };
    // The texels and their decoding by plain (bounds-checked) loads: on the AMD EPYC measured,
    // 32 texel and 96 table loads take as long as 16 gathers (83 and 82 ns per call), and they
    // need no unchecked indexing.
    let mut index = [[0i32; 8]; 4];
    for (slot, (x, y)) in index.iter_mut().zip([(xa, ya), (xb, ya), (xa, yb), (xb, yb)]) {
        // SAFETY: `slot` is 8 i32s, the unaligned store's width.
        unsafe { _mm256_storeu_si256(slot.as_mut_ptr().cast(), at(x, y)) };
    }
    let mut channels = [[[0f32; 8]; 4]; 4];
    for (corner, idx) in channels.iter_mut().zip(&index) {
        for lane in 0..8 {
            let t = texels[idx[lane] as usize];
            corner[0][lane] = decode[t[0] as usize];
            corner[1][lane] = decode[t[1] as usize];
            corner[2][lane] = decode[t[2] as usize];
            corner[3][lane] = f32::from(t[3]) * (1.0 / 255.0);
        }
    }
    // SAFETY: each array is 8 f32s, the unaligned load's width.
    let load = |c: &[[f32; 8]; 4]| c.map(|lane| unsafe { _mm256_loadu_ps(lane.as_ptr()) });
    let [a, b, c, d] = [load(&channels[0]), load(&channels[1]), load(&channels[2]), load(&channels[3])];
    let blend = |k: usize| {
        // top = a + (b - a) * fx; bottom = c + (d - c) * fx; top + (bottom - top) * fy.
        let top = _mm256_add_ps(a[k], _mm256_mul_ps(_mm256_sub_ps(b[k], a[k]), fx));
        let bottom = _mm256_add_ps(c[k], _mm256_mul_ps(_mm256_sub_ps(d[k], c[k]), fx));
        let value = _mm256_add_ps(top, _mm256_mul_ps(_mm256_sub_ps(bottom, top), fy));
        // Between the levels: lo + (hi - lo) * t, or lo alone when t is 0.
        let (lo, hi) = (_mm256_castps256_ps128(value), _mm256_extractf128_ps::<1>(value));
        if t == 0.0 { lo } else { _mm_add_ps(lo, _mm_mul_ps(_mm_sub_ps(hi, lo), _mm_set1_ps(t))) }
    };
    let (r, g, b, a) = (blend(0), blend(1), blend(2), blend(3));
    // Channel-major to pixel-major (a 4x4 transpose).
    let (t0, t1) = (_mm_unpacklo_ps(r, g), _mm_unpacklo_ps(b, a));
    let (t2, t3) = (_mm_unpackhi_ps(r, g), _mm_unpackhi_ps(b, a));
    let pixels = [_mm_movelh_ps(t0, t1), _mm_movehl_ps(t1, t0), _mm_movelh_ps(t2, t3), _mm_movehl_ps(t3, t2)];
    let mut out = [[0f32; 4]; 4];
    for (o, p) in out.iter_mut().zip(pixels) {
        // SAFETY: `o` is 4 f32s, the unaligned store's width.
        unsafe { _mm_storeu_ps(o.as_mut_ptr(), p) };
    }
    Some(out)
}
