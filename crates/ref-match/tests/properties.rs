//! Property tests (proptest) and the thread-count determinism of matching.

use ref_testkit::matching as common;

use common::*;
use proptest::prelude::*;
use ref_match::{Correspondence, Match, MatchConfig, RansacConfig, mutual_nearest_neighbours, verify};

/// Small-integer descriptors: every dot product is exact in f32 whatever the summation order,
/// so matching A to B and B to A compare exactly, ties included.
fn integer_descriptors(max_n: usize, dim: usize) -> impl Strategy<Value = Vec<f32>> {
    (1..=max_n).prop_flat_map(move |n| proptest::collection::vec((-4i32..=4).prop_map(|v| v as f32), n * dim))
}

fn pairs(m: &[Match]) -> Vec<(u32, u32, f32)> {
    m.iter().map(|m| (m.query, m.reference, m.similarity)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn mnn_is_symmetric_and_sorted(
        (dim, a, b) in (1usize..10).prop_flat_map(|dim| (Just(dim), integer_descriptors(40, dim), integer_descriptors(40, dim))),
        ratio in prop_oneof![Just(None), (0.5f32..1.0).prop_map(Some)],
    ) {
        let config = MatchConfig { ratio, ..Default::default() };
        let ab = mutual_nearest_neighbours(&a, &b, dim, &config).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let ba = mutual_nearest_neighbours(&b, &a, dim, &config).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut swapped: Vec<(u32, u32, f32)> = ba.iter().map(|m| (m.reference, m.query, m.similarity)).collect();
        swapped.sort_by_key(|p| p.0);
        prop_assert_eq!(pairs(&ab), swapped);
        // Sorted by query, each reference at most once.
        prop_assert!(ab.windows(2).all(|w| w[0].query < w[1].query));
        let mut refs: Vec<u32> = ab.iter().map(|m| m.reference).collect();
        refs.sort_unstable();
        prop_assert!(refs.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn homography_from_exact_correspondences(seed in 0u64..100_000, n in 4usize..40) {
        let mut rng = rng(seed);
        let h = random_homography(&mut rng);
        // Points on a jittered grid over the image, so that no three are nearly collinear
        // (random points can be, and then no method recovers H to 1e-9).
        let cols = (n as f64).sqrt().ceil() as usize;
        let c: Vec<Correspondence> = (0..n)
            .map(|i| {
                let (gx, gy) = ((i % cols) as f64, (i / cols) as f64);
                let rows = n.div_ceil(cols) as f64;
                let jitter = |r: &mut rand_pcg::Pcg64| rand::Rng::random_range(r, 0.2..0.8);
                let a = [(gx + jitter(&mut rng)) * WIDTH / cols as f64, (gy + jitter(&mut rng)) * HEIGHT / rows];
                Correspondence { a, b: apply(&h, a) }
            })
            .collect();
        let v = verify(&c, &RansacConfig { seed, ..Default::default() })
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let v = v.ok_or_else(|| TestCaseError::fail("no model"))?;
        let diff: f64 = v.model.iter().zip(&h).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let norm: f64 = h.iter().map(|x| x * x).sum::<f64>().sqrt();
        prop_assert!(diff / norm < 1e-9, "relative error {:e}", diff / norm);
        prop_assert_eq!(v.inliers.len(), n);
    }
}

#[test]
fn matching_is_bit_identical_across_thread_counts() {
    // Sizes that give several row blocks and column tiles.
    let (a, b) = planted_descriptors(5, 1500, 1100, 64, 600, 0.05);
    for config in [MatchConfig::default(), MatchConfig { ratio: Some(0.9), min_similarity: Some(0.2) }] {
        let bits = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
            pool.install(|| mutual_nearest_neighbours(&a, &b, 64, &config))
                .unwrap_or_else(|e| panic!("{e}"))
                .iter()
                .map(|m| (m.query, m.reference, m.similarity.to_bits()))
                .collect::<Vec<_>>()
        };
        let one = bits(1);
        assert!(one.len() > 500, "{} matches", one.len());
        for threads in [2, 3, 4] {
            assert_eq!(bits(threads), one, "{threads} threads, {config:?}");
        }
    }
}
