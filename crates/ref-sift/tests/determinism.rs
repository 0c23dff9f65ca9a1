//! Output invariants that need no reference data: bit-identical results for any rayon thread
//! count, valid `Features`, the feature budget as a prefix of the full list, RootSIFT.

use ref_features::{FeatureExtractor, RgbImage};
use ref_sift::{GrayImage, Sift, SiftConfig, SiftFeatures};

/// A textured 200 x 150 test image: blobs, stripes, dots and pseudo-random noise.
fn synthetic() -> RgbImage {
    let (w, h) = (200u32, 150u32);
    let mut state = 12345u32;
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (state >> 24) as f32 / 255.0 - 0.5;
            let (fx, fy) = (x as f32, y as f32);
            let blobs = [(50.0, 40.0, 6.0), (140.0, 90.0, 9.0), (100.0, 120.0, 4.0), (170.0, 30.0, 3.0)]
                .iter()
                .map(|&(cx, cy, s): &(f32, f32, f32)| {
                    90.0 * (-((fx - cx).powi(2) + (fy - cy).powi(2)) / (2.0 * s * s)).exp()
                })
                .sum::<f32>();
            let v =
                100.0 + blobs + 30.0 * (fx * 0.21 + fy * 0.05).sin() * (fy * 0.13).cos() + 12.0 * noise + dots(fx, fy);
            let v = v.clamp(0.0, 255.0) as u8;
            data.extend_from_slice(&[v, v.saturating_add(10), v / 2]);
        }
    }
    RgbImage::new(w, h, data).unwrap_or_else(|| unreachable!())
}

/// Small bright dots (sigma 1.5 px) on a 23 px grid: structure for the upsampled octave.
fn dots(x: f32, y: f32) -> f32 {
    let (dx, dy) = ((x - 11.0).rem_euclid(23.0) - 6.0, (y - 7.0).rem_euclid(23.0) - 6.0);
    100.0 * (-(dx * dx + dy * dy) / (2.0 * 1.5 * 1.5)).exp()
}

fn run(config: SiftConfig, threads: usize, img: &RgbImage) -> SiftFeatures {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
    let sift = Sift::new(config).unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| sift.detect_and_compute(&GrayImage::from_rgb(img))).unwrap_or_else(|e| panic!("{e}"))
}

fn bits(f: &SiftFeatures) -> Vec<u32> {
    f.keypoints
        .iter()
        .flat_map(|k| {
            [
                k.x.to_bits(),
                k.y.to_bits(),
                k.size.to_bits(),
                k.angle_deg.to_bits(),
                k.response.to_bits(),
                k.octave as u32,
            ]
        })
        .chain(f.descriptors.iter().map(|v| v.to_bits()))
        .collect()
}

#[test]
fn bit_identical_for_any_thread_count() {
    let img = synthetic();
    let one = run(SiftConfig::default(), 1, &img);
    assert!(one.keypoints.len() > 30, "only {} keypoints on the test image", one.keypoints.len());
    for threads in [2, 3, 5] {
        assert_eq!(bits(&run(SiftConfig::default(), threads, &img)), bits(&one), "{threads} threads");
    }
}

#[test]
fn features_are_valid_strongest_first_and_the_budget_is_a_prefix() {
    let img = synthetic();
    let sift = Sift::new(SiftConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let features = sift.extract(&img).unwrap_or_else(|e| panic!("{e}"));
    features.validate().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(features.image_size, [200, 150]);
    assert!(features.scores.windows(2).all(|p| p[0] >= p[1]), "not strongest first");
    assert!(features.keypoints.iter().all(|k| k.x >= 0.0
        && k.y >= 0.0
        && k.x <= 199.0
        && k.y <= 149.0
        && k.scale > 1.0));

    let all = run(SiftConfig::default(), 2, &img);
    let best = run(SiftConfig { n_features: Some(20), ..SiftConfig::default() }, 2, &img);
    // OpenCV's retainBest keeps keypoints tied with the 20th (other orientations of it).
    assert!((20..=23).contains(&best.keypoints.len()), "{}", best.keypoints.len());
    assert_eq!(best.keypoints[..], all.keypoints[..best.keypoints.len()]);
    assert_eq!(best.descriptors[..], all.descriptors[..best.descriptors.len()]);
    assert_eq!(run(SiftConfig { n_features: Some(0), ..SiftConfig::default() }, 2, &img), all);
}

#[test]
fn root_sift_is_the_hellinger_map_of_sift() {
    let img = synthetic();
    let plain = run(SiftConfig::default(), 2, &img);
    let root = run(SiftConfig { root_sift: true, ..SiftConfig::default() }, 2, &img);
    assert_eq!(plain.keypoints, root.keypoints);
    for i in 0..plain.keypoints.len() {
        let (p, r) = (plain.descriptor(i), root.descriptor(i));
        let l1: f32 = p.iter().sum();
        for (a, b) in p.iter().zip(r) {
            assert!(((a / l1).sqrt() - b).abs() < 1e-5);
        }
    }
}

#[test]
fn without_upsampling_the_finest_scale_is_sigma() {
    let img = synthetic();
    let up = run(SiftConfig::default(), 2, &img);
    let flat = run(SiftConfig { upsample: false, ..SiftConfig::default() }, 2, &img);
    assert!(!flat.keypoints.is_empty() && flat.keypoints != up.keypoints);
    // The packed octave (low byte, signed) says where each was found: -1 is the upsampled octave.
    let octaves = |f: &SiftFeatures| f.keypoints.iter().map(|k| (k.octave & 255) as u8 as i8).collect::<Vec<i8>>();
    assert!(octaves(&up).iter().all(|&o| o >= -1) && octaves(&up).contains(&-1));
    assert!(octaves(&flat).iter().all(|&o| o >= 0));
}
