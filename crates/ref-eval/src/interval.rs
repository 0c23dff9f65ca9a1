//! 95 % confidence intervals of a recall: the Wilson score interval for independent trials,
//! and a cluster (per-query) percentile bootstrap for retrievals that share a query.
//!
//! Every interval is in percent, like the recalls it belongs to.

/// The standard normal quantile of 0.975: a two-sided 95 % interval.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// A confidence interval, percent.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    /// The smallest interval holding both.
    pub fn hull(self, other: Interval) -> Interval {
        Interval { lo: self.lo.min(other.lo), hi: self.hi.max(other.hi) }
    }
}

/// The Wilson score interval of `successes` out of `trials` independent trials at normal
/// quantile `z` (use [`Z_95`]), percent:
/// `(p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)`.
/// Unlike the normal approximation `p ± z sqrt(p(1-p)/n)` it stays inside [0, 100] and does not
/// collapse to a point at 0 or n successes. No trials: [0, 100] (nothing is known).
pub fn wilson(successes: usize, trials: usize, z: f64) -> Interval {
    if trials == 0 {
        return Interval { lo: 0.0, hi: 100.0 };
    }
    let n = trials as f64;
    let p = successes.min(trials) as f64 / n;
    let z2 = z * z;
    let d = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / d;
    let half = z / d * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    // At 0 or n successes the closed form's bound is exactly 0 or 1; say so rather than
    // leave it to rounding.
    let lo = if successes == 0 { 0.0 } else { (100.0 * (centre - half)).max(0.0) };
    let hi = if successes >= trials { 100.0 } else { (100.0 * (centre + half)).min(100.0) };
    Interval { lo, hi }
}

/// SplitMix64 (Steele, Lea and Flood 2014): a small, fixed generator, so a bootstrap gives
/// the same interval on every machine and build.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (multiply-shift; the bias is below 2^-40 for the cluster counts here).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

/// The `q` quantile of sorted values, linear between order statistics (R's type 7).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let Some(last) = sorted.len().checked_sub(1) else { return f64::NAN };
    let h = q * last as f64;
    let k = h.floor() as usize;
    let next = sorted[(k + 1).min(last)];
    sorted[k] + (h - k as f64) * (next - sorted[k])
}

/// A 95 % percentile bootstrap interval, percent, of `sum(hits) / sum(trials)` when the trials
/// come in clusters (`(hits, trials)` per cluster, for example one query's retrievals at every
/// angle): each of `resamples` resamples draws as many clusters as there are, with
/// replacement, and keeps all of a drawn cluster's trials. The same `seed` and clusters give
/// the same interval; several figures computed with the same seed and cluster order see the
/// same resamples. No clusters or no trials: [0, 100].
///
/// A percentile bootstrap collapses to a point when every cluster has the same rate (all
/// correct, say); callers that need a width there take its hull with [`wilson`].
pub fn cluster_bootstrap(clusters: &[(usize, usize)], resamples: usize, seed: u64) -> Interval {
    let total: usize = clusters.iter().map(|c| c.1).sum();
    if clusters.is_empty() || total == 0 || resamples == 0 {
        return Interval { lo: 0.0, hi: 100.0 };
    }
    let mut rng = SplitMix64(seed);
    let mut rates: Vec<f64> = Vec::with_capacity(resamples);
    while rates.len() < resamples {
        let (mut hits, mut trials) = (0usize, 0usize);
        for _ in 0..clusters.len() {
            let (h, t) = clusters[rng.below(clusters.len())];
            hits += h;
            trials += t;
        }
        // A resample of empty clusters only (possible when some clusters hold no trials)
        // has no rate; it counts towards the resamples but not the quantiles.
        rates.push(if trials == 0 { f64::NAN } else { 100.0 * hits as f64 / trials as f64 });
    }
    rates.retain(|r| !r.is_nan());
    if rates.is_empty() {
        return Interval { lo: 0.0, hi: 100.0 };
    }
    rates.sort_by(f64::total_cmp);
    Interval { lo: quantile(&rates, 0.025), hi: quantile(&rates, 0.975) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Interval, lo: f64, hi: f64) {
        assert!((a.lo - lo).abs() < 1e-9 && (a.hi - hi).abs() < 1e-9, "{a:?} is not [{lo}, {hi}]");
    }

    // Expected values from the closed form with z = 1.959963984540054, n = 20 (computed
    // separately in Python):
    //   0/20:  lo = 0, hi = z²/(n + z²) = 3.841459/23.841459 = 0.161125158
    //   20/20: lo = n/(n + z²) = 20/23.841459 = 0.838874842, hi = 1
    //   10/20: 0.5 ± (z/1.192073) sqrt(0.0125 + 0.000600228) = 0.5 ± 0.200701992
    //   7/20:  centre (0.35 + 0.096036)/1.192073 = 0.374169, half 0.192977 -> [0.181192, 0.567146]
    // The 7/20 value matches published tables (Newcombe 1998: 0.1812 to 0.5671).
    #[test]
    fn wilson_matches_the_closed_form() {
        close(wilson(0, 20, Z_95), 0.0, 16.112515805281937);
        close(wilson(20, 20, Z_95), 83.88748419471807, 100.0);
        close(wilson(10, 20, Z_95), 29.929800819821228, 70.07019918017878);
        close(wilson(7, 20, Z_95), 18.119182410108206, 56.714572331476376);
        close(wilson(0, 0, Z_95), 0.0, 100.0);
    }

    // The normal (Wald) approximation p ± z sqrt(p(1-p)/n) gives [0, 0] at 0/20, [100, 100]
    // at 20/20, [14.10, 55.90] at 7/20 (symmetric about 35) and [-4.55, 14.55] at 1/20; the
    // Wilson interval is none of these.
    #[test]
    fn wilson_is_not_the_normal_approximation() {
        let wald = |k: f64, n: f64| {
            let p = k / n;
            let h = Z_95 * (p * (1.0 - p) / n).sqrt();
            (100.0 * (p - h), 100.0 * (p + h))
        };
        assert!(wilson(0, 20, Z_95).hi > 16.0 && wald(0.0, 20.0).1 == 0.0);
        assert!(wilson(20, 20, Z_95).lo < 84.0 && wald(20.0, 20.0).0 == 100.0);
        let w = wilson(7, 20, Z_95);
        let (lo, hi) = wald(7.0, 20.0);
        assert!((w.lo - lo).abs() > 3.0 && (w.hi - hi).abs() > 0.5, "{w:?} vs [{lo}, {hi}]");
        // Asymmetric about p = 35 %, pulled towards 50 %.
        assert!(35.0 - w.lo < w.hi - 35.0);
        close(wilson(1, 20, Z_95), 0.8881448800795402, 23.613119344674203);
    }

    #[test]
    fn bootstrap_is_deterministic_and_sensible() {
        // 100 single-trial clusters, 50 hits: close to Wilson's [40.4, 59.6].
        let c: Vec<(usize, usize)> = (0..100).map(|k| (k % 2, 1)).collect();
        let b = cluster_bootstrap(&c, 2000, 0);
        assert_eq!(b, cluster_bootstrap(&c, 2000, 0));
        assert!((b.lo - 40.0).abs() <= 2.5 && (b.hi - 60.0).abs() <= 2.5, "{b:?}");
        // Another seed, other resamples (clusters of different sizes, so the rates of two
        // resample sets do not fall on the same few values).
        let uneven: Vec<(usize, usize)> = (0..30).map(|k| (k % 3, k % 5 + 2)).collect();
        assert_ne!(cluster_bootstrap(&uneven, 2000, 0), cluster_bootstrap(&uneven, 2000, 1));
        // Every cluster at the same rate: every resample has that rate.
        close(cluster_bootstrap(&[(4, 8); 20], 500, 3), 50.0, 50.0);
        // Clusters all-or-nothing (a query right at every angle or at none) are wider than
        // the same count treated as 160 independent trials.
        let all_or_none: Vec<(usize, usize)> = (0..20).map(|k| if k < 10 { (8, 8) } else { (0, 8) }).collect();
        let clustered = cluster_bootstrap(&all_or_none, 2000, 0);
        let naive = wilson(80, 160, Z_95);
        assert!(clustered.hi - clustered.lo > 1.5 * (naive.hi - naive.lo), "{clustered:?} vs {naive:?}");
        close(cluster_bootstrap(&[], 100, 0), 0.0, 100.0);
        close(cluster_bootstrap(&[(0, 0)], 100, 0), 0.0, 100.0);
    }

    #[test]
    fn quantile_interpolates() {
        let v = [0.0, 10.0, 20.0, 30.0, 40.0];
        assert_eq!(quantile(&v, 0.0), 0.0);
        assert_eq!(quantile(&v, 1.0), 40.0);
        assert_eq!(quantile(&v, 0.5), 20.0);
        assert!((quantile(&v, 0.1) - 4.0).abs() < 1e-12);
    }
}
