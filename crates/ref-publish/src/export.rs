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
    let [qw, qx, qy, qz, tx, ty, tz] = colmap_rigid(a);
    format!("{qw:.12} {qx:.12} {qy:.12} {qz:.12} {tx:.9} {ty:.9} {tz:.9}")
}

/// A rigid transform as COLMAP stores one: `[qw, qx, qy, qz, tx, ty, tz]`, the unit quaternion
/// with `qw >= 0` (the text model and the database alike).
pub(crate) fn colmap_rigid(a: &DAffine3) -> [f64; 7] {
    let q = DQuat::from_mat3(&a.matrix3).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let t = a.translation;
    [q.w, q.x, q.y, q.z, t.x, t.y, t.z]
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

/// One camera of a COLMAP model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelCamera {
    /// `CAMERA_ID`, from 1.
    pub id: u32,
    /// The camera (size and pinhole) of every image taken with it.
    pub camera: ref_raster::Camera,
    /// Its lens distortion, if the flight had one.
    pub lens: Option<ref_conditions::RadTan>,
}

impl ModelCamera {
    /// COLMAP's model name, its id in a database (`CameraModelId`) and its parameters.
    pub fn colmap(&self) -> (&'static str, i64, Vec<f64>) {
        let c = &self.camera;
        let pinhole = [c.fx_px, c.fy_px, c.cx_px, c.cy_px];
        match &self.lens {
            None => ("PINHOLE", 1, pinhole.to_vec()),
            Some(l) if l.k3 == 0.0 => ("OPENCV", 4, [&pinhole[..], &[l.k1, l.k2, l.p1, l.p2]].concat()),
            Some(l) => ("FULL_OPENCV", 6, [&pinhole[..], &[l.k1, l.k2, l.p1, l.p2, l.k3, 0.0, 0.0, 0.0]].concat()),
        }
    }
}

/// One image of a COLMAP model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelImage {
    /// `IMAGE_ID`, from 1.
    pub id: u32,
    /// The image path relative to the dataset root.
    pub name: String,
    /// The camera it was taken with.
    pub camera_id: u32,
    /// World-to-camera transform of the OpenCV camera frame.
    pub cam_from_world: DAffine3,
    /// Its trajectory (index into the dataset's trajectories).
    pub trajectory: usize,
    /// Camera index in the trajectory's rig.
    pub camera_index: usize,
    /// Pose index along the trajectory.
    pub pose_index: u32,
    /// Image index (the file name).
    pub image_index: u32,
}

/// One rig: a trajectory's cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRig {
    /// `RIG_ID`, from 1.
    pub id: u32,
    /// The reference sensor (the trajectory's camera 0).
    pub ref_camera_id: u32,
    /// Every other camera with its `sensor_from_rig`, `None` when no pose shows it next to
    /// camera 0.
    pub sensors: Vec<(u32, Option<DAffine3>)>,
}

/// One frame: the images of one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFrame {
    /// `FRAME_ID`, from 1.
    pub id: u32,
    /// The rig.
    pub rig_id: u32,
    /// The rig's pose (its reference camera's world-to-camera).
    pub rig_from_world: DAffine3,
    /// `(camera id, image id)` of each image of the pose.
    pub data: Vec<(u32, u32)>,
}

/// A COLMAP model of a dataset's ground-truth poses: what `export colmap` writes as text and,
/// with a database, the ids its tables use.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ColmapModel {
    /// Cameras, one per trajectory and rig camera, in order.
    pub cameras: Vec<ModelCamera>,
    /// Images, in the trajectories' view order.
    pub images: Vec<ModelImage>,
    /// Rigs, one per trajectory (empty without the rig).
    pub rigs: Vec<ModelRig>,
    /// Frames, one per pose (empty without the rig).
    pub frames: Vec<ModelFrame>,
}

/// The COLMAP model of the given trajectories (all when empty): ids from 1 in the dataset's
/// order of trajectories, rig cameras and views; with `rig`, one rig per trajectory and one
/// frame per pose (a pose whose cameras all lack a measured mount is left out of the frames).
pub fn colmap_model(ds: &Dataset, trajectories: &[String], rig: bool) -> Result<ColmapModel, PublishError> {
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
    let mut model = ColmapModel::default();
    for (index, t) in ds.trajectories.iter().enumerate() {
        if !(trajectories.is_empty() || trajectories.contains(&t.name)) {
            continue;
        }
        let first_id = model.cameras.len() as u32 + 1;
        for _ in &t.record.rig.cameras {
            model.cameras.push(ModelCamera {
                id: model.cameras.len() as u32 + 1,
                camera: t.record.rig.model.camera(DAffine3::IDENTITY),
                lens: t.record.conditions.camera.distortion,
            });
        }
        // Image ids of each pose's views, for its frame.
        let mut poses: std::collections::BTreeMap<u32, Vec<(usize, u32, &View)>> = std::collections::BTreeMap::new();
        for v in &t.views {
            let id = model.images.len() as u32 + 1;
            model.images.push(ModelImage {
                id,
                name: v.image.clone(),
                camera_id: first_id + v.camera_index as u32,
                cam_from_world: v.world_from_camera.inverse(),
                trajectory: index,
                camera_index: v.camera_index,
                pose_index: v.pose_index,
                image_index: v.image_index,
            });
            poses.entry(v.pose_index).or_default().push((v.camera_index, id, v));
        }
        if !rig {
            continue;
        }
        let calibration = rig_calibration(t)?;
        let rig_id = model.rigs.len() as u32 + 1;
        model.rigs.push(ModelRig {
            id: rig_id,
            ref_camera_id: first_id,
            sensors: (1..calibration.len()).map(|k| (first_id + k as u32, calibration[k])).collect(),
        });
        for views in poses.values() {
            // The rig's pose from its reference camera, or from any camera with a known mount.
            let Some(rig_from_world) =
                views.iter().find_map(|(k, _, v)| calibration[*k].map(|s| s.inverse() * v.world_from_camera.inverse()))
            else {
                continue;
            };
            model.frames.push(ModelFrame {
                id: model.frames.len() as u32 + 1,
                rig_id,
                rig_from_world,
                data: views.iter().map(|(k, id, _)| (first_id + *k as u32, *id)).collect(),
            });
        }
    }
    Ok(model)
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
    let model = colmap_model(ds, trajectories, rig)?;
    write_colmap_text(&model, rig, out)
}

/// Writes a model as COLMAP text files into `out` (see [`export_colmap`]).
pub fn write_colmap_text(model: &ColmapModel, rig: bool, out: &Path) -> Result<Vec<PathBuf>, PublishError> {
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
    for c in &model.cameras {
        let _ = writeln!(cameras, "{} {}", c.id, colmap_camera(&c.camera, c.lens.as_ref()));
    }
    for i in &model.images {
        let _ = writeln!(images, "{} {} {} {}\n", i.id, qt(&i.cam_from_world), i.camera_id, i.name);
    }
    for r in &model.rigs {
        // A camera that no pose shows next to camera 0 has no measured mount: left unposed.
        let sensors: Vec<String> = r
            .sensors
            .iter()
            .map(|(id, mount)| match mount {
                Some(a) => format!("CAMERA {id} 1 {}", qt(a)),
                None => format!("CAMERA {id} 0"),
            })
            .collect();
        let _ = writeln!(rigs, "{} {} CAMERA {} {}", r.id, r.sensors.len() + 1, r.ref_camera_id, sensors.join(" "));
    }
    for f in &model.frames {
        let data: Vec<String> = f.data.iter().map(|(camera, image)| format!("CAMERA {camera} {image}")).collect();
        let _ = writeln!(frames, "{} {} {} {} {}", f.id, f.rig_id, qt(&f.rig_from_world), f.data.len(), data.join(" "));
    }
    let _ = writeln!(cameras, "# Number of cameras: {}", model.cameras.len());
    let _ = writeln!(images, "# Number of images: {}", model.images.len());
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
        let _ = writeln!(rigs, "# Number of rigs: {}", model.rigs.len());
        let _ = writeln!(frames, "# Number of frames: {}", model.frames.len());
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

/// A COLMAP camera line after its id: `PINHOLE w h fx fy cx cy`, or with lens distortion
/// `OPENCV w h fx fy cx cy k1 k2 p1 p2` (COLMAP's OPENCV model has no k3; a non-zero k3 is
/// written as `FULL_OPENCV`).
fn colmap_camera(c: &ref_raster::Camera, lens: Option<&ref_conditions::RadTan>) -> String {
    let (name, _, params) = ModelCamera { id: 0, camera: *c, lens: lens.copied() }.colmap();
    let params: Vec<String> = params.iter().map(|p| format!("{p:.9}")).collect();
    format!("{name} {} {} {}", c.width, c.height, params.join(" "))
}
