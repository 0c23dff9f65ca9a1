//! Seeds, a small random-number wrapper, integer hashing and periodic noise.
//!
//! Everything here is plain integer and `f32` arithmetic (`floor`, `+`, `*`, `sqrt`), so the
//! results are identical on every run and on every thread. Per-object random streams are
//! derived from `(seed, stream, id)` with [`sub_seed`], so the order in which objects are
//! generated (or which thread generates them) cannot change what they look like.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Random stream identifiers passed to [`sub_seed`].
pub(crate) mod stream {
    pub(crate) const LAYOUT: u64 = 1;
    pub(crate) const RIVER: u64 = 2;
    pub(crate) const BLOCK: u64 = 3;
    pub(crate) const STREET: u64 = 4;
    pub(crate) const TEXTURE: u64 = 5;
    pub(crate) const BRIDGE: u64 = 7;
}

/// SplitMix64 finaliser: a good 64-bit mixing function.
pub(crate) fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of object `id` in random stream `stream` of the city seeded with `seed`.
pub(crate) fn sub_seed(seed: u64, stream: u64, id: u64) -> u64 {
    splitmix(
        splitmix(splitmix(seed) ^ stream.wrapping_mul(0xA24B_AED4_963E_E407)) ^ id.wrapping_mul(0x9FB2_1C65_1E98_DF25),
    )
}

/// A seeded random generator with panic-free helpers (empty ranges return their start).
#[derive(Debug, Clone)]
pub(crate) struct Rand(Pcg64);

impl Rand {
    /// Generator for object `id` of `stream`.
    pub(crate) fn new(seed: u64, stream: u64, id: u64) -> Self {
        Self(Pcg64::seed_from_u64(sub_seed(seed, stream, id)))
    }

    /// Uniform in `[a, b)`; `a` when the range is empty.
    pub(crate) fn f(&mut self, a: f32, b: f32) -> f32 {
        if b > a { self.0.random_range(a..b) } else { a }
    }

    /// Uniform integer in `[a, b)`; `a` when the range is empty.
    pub(crate) fn i(&mut self, a: i64, b: i64) -> i64 {
        if b > a { self.0.random_range(a..b) } else { a }
    }

    /// Uniform index in `[0, n)`; 0 when `n == 0`.
    pub(crate) fn index(&mut self, n: usize) -> usize {
        if n > 1 { self.0.random_range(0..n) } else { 0 }
    }

    /// True with probability `p`.
    pub(crate) fn chance(&mut self, p: f32) -> bool {
        self.0.random::<f32>() < p
    }

    /// An independent generator seeded from this one.
    pub(crate) fn fork(&mut self) -> Rand {
        Rand(Pcg64::seed_from_u64(self.u64()))
    }

    /// A fresh 64-bit value (for deriving seeds).
    pub(crate) fn u64(&mut self) -> u64 {
        self.0.random::<u64>()
    }

    /// Index chosen with probability proportional to `weights` (non-negative); 0 if all zero.
    /// A uniformly chosen element of a non-empty slice.
    pub(crate) fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.index(items.len())]
    }

    pub(crate) fn weighted(&mut self, weights: &[f32]) -> usize {
        let total: f32 = weights.iter().map(|w| w.max(0.0)).sum();
        if total <= 0.0 {
            return 0;
        }
        let mut x = self.f(0.0, total);
        for (i, w) in weights.iter().enumerate() {
            x -= w.max(0.0);
            if x < 0.0 {
                return i;
            }
        }
        weights.len().saturating_sub(1)
    }
}

/// 32-bit integer hash of a lattice point and a seed.
pub(crate) fn hash2(x: i32, y: i32, seed: u32) -> u32 {
    let mut h =
        (x as u32).wrapping_mul(0x8DA6_B343) ^ (y as u32).wrapping_mul(0xD816_3841) ^ seed.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7FEB_352D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846C_A68B);
    h ^= h >> 16;
    h
}

/// [`hash2`] mapped to `[0, 1)`.
pub(crate) fn hash01(x: i32, y: i32, seed: u32) -> f32 {
    (hash2(x, y, seed) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// `floor` as an integer (exact for the coordinate ranges used here; avoids a libm call).
#[inline(always)]
fn ifloor(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x { i - 1 } else { i }
}

#[inline(always)]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

const GRADIENTS: [(f32, f32); 8] = [
    (1.0, 0.0),
    (-1.0, 0.0),
    (0.0, 1.0),
    (0.0, -1.0),
    (0.707_106_77, 0.707_106_77),
    (-0.707_106_77, 0.707_106_77),
    (0.707_106_77, -0.707_106_77),
    (-0.707_106_77, -0.707_106_77),
];

/// `i` modulo `p` (non-negative), avoiding the division in the common cases.
#[inline(always)]
fn wrap(i: i32, p: i32) -> i32 {
    if (0..p).contains(&i) {
        i
    } else if i < 0 && i >= -p {
        i + p
    } else if i >= p && i < 2 * p {
        i - p
    } else {
        i.rem_euclid(p)
    }
}

#[inline(always)]
fn grad(ix: i32, iy: i32, pu: i32, pv: i32, seed: u32, dx: f32, dy: f32) -> f32 {
    let h = hash2(wrap(ix, pu), wrap(iy, pv), seed);
    let (gx, gy) = GRADIENTS[(h & 7) as usize];
    gx * dx + gy * dy
}

/// Gradient (Perlin) noise at `(u, v)` in lattice cells, periodic with `period` cells on both
/// axes, roughly in `[-1, 1]`.
pub(crate) fn perlin(u: f32, v: f32, period: i32, seed: u32) -> f32 {
    perlin2(u, v, period, period, seed)
}

/// [`perlin`] with separate periods along `u` and `v`.
pub(crate) fn perlin2(u: f32, v: f32, pu: i32, pv: i32, seed: u32) -> f32 {
    let pu = pu.max(1);
    let pv = pv.max(1);
    let ix = ifloor(u);
    let iy = ifloor(v);
    let tx = u - ix as f32;
    let ty = v - iy as f32;
    let n00 = grad(ix, iy, pu, pv, seed, tx, ty);
    let n10 = grad(ix + 1, iy, pu, pv, seed, tx - 1.0, ty);
    let n01 = grad(ix, iy + 1, pu, pv, seed, tx, ty - 1.0);
    let n11 = grad(ix + 1, iy + 1, pu, pv, seed, tx - 1.0, ty - 1.0);
    let sx = fade(tx);
    let sy = fade(ty);
    let a = n00 + (n10 - n00) * sx;
    let b = n01 + (n11 - n01) * sx;
    (a + (b - a) * sy) * 1.4
}

/// Anisotropic fractal noise on a texture of side 1: `pu` x `pv` cells in the first octave.
pub(crate) fn fbm2(x: f32, y: f32, pu: i32, pv: i32, octaves: u32, gain: f32, seed: u32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let (mut a, mut b) = (pu.max(1), pv.max(1));
    for o in 0..octaves {
        sum += amp * perlin2(x * a as f32, y * b as f32, a, b, seed.wrapping_add(o.wrapping_mul(0x9E37)));
        norm += amp;
        amp *= gain;
        a = a.saturating_mul(2);
        b = b.saturating_mul(2);
    }
    if norm > 0.0 { sum / norm } else { 0.0 }
}

/// Fractal sum of [`perlin`] octaves on a texture of side 1: `(x, y)` in `[0, 1)`, the first
/// octave has `period` cells across the texture, each further octave doubles it. Result is
/// normalised to roughly `[-1, 1]`; the pattern tiles with period 1.
pub(crate) fn fbm(x: f32, y: f32, period: i32, octaves: u32, gain: f32, seed: u32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut p = period.max(1);
    for o in 0..octaves {
        sum += amp * perlin(x * p as f32, y * p as f32, p, seed.wrapping_add(o.wrapping_mul(0x9E37)));
        norm += amp;
        amp *= gain;
        p = p.saturating_mul(2);
    }
    if norm > 0.0 { sum / norm } else { 0.0 }
}

/// Non-periodic fractal noise on world coordinates (metres), `scale` metres per first-octave
/// cell; roughly `[-1, 1]`.
pub(crate) fn world_fbm(x: f32, z: f32, scale: f32, octaves: u32, seed: u32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut f = 1.0 / scale.max(1e-3);
    for o in 0..octaves {
        sum += amp * perlin(x * f, z * f, 1 << 20, seed.wrapping_add(o.wrapping_mul(0x51ED)));
        norm += amp;
        amp *= 0.5;
        f *= 2.0;
    }
    if norm > 0.0 { sum / norm } else { 0.0 }
}

/// Result of a cellular (Worley) noise lookup.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cell {
    /// Distance to the nearest feature point, in cells.
    pub f1: f32,
    /// Distance to the second nearest feature point, in cells.
    pub f2: f32,
    /// Hash identifying the nearest cell (stable under wrapping).
    pub id: u32,
    /// Offset from the nearest feature point to the query, in cells.
    pub dx: f32,
    /// Offset from the nearest feature point to the query, in cells.
    pub dy: f32,
}

/// Periodic cellular noise at `(u, v)` in cells, one jittered feature point per cell,
/// `jitter` in `[0, 1]`.
pub(crate) fn worley(u: f32, v: f32, period: i32, jitter: f32, seed: u32) -> Cell {
    let period = period.max(1);
    let ix = ifloor(u);
    let iy = ifloor(v);
    let (mut d1, mut d2) = (f32::MAX, f32::MAX);
    let (mut id, mut bx, mut by) = (0, 0.0, 0.0);
    for oy in -1..=1 {
        let cy = iy + oy;
        let wy = wrap(cy, period);
        for ox in -1..=1 {
            let cx = ix + ox;
            let h = hash2(wrap(cx, period), wy, seed);
            let jx = ((h & 0xFFFF) as f32 * (1.0 / 65_535.0) - 0.5) * jitter + 0.5;
            let jy = ((h >> 16) as f32 * (1.0 / 65_535.0) - 0.5) * jitter + 0.5;
            let dx = u - (cx as f32 + jx);
            let dy = v - (cy as f32 + jy);
            let d = dx * dx + dy * dy;
            if d < d1 {
                d2 = d1;
                d1 = d;
                id = h;
                bx = dx;
                by = dy;
            } else if d < d2 {
                d2 = d;
            }
        }
    }
    Cell { f1: d1.sqrt(), f2: d2.sqrt(), id, dx: bx, dy: by }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perlin_is_periodic() {
        for i in 0..20 {
            let u = i as f32 * 0.37;
            let v = i as f32 * 0.91;
            let a = perlin(u, v, 8, 3);
            let b = perlin(u + 8.0, v - 16.0, 8, 3);
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        let a = fbm(0.0, 0.3, 4, 5, 0.5, 9);
        let b = fbm(1.0, 1.3, 4, 5, 0.5, 9);
        assert!((a - b).abs() < 1e-3);
    }

    #[test]
    fn sub_seeds_differ() {
        assert_ne!(sub_seed(0, 1, 0), sub_seed(0, 1, 1));
        assert_ne!(sub_seed(0, 1, 0), sub_seed(0, 2, 0));
        assert_ne!(sub_seed(0, 1, 0), sub_seed(1, 1, 0));
        let mut r = Rand::new(5, 1, 2);
        for _ in 0..100 {
            let x = r.f(2.0, 3.0);
            assert!((2.0..3.0).contains(&x));
        }
        assert_eq!(r.f(3.0, 3.0), 3.0);
    }
}
