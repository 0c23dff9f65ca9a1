//! The lens model against OpenCV: `projectPoints` of camera-frame points and
//! `undistortPoints` of distorted pixels agree with `RadTan::distort` / `undistort`.
//!
//! Tolerances: 1e-6 px for projection (the same polynomial in double precision; only the
//! summation order differs) and 1e-7 in normalised units for undistortion (both iterate to
//! convergence; 1e-7 is 2e-5 px at f = 200 px).

use ref_sensor::RadTan;
use ref_testkit::python::{python_with, run_helper};

#[test]
fn distortion_round_trips_with_opencv() {
    let Some(python) = python_with(&["cv2", "numpy"]) else { return };
    let (fx, fy, cx, cy) = (200.0, 210.0, 160.0, 120.0);
    let lenses = [
        RadTan { k1: -0.12, k2: 0.03, p1: 0.0008, p2: -0.0006, k3: 0.0 },
        RadTan { k1: 0.08, k2: -0.01, p1: -0.001, p2: 0.002, k3: 0.004 },
    ];
    for lens in lenses {
        let points: Vec<[f64; 3]> = (0..40)
            .map(|i| {
                let t = f64::from(i) / 39.0;
                [(t - 0.5) * 1.4 * 30.0, ((t * 7.0).sin()) * 0.5 * 30.0, 30.0 + 5.0 * t]
            })
            .collect();
        let pixels: Vec<[f64; 2]> =
            (0..40).map(|i| [f64::from(i % 8) * 45.0 + 2.0, f64::from(i / 8) * 58.0 + 3.0]).collect();
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let input = dir.path().join("in.json");
        let output = dir.path().join("out.json");
        let body = serde_json::json!({
            "k": [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
            "dist": lens.opencv(),
            "points": points,
            "pixels": pixels,
        });
        std::fs::write(&input, body.to_string()).unwrap_or_else(|e| panic!("{e}"));
        run_helper(&python, "opencv_lens.py", &[&input, &output]);
        let out: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&output).unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
        let get = |key: &str, i: usize| -> (f64, f64) {
            (out[key][i][0].as_f64().unwrap_or(f64::NAN), out[key][i][1].as_f64().unwrap_or(f64::NAN))
        };
        for (i, p) in points.iter().enumerate() {
            let (xd, yd) = lens.distort(p[0] / p[2], p[1] / p[2]);
            let (u, v) = (fx * xd + cx, fy * yd + cy);
            let (ou, ov) = get("projected", i);
            assert!(
                (u - ou).abs() < 1e-6 && (v - ov).abs() < 1e-6,
                "{lens:?} point {i}: ({u}, {v}) vs OpenCV ({ou}, {ov})"
            );
        }
        for (i, px) in pixels.iter().enumerate() {
            let (x, y) = lens.undistort((px[0] - cx) / fx, (px[1] - cy) / fy).unwrap_or((f64::NAN, f64::NAN));
            let (ox, oy) = get("undistorted", i);
            assert!(
                (x - ox).abs() < 1e-7 && (y - oy).abs() < 1e-7,
                "{lens:?} pixel {i}: ({x}, {y}) vs OpenCV ({ox}, {oy})"
            );
        }
        // Negative control: OpenCV's projection of the same points without distortion is far.
        let (xd, _) = lens.distort(points[0][0] / points[0][2], points[0][1] / points[0][2]);
        assert!((fx * points[0][0] / points[0][2] - (fx * xd)).abs() > 1.0);
    }
}
