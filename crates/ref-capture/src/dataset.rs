//! Renders a trajectory with a rig into an indexed, verifiable image set.
//!
//! Layout of a dataset folder `DIR` (all paths in the manifest are relative to it):
//! ```text
//! DIR/manifest.json                      scene, rasteriser, trajectories, sha256 of every file
//! DIR/<traj>/trajectory.json, rig.json    the resolved inputs (re-render with them)
//! DIR/<traj>/intrinsics.json              K and size of every camera, depth encoding
//! DIR/<traj>/poses.csv                    world_from_camera of every image (OpenCV frame)
//! DIR/<traj>/<camera>/<image_index:05>.png           8-bit sRGB colour
//! DIR/<traj>/depth/<camera>/<image_index:05>.png     16-bit depth (or .npy float32)
//! DIR/<query>/ground_truth.json           true references and overlaps (see [`crate::truth`])
//! ```
//! Every file is written to a temporary name and renamed when complete. A run skips the
//! poses whose files the manifest lists with a matching size and sha256, and renders the
//! rest, so an interrupted run resumes where it stopped and a corrupted file is redone.

use glam::DVec2;
use rayon::prelude::*;
use ref_raster::{Camera, RasterConfig, RasterScene, render_views};
use ref_rig::{DronePose, Rig, Trajectory};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::depth::{self, DepthFormat};
use crate::hash::{sha256_file, sha256_hex};
use crate::manifest::{
    FORMAT, FileRecord, MANIFEST, Manifest, SceneRecord, TrajectoryRecord, shard_manifest_name, shard_manifests, tool,
    write_atomic,
};
use crate::surface::SurfaceMap;

/// Which part of the poses a run renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0.
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

impl Shard {
    /// Parses `I/N` (0 <= I < N).
    pub fn parse(s: &str) -> Option<Shard> {
        let (i, n) = s.split_once('/')?;
        let (index, count) = (i.trim().parse().ok()?, n.trim().parse().ok()?);
        (count > 0 && index < count).then_some(Shard { index, count })
    }
}

/// Progress of a run, reported to the caller (the CLI draws a bar).
pub trait Progress: Sync {
    /// Work of `total` images starts (`skipped` of them were already verified).
    fn start(&self, total: u64, skipped: u64, message: &str);
    /// `n` more images are done.
    fn advance(&self, n: u64);
    /// The run ends.
    fn finish(&self);
}

/// A [`Progress`] that reports nothing.
#[derive(Debug)]
pub struct Quiet;

impl Progress for Quiet {
    fn start(&self, _: u64, _: u64, _: &str) {}
    fn advance(&self, _: u64) {}
    fn finish(&self) {}
}

/// What to render.
#[derive(Debug)]
pub struct RenderJob<'a> {
    /// Dataset folder.
    pub out_dir: PathBuf,
    /// The prepared scene.
    pub scene: &'a RasterScene,
    /// Where the scene came from and its hash.
    pub scene_record: SceneRecord,
    /// Its height map (trajectory checks, ground height).
    pub surface: &'a SurfaceMap,
    /// The trajectory to fly.
    pub trajectory: Trajectory,
    /// For a query trajectory (`index_from`), its reference trajectory.
    pub reference: Option<Trajectory>,
    /// The rig it carries.
    pub rig: Rig,
    /// Rasteriser settings.
    pub raster: RasterConfig,
    /// Depth storage.
    pub depth: DepthFormat,
    /// Render only the first `limit` poses.
    pub limit: Option<u32>,
    /// Render only one shard of the poses.
    pub shard: Option<Shard>,
    /// Replace a dataset made with another configuration instead of refusing.
    pub force: bool,
    /// Poses rendered together (their views are drawn in parallel).
    pub batch_poses: usize,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RenderReport {
    /// Trajectory name.
    pub trajectory: String,
    /// Poses of the trajectory.
    pub poses: u32,
    /// Images this run was asked for (after `limit` and `shard`).
    pub images_wanted: u64,
    /// Images rendered now.
    pub images_rendered: u64,
    /// Images already present and verified.
    pub images_verified: u64,
    /// Whether all poses of the trajectory are now rendered.
    pub complete: bool,
    /// Seconds spent rendering and writing.
    pub render_s: f64,
    /// Warnings recorded in the manifest.
    pub warnings: Vec<String>,
    /// The manifest written.
    pub manifest: PathBuf,
}

/// Poses of `trajectory` over `surface`, checked: each inside the scene's extent and above
/// its surface.
pub fn sample_checked(trajectory: &Trajectory, surface: &SurfaceMap) -> Result<Vec<DronePose>, CaptureError> {
    trajectory.validate()?;
    let what = format!("trajectory '{}'", trajectory.name);
    let (x0, z0) = (surface.origin_x, surface.origin_z);
    let (x1, z1) = (x0 + surface.cell_m * surface.nx as f64, z0 + surface.cell_m * surface.nz as f64);
    for (i, w) in trajectory.waypoints_m.iter().enumerate() {
        if w[0] < x0 || w[0] > x1 || w[1] < z0 || w[1] > z1 {
            return Err(CaptureError::invalid(
                &what,
                format!(
                    "waypoint {i} ({:.1}, {:.1}) is outside the scene bounds x {x0:.1}..{x1:.1}, z {z0:.1}..{z1:.1}",
                    w[0], w[1]
                ),
            ));
        }
    }
    let ground = |x: f64, z: f64| surface.ground(x, z).unwrap_or(f64::NAN);
    let poses = trajectory.sample(&ground);
    for p in &poses {
        let (x, y, z) = (p.position.x, p.position.y, p.position.z);
        if !y.is_finite() {
            return Err(CaptureError::invalid(
                &what,
                format!("pose {} at ({x:.1}, {z:.1}) has no ground below it (outside the scene's content)", p.index),
            ));
        }
        if let Some(top) = surface.top_within(x, z, 2.0)
            && y < top + 1.0
        {
            return Err(CaptureError::invalid(
                &what,
                format!(
                    "pose {} at ({x:.1}, {y:.1}, {z:.1}) is under the ground or inside the scene (surface at y = {top:.1} \
                     m; fly at least 1 m above it)",
                    p.index
                ),
            ));
        }
    }
    if poses.is_empty() {
        return Err(CaptureError::invalid(&what, "has no poses"));
    }
    Ok(poses)
}

/// The `image_index` of every pose: the pose index, or for a query trajectory the index of
/// the nearest reference pose (camera centres in 3D). Two queries may not share an index.
pub fn image_indices(
    trajectory: &Trajectory,
    poses: &[DronePose],
    reference: Option<&[DronePose]>,
) -> Result<Vec<u32>, CaptureError> {
    let Some(reference) = reference else { return Ok(poses.iter().map(|p| p.index).collect()) };
    let mut seen = BTreeMap::new();
    let mut out = Vec::with_capacity(poses.len());
    for p in poses {
        let nearest = nearest_pose(p, reference).ok_or_else(|| {
            CaptureError::invalid(format!("trajectory '{}'", trajectory.name), "reference has no poses")
        })?;
        if let Some(other) = seen.insert(nearest, p.index) {
            return Err(CaptureError::invalid(
                format!("trajectory '{}'", trajectory.name),
                format!(
                    "poses {other} and {} are both nearest to reference pose {nearest}: queries must be further apart \
                     than the reference spacing",
                    p.index
                ),
            ));
        }
        out.push(nearest);
    }
    Ok(out)
}

/// Index of the reference pose whose camera centre is nearest (ties: the lower index).
pub fn nearest_pose(p: &DronePose, reference: &[DronePose]) -> Option<u32> {
    reference
        .iter()
        .map(|r| (r.position.distance_squared(p.position), r.index))
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
        .map(|(_, i)| i)
}

/// Relative paths of one image's files.
fn image_path(traj: &str, camera: &str, image_index: u32) -> String {
    format!("{traj}/{camera}/{image_index:05}.png")
}

pub(crate) fn depth_path(traj: &str, camera: &str, image_index: u32, format: DepthFormat) -> Option<String> {
    format.suffix().map(|s| format!("{traj}/depth/{camera}/{image_index:05}{s}"))
}

/// The depth unit for 16-bit PNG: covers the largest depth any view can see.
fn depth_unit(format: DepthFormat, poses: &[DronePose], rig: &Rig, surface: &SurfaceMap) -> Option<f64> {
    if format != DepthFormat::Png16 {
        return None;
    }
    let lowest = surface.lowest_y();
    let highest_drone = poses.iter().map(|p| p.position.y).fold(f64::NEG_INFINITY, f64::max);
    let max_pitch = rig.cameras.iter().map(|c| c.pitch_deg.abs()).fold(0.0f64, f64::max);
    let drop = (highest_drone - lowest).max(1.0);
    // Camera z of a ground point seen by a camera pitched by `a` is at most drop / cos(a)
    // plus the image corner's lean; 10% headroom.
    Some(depth::png16_unit_for(1.1 * drop / max_pitch.to_radians().cos().max(0.05)))
}

/// Loads the dataset's manifests (the main one and any shard manifests), merged.
pub fn load_manifests(dir: &Path) -> Result<Option<Manifest>, CaptureError> {
    let main = dir.join(MANIFEST);
    let mut merged = if main.exists() { Some(Manifest::read(&main)?) } else { None };
    for path in shard_manifests(dir)? {
        let shard = Manifest::read(&path)?;
        match &mut merged {
            None => merged = Some(shard),
            Some(m) => {
                if let Some(problem) = m.same_dataset(&shard) {
                    return Err(CaptureError::Conflict { path, problem });
                }
                for (name, rec) in shard.trajectories {
                    match m.trajectories.get(&name) {
                        Some(existing) if !existing.same_config(&rec) => {
                            return Err(CaptureError::Conflict {
                                path,
                                problem: format!("trajectory '{name}' was rendered with another configuration"),
                            });
                        }
                        Some(_) => {}
                        None => {
                            m.trajectories.insert(name, rec);
                        }
                    }
                }
                m.files.extend(shard.files);
            }
        }
    }
    Ok(merged)
}

/// Whether `rel` is present with the size and hash the manifest lists.
fn verified(dir: &Path, rel: &str, record: Option<&FileRecord>) -> bool {
    let Some(record) = record else { return false };
    let path = dir.join(rel);
    match std::fs::metadata(&path) {
        Ok(m) if m.len() == record.bytes => {
            sha256_file(&path).is_ok_and(|(sha, bytes)| bytes == record.bytes && sha == record.sha256)
        }
        _ => false,
    }
}

/// One camera's intrinsics as written to `intrinsics.json`.
#[derive(Serialize)]
struct CameraIntrinsics {
    width: u32,
    height: u32,
    fx_px: f64,
    fy_px: f64,
    cx_px: f64,
    cy_px: f64,
    k: [[f64; 3]; 3],
    fov_x_deg: f64,
    near_m: f64,
    far_m: f64,
    yaw_deg: f64,
    pitch_deg: f64,
    roll_deg: f64,
    body_from_camera: [[f64; 4]; 3],
}

#[derive(Serialize)]
struct IntrinsicsFile<'a> {
    conventions: &'a str,
    depth: DepthInfo,
    cameras: BTreeMap<String, CameraIntrinsics>,
}

#[derive(Serialize)]
struct DepthInfo {
    format: DepthFormat,
    unit_m: Option<f64>,
    meaning: &'static str,
}

const CONVENTIONS: &str = "World: the scene frame, right-handed, +Y up, metres. Camera: OpenCV (x right, y down, z \
                           forward). Pixel centres at integer + 0.5: the top-left pixel's centre is (0.5, 0.5). \
                           poses.csv holds world_from_camera, row-major 3x4. Depth is camera-frame z in metres.";

fn rows3x4(m: glam::DAffine3) -> [[f64; 4]; 3] {
    let (r, t) = (m.matrix3, m.translation);
    [
        [r.x_axis.x, r.y_axis.x, r.z_axis.x, t.x],
        [r.x_axis.y, r.y_axis.y, r.z_axis.y, t.y],
        [r.x_axis.z, r.y_axis.z, r.z_axis.z, t.z],
    ]
}

fn intrinsics_json(rig: &Rig, format: DepthFormat, unit_m: Option<f64>) -> Result<Vec<u8>, CaptureError> {
    let mut cameras = BTreeMap::new();
    for (k, c) in rig.cameras.iter().enumerate() {
        let body_from_camera = ref_rig::body_from_camera(c);
        let cam = rig.model.camera(body_from_camera);
        cameras.insert(
            rig.camera_name(k),
            CameraIntrinsics {
                width: cam.width,
                height: cam.height,
                fx_px: cam.fx_px,
                fy_px: cam.fy_px,
                cx_px: cam.cx_px,
                cy_px: cam.cy_px,
                k: cam.k(),
                fov_x_deg: rig.model.fov_x_deg,
                near_m: cam.near_m,
                far_m: cam.far_m,
                yaw_deg: c.yaw_deg,
                pitch_deg: c.pitch_deg,
                roll_deg: c.roll_deg,
                body_from_camera: rows3x4(body_from_camera),
            },
        );
    }
    let meaning = match format {
        DepthFormat::Png16 => "16-bit PNG: depth_m = value * unit_m; 0 = sky; 65535 = beyond range",
        DepthFormat::Npy => "float32 .npy of shape (height, width): depth in metres; 0 = sky",
        DepthFormat::None => "no depth stored",
    };
    let file = IntrinsicsFile { conventions: CONVENTIONS, depth: DepthInfo { format, unit_m, meaning }, cameras };
    serde_json::to_vec_pretty(&file).map_err(|e| CaptureError::invalid("intrinsics", e.to_string()))
}

fn poses_csv(traj: &str, rig: &Rig, poses: &[DronePose], indices: &[u32], format: DepthFormat) -> String {
    let mut s = String::from(
        "image_index,pose_index,camera,image,depth,r00,r01,r02,tx,r10,r11,r12,ty,r20,r21,r22,tz,drone_x,drone_y,drone_z,\
         heading_deg,distance_m\n",
    );
    for (p, &idx) in poses.iter().zip(indices) {
        for (k, cam) in rig.cameras(p.world_from_body()).iter().enumerate() {
            let name = rig.camera_name(k);
            let m = rows3x4(cam.world_from_camera);
            let depth = depth_path(traj, &name, idx, format).unwrap_or_default();
            s.push_str(&format!("{idx},{},{name},{},{depth}", p.index, image_path(traj, &name, idx)));
            for row in m {
                for v in row {
                    s.push_str(&format!(",{v:.9}"));
                }
            }
            s.push_str(&format!(
                ",{:.6},{:.6},{:.6},{:.6},{:.6}\n",
                p.position.x,
                p.position.y,
                p.position.z,
                p.heading_rad.to_degrees(),
                p.distance_m
            ));
        }
    }
    s
}

/// Writes `bytes` under `dir/rel` and returns its record.
fn put(dir: &Path, rel: &str, bytes: &[u8], sky_fraction: Option<f32>) -> Result<(String, FileRecord), CaptureError> {
    write_atomic(&dir.join(rel), bytes)?;
    Ok((rel.to_owned(), FileRecord { sha256: sha256_hex(bytes), bytes: bytes.len() as u64, sky_fraction }))
}

/// Renders the job; see the module docs.
pub fn render_trajectory(job: &RenderJob<'_>, progress: &dyn Progress) -> Result<RenderReport, CaptureError> {
    let started = std::time::Instant::now();
    let traj = &job.trajectory;
    let name = traj.name.clone();
    job.rig.validate()?;
    job.raster.validate()?;
    let poses = sample_checked(traj, job.surface)?;
    let reference_poses = match (&traj.index_from, &job.reference) {
        (Some(want), Some(r)) if &r.name == want => Some(sample_checked(r, job.surface)?),
        (Some(want), _) => {
            return Err(CaptureError::invalid(
                format!("trajectory '{name}'"),
                format!("its images are indexed by trajectory '{want}', which was not given"),
            ));
        }
        (None, _) => None,
    };
    let indices = image_indices(traj, &poses, reference_poses.as_deref())?;
    let unit_m = depth_unit(job.depth, &poses, &job.rig, job.surface);
    let dir = &job.out_dir;
    std::fs::create_dir_all(dir)
        .map_err(|e| CaptureError::io(dir, format!("cannot create the dataset folder: {e}")))?;

    // The manifest this run extends (or refuses, or replaces with --force).
    let mut manifest = Manifest {
        format: FORMAT.into(),
        tool: tool(),
        scene: job.scene_record.clone(),
        raster: job.raster.clone(),
        trajectories: BTreeMap::new(),
        files: BTreeMap::new(),
    };
    let record = TrajectoryRecord {
        trajectory: traj.clone(),
        rig: job.rig.clone(),
        depth_format: job.depth,
        depth_unit_m: unit_m,
        image_indices: indices.clone(),
        poses_rendered: 0,
        complete: false,
        warnings: Vec::new(),
    };
    if let Some(old) = load_manifests(dir)? {
        let mut stale: Vec<String> = Vec::new();
        if let Some(problem) = manifest.same_dataset(&old) {
            if !job.force {
                return Err(CaptureError::Conflict {
                    path: dir.clone(),
                    problem: format!("holds a dataset {problem}; choose another --out or pass --force to replace it"),
                });
            }
            stale.extend(old.files.keys().cloned());
        } else {
            manifest.trajectories = old.trajectories.clone();
            manifest.files = old.files.clone();
            if let Some(existing) = old.trajectories.get(&name)
                && !existing.same_config(&record)
            {
                if !job.force {
                    return Err(CaptureError::Conflict {
                        path: dir.clone(),
                        problem: format!(
                            "trajectory '{name}' was rendered with another trajectory, rig or depth setting; choose \
                             another --out or pass --force to replace it"
                        ),
                    });
                }
                let prefix = format!("{name}/");
                stale.extend(old.files.keys().filter(|k| k.starts_with(&prefix)).cloned());
                manifest.trajectories.remove(&name);
            }
        }
        for rel in &stale {
            let _ = std::fs::remove_file(dir.join(rel));
            manifest.files.remove(rel);
        }
        if !stale.is_empty() {
            manifest.trajectories.retain(|n, _| stale.iter().all(|s| !s.starts_with(&format!("{n}/"))));
        }
    }

    // The small files first: they also prove the folder is writable.
    let mut files: BTreeMap<String, FileRecord> = BTreeMap::new();
    let rig_json = serde_json::to_vec_pretty(&job.rig).map_err(|e| CaptureError::invalid("rig", e.to_string()))?;
    let traj_json = serde_json::to_vec_pretty(traj).map_err(|e| CaptureError::invalid("trajectory", e.to_string()))?;
    for (rel, bytes) in [
        (format!("{name}/trajectory.json"), traj_json),
        (format!("{name}/rig.json"), rig_json),
        (format!("{name}/intrinsics.json"), intrinsics_json(&job.rig, job.depth, unit_m)?),
        (format!("{name}/poses.csv"), poses_csv(&name, &job.rig, &poses, &indices, job.depth).into_bytes()),
    ] {
        let (rel, rec) = put(dir, &rel, &bytes, None)?;
        files.insert(rel, rec);
    }

    // Which poses this run covers, and which of those are already done.
    let limit = job.limit.map_or(poses.len(), |l| (l as usize).min(poses.len()));
    let wanted: Vec<usize> = (0..limit).filter(|&i| job.shard.is_none_or(|s| i as u32 % s.count == s.index)).collect();
    let cams = job.rig.cameras.len();
    let pose_files = |i: usize| -> Vec<String> {
        (0..cams)
            .flat_map(|k| {
                let cam = job.rig.camera_name(k);
                std::iter::once(image_path(&name, &cam, indices[i]))
                    .chain(depth_path(&name, &cam, indices[i], job.depth))
            })
            .collect()
    };
    let done: Vec<bool> = wanted
        .par_iter()
        .map(|&i| pose_files(i).iter().all(|rel| verified(dir, rel, manifest.files.get(rel))))
        .collect();
    let todo: Vec<usize> = wanted.iter().zip(&done).filter(|(_, d)| !**d).map(|(&i, _)| i).collect();
    for (&i, _) in wanted.iter().zip(&done).filter(|(_, d)| **d) {
        for rel in pose_files(i) {
            if let Some(r) = manifest.files.get(&rel) {
                files.insert(rel, r.clone());
            }
        }
    }
    let skipped = (wanted.len() - todo.len()) as u64 * cams as u64;
    progress.start(wanted.len() as u64 * cams as u64, skipped, &name);

    let manifest_path = match job.shard {
        Some(s) => dir.join(shard_manifest_name(&name, s.index, s.count)),
        None => dir.join(MANIFEST),
    };
    let save = |manifest: &mut Manifest, files: &BTreeMap<String, FileRecord>, final_save: bool| {
        manifest.files.extend(files.iter().map(|(k, v)| (k.clone(), v.clone())));
        let rendered = (0..poses.len())
            .filter(|&i| pose_files(i).iter().all(|rel| manifest.files.contains_key(rel)))
            .count() as u32;
        let mut rec = record.clone();
        rec.poses_rendered = rendered;
        rec.complete = rendered as usize == poses.len();
        if final_save {
            rec.warnings = warnings(&rec, manifest, &name, cams, &pose_files);
        }
        manifest.trajectories.insert(name.clone(), rec);
        manifest.write(&manifest_path)
    };
    save(&mut manifest, &files, false)?;

    let batch = job.batch_poses.max(1);
    let mut rendered = 0u64;
    for chunk in todo.chunks(batch) {
        let cameras: Vec<(usize, usize, Camera)> = chunk
            .iter()
            .flat_map(|&i| {
                job.rig.cameras(poses[i].world_from_body()).into_iter().enumerate().map(move |(k, c)| (i, k, c))
            })
            .collect();
        let views: Vec<Camera> = cameras.iter().map(|c| c.2).collect();
        let frames = render_views(job.scene, &views, &job.raster)?;
        let written: Vec<Vec<(String, FileRecord)>> = cameras
            .par_iter()
            .zip(frames.par_iter())
            .map(|(&(i, k, _), frame)| -> Result<Vec<(String, FileRecord)>, CaptureError> {
                let cam = job.rig.camera_name(k);
                let sky = frame.depth_m.iter().filter(|&&d| d <= 0.0).count() as f32 / frame.depth_m.len() as f32;
                let png = ref_import::png::encode_rgb8(&frame.rgb, frame.width, frame.height)
                    .map_err(|e| CaptureError::invalid("colour image", e))?;
                let mut out = vec![put(dir, &image_path(&name, &cam, indices[i]), &png, Some(sky))?];
                if let Some(rel) = depth_path(&name, &cam, indices[i], job.depth) {
                    let bytes = match job.depth {
                        DepthFormat::Png16 => {
                            depth::encode_png16(&frame.depth_m, frame.width, frame.height, unit_m.unwrap_or(0.001))?.0
                        }
                        _ => depth::encode_npy(&frame.depth_m, frame.width, frame.height),
                    };
                    out.push(put(dir, &rel, &bytes, None)?);
                }
                Ok(out)
            })
            .collect::<Result<_, _>>()?;
        for w in written {
            files.extend(w);
        }
        rendered += views.len() as u64;
        progress.advance(views.len() as u64);
        save(&mut manifest, &files, false)?;
    }
    save(&mut manifest, &files, true)?;
    if job.shard.is_none() {
        // The main manifest now lists everything the shard manifests of this trajectory did.
        for path in shard_manifests(dir)? {
            let shard_of_this =
                path.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&format!("manifest.{name}.shard")));
            if shard_of_this {
                std::fs::remove_file(&path).map_err(|e| CaptureError::io(&path, e))?;
            }
        }
    }
    progress.finish();
    let rec = manifest.trajectories.get(&name).cloned();
    Ok(RenderReport {
        trajectory: name,
        poses: poses.len() as u32,
        images_wanted: wanted.len() as u64 * cams as u64,
        images_rendered: rendered,
        images_verified: skipped,
        complete: rec.as_ref().is_some_and(|r| r.complete),
        render_s: started.elapsed().as_secs_f64(),
        warnings: rec.map(|r| r.warnings).unwrap_or_default(),
        manifest: manifest_path,
    })
}

/// Views that show much sky (the trajectory leaves the scene) and depth beyond range.
fn warnings(
    rec: &TrajectoryRecord,
    manifest: &Manifest,
    traj: &str,
    cams: usize,
    pose_files: &dyn Fn(usize) -> Vec<String>,
) -> Vec<String> {
    let mut sky_views = Vec::new();
    let mut worst = (0.0f32, String::new());
    for i in 0..rec.image_indices.len() {
        for rel in pose_files(i).into_iter().filter(|r| !r.contains("/depth/")) {
            if let Some(s) = manifest.files.get(&rel).and_then(|f| f.sky_fraction) {
                if s > 0.05 {
                    sky_views.push(rel.clone());
                }
                if s > worst.0 {
                    worst = (s, rel);
                }
            }
        }
    }
    let mut out = Vec::new();
    if !sky_views.is_empty() {
        out.push(format!(
            "{} of {} views of '{traj}' show more than 5% sky (worst {:.0}%: {}); the trajectory reaches the edge of \
             the scene",
            sky_views.len(),
            rec.image_indices.len() * cams,
            worst.0 * 100.0,
            worst.1
        ));
    }
    out
}

/// Horizontal distance between two poses, metres.
pub fn ground_distance(a: &DronePose, b: &DronePose) -> f64 {
    DVec2::new(a.position.x, a.position.z).distance(DVec2::new(b.position.x, b.position.z))
}
