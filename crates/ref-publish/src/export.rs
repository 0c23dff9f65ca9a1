//! Interop: a COLMAP text model of the ground-truth poses and hloc-style pair lists.
//!
//! COLMAP: `cameras.txt` (one `PINHOLE` camera per trajectory and rig camera: `fx fy cx cy`;
//! COLMAP also puts pixel centres at integer + 0.5, so the principal point is unchanged),
//! `images.txt` (`IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` with the world-to-camera
//! rotation and translation of the OpenCV camera frame, COLMAP's convention, then an empty
//! 2D-points line), and an empty `points3D.txt`. `NAME` is the image path relative to the
//! dataset root, so `--image_path DATASET` finds the files. With the rig (the default), COLMAP
//! 3.12's `rigs.txt` and `frames.txt` too: one rig per trajectory (its camera 0 the reference
//! sensor, each other camera's `sensor_from_rig` measured from the poses and checked to be the
//! same at every pose within 1e-6), one frame per pose (`rig_from_world` = camera 0's
//! `cam_from_world`) holding that pose's images, so COLMAP and pycolmap see 8 cameras on one
//! drone, not 8 unrelated cameras.
//!
//! Pairs (hloc's `pairs.txt` format, `name0 name1` per line): for every query trajectory and
//! every camera of its reference rig, `pairs-<query>-<camera>.txt` with each query against every
//! reference image of that camera (the retrieval protocol), or only against its ground-truth
//! positives with `positives_only`; `pairs-<query>.txt` with every camera pooled; and
//! `queries_with_intrinsics-<query>.txt` (hloc's query list: `name PINHOLE w h fx fy cx cy`).

use glam::{DAffine3, DQuat};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::PublishError;
use ref_dataset_format::{Dataset, TrajectoryData, View};

fn write(dir: &Path, name: &str, text: &str) -> Result<PathBuf, PublishError> {
    let path = dir.join(name);
    ref_dataset_format::write_atomic(&path, text.as_bytes())?;
    Ok(path)
}

/// How far apart two rigid transforms may be and still count as one (metres, and the rotation
/// matrices' largest element difference).
const RIG_TOLERANCE: f64 = 1e-6;

/// A transform as COLMAP writes it: `QW QX QY QZ TX TY TZ` (quaternion with qw >= 0, COLMAP's
/// convention).
fn qt(a: &DAffine3) -> String {
    let q = DQuat::from_mat3(&a.matrix3).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let t = a.translation;
    format!("{:.12} {:.12} {:.12} {:.12} {:.9} {:.9} {:.9}", q.w, q.x, q.y, q.z, t.x, t.y, t.z)
}

fn same_transform(a: &DAffine3, b: &DAffine3) -> bool {
    (a.translation - b.translation).abs().max_element() <= RIG_TOLERANCE
        && (a.matrix3 - b.matrix3).to_cols_array().iter().all(|d| d.abs() <= RIG_TOLERANCE)
}

/// The `sensor_from_rig` of each camera of a trajectory's rig (camera 0 the reference, the
/// identity), measured from the poses: camera `k`'s `cam_from_world` times camera 0's
/// `world_from_cam` at the same pose, the same at every pose or an error naming the pose.
fn rig_calibration(t: &TrajectoryData) -> Result<Vec<Option<DAffine3>>, PublishError> {
    let n = t.record.rig.cameras.len();
    let mut sensor_from_rig: Vec<Option<DAffine3>> = vec![None; n];
    sensor_from_rig[0] = Some(DAffine3::IDENTITY);
    let mut by_pose: std::collections::BTreeMap<u32, Vec<&View>> = std::collections::BTreeMap::new();
    for v in &t.views {
        by_pose.entry(v.pose_index).or_default().push(v);
    }
    for (pose, views) in &by_pose {
        let Some(reference) = views.iter().find(|v| v.camera_index == 0) else { continue };
        for v in views.iter().filter(|v| v.camera_index != 0) {
            let rel = v.world_from_camera.inverse() * reference.world_from_camera;
            match &sensor_from_rig[v.camera_index] {
                None => sensor_from_rig[v.camera_index] = Some(rel),
                Some(known) if same_transform(known, &rel) => {}
                Some(_) => {
                    return Err(PublishError::Invalid {
                        what: format!("trajectory '{}'", t.name),
                        problem: format!(
                            "camera {} moves against camera 0 at pose {pose}: not a rigid rig (export with --no-rig)",
                            v.camera
                        ),
                    });
                }
            }
        }
    }
    Ok(sensor_from_rig)
}

/// Writes `cameras.txt`, `images.txt` and `points3D.txt` for the given trajectories (all when
/// empty) into `out`, and with `rig` the rigs and frames (`rigs.txt`, `frames.txt`). Returns
/// the files written.
pub fn export_colmap(
    ds: &Dataset,
    trajectories: &[String],
    rig: bool,
    out: &Path,
) -> Result<Vec<PathBuf>, PublishError> {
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
    let mut rigs = String::from(
        "# Rig calib list with one line of data per calib:\n#   RIG_ID, NUM_SENSORS, REF_SENSOR_TYPE, REF_SENSOR_ID, SENSORS[] as (SENSOR_TYPE, SENSOR_ID, HAS_POSE, [QW, QX, QY, QZ, TX, TY, TZ])\n",
    );
    let mut frames = String::from(
        "# Frame list with one line of data per frame:\n#   FRAME_ID, RIG_ID, RIG_FROM_WORLD[QW, QX, QY, QZ, TX, TY, TZ], NUM_DATA_IDS, DATA_IDS[] as (SENSOR_TYPE, SENSOR_ID, DATA_ID)\n",
    );
    let mut camera_id = 0u32;
    let mut image_id = 0u32;
    let mut frame_id = 0u32;
    let mut n_cameras = 0;
    let mut n_images = 0;
    for (rig_id, t) in chosen.iter().enumerate() {
        let first_id = camera_id + 1;
        for _ in &t.record.rig.cameras {
            camera_id += 1;
            let c = t.record.rig.model.camera(glam::DAffine3::IDENTITY);
            let _ =
                writeln!(cameras, "{camera_id} {}", colmap_camera(&c, t.record.conditions.camera.distortion.as_ref()));
            n_cameras += 1;
        }
        // Image ids of each pose's views, for its frame.
        let mut poses: std::collections::BTreeMap<u32, Vec<(usize, u32, &View)>> = std::collections::BTreeMap::new();
        for v in &t.views {
            image_id += 1;
            let camera_from_world = v.world_from_camera.inverse();
            let _ = writeln!(
                images,
                "{image_id} {} {} {}\n",
                qt(&camera_from_world),
                first_id + v.camera_index as u32,
                v.image
            );
            n_images += 1;
            poses.entry(v.pose_index).or_default().push((v.camera_index, image_id, v));
        }
        if !rig {
            continue;
        }
        let calibration = rig_calibration(t)?;
        let rig_id = rig_id + 1;
        // A camera that no pose shows next to camera 0 has no measured mount: left unposed.
        let sensors: Vec<String> = (1..calibration.len())
            .map(|k| match &calibration[k] {
                Some(a) => format!("CAMERA {} 1 {}", first_id + k as u32, qt(a)),
                None => format!("CAMERA {} 0", first_id + k as u32),
            })
            .collect();
        let _ = writeln!(rigs, "{rig_id} {} CAMERA {first_id} {}", calibration.len(), sensors.join(" "));
        for views in poses.values() {
            // The rig's pose from its reference camera, or from any camera with a known mount.
            let Some(rig_from_world) =
                views.iter().find_map(|(k, _, v)| calibration[*k].map(|s| s.inverse() * v.world_from_camera.inverse()))
            else {
                continue;
            };
            frame_id += 1;
            let data: Vec<String> =
                views.iter().map(|(k, id, _)| format!("CAMERA {} {id}", first_id + *k as u32)).collect();
            let _ = writeln!(frames, "{frame_id} {rig_id} {} {} {}", qt(&rig_from_world), views.len(), data.join(" "));
        }
    }
    let _ = writeln!(cameras, "# Number of cameras: {n_cameras}");
    let _ = writeln!(images, "# Number of images: {n_images}");
    std::fs::create_dir_all(out).map_err(|e| PublishError::io(out, format!("cannot create folder: {e}")))?;
    let mut written = vec![
        write(out, "cameras.txt", &cameras)?,
        write(out, "images.txt", &images)?,
        write(
            out,
            "points3D.txt",
            "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, X, Y, ERROR)\n# Number of points: 0\n",
        )?,
    ];
    if rig {
        let _ = writeln!(rigs, "# Number of rigs: {}", chosen.len());
        let _ = writeln!(frames, "# Number of frames: {frame_id}");
        written.push(write(out, "rigs.txt", &rigs)?);
        written.push(write(out, "frames.txt", &frames)?);
    } else {
        // A model exported before without the rig must not keep a stale one.
        for stale in ["rigs.txt", "frames.txt"] {
            let p = out.join(stale);
            if p.exists() {
                std::fs::remove_file(&p).map_err(|e| PublishError::io(&p, format!("cannot remove: {e}")))?;
            }
        }
    }
    Ok(written)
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
