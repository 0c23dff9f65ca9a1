//! Interop: a COLMAP text model of the ground-truth poses and hloc-style pair lists.
//!
//! COLMAP: `cameras.txt` (one `PINHOLE` camera per trajectory and rig camera: `fx fy cx cy`;
//! COLMAP also puts pixel centres at integer + 0.5, so the principal point is unchanged),
//! `images.txt` (`IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` with the world-to-camera
//! rotation and translation of the OpenCV camera frame, COLMAP's convention, then an empty
//! 2D-points line), and an empty `points3D.txt`. `NAME` is the image path relative to the
//! dataset root, so `--image_path DATASET` finds the files.
//!
//! Pairs (hloc's `pairs.txt` format, `name0 name1` per line): for every query trajectory and
//! every camera of its reference rig, `pairs-<query>-<camera>.txt` with each query against every
//! reference image of that camera (the retrieval protocol), or only against its ground-truth
//! positives with `positives_only`; `pairs-<query>.txt` with every camera pooled; and
//! `queries_with_intrinsics-<query>.txt` (hloc's query list: `name PINHOLE w h fx fy cx cy`).

use glam::DQuat;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::PublishError;
use ref_dataset_format::Dataset;

fn write(dir: &Path, name: &str, text: &str) -> Result<PathBuf, PublishError> {
    let path = dir.join(name);
    ref_dataset_format::write_atomic(&path, text.as_bytes())?;
    Ok(path)
}

/// Writes `cameras.txt`, `images.txt` and `points3D.txt` for the given trajectories (all when
/// empty) into `out`. Returns the files written.
pub fn export_colmap(ds: &Dataset, trajectories: &[String], out: &Path) -> Result<Vec<PathBuf>, PublishError> {
    for t in trajectories {
        if ds.trajectory(t).is_none() {
            return Err(PublishError::Invalid {
                what: format!("trajectory '{t}'"),
                problem: format!(
                    "not in the dataset (it has {})",
                    ds.trajectories.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            });
        }
    }
    let chosen: Vec<_> =
        ds.trajectories.iter().filter(|t| trajectories.is_empty() || trajectories.contains(&t.name)).collect();
    let mut cameras = String::from(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n",
    );
    let mut images = String::from(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    let mut camera_id = 0u32;
    let mut image_id = 0u32;
    let mut n_cameras = 0;
    let mut n_images = 0;
    for t in &chosen {
        let first_id = camera_id + 1;
        for _ in &t.record.rig.cameras {
            camera_id += 1;
            let c = t.record.rig.model.camera(glam::DAffine3::IDENTITY);
            let _ =
                writeln!(cameras, "{camera_id} {}", colmap_camera(&c, t.record.conditions.camera.distortion.as_ref()));
            n_cameras += 1;
        }
        for v in &t.views {
            image_id += 1;
            let camera_from_world = v.world_from_camera.inverse();
            let q = DQuat::from_mat3(&camera_from_world.matrix3).normalize();
            // COLMAP writes quaternions with qw >= 0 by convention.
            let q = if q.w < 0.0 { -q } else { q };
            let tr = camera_from_world.translation;
            let _ = writeln!(
                images,
                "{image_id} {:.12} {:.12} {:.12} {:.12} {:.9} {:.9} {:.9} {} {}\n",
                q.w,
                q.x,
                q.y,
                q.z,
                tr.x,
                tr.y,
                tr.z,
                first_id + v.camera_index as u32,
                v.image
            );
            n_images += 1;
        }
    }
    let _ = writeln!(cameras, "# Number of cameras: {n_cameras}");
    let _ = writeln!(images, "# Number of images: {n_images}");
    std::fs::create_dir_all(out).map_err(|e| PublishError::io(out, format!("cannot create folder: {e}")))?;
    Ok(vec![
        write(out, "cameras.txt", &cameras)?,
        write(out, "images.txt", &images)?,
        write(
            out,
            "points3D.txt",
            "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, X, Y, ERROR)\n# Number of points: 0\n",
        )?,
    ])
}

/// Writes the pair lists into `out`; returns the files written.
pub fn export_pairs(ds: &Dataset, positives_only: bool, out: &Path) -> Result<Vec<PathBuf>, PublishError> {
    let pairs = ds.query_pairs();
    if pairs.is_empty() {
        return Err(PublishError::Invalid {
            what: format!("dataset {}", ds.root.display()),
            problem: "has no query trajectory with its reference rendered: nothing to pair".into(),
        });
    }
    std::fs::create_dir_all(out).map_err(|e| PublishError::io(out, format!("cannot create folder: {e}")))?;
    let mut written = Vec::new();
    for (q, r) in pairs {
        let tol = 2u32;
        let queries: Vec<_> = q.views.iter().filter(|v| v.camera_index == 0).collect();
        let mut pooled = String::new();
        for (k, _) in r.record.rig.cameras.iter().enumerate() {
            let cam = r.record.rig.camera_name(k);
            let refs: Vec<_> = r.views.iter().filter(|v| v.camera_index == k).collect();
            let mut text = String::new();
            for qv in &queries {
                for rv in &refs {
                    if !positives_only || rv.image_index.abs_diff(qv.image_index) <= tol {
                        let _ = writeln!(text, "{} {}", qv.image, rv.image);
                    }
                }
            }
            pooled.push_str(&text);
            written.push(write(out, &format!("pairs-{}-{cam}.txt", q.name), &text)?);
        }
        // Every angle in one list (the pooled protocol), and the queries with their cameras
        // as hloc's localisation reads them (`name PINHOLE width height fx fy cx cy`; COLMAP's
        // pixel centres are at integer + 0.5 as ours, so the principal point is unchanged).
        written.push(write(out, &format!("pairs-{}.txt", q.name), &pooled)?);
        let mut intrinsics = String::new();
        for qv in &queries {
            let c = q.camera(qv);
            let _ = writeln!(
                intrinsics,
                "{} {}",
                qv.image,
                colmap_camera(&c, q.record.conditions.camera.distortion.as_ref())
            );
        }
        written.push(write(out, &format!("queries_with_intrinsics-{}.txt", q.name), &intrinsics)?);
    }
    Ok(written)
}

/// A COLMAP camera: `PINHOLE w h fx fy cx cy`, or with lens distortion `OPENCV w h fx fy cx cy
/// k1 k2 p1 p2` (COLMAP's OPENCV model has no k3; a non-zero k3 is written as `FULL_OPENCV`).
fn colmap_camera(c: &ref_raster::Camera, lens: Option<&ref_conditions::RadTan>) -> String {
    match lens {
        None => format!("PINHOLE {} {} {:.9} {:.9} {:.9} {:.9}", c.width, c.height, c.fx_px, c.fy_px, c.cx_px, c.cy_px),
        Some(l) if l.k3 == 0.0 => format!(
            "OPENCV {} {} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            c.width, c.height, c.fx_px, c.fy_px, c.cx_px, c.cy_px, l.k1, l.k2, l.p1, l.p2
        ),
        Some(l) => format!(
            "FULL_OPENCV {} {} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} 0 0 0",
            c.width, c.height, c.fx_px, c.fy_px, c.cx_px, c.cy_px, l.k1, l.k2, l.p1, l.p2, l.k3
        ),
    }
}
