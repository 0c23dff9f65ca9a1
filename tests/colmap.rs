//! The COLMAP export with a database, end to end through the binary: a small survey of the
//! default city (40 reference poses 35 m apart, 4 queries) rendered at 240 x 180, enough for
//! SIFT, `export colmap --database`, then pycolmap 4.2 reads the database (cameras, rigs,
//! frames and images under the text model's ids) and triangulates its verified matches on our
//! poses; the 3D points must reproject within a pixel and agree with the rendered depth.
//! Negative control: the same database with every keypoint moved by 3 px triangulates worse on
//! both measures (measured: 0.41 -> 0.46 px, median depth error 0.7 % -> 1.6 %).

use ref_testkit::cli::code::USAGE;
use ref_testkit::python::{python_with, run_helper};
use std::path::Path;

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

fn ok(args: &[&str]) -> String {
    ref_testkit::cli::ok(BIN, args)
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn json_line(text: &str) -> serde_json::Value {
    let line = text.lines().rev().find(|l| l.starts_with('{')).unwrap_or_else(|| panic!("no JSON in {text}"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

/// Moves every keypoint of the database by `dx` pixels (sqlite3 through Python's own module).
fn shift_keypoints(python: &Path, db: &Path, dx: f32) {
    let script = format!(
        "import sqlite3, numpy as np\n\
         c = sqlite3.connect({db:?})\n\
         for i, r, d in c.execute('select image_id, rows, data from keypoints').fetchall():\n\
         \x20   k = np.frombuffer(d, dtype=np.float32).reshape(r, 2) + np.float32({dx})\n\
         \x20   c.execute('update keypoints set data = ? where image_id = ?', (k.tobytes(), i))\n\
         c.commit()\n",
        db = s(db)
    );
    let o = std::process::Command::new(python).args(["-c", &script]).output().unwrap_or_else(|e| panic!("{e}"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_colmap_database_triangulates_on_our_poses_in_pycolmap() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = s(&tmp.path().join("ds"));
    let plan = tmp.path().join("plan");
    ok(&["traj", "plan", "--out-dir", &s(&plan), "--reference-positions", "40", "--query-positions", "4"]);
    for traj in ["brown", "yellow"] {
        let file = s(&plan.join(format!("{traj}.json")));
        ok(&["render", "--traj", &file, "--size", "240x180", "--samples", "1", "--out", &ds]);
    }
    let model = tmp.path().join("colmap");
    let cache = s(&tmp.path().join("cache"));
    let args = ["export", "colmap", "--dataset", &ds, "--out", &s(&model), "--database", "--cache", &cache, "--json"];
    let report: serde_json::Value =
        serde_json::from_str(&ok(&args)).unwrap_or_else(|e| panic!("export --json is not JSON: {e}"));
    let db = &report["database"];
    let images = db["images"].as_u64().unwrap_or(0);
    assert_eq!(images, 40 * 8 + 4, "{report}");
    assert!(db["verified_pairs"].as_u64().unwrap_or(0) * 2 > db["pairs"].as_u64().unwrap_or(0), "{report}");
    let bytes = std::fs::read(model.join("database.db")).unwrap_or_else(|e| panic!("{e}"));
    // Deterministic: a second export (its features from the cache) writes the same bytes.
    let again = tmp.path().join("again");
    ok(&["export", "colmap", "--dataset", &ds, "--out", &s(&again), "--database", "--cache", &cache]);
    assert!(std::fs::read(again.join("database.db")).ok() == Some(bytes), "database.db differs between runs");
    // Options of the database only make sense with it.
    ref_testkit::cli::fails(BIN, USAGE, &["export", "colmap", "--dataset", &ds, "--out", &s(&again), "--overlap", "3"]);

    let Some(python) = python_with(&["pycolmap", "numpy", "cv2"]) else { return };
    let good = json_line(&run_helper(&python, "check_colmap.py", &[&model, &tmp.path().join("ds")]));
    assert_eq!(good["database"]["keypoints"].as_u64(), Some(db["keypoints"].as_u64().unwrap_or(0)), "{good}");
    assert_eq!(good["database"]["inliers"].as_u64(), Some(db["inliers"].as_u64().unwrap_or(0)), "{good}");
    let tri = &good["triangulation"];
    let points = tri["points"].as_u64().unwrap_or(0);
    let reprojection = tri["mean_reprojection_error_px"].as_f64().unwrap_or(f64::NAN);
    let within = tri["within_2_percent"].as_f64().unwrap_or(0.0);
    // Measured: 14,671 points, 0.41 px, median depth error 0.7 %, 72 % within 2 % (depth from
    // baselines of 35-70 m at 120 m: about 1 % per 0.4 px).
    assert!(points > 5000, "{good}");
    assert!(reprojection < 0.8, "{good}");
    assert!(tri["median_depth_error"].as_f64().unwrap_or(1.0) < 0.02, "{good}");
    assert!(within > 0.5, "{good}");
    // Negative control: keypoints 3 px off no longer fit the poses.
    shift_keypoints(&python, &again.join("database.db"), 3.0);
    let bad = json_line(&run_helper(&python, "check_colmap.py", &[&again, &tmp.path().join("ds")]));
    let bad_tri = &bad["triangulation"];
    let bad_reprojection = bad_tri["mean_reprojection_error_px"].as_f64().unwrap_or(f64::INFINITY);
    let bad_within = bad_tri["within_2_percent"].as_f64().unwrap_or(0.0);
    assert!(bad_reprojection > reprojection && bad_within < within, "{good}\n{bad}");
}
