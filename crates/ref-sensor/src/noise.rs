//! Shot and read noise in linear light (see the crate docs for the model).

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;

use crate::SensorNoise;

/// The standard deviation, in linear units, of a pixel whose mean linear value is `mean`.
pub fn sigma(mean: f32, n: &SensorNoise) -> f32 {
    let e = mean.max(0.0) * n.full_well_e;
    (e + n.read_noise_e * n.read_noise_e).sqrt() / n.full_well_e
}

/// SplitMix64 finaliser: decorrelates the per-row seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Adds noise to every value of `linear` (rows of `row_len` values, one stream per row) and
/// clips to [0, 1].
pub fn add_noise(linear: &mut [f32], row_len: usize, n: &SensorNoise, seed: u64) {
    let (full_well, read2) = (n.full_well_e, n.read_noise_e * n.read_noise_e);
    linear.par_chunks_mut(row_len.max(1)).enumerate().for_each(|(row, values)| {
        let mut rng = Pcg64Mcg::seed_from_u64(mix(seed ^ mix(row as u64)));
        for v in values.iter_mut() {
            // Standard normal by rand_distr's ziggurat.
            let z: f32 = rng.sample(StandardNormal);
            let e = v.max(0.0) * full_well;
            let noisy = *v + (e + read2).sqrt() / full_well * z;
            *v = noisy.clamp(0.0, 1.0);
        }
    });
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_stated_mean_and_variance() {
        let n = SensorNoise { full_well_e: 2000.0, read_noise_e: 8.0 };
        for mean in [0.05f32, 0.25, 0.6] {
            let mut v = vec![mean; 200_000];
            add_noise(&mut v, 1000, &n, 42);
            let m = v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|&x| (f64::from(x) - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
            let want = f64::from(sigma(mean, &n));
            // Mean within 4 standard errors; the sample standard deviation within 1 %
            // (its relative standard error is 1/sqrt(2N) = 0.16 %).
            assert!((m - f64::from(mean)).abs() < 4.0 * want / (v.len() as f64).sqrt(), "mean {m} vs {mean}");
            assert!((var.sqrt() / want - 1.0).abs() < 0.01, "sigma {} vs {want}", var.sqrt());
            // Negative control: shot noise alone (no read noise) is measurably smaller.
            let shot_only = (f64::from(mean) * 2000.0).sqrt() / 2000.0;
            assert!((var.sqrt() / shot_only - 1.0).abs() > 0.01 || mean > 0.5);
        }
        // sigma^2 = (e + r^2) / W^2: at mean 0.25, (500 + 64) / 4e6.
        assert!((sigma(0.25, &n) - (564f32).sqrt() / 2000.0).abs() < 1e-7);
    }

    #[test]
    fn noise_is_deterministic_and_seeded() {
        let n = SensorNoise { full_well_e: 1000.0, read_noise_e: 3.0 };
        let mut a = vec![0.3f32; 5000];
        let mut b = a.clone();
        let mut c = a.clone();
        add_noise(&mut a, 100, &n, 7);
        add_noise(&mut b, 100, &n, 7);
        add_noise(&mut c, 100, &n, 8);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let mut d = vec![0.3f32; 5000];
        pool.install(|| add_noise(&mut d, 100, &n, 7));
        assert_eq!(a, d, "one thread gives the same noise");
    }
}
