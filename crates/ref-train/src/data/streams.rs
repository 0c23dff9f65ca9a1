//! Independent random streams per `(seed, pair index, purpose)`.
//!
//! Every random choice of pair `i` draws from a stream seeded from the data seed, `i` and a
//! fixed tag for what it decides, so a pair never depends on another pair, on the order pairs
//! are made in or on the thread count, and turning one option on (rotation augmentation, for
//! example) leaves every other choice of the pair as it was.

use rand::SeedableRng;
use rand_pcg::Pcg64;

/// What a stream decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub(crate) enum Stream {
    /// Rendered or synthetic, and which city.
    Kind = 1,
    /// Poses, crops and the tint of rendered views.
    View = 2,
    /// The homography of a synthetic pair.
    Homography = 3,
    /// The photometric jitter of a synthetic pair.
    Jitter = 4,
    /// The rotation augmentation.
    Rotation = 5,
    /// The flight conditions of each view.
    Conditions = 6,
}

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The stream of `purpose` for pair `index` under `seed`.
pub(crate) fn stream(seed: u64, index: u64, purpose: Stream) -> Pcg64 {
    Pcg64::seed_from_u64(mix(mix(mix(seed) ^ index) ^ purpose as u64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_differ_by_seed_index_and_purpose() {
        let draw = |s, i, p| stream(s, i, p).random::<u64>();
        let a = draw(1, 2, Stream::View);
        assert_eq!(a, draw(1, 2, Stream::View));
        assert_ne!(a, draw(2, 2, Stream::View));
        assert_ne!(a, draw(1, 3, Stream::View));
        assert_ne!(a, draw(1, 2, Stream::Kind));
        // Seed and index do not simply commute.
        assert_ne!(draw(1, 2, Stream::View), draw(2, 1, Stream::View));
    }
}
