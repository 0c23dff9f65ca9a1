//! The `pydegensac` verifier against pydegensac 0.3.0 itself (through
//! `tests/helpers/pydegensac_verify.py`), on the same correspondences and seeds:
//! `pydegensac.findHomography(a, b, 8.0, 0.99, 10000, seed=s)` (Sampson error, symmetric check:
//! its defaults, as RoRD's evaluation calls it) against [`verify`] with
//! `verifier = Pydegensac` and the same seed.
//!
//! Skipped, with a message, when no Python with pydegensac is found (`REF_PYTHON`, else
//! `python3`); a failure when `REF_REQUIRE_PEERS=1`.

use ref_testkit::matching as common;

use common::*;
use ref_match::{Correspondence, RansacConfig, Verifier, verify};
use std::path::PathBuf;

const HELPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/helpers/pydegensac_verify.py");

fn python() -> Option<PathBuf> {
    peer_python("numpy, pydegensac")
}

/// pydegensac's masks for `sets` (each run with its seed).
fn pydegensac(python: &PathBuf, sets: &[(Vec<Correspondence>, u64)]) -> Vec<Option<Vec<bool>>> {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let input = dir.path().join("in.bin");
    let seeds: Vec<u64> = sets.iter().map(|s| s.1).collect();
    let params = serde_json::json!({"sets": sets.len(), "threshold": 8.0, "confidence": 0.99, "max_iters": 10000, "seeds": seeds});
    let slices: Vec<&[Correspondence]> = sets.iter().map(|s| s.0.as_slice()).collect();
    write_point_sets(&input, params, &slices);
    let output = dir.path().join("out.json");
    let o = std::process::Command::new(python).arg(HELPER).arg(&input).arg(&output).output();
    let o = o.unwrap_or_else(|e| panic!("{HELPER}: {e}"));
    assert!(o.status.success(), "pydegensac_verify.py failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&output).unwrap_or_else(|e| panic!("{}: {e}", output.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    (0..sets.len())
        .map(|k| {
            let set = &v["sets"][k];
            set["H"].is_array().then(|| {
                set["mask"].as_array().map(|m| m.iter().map(|x| x.as_u64() == Some(1)).collect()).unwrap_or_default()
            })
        })
        .collect()
}

/// The inlier mask `verify` gives under `config`, `None` for no model.
fn mask(c: &[Correspondence], config: &RansacConfig) -> Option<Vec<bool>> {
    let v = verify(c, config).unwrap_or_else(|e| panic!("{e}"))?;
    let mut mask = vec![false; c.len()];
    v.inliers.iter().for_each(|&i| mask[i as usize] = true);
    Some(mask)
}

fn ours(c: &[Correspondence], seed: u64) -> Option<Vec<bool>> {
    mask(c, &RansacConfig { verifier: Verifier::Pydegensac, seed, ..Default::default() })
}

#[test]
fn pydegensac_verifier_gives_pydegensacs_inliers() {
    let Some(python) = python() else { return };
    // Clean pairs: (correspondences, outlier ratio, noise px), outliers at least 30 px off.
    let clean = [(600, 0.2, 0.5), (600, 0.5, 1.0), (600, 0.7, 0.5), (800, 0.5, 2.0), (300, 0.4, 1.0), (120, 0.6, 1.0)];
    let mut sets: Vec<(Vec<Correspondence>, u64)> = Vec::new();
    for (k, &(n, o, noise)) in clean.iter().enumerate() {
        for seed in [1u64, 7, 12345] {
            sets.push((homography_scene(900 + k as u64, n, o, noise, 30.0).correspondences, seed));
        }
    }
    let n_clean = sets.len();
    // Wrong pairs (what most retrieval candidates are): uncorrelated points; the inlier count
    // is what retrieval ranks by.
    for k in 0..12u64 {
        sets.push((uncorrelated_correspondences(700 + k, 200 + 50 * k as usize), 3 + k));
    }
    let theirs = pydegensac(&python, &sets);
    let (mut same, mut count_same) = (0, 0);
    for (k, ((c, seed), t)) in sets.iter().zip(&theirs).enumerate() {
        let o = ours(c, *seed);
        let count = |m: &Option<Vec<bool>>| m.as_ref().map_or(0, |m| m.iter().filter(|&&x| x).count());
        let diff = match (&o, t) {
            (Some(a), Some(b)) => a.iter().zip(b).filter(|(x, y)| x != y).count(),
            (None, None) => 0,
            _ => usize::MAX,
        };
        eprintln!(
            "set {k} ({} correspondences, seed {seed}): ours {} inliers, pydegensac {}, {} differ",
            c.len(),
            count(&o),
            count(t),
            if diff == usize::MAX { "model found by one only".to_string() } else { diff.to_string() }
        );
        same += usize::from(diff == 0);
        count_same += usize::from(count(&o) == count(t));
        if k < n_clean {
            assert_eq!(diff, 0, "clean set {k}: the inlier sets differ");
        }
    }
    eprintln!("identical inlier sets: {same} of {}; identical counts: {count_same}", sets.len());
    // Negative control: our own LO-RANSAC (another error, score and sampler) gives other
    // inlier sets on some of these, so agreement is not a property of the data.
    let other = sets
        .iter()
        .zip(&theirs)
        .filter(|((c, seed), t)| mask(c, &RansacConfig { seed: *seed, ..Default::default() }) != **t)
        .count();
    eprintln!("LO-RANSAC's inlier sets differ from pydegensac's on {other} of {}", sets.len());
    assert!(other >= sets.len() / 3, "the comparison cannot tell verifiers apart: {other}");
    // Measured: all 30 identical. Margin: one.
    assert!(same + 1 >= sets.len(), "{same} of {} identical", sets.len());
}

#[test]
fn pydegensac_verifier_gives_pydegensacs_inliers_on_real_benchmark_pairs() {
    // Real SIFT matches (with the duplicate keypoints SIFT produces at one location, which make
    // four-point subsets rank-deficient) and 10-35 inliers among 130-200 matches: the regime in
    // which most retrieval candidates are, and where all 10,000 samples and several local
    // optimisations run.
    let Some(python) = python() else { return };
    // `tests/data/benchmark_pairs.f32`: SIFT's mutual-nearest-neighbour matches of 24 top-3
    // candidate pairs (every 10th of 240) of `eval --method sift` on the default dataset
    // (revisit conditions), 2026-12-24. Per pair: a u32 count n, then n x (query x, y,
    // reference x, y) as little-endian f32 (the keypoints are f32: exact).
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/benchmark_pairs.f32");
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut sets: Vec<(Vec<Correspondence>, u64)> = Vec::new();
    let mut at = 0;
    let word = |at: usize| u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    while at < bytes.len() {
        let n = word(at) as usize;
        at += 4;
        let f = |k: usize| f64::from(f32::from_bits(word(at + 4 * k)));
        sets.push((
            (0..n).map(|i| Correspondence { a: [f(4 * i), f(4 * i + 1)], b: [f(4 * i + 2), f(4 * i + 3)] }).collect(),
            0,
        ));
        at += 16 * n;
    }
    assert_eq!(sets.len(), 24);
    let theirs = pydegensac(&python, &sets);
    let same = sets.iter().zip(&theirs).filter(|((c, seed), t)| ours(c, *seed) == **t).count();
    eprintln!("real benchmark pairs: identical inlier sets on {same} of {}", sets.len());
    // Measured: 24 of 24 (238 of 240 on the whole sample these come from, docs/benchmarks.md).
    assert!(same + 1 >= sets.len(), "{same} of {} identical", sets.len());
}
