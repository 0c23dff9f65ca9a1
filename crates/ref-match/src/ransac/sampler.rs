//! Uniform minimal samples from a seeded PCG.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Draws `k` distinct indices out of `0..n`, uniformly, reproducibly from a seed.
#[derive(Debug)]
pub(crate) struct Sampler {
    rng: Pcg64,
    n: usize,
}

impl Sampler {
    /// A sampler over `0..n`.
    pub fn new(seed: u64, n: usize) -> Self {
        Sampler { rng: Pcg64::seed_from_u64(seed), n }
    }

    /// Fills `out` with distinct indices (rejection of repeats: `k` is tiny next to `n` in
    /// practice). Callers guarantee `out.len() <= n`, which makes the loop terminate.
    pub fn draw(&mut self, out: &mut [usize]) {
        debug_assert!(out.len() <= self.n);
        for k in 0..out.len() {
            out[k] = loop {
                let i = self.rng.random_range(0..self.n);
                if !out[..k].contains(&i) {
                    break i;
                }
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distinct_reproducible_and_covering() {
        let (mut s1, mut s2) = (Sampler::new(9, 5), Sampler::new(9, 5));
        let mut seen = [0usize; 5];
        for _ in 0..200 {
            let (mut a, mut b) = ([0; 4], [0; 4]);
            s1.draw(&mut a);
            s2.draw(&mut b);
            assert_eq!(a, b);
            for i in 0..4 {
                assert!(a[i] < 5 && !a[..i].contains(&a[i]));
                seen[a[i]] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c > 100), "{seen:?}");
        let mut all = [0; 5];
        Sampler::new(1, 5).draw(&mut all);
        all.sort_unstable();
        assert_eq!(all, [0, 1, 2, 3, 4]);
    }
}
