//! Golden comparison with OpenCV 4.12 (opencv-python-headless, through
//! `tests/helpers/opencv_match.py`) on the same inputs:
//!
//! - `cv2.findHomography(src, dst, cv2.RANSAC, 8.0, maxIters=10000, confidence=0.99)` against
//!   [`verify`] with the default configuration, on synthetic sets with 20-70 % outliers and
//!   0.5-3 px noise;
//! - `cv2.BFMatcher(cv2.NORM_L2, crossCheck=True)` against [`mutual_nearest_neighbours`].
//!
//! Skipped, with a message, when no Python with cv2 is found (`REF_PYTHON`, else `python3`);
//! a failure when `REF_REQUIRE_PEERS=1`.

use ref_testkit::matching as common;

use common::*;
use ref_match::{MatchConfig, RansacConfig, mutual_nearest_neighbours, verify};
use std::path::{Path, PathBuf};

const HELPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/helpers/opencv_match.py");

fn python() -> Option<PathBuf> {
    peer_python("numpy, cv2")
}

fn run_helper(python: &Path, mode: &str, input: &Path, output: &Path) -> serde_json::Value {
    let o = std::process::Command::new(python)
        .arg(HELPER)
        .arg(mode)
        .arg(input)
        .arg(output)
        .output()
        .unwrap_or_else(|e| panic!("{HELPER}: {e}"));
    assert!(o.status.success(), "opencv_match.py {mode} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(output).unwrap_or_else(|e| panic!("{}: {e}", output.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"))
}

/// RMS forward error of `h` over the scene's true inliers, pixels.
fn rms(h: &[f64; 9], scene: &Scene) -> f64 {
    let (mut sum, mut count) = (0.0, 0.0);
    for (c, _) in scene.correspondences.iter().zip(&scene.inlier).filter(|(_, t)| **t) {
        let p = apply(h, c.a);
        sum += (p[0] - c.b[0]).powi(2) + (p[1] - c.b[1]).powi(2);
        count += 1.0;
    }
    (sum / count).sqrt()
}

#[test]
fn homography_inliers_agree_with_opencv() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    // (correspondences, outlier ratio, noise px). Outliers are uniform (no exclusion zone),
    // so some fall near the threshold by chance; 3 px noise puts ~3 % of the inliers beyond
    // 8 px, where the two implementations may disagree.
    let sets = [(600, 0.2, 0.5), (600, 0.5, 1.0), (600, 0.7, 0.5), (800, 0.5, 3.0), (300, 0.4, 2.0)];
    let scenes: Vec<Scene> =
        sets.iter().enumerate().map(|(k, &(n, o, noise))| homography_scene(500 + k as u64, n, o, noise, 0.0)).collect();
    let input = dir.path().join("homography.bin");
    let params = serde_json::json!({"sets": sets.len(), "threshold": 8.0, "max_iters": 10000, "confidence": 0.99});
    let slices: Vec<&[ref_match::Correspondence]> = scenes.iter().map(|s| s.correspondences.as_slice()).collect();
    write_point_sets(&input, params, &slices);
    let out = run_helper(&python, "homography", &input, &dir.path().join("homography.json"));

    for (k, scene) in scenes.iter().enumerate() {
        let n = scene.correspondences.len();
        let cv = &out["sets"][k];
        let mask: Vec<bool> = cv["mask"]
            .as_array()
            .unwrap_or_else(|| panic!("set {k}: no mask"))
            .iter()
            .map(|v| v.as_u64() == Some(1))
            .collect();
        assert_eq!(mask.len(), n);
        let cv_h: Vec<f64> = cv["H"]
            .as_array()
            .unwrap_or_else(|| panic!("set {k}: OpenCV found no homography"))
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect();
        let cv_h: [f64; 9] = cv_h.try_into().unwrap_or_else(|_| panic!("set {k}: H is not 3x3"));

        let ours = verify(&scene.correspondences, &RansacConfig::default())
            .unwrap_or_else(|e| panic!("{e}"))
            .unwrap_or_else(|| panic!("set {k}: we found no homography"));
        let mut ours_mask = vec![false; n];
        ours.inliers.iter().for_each(|&i| ours_mask[i as usize] = true);
        let sym_diff = ours_mask.iter().zip(&mask).filter(|(a, b)| a != b).count();
        let (e_ours, e_cv) = (corner_error(&ours.model, &scene.model), corner_error(&cv_h, &scene.model));
        let (r_ours, r_cv, r_true) = (rms(&ours.model, scene), rms(&cv_h, scene), rms(&scene.model, scene));
        eprintln!(
            "set {k} {:?}: ours {} inliers, OpenCV {}, symmetric difference {sym_diff} ({:.2} %); \
             corner error vs truth: ours {e_ours:.3} px, OpenCV {e_cv:.3} px, between {:.3} px; \
             RMS error on the true inliers: ours {r_ours:.3}, OpenCV {r_cv:.3}, truth {r_true:.3} px",
            sets[k],
            ours.inliers.len(),
            mask.iter().filter(|&&m| m).count(),
            100.0 * sym_diff as f64 / n as f64,
            corner_error(&ours.model, &cv_h)
        );
        // Margin: 2 % of the correspondences. The two draw different samples (PCG vs OpenCV's
        // RNG), we report the inliers of the locally optimised and re-fitted model where OpenCV
        // reports its best minimal-sample model's mask (it re-fits and LM-refines H afterwards
        // but keeps the mask), and OpenCV tests float32 coordinates: only points whose error is
        // close to 8 px under either model can differ.
        assert!(sym_diff * 50 <= n, "set {k}: {sym_diff} of {n} differ");
        // Both recover H. Corners: within max(1.5, 1.5 x noise) px of the truth; the image
        // corners are where a least-squares fit of points spread over the image is least
        // constrained, and the error grows with the noise (at 3 px noise OpenCV's is ~4 px).
        let corner_tolerance = (1.5 * sets[k].2).max(1.5);
        assert!(
            e_ours < corner_tolerance && e_cv < corner_tolerance,
            "set {k}: corner errors {e_ours} (ours), {e_cv} (OpenCV), tolerance {corner_tolerance}"
        );
        // On the data: each model explains the true inliers within 5 % of the RMS error of the
        // true homography itself (a fit to the noisy points can do slightly better than it).
        assert!(
            r_ours < 1.05 * r_true && r_cv < 1.05 * r_true,
            "set {k}: RMS {r_ours} (ours), {r_cv} (OpenCV), {r_true}"
        );
    }
}

#[test]
fn mutual_nearest_neighbours_equal_bfmatcher_cross_check() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (n, m, dim) = (800, 700, 128);
    // Random Gaussian directions (no exact ties) with 400 planted near-duplicates, so that
    // there are both confident matches and mutual pairs among unrelated descriptors.
    let (a, b) = planted_descriptors(77, n, m, dim, 400, 0.05);
    let input = dir.path().join("bf.bin");
    write_peer_file(
        &input,
        serde_json::json!({}),
        &[Array::F32("query", &a, [n, dim]), Array::F32("train", &b, [m, dim])],
    );
    let out = run_helper(&python, "bf", &input, &dir.path().join("bf.json"));
    let cv: Vec<(u32, u32, f64)> = out["matches"]
        .as_array()
        .unwrap_or_else(|| panic!("no matches"))
        .iter()
        .map(|t| {
            let v = |i: usize| t[i].as_f64().unwrap_or(f64::NAN);
            (v(0) as u32, v(1) as u32, v(2))
        })
        .collect();
    let ours = mutual_nearest_neighbours(&a, &b, dim, &MatchConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    eprintln!("{} mutual matches (OpenCV {})", ours.len(), cv.len());
    let ours_pairs: Vec<(u32, u32)> = ours.iter().map(|m| (m.query, m.reference)).collect();
    let cv_pairs: Vec<(u32, u32)> = cv.iter().map(|t| (t.0, t.1)).collect();
    // Exactly the same pairs: for unit descriptors ||a - b||² = 2 - 2 a·b, so the L2 order is the
    // similarity order, and random Gaussian descriptors have no ties at f32 precision.
    assert_eq!(ours_pairs, cv_pairs);
    assert!(ours.len() >= 400);
    // OpenCV's distance is sqrt(2 - 2 s) up to float32 rounding of both computations.
    for (o, c) in ours.iter().zip(&cv) {
        let d = (2.0 - 2.0 * f64::from(o.similarity)).max(0.0).sqrt();
        assert!((d - c.2).abs() < 1e-4, "match {o:?}: distance {d} vs OpenCV {}", c.2);
    }
}
