//! sRGB transfer functions: a 256-entry decode table and an exactly rounded encoder.
//!
//! Encoding is `round(255 * srgb(linear))` computed without `powf` on the hot path: the 255
//! decision thresholds (the linear values whose sRGB encoding is `k + 0.5`) are precomputed
//! once, and a branch-free binary search over them gives the same byte as the exact formula.

use std::sync::OnceLock;

/// sRGB-encoded value in [0, 1] to linear, the IEC 61966-2-1 formula.
pub fn srgb_to_linear(s: f64) -> f64 {
    if s <= 0.04045 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
}

/// Linear value in [0, 1] to sRGB-encoded, the IEC 61966-2-1 formula.
pub fn linear_to_srgb(l: f64) -> f64 {
    if l <= 0.003_130_8 { l * 12.92 } else { 1.055 * l.powf(1.0 / 2.4) - 0.055 }
}

/// Bins of the encoder's first guess.
const GUESS_BINS: usize = 4096;

struct Tables {
    decode: [f32; 256],
    /// `thresholds[k]` is the smallest linear value that encodes to `k + 1` (padded to 256).
    thresholds: [f32; 256],
    /// `guess[i]` is the encoding of the lowest linear value of bin `i` (width 1/4096): a
    /// lower bound that the thresholds then correct by at most a few steps.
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
        let guess = (0..GUESS_BINS)
            .map(|i| {
                let lo = i as f32 / GUESS_BINS as f32;
                thresholds.iter().take_while(|&&t| t <= lo).count() as u8
            })
            .collect();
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
    /// Exactly rounded sRGB byte of `linear`: a table lookup for a lower bound, then steps
    /// up over the exact thresholds (at most 3 in the darkest bins, usually 0).
    #[inline]
    pub fn encode(&self, linear: f32) -> u8 {
        // NaN and negatives encode as 0.
        if linear.is_nan() || linear <= 0.0 {
            return 0;
        }
        if linear >= 1.0 {
            return 255;
        }
        let bin = ((linear * GUESS_BINS as f32) as usize).min(GUESS_BINS - 1);
        let mut k = self.guess[bin] as usize;
        while k < 255 && self.thresholds[k] <= linear {
            k += 1;
        }
        k as u8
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
    }

    #[test]
    fn decode_then_encode_round_trips_every_byte() {
        for k in 0..=255u8 {
            assert_eq!(encode(decode_table()[k as usize]), k);
        }
    }
}
