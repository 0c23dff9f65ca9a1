//! RANSAC on synthetic scenes with known models and labels: exact recovery, noisy scenes with
//! many outliers, degenerate input, determinism, the two-view fundamental matrix, and the
//! ensemble feeding RANSAC.

use ref_testkit::matching as common;

use common::*;
use rand::Rng;
use ref_features::{Features, Keypoint};
use ref_match::{
    Correspondence, EnsemblePart, GeometricModel, MatchConfig, RansacConfig, ensemble, match_features, verify,
};

fn relative_error(h: &[f64; 9], g: &[f64; 9]) -> f64 {
    let diff: f64 = h.iter().zip(g).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
    diff / g.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn run(c: &[Correspondence], config: &RansacConfig) -> Option<ref_match::Verification> {
    verify(c, config).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn exact_correspondences_give_the_homography() {
    for seed in 0..5 {
        let s = homography_scene(seed, 60, 0.0, 0.0, 0.0);
        let v = run(&s.correspondences, &RansacConfig::default()).unwrap_or_else(|| panic!("no model"));
        // Exact data: only rounding separates the estimate from the truth.
        assert!(relative_error(&v.model, &s.model) < 1e-9, "seed {seed}: {:e}", relative_error(&v.model, &s.model));
        assert_eq!(v.inliers.len(), 60);
        // All inliers: one iteration is enough at 99 % confidence.
        assert_eq!(v.iterations, 1);
    }
}

#[test]
fn noisy_scenes_with_many_outliers() {
    // 0.5 px noise, 40-70 % outliers, RoRD's settings. Outliers are at least 3x the threshold
    // from their true position, inliers within a few sigma of it (far inside 8 px), so an
    // exact RANSAC would score 1.0; 0.98 leaves room for a handful of unlucky points.
    for (k, &outliers) in [0.4, 0.5, 0.6, 0.7].iter().enumerate() {
        for seed in 0..3 {
            let s = homography_scene(100 + 10 * k as u64 + seed, 800, outliers, 0.5, 24.0);
            let v = run(&s.correspondences, &RansacConfig { seed, ..Default::default() })
                .unwrap_or_else(|| panic!("no model"));
            let (recall, precision) = recall_precision(&v.inliers, &s.inlier);
            assert!(recall >= 0.98 && precision >= 0.98, "{outliers} outliers: recall {recall}, precision {precision}");
            assert!(v.inliers.windows(2).all(|w| w[0] < w[1]));
            // Hundreds of inliers with 0.5 px noise pin the corners down to a fraction of a pixel.
            let err = corner_error(&v.model, &s.model);
            assert!(err < 1.0, "{outliers} outliers: corner error {err} px");
        }
    }
}

#[test]
fn local_optimisation_does_not_lose_inliers_on_a_noisy_scene() {
    let s = homography_scene(7, 600, 0.6, 2.0, 24.0);
    let with = run(&s.correspondences, &RansacConfig::default()).unwrap_or_else(|| panic!("no model"));
    let without = run(&s.correspondences, &RansacConfig { local_optimisation: false, ..Default::default() })
        .unwrap_or_else(|| panic!("no model"));
    assert!(with.inliers.len() >= without.inliers.len(), "{} < {}", with.inliers.len(), without.inliers.len());
}

#[test]
fn degenerate_input_gives_none() {
    let config = RansacConfig::default();
    // Fewer than four correspondences.
    let s = homography_scene(1, 3, 0.0, 0.0, 0.0);
    assert!(run(&s.correspondences, &config).is_none());
    assert!(run(&[], &config).is_none());
    // All points on a line in both images.
    let mut rng = rng(5);
    let line: Vec<Correspondence> = (0..500)
        .map(|_| {
            let t: f64 = rng.random_range(0.0..600.0);
            Correspondence { a: [t, 0.5 * t + 10.0], b: [2.0 * t - 5.0, 100.0 - 0.25 * t] }
        })
        .collect();
    assert!(run(&line, &config).is_none());
    // Collinear in one image only.
    let one_line: Vec<Correspondence> =
        line.iter().enumerate().map(|(i, c)| Correspondence { a: c.a, b: [c.b[0], (i * i % 97) as f64] }).collect();
    assert!(run(&one_line, &config).is_none());
    // The same correspondence 100 times, and three distinct ones repeated.
    let same = vec![Correspondence { a: [10.0, 20.0], b: [30.0, 40.0] }; 100];
    assert!(run(&same, &config).is_none());
    let three: Vec<Correspondence> = s.correspondences.iter().cycle().take(60).copied().collect();
    assert!(run(&three, &config).is_none());
    // The fundamental matrix needs eight.
    let f = RansacConfig { model: GeometricModel::Fundamental, ..config };
    let s = homography_scene(2, 7, 0.0, 0.0, 0.0);
    assert!(run(&s.correspondences, &f).is_none());
    assert!(run(&same, &f).is_none());
}

#[test]
fn invalid_input_is_an_error() {
    let s = homography_scene(3, 10, 0.0, 0.0, 0.0);
    let mut c = s.correspondences.clone();
    c[4].b[1] = f64::NAN;
    assert!(verify(&c, &RansacConfig::default()).is_err());
    for bad in [
        RansacConfig { threshold_px: 0.0, ..Default::default() },
        RansacConfig { threshold_px: f64::INFINITY, ..Default::default() },
        RansacConfig { confidence: 1.5, ..Default::default() },
        RansacConfig { max_iterations: 0, ..Default::default() },
    ] {
        assert!(verify(&s.correspondences, &bad).is_err(), "{bad:?}");
    }
}

#[test]
fn deterministic_for_a_seed_and_any_thread_count() {
    let s = homography_scene(11, 500, 0.6, 1.0, 24.0);
    let config = RansacConfig { seed: 42, ..Default::default() };
    let reference = run(&s.correspondences, &config);
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
        let again = pool.install(|| run(&s.correspondences, &config));
        assert_eq!(again, reference, "{threads} threads");
    }
    // Another seed draws other samples but finds the same structure.
    let other = run(&s.correspondences, &RansacConfig { seed: 43, ..Default::default() });
    let (a, b) = (reference.unwrap_or_else(|| panic!("none")), other.unwrap_or_else(|| panic!("none")));
    assert!(a.inliers.len().abs_diff(b.inliers.len()) <= 5);
}

#[test]
fn config_serialises_with_defaults_and_rejects_unknown_fields() {
    let c = RansacConfig::default();
    let text = serde_json::to_string(&c).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        text,
        r#"{"threshold_px":8.0,"confidence":0.99,"max_iterations":10000,"seed":0,"local_optimisation":true,"model":"homography"}"#
    );
    let f: RansacConfig =
        serde_json::from_str(r#"{"model": "fundamental", "threshold_px": 1.0}"#).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((f.model, f.threshold_px, f.max_iterations), (GeometricModel::Fundamental, 1.0, 10000));
    assert!(serde_json::from_str::<RansacConfig>(r#"{"treshold_px": 1.0}"#).is_err());
    // The verifier is written only when it is not the default, and read back.
    let p = RansacConfig { verifier: ref_match::Verifier::Pydegensac, ..Default::default() };
    let text = serde_json::to_string(&p).unwrap_or_else(|e| panic!("{e}"));
    assert!(text.ends_with(r#","verifier":"pydegensac"}"#), "{text}");
    assert_eq!(serde_json::from_str::<RansacConfig>(&text).ok(), Some(p));
    let bad = RansacConfig { model: GeometricModel::Fundamental, ..p };
    assert!(bad.validate().is_err(), "pydegensac fits homographies only");
}

/// A two-view scene: points 4-12 m in front of camera a, camera b rotated by a few degrees and
/// moved 1 m sideways; K with f = 500 px. Returns the correspondences, labels and the true F.
fn two_view_scene(seed: u64, n: usize, outliers: f64, noise_px: f64, min_outlier_px: f64) -> Scene {
    let mut rng = rng(seed);
    let (yaw, pitch): (f64, f64) = (0.12, -0.05);
    let ry = [yaw.cos(), 0.0, yaw.sin(), 0.0, 1.0, 0.0, -yaw.sin(), 0.0, yaw.cos()];
    let rx = [1.0, 0.0, 0.0, 0.0, pitch.cos(), -pitch.sin(), 0.0, pitch.sin(), pitch.cos()];
    let r = mul(&rx, &ry);
    let t = [-1.0, 0.15, 0.1];
    let k = [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0];
    let k_inv = [1.0 / 500.0, 0.0, -320.0 / 500.0, 0.0, 1.0 / 500.0, -240.0 / 500.0, 0.0, 0.0, 1.0];
    let tx = [0.0, -t[2], t[1], t[2], 0.0, -t[0], -t[1], t[0], 0.0];
    let k_inv_t = [k_inv[0], k_inv[3], k_inv[6], k_inv[1], k_inv[4], k_inv[7], k_inv[2], k_inv[5], k_inv[8]];
    let f = mul(&mul(&k_inv_t, &mul(&tx, &r)), &k_inv);
    let project = |p: [f64; 3]| {
        let q = [k[0] * p[0] + k[2] * p[2], k[4] * p[1] + k[5] * p[2], p[2]];
        [q[0] / q[2], q[1] / q[2]]
    };
    let sampson = |a: [f64; 2], b: [f64; 2]| {
        let fa = [f[0] * a[0] + f[1] * a[1] + f[2], f[3] * a[0] + f[4] * a[1] + f[5], f[6] * a[0] + f[7] * a[1] + f[8]];
        let ftb = [f[0] * b[0] + f[3] * b[1] + f[6], f[1] * b[0] + f[4] * b[1] + f[7]];
        let e = b[0] * fa[0] + b[1] * fa[1] + fa[2];
        (e * e / (fa[0] * fa[0] + fa[1] * fa[1] + ftb[0] * ftb[0] + ftb[1] * ftb[1])).sqrt()
    };
    let n_out = (n as f64 * outliers).round() as usize;
    let mut correspondences = Vec::new();
    let mut inlier = Vec::new();
    while correspondences.len() < n {
        let z = rng.random_range(4.0..12.0);
        let pa = [z * rng.random_range(-0.6..0.6), z * rng.random_range(-0.45..0.45), z];
        let pb = [
            r[0] * pa[0] + r[1] * pa[1] + r[2] * pa[2] + t[0],
            r[3] * pa[0] + r[4] * pa[1] + r[5] * pa[2] + t[1],
            r[6] * pa[0] + r[7] * pa[1] + r[8] * pa[2] + t[2],
        ];
        let (a, b) = (project(pa), project(pb));
        if !(0.0..WIDTH).contains(&b[0]) || !(0.0..HEIGHT).contains(&b[1]) {
            continue;
        }
        let i = correspondences.len();
        let is_outlier = (i * n_out) / n != ((i + 1) * n_out) / n;
        let b = if is_outlier {
            loop {
                let b = [rng.random_range(0.0..WIDTH), rng.random_range(0.0..HEIGHT)];
                if sampson(a, b) >= min_outlier_px {
                    break b;
                }
            }
        } else {
            [b[0] + noise_px * normal(&mut rng), b[1] + noise_px * normal(&mut rng)]
        };
        correspondences.push(Correspondence { a, b });
        inlier.push(!is_outlier);
    }
    Scene { correspondences, inlier, model: f }
}

fn sampson_px(f: &[f64; 9], c: &Correspondence) -> f64 {
    let (a, b) = (c.a, c.b);
    let fa = [f[0] * a[0] + f[1] * a[1] + f[2], f[3] * a[0] + f[4] * a[1] + f[5], f[6] * a[0] + f[7] * a[1] + f[8]];
    let ftb = [f[0] * b[0] + f[3] * b[1] + f[6], f[1] * b[0] + f[4] * b[1] + f[7]];
    let e = b[0] * fa[0] + b[1] * fa[1] + fa[2];
    (e * e / (fa[0] * fa[0] + fa[1] * fa[1] + ftb[0] * ftb[0] + ftb[1] * ftb[1])).sqrt()
}

#[test]
fn fundamental_matrix_on_a_two_view_scene() {
    // 0.5 px noise, 40 % outliers at least 3x the threshold from their epipolar line.
    let threshold_px = 1.5;
    let s = two_view_scene(21, 400, 0.4, 0.5, 3.0 * threshold_px);
    let config = RansacConfig { model: GeometricModel::Fundamental, threshold_px, ..Default::default() };
    let v = run(&s.correspondences, &config).unwrap_or_else(|| panic!("no model"));
    // Rank 2, unit norm.
    let f = v.model;
    let det =
        f[0] * (f[4] * f[8] - f[5] * f[7]) - f[1] * (f[3] * f[8] - f[5] * f[6]) + f[2] * (f[3] * f[7] - f[4] * f[6]);
    assert!(det.abs() < 1e-12, "det {det}");
    // The true inliers satisfy the estimated epipolar constraint: Sampson distance under the
    // threshold for (almost) all of them (0.5 px noise: 1.5 px is 3 sigma in the normal
    // direction, so about 0.3 % fall outside by chance).
    let truth: Vec<&Correspondence> =
        s.correspondences.iter().zip(&s.inlier).filter(|(_, t)| **t).map(|(c, _)| c).collect();
    let below = truth.iter().filter(|c| sampson_px(&f, c) <= threshold_px).count();
    assert!(below as f64 >= 0.98 * truth.len() as f64, "{below} of {}", truth.len());
    let (recall, precision) = recall_precision(&v.inliers, &s.inlier);
    assert!(recall >= 0.98 && precision >= 0.98, "recall {recall}, precision {precision}");
    // The estimate agrees with the true F on the inliers (to within the noise).
    let worst_true = truth.iter().map(|c| sampson_px(&s.model, c)).fold(0.0, f64::max);
    assert!(worst_true < threshold_px * 1.5, "{worst_true}");
}

#[test]
fn ensemble_feeds_ransac() {
    // Two "extractors" on the same image pair, each with 300 keypoints, 150 of which are seen
    // in both images (mapped by H, 0.5 px noise) with similar descriptors.
    let mut rng = rng(31);
    let h = random_homography(&mut rng);
    let mut parts_owned = Vec::new();
    for model in 0..2u64 {
        let (n, dim) = (300, 32);
        let (da, db) = planted_descriptors(40 + model, n, n, dim, 150, 0.15);
        let ka: Vec<Keypoint> = (0..n)
            .map(|_| Keypoint {
                x: rng.random_range(0.0..WIDTH) as f32,
                y: rng.random_range(0.0..HEIGHT) as f32,
                scale: 1.0,
            })
            .collect();
        // Reference keypoint j < 150 is query keypoint (j * 7919) % n moved by H.
        let kb: Vec<Keypoint> = (0..n)
            .map(|j| {
                if j < 150 {
                    let p = ka[(j * 7919) % n];
                    let [x, y] = apply(&h, [f64::from(p.x), f64::from(p.y)]);
                    Keypoint {
                        x: (x + 0.5 * normal(&mut rng)) as f32,
                        y: (y + 0.5 * normal(&mut rng)) as f32,
                        scale: 1.0,
                    }
                } else {
                    Keypoint {
                        x: rng.random_range(0.0..WIDTH) as f32,
                        y: rng.random_range(0.0..HEIGHT) as f32,
                        scale: 1.0,
                    }
                }
            })
            .collect();
        let fa = Features {
            image_size: [640, 480],
            keypoints: ka,
            scores: vec![1.0; n],
            descriptors: da,
            dim,
            orientations_deg: Vec::new(),
            octaves: Vec::new(),
        };
        let fb = Features {
            image_size: [640, 480],
            keypoints: kb,
            scores: vec![1.0; n],
            descriptors: db,
            dim,
            orientations_deg: Vec::new(),
            octaves: Vec::new(),
        };
        let m = match_features(&fa, &fb, &MatchConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        parts_owned.push((fa, fb, m));
    }
    let parts: Vec<EnsemblePart<'_>> =
        parts_owned.iter().map(|(a, b, m)| EnsemblePart::new(a, b, m).unwrap_or_else(|e| panic!("{e}"))).collect();
    let pooled = ensemble(&parts, 0.5);
    let total: usize = parts_owned.iter().map(|p| p.2.len()).sum();
    assert_eq!(pooled.len(), total / 2);
    // The planted matches are the most similar ones, so the kept half is mostly correct.
    let c: Vec<Correspondence> = pooled.iter().map(|p| p.correspondence()).collect();
    let v = run(&c, &RansacConfig::default()).unwrap_or_else(|| panic!("no model"));
    assert!(v.inliers.len() as f64 >= 0.9 * pooled.len() as f64, "{} of {}", v.inliers.len(), pooled.len());
    assert!(corner_error(&v.model, &h) < 2.0);
    assert!(pooled.iter().any(|p| p.model == 0) && pooled.iter().any(|p| p.model == 1));
}
