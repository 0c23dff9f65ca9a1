//! Golden comparison with OpenCV 4.12's `cv2.SIFT` (default settings) on real aerial images; the
//! peer (`tests/helpers/opencv_sift.py`) runs on the same pixels, and both sides hash the gray
//! image they detect on to prove it.
//!
//! Measured (2026-12, opencv-python-headless 4.12.0.88 on x86-64 with AVX-512): on both images
//! every OpenCV keypoint has one of ours and vice versa (223 and 735 keypoints), positions within
//! 0.003 px, sizes within 0.02%, orientations within 0.03 degree, the same octave and layer,
//! descriptor cosine 0.99998 (OpenCV's 8-bit rounding). The tolerances, and why:
//! * Keypoints: at least 95% of OpenCV's keypoints have one of ours within 0.5 px and 5% in size,
//!   and at least 95% of ours have one of OpenCV's. The algorithm is the same, but OpenCV's float blurs run
//!   through IPP / SIMD code with other summation orders and fused multiply-adds (which code
//!   depends on the CPU), so DoG values differ in the last bits; an extremum sitting exactly at a
//!   threshold (contrast, edge ratio, 80% orientation peak, the 26-neighbour test with ties) can
//!   flip either way. A wrong coordinate scale, octave offset or the quarter-pixel convention of
//!   the upsampling fails this by far.
//! * Same octave and layer for >= 99% of the pairs, response within 1% for the median.
//! * Orientation: median difference < 0.1 degree, >= 95% within 2 degrees (the same histogram,
//!   so only last-bit noise moves the interpolated peak; a missing or mirrored orientation
//!   assignment fails this).
//! * Descriptors: median cosine >= 0.9995 and >= 95% of pairs above 0.99. OpenCV rounds each entry
//!   to an integer after scaling by 512 / norm, which alone costs about 2e-5 in cosine; a wrong
//!   window, rotation sense or interpolation costs far more.

mod common;

use common::{Source, agreement, median};
use ref_features::RgbImage;
use ref_sift::GrayImage;

fn fraction(v: impl Iterator<Item = bool>) -> f64 {
    let (mut n, mut yes) = (0usize, 0usize);
    for b in v {
        n += 1;
        yes += b as usize;
    }
    yes as f64 / n.max(1) as f64
}

/// Compares ours and OpenCV's on one image and checks the tolerances above.
fn compare(name: &str, img: &RgbImage, source: Source) {
    let Some(python) = common::python_with_cv2() else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let cv = common::opencv(&python, source, dir.path(), name);
    let gray = GrayImage::from_rgb(img);
    assert_eq!(cv.gray_sha256, ref_features::fingerprint_hash(&[&gray.data]), "{name}: different gray images");
    let ours = common::ours(img);
    let a = agreement(&ours, &cv.features, 0.5, 0.05);
    let max = |v: &[f32]| v.iter().copied().fold(0.0f32, f32::max);
    let within2 = fraction(a.angle_diff_deg.iter().map(|&d| d <= 2.0));
    let cos_above = fraction(a.cosine.iter().map(|&c| c >= 0.99));
    let same_octave = fraction(a.same_octave_layer.iter().copied());
    let (med_angle, med_cos, med_response) =
        (median(&a.angle_diff_deg), median(&a.cosine), median(&a.response_diff_rel));
    println!(
        "{name} ({}x{}): OpenCV {} {} keypoints, ours {}; OpenCV's found {:.3}, ours found {:.3}; max position diff \
         {:.1e} px, max size diff {:.1e}; same octave and layer {same_octave:.3}, median response diff {med_response:.1e}; \
         angle diff median {med_angle:.1e} max {:.1e} deg, within 2 deg {within2:.3}; cosine median {med_cos:.5} min {:.5}",
        img.width,
        img.height,
        cv.version,
        cv.features.keypoints.len(),
        ours.keypoints.len(),
        a.reference_found,
        a.ours_found,
        max(&a.position_diff_px),
        max(&a.size_diff_rel),
        max(&a.angle_diff_deg),
        a.cosine.iter().copied().fold(1.0f32, f32::min),
    );
    assert!(cv.features.keypoints.len() > 100, "{name}: too few OpenCV keypoints for a meaningful test");
    assert!(a.reference_found >= 0.95, "{name}: only {:.3} of OpenCV's keypoints found", a.reference_found);
    assert!(a.ours_found >= 0.95, "{name}: only {:.3} of our keypoints are OpenCV's", a.ours_found);
    assert!(same_octave >= 0.99 && med_response < 0.01, "{name}: octave/layer {same_octave}, response {med_response}");
    assert!(
        med_angle < 0.1 && within2 >= 0.95,
        "{name}: orientations differ (median {med_angle}, within 2 deg {within2})"
    );
    assert!(med_cos >= 0.9995 && cos_above >= 0.95, "{name}: descriptor cosine median {med_cos}, >= 0.99: {cos_above}");
}

#[test]
fn same_features_as_opencv_on_aerial_crop() {
    let Some(shared) = common::shared() else { return };
    let path = shared.join("golden/r2d2/input.png");
    let img = common::load_png(&path);
    compare("r2d2_input", &img, Source::Png(&path));
}

#[test]
fn same_features_as_opencv_on_orthomosaic_crop() {
    let Some(shared) = common::shared() else { return };
    let ortho = common::load_png(&shared.join("assets/aukerman/aukerman_orthomosaic.png"));
    // Parking lot, cars, trees and a road: 384 x 288, away from the crop of the test above.
    let img = common::crop(&ortho, 560, 420, 384, 288);
    compare("aukerman_crop", &img, Source::Pixels(&img));
}
