//! sRGB transfer functions: a 256-entry decode table and an exactly rounded encoder.
//!
//! Encoding is `round(255 * srgb(linear))` computed without `powf` on the hot path: the 255
//! decision thresholds (the linear values whose sRGB encoding is `k + 0.5`) are precomputed
//! once. A value's top 16 bits (exponent and 7 mantissa bits) pick a bin so narrow that it holds
//! at most one threshold, so a table lookup and one comparison give the same byte as the exact
//! formula, without branches.

use std::sync::OnceLock;

/// sRGB-encoded value in [0, 1] to linear, the IEC 61966-2-1 formula.
pub fn srgb_to_linear(s: f64) -> f64 {
    if s <= 0.04045 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
}

/// Linear value in [0, 1] to sRGB-encoded, the IEC 61966-2-1 formula.
pub fn linear_to_srgb(l: f64) -> f64 {
    if l <= 0.003_130_8 { l * 12.92 } else { 1.055 * l.powf(1.0 / 2.4) - 0.055 }
}

/// The encoder's bins: one per value of `bits >> 16` from [`LOW_BIN`] (the bits of 2^-13) up
/// to 1.0: 13 octaves of 128 bins. Everything below 2^-13 falls in bin 0 and encodes to 0 (the
/// first threshold is 1.5e-4).
const BIN_SHIFT: u32 = 16;
const LOW_BIN: u32 = 0x3900_0000 >> BIN_SHIFT;
const BINS: usize = ((0x3f80_0000 >> BIN_SHIFT) - LOW_BIN) as usize;

/// The encoder's bin of a value in [0, 1).
#[inline]
fn bin(linear: f32) -> usize {
    ((linear.to_bits() >> BIN_SHIFT).saturating_sub(LOW_BIN) as usize).min(BINS - 1)
}

struct Tables {
    decode: [f32; 256],
    /// `thresholds[k]` is the smallest linear value that encodes to `k + 1` (padded to 256).
    thresholds: [f32; 256],
    /// `guess[i]` is the encoding of the lowest linear value of bin `i` (see [`bin`]): the
    /// answer, or one below it when the bin holds a threshold.
    guess: Vec<u8>,
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut decode = [0.0f32; 256];
        for (k, d) in decode.iter_mut().enumerate() {
            *d = srgb_to_linear(k as f64 / 255.0) as f32;
        }
        let mut thresholds = [f32::INFINITY; 256];
        for (k, t) in thresholds.iter_mut().enumerate().take(255) {
            // Smallest f32 whose exact encoding rounds up to k + 1.
            let mid = srgb_to_linear((k as f64 + 0.5) / 255.0) as f32;
            let mut v = mid;
            while v > 0.0 && (linear_to_srgb(f64::from(prev_f32(v))) * 255.0 + 0.5).floor() as usize > k {
                v = prev_f32(v);
            }
            while (linear_to_srgb(f64::from(v)) * 255.0 + 0.5).floor() as usize <= k {
                v = next_f32(v);
            }
            *t = v;
        }
        let lowest = |i: usize| if i == 0 { 0.0 } else { f32::from_bits((LOW_BIN + i as u32) << BIN_SHIFT) };
        let guess: Vec<u8> =
            (0..BINS).map(|i| thresholds.iter().take_while(|&&t| t <= lowest(i)).count() as u8).collect();
        // The encoder's one comparison is enough only if no bin holds two thresholds.
        for i in 0..BINS {
            let below_next = if i + 1 < BINS { lowest(i + 1) } else { 1.0 };
            let inside = thresholds.iter().filter(|&&t| t > lowest(i) && t < below_next).count();
            assert!(inside <= 1, "sRGB encoder bin {i} holds {inside} thresholds");
        }
        Tables { decode, thresholds, guess }
    })
}

fn next_f32(v: f32) -> f32 {
    f32::from_bits(v.to_bits() + 1)
}

fn prev_f32(v: f32) -> f32 {
    f32::from_bits(v.to_bits() - 1)
}

/// The decode table: `table[k]` is the linear value of the sRGB byte `k`.
pub fn decode_table() -> &'static [f32; 256] {
    &tables().decode
}

/// Exactly rounded sRGB encoding of a linear value (clamped to [0, 1]; NaN encodes as 0).
#[inline]
pub fn encode(linear: f32) -> u8 {
    Encoder::default().encode(linear)
}

/// [`encode`] with the tables fetched once, for loops.
#[derive(Clone, Copy, Debug)]
pub struct Encoder {
    thresholds: &'static [f32; 256],
    guess: &'static [u8],
}

impl Default for Encoder {
    fn default() -> Self {
        let t = tables();
        Self { thresholds: &t.thresholds, guess: &t.guess }
    }
}

impl Encoder {
    /// Exactly rounded sRGB byte of `linear`: the bin's lower bound, plus one when `linear`
    /// reaches the next threshold (a bin holds at most one).
    #[inline]
    pub fn encode(&self, linear: f32) -> u8 {
        // NaN and negatives encode as 0; `v` is then in [0, 1].
        let v = if linear > 0.0 { linear.min(1.0) } else { 0.0 };
        if v == 1.0 {
            return 255;
        }
        let k = self.guess[bin(v)];
        // thresholds[255] is infinite, so k + 1 never passes 255.
        k + u8::from(self.thresholds[k as usize] <= v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_matches_the_formula_on_a_dense_sweep() {
        for i in 0..=200_000u32 {
            let l = i as f32 / 200_000.0;
            let exact = (linear_to_srgb(f64::from(l)) * 255.0 + 0.5).floor() as u8;
            assert_eq!(encode(l), exact, "linear {l}");
        }
        assert_eq!(encode(-1.0), 0);
        assert_eq!(encode(2.0), 255);
        assert_eq!(encode(f32::NAN), 0);
        assert_eq!(encode(f32::INFINITY), 255);
        assert_eq!(encode(f32::NEG_INFINITY), 0);
        assert_eq!(encode(f32::MIN_POSITIVE / 2.0), 0);
    }

    #[test]
    fn encode_is_exact_on_every_16th_f32_in_the_unit_interval() {
        // (Run once over every f32 in [0, 1]: no difference; that takes 5 s.)
        let mut wrong = Vec::new();
        for bits in (0..=1.0f32.to_bits()).step_by(16) {
            let l = f32::from_bits(bits);
            let exact = (linear_to_srgb(f64::from(l)) * 255.0 + 0.5).floor() as u8;
            if encode(l) != exact && wrong.len() < 10 {
                wrong.push(l);
            }
        }
        assert!(wrong.is_empty(), "encoded wrongly: {wrong:?}");
    }

    #[test]
    fn encode_is_exact_around_every_threshold() {
        // The decisions happen at the thresholds: the values just below and at each one, and a
        // few ulps around, against the f64 formula.
        for &t in &tables().thresholds[..255] {
            for d in -4i32..=4 {
                let l = f32::from_bits((t.to_bits() as i32 + d) as u32);
                let exact = (linear_to_srgb(f64::from(l)) * 255.0 + 0.5).floor() as u8;
                assert_eq!(encode(l), exact, "linear {l:e} (threshold {t:e} {d:+} ulp)");
            }
        }
        // Every bin's edges.
        for i in 1..BINS {
            let lo = f32::from_bits((LOW_BIN + i as u32) << BIN_SHIFT);
            for l in [lo, f32::from_bits(lo.to_bits() - 1)] {
                let exact = (linear_to_srgb(f64::from(l)) * 255.0 + 0.5).floor() as u8;
                assert_eq!(encode(l), exact, "linear {l:e} (bin {i})");
            }
        }
    }

    #[test]
    fn decode_then_encode_round_trips_every_byte() {
        for k in 0..=255u8 {
            assert_eq!(encode(decode_table()[k as usize]), k);
        }
    }
}
