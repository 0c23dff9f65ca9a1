//! Functional test of rotation invariance: features of an aerial image and of its rotation by
//! 90 degrees (exact, `RgbImage::rot90_ccw`) and by 30 degrees (bilinear resampling) are matched
//! by mutual nearest neighbours; a match is correct when the known rotation maps one keypoint
//! within 3 px of the other. Only keypoints that the rotation keeps inside the other image take
//! part. When the OpenCV peer is available its features on the same pixels are matched the same
//! way, and ours must do at least about as well.
//!
//! Thresholds (measured 2026-12 with OpenCV 4.12: 90 degrees 205 matches, 1.000 correct for
//! ours and for OpenCV; 30 degrees 89 matches, 0.944 correct for both): 90 degrees >= 0.95
//! (a rotation by a multiple of 90 degrees resamples nothing, so only the upsampling's
//! quarter-pixel shift and the pixel grid's asymmetries differ), 30 degrees >= 0.85 (bilinear
//! resampling blurs the rotated image and moves the grid).
//! Without orientation assignment, or with a wrong angle sign, the 90-degree case drops to a few
//! percent; the median angle error of the correct matches must also be under 2 degrees.

mod common;

use common::{MatchStats, Rigid, Source, match_under};
use ref_features::RgbImage;

fn check(name: &str, a: &RgbImage, b: &RgbImage, map: &Rigid, min_fraction: f64) {
    let (fa, fb) = (common::ours(a), common::ours(b));
    let ours = match_under(&fa, (a.width, a.height), &fb, (b.width, b.height), map);
    println!(
        "{name}: ours {} and {} keypoints, {} mutual matches, {:.3} correct, median angle error {:.2} deg",
        fa.keypoints.len(),
        fb.keypoints.len(),
        ours.matches,
        ours.inlier_fraction,
        ours.median_angle_error_deg
    );
    assert!(ours.matches >= 50, "{name}: only {} matches", ours.matches);
    assert!(ours.inlier_fraction >= min_fraction, "{name}: {:.3} correct", ours.inlier_fraction);
    assert!(ours.median_angle_error_deg < 2.0, "{name}: angle error {}", ours.median_angle_error_deg);
    // The check can fail: the same matches judged against a map without the rotation.
    let wrong = Rigid { angle_rad: 0.0, ..*map };
    let control = match_under(&fa, (a.width, a.height), &fb, (b.width, b.height), &wrong);
    assert!(control.inlier_fraction < 0.2, "{name}: the unrotated map explains {:.3}", control.inlier_fraction);

    let Some(python) = common::python_with_cv2() else { return };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ca = common::opencv(&python, Source::Pixels(a), dir.path(), "a").features;
    let cb = common::opencv(&python, Source::Pixels(b), dir.path(), "b").features;
    let cv: MatchStats = match_under(&ca, (a.width, a.height), &cb, (b.width, b.height), map);
    println!(
        "{name}: OpenCV {} and {} keypoints, {} mutual matches, {:.3} correct, median angle error {:.2} deg",
        ca.keypoints.len(),
        cb.keypoints.len(),
        cv.matches,
        cv.inlier_fraction,
        cv.median_angle_error_deg
    );
    assert!(
        ours.inlier_fraction >= cv.inlier_fraction - 0.03,
        "{name}: ours {:.3} correct, OpenCV {:.3}",
        ours.inlier_fraction,
        cv.inlier_fraction
    );
}

#[test]
fn matches_survive_a_90_degree_rotation() {
    let Some(shared) = common::shared() else { return };
    let a = common::load_png(&shared.join("golden/r2d2/input.png"));
    let b = a.rot90_ccw();
    // rot90_ccw: output (x, y) is input (w - 1 - y, x), so input (x, y) goes to
    // (y, w - 1 - x) = R(-90 deg) (x, y) + (0, w - 1).
    let map = Rigid { angle_rad: -std::f64::consts::FRAC_PI_2, from: (0.0, 0.0), to: (0.0, (a.width - 1) as f64) };
    check("rot90", &a, &b, &map, 0.95);
}

#[test]
fn matches_survive_a_30_degree_rotation() {
    let Some(shared) = common::shared() else { return };
    let ortho = common::load_png(&shared.join("assets/aukerman/aukerman_orthomosaic.png"));
    let (w, h) = (320u32, 240u32);
    let (x0, y0) = (526 - w / 2, 405 - h / 2);
    let a = common::crop(&ortho, x0, y0, w, h);
    let centre = ((w - 1) as f64 / 2.0, (h - 1) as f64 / 2.0);
    let angle_rad = 30f64.to_radians();
    let src_centre = (x0 as f64 + centre.0, y0 as f64 + centre.1);
    let b = common::resample(&ortho, &Rigid { angle_rad, from: src_centre, to: centre }, w, h);
    check("rot30", &a, &b, &Rigid { angle_rad, from: centre, to: centre }, 0.85);
}
