//! Renders a trajectory with a rig into an indexed, verifiable image set, in the layout of
//! `ref_dataset_format` (which writes and reads every file).
//!
//! A run goes through four stages: [`plan_work`] (poses, image indices, depth unit),
//! [`reconcile`] (the manifest this run extends, refuses, or replaces with `force`),
//! [`render_poses`] (the images not yet present and verified, in batches, the manifest saved
//! after each) and finalising (warnings, the shard manifests an unsharded run has merged). Every
//! file is written to a temporary name and renamed when complete. A run skips the poses whose
//! files the manifest lists with a matching size and sha256, and renders the rest, so an
//! interrupted run resumes where it stopped and a corrupted file is redone.

use glam::DVec2;
use rayon::prelude::*;
use ref_dataset_format::depth::{self, DepthFormat};
use ref_dataset_format::intrinsics::IntrinsicsFile;
use ref_dataset_format::layout::{self, depth_path, image_path};
use ref_dataset_format::manifest::{
    FORMAT, FileRecord, MANIFEST, Manifest, SceneRecord, TrajectoryRecord, file_record, load_merged,
    shard_manifest_name, shard_manifests, verified,
};
use ref_dataset_format::poses::View;
use ref_dataset_format::write_atomic;
use ref_raster::{Camera, RasterConfig};

use crate::stream::Scenery;
use ref_rig::{DronePose, Rig, Trajectory};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::conditions::{Developed, flown_poses, render_developed, velocity_m_s};
use crate::surface::SurfaceMap;

pub use ref_dataset_format::Shard;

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
    pub scene: &'a Scenery,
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
    /// The flight's conditions (light, camera, air, viewpoint).
    pub conditions: ref_conditions::Conditions,
    /// Whether the scene is the procedural city (which the light shades; scene files have
    /// their light baked in).
    pub procedural: bool,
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
    /// What the tile cache did, for a streamed tiled scene (counted from when it was opened).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tile_cache: Option<crate::stream::StreamStats>,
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
    Ok(load_merged(dir)?)
}

/// The rows of `poses.csv` for a trajectory flown with a rig.
pub fn pose_views(traj: &str, rig: &Rig, poses: &[DronePose], indices: &[u32], format: DepthFormat) -> Vec<View> {
    let mut views = Vec::with_capacity(poses.len() * rig.cameras.len());
    for (p, &idx) in poses.iter().zip(indices) {
        for (k, cam) in rig.cameras(p.world_from_body()).iter().enumerate() {
            let name = rig.camera_name(k);
            views.push(View {
                image_index: idx,
                pose_index: p.index,
                image: image_path(traj, &name, idx),
                depth: depth_path(traj, &name, idx, format),
                camera: name,
                camera_index: k,
                world_from_camera: cam.world_from_camera,
                drone_position: p.position,
                heading_deg: p.heading_rad.to_degrees(),
                distance_m: p.distance_m,
            });
        }
    }
    views
}

/// Writes `bytes` under `dir/rel` and returns its record.
fn put(dir: &Path, rel: &str, bytes: &[u8], sky_fraction: Option<f32>) -> Result<(String, FileRecord), CaptureError> {
    write_atomic(&dir.join(rel), bytes)?;
    Ok((rel.to_owned(), file_record(bytes, sky_fraction)))
}

/// What a run must do: the trajectory's poses and image indices, checked.
#[derive(Debug)]
pub struct Work {
    /// The trajectory's name.
    pub name: String,
    /// Every pose.
    pub poses: Vec<DronePose>,
    /// The image_index of every pose.
    pub indices: Vec<u32>,
    /// Metres per step of 16-bit depth.
    pub unit_m: Option<f64>,
    /// Poses this run covers (after `limit` and `shard`).
    pub wanted: Vec<usize>,
}

impl Work {
    /// Relative paths of every file of pose `i`.
    fn pose_files(&self, rig: &Rig, depth: DepthFormat, i: usize) -> Vec<String> {
        (0..rig.cameras.len())
            .flat_map(|k| {
                let cam = rig.camera_name(k);
                std::iter::once(image_path(&self.name, &cam, self.indices[i])).chain(depth_path(
                    &self.name,
                    &cam,
                    self.indices[i],
                    depth,
                ))
            })
            .collect()
    }
}

/// Stage 1: samples and checks the poses, their image indices and the depth unit.
pub fn plan_work(job: &RenderJob<'_>) -> Result<Work, CaptureError> {
    let traj = &job.trajectory;
    let name = traj.name.clone();
    job.rig.validate()?;
    job.raster.validate()?;
    job.conditions.validate("conditions").map_err(|e| CaptureError::invalid("conditions", e.to_string()))?;
    let poses = flown_poses(traj, &job.conditions, job.surface)?;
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
    let limit = job.limit.map_or(poses.len(), |l| (l as usize).min(poses.len()));
    let wanted: Vec<usize> = (0..limit).filter(|&i| job.shard.is_none_or(|s| s.owns(i))).collect();
    Ok(Work { name, poses, indices, unit_m, wanted })
}

/// The trajectory's record as this run renders it (no poses rendered yet).
fn trajectory_record(job: &RenderJob<'_>, work: &Work) -> TrajectoryRecord {
    TrajectoryRecord {
        trajectory: job.trajectory.clone(),
        rig: job.rig.clone(),
        depth_format: job.depth,
        depth_unit_m: work.unit_m,
        image_indices: work.indices.clone(),
        poses_rendered: 0,
        complete: false,
        warnings: Vec::new(),
        conditions: job.conditions.clone(),
    }
}

/// Stage 2: the manifest this run extends. A folder holding a dataset of another scene, tool or
/// rasteriser, or this trajectory with another configuration, is refused unless `force`, which
/// removes the stale files.
pub fn reconcile(job: &RenderJob<'_>, work: &Work) -> Result<Manifest, CaptureError> {
    let dir = &job.out_dir;
    let name = &work.name;
    let mut manifest = Manifest {
        format: FORMAT.into(),
        tool: ref_dataset_format::tool(),
        scene: job.scene_record.clone(),
        raster: job.raster.clone(),
        trajectories: BTreeMap::new(),
        files: BTreeMap::new(),
    };
    let Some(old) = load_manifests(dir)? else { return Ok(manifest) };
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
        if let Some(existing) = old.trajectories.get(name)
            && !existing.same_config(&trajectory_record(job, work))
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
            manifest.trajectories.remove(name);
        }
    }
    for rel in &stale {
        let _ = std::fs::remove_file(dir.join(rel));
        manifest.files.remove(rel);
    }
    if !stale.is_empty() {
        manifest.trajectories.retain(|n, _| stale.iter().all(|s| !s.starts_with(&format!("{n}/"))));
    }
    Ok(manifest)
}

/// The pretty JSON of `value` (an object) with the dataset format's `format` tag as its first
/// field, the value's own fields after it in their order.
fn tagged_json(format: &str, value: &impl Serialize, what: &str) -> Result<Vec<u8>, CaptureError> {
    let body = serde_json::to_string_pretty(value).map_err(|e| CaptureError::invalid(what, e.to_string()))?;
    let Some(fields) = body.strip_prefix('{') else {
        return Err(CaptureError::invalid(what, "not a JSON object"));
    };
    let tag = serde_json::to_string(format).map_err(|e| CaptureError::invalid(what, e.to_string()))?;
    let sep = if fields.trim() == "}" { "" } else { "," };
    Ok(format!("{{\n  \"format\": {tag}{sep}{fields}").into_bytes())
}

/// The small files of a trajectory (also proving the folder is writable). Of a sharded run's
/// shards only shard 0 writes them, so that no two shards ever write one file (the merging
/// unsharded run writes them again in any case).
fn write_trajectory_files(job: &RenderJob<'_>, work: &Work) -> Result<BTreeMap<String, FileRecord>, CaptureError> {
    if job.shard.is_some_and(|s| s.index != 0) {
        return Ok(BTreeMap::new());
    }
    let name = &work.name;
    let views = pose_views(name, &job.rig, &work.poses, &work.indices, job.depth);
    let mut files = BTreeMap::new();
    for (rel, bytes) in [
        (layout::trajectory_json(name), tagged_json(layout::TRAJECTORY_FORMAT, &job.trajectory, "trajectory")?),
        (layout::rig_json(name), tagged_json(layout::RIG_FORMAT, &job.rig, "rig")?),
        (
            layout::intrinsics_json(name),
            IntrinsicsFile::for_rig(&job.rig, job.depth, work.unit_m, job.conditions.camera.distortion.as_ref())
                .to_json()?,
        ),
        (layout::conditions_json(name), tagged_json(layout::CONDITIONS_FORMAT, &job.conditions, "conditions")?),
        (layout::poses_csv(name), ref_dataset_format::poses::write(&views).into_bytes()),
    ] {
        let (rel, rec) = put(&job.out_dir, &rel, &bytes, None)?;
        files.insert(rel, rec);
    }
    Ok(files)
}

/// The manifest being extended by a run, saved after every batch.
struct Saver<'a> {
    job: &'a RenderJob<'a>,
    work: &'a Work,
    record: TrajectoryRecord,
    path: PathBuf,
}

impl Saver<'_> {
    fn save(
        &self,
        manifest: &mut Manifest,
        files: &BTreeMap<String, FileRecord>,
        final_save: bool,
    ) -> Result<(), CaptureError> {
        manifest.files.extend(files.iter().map(|(k, v)| (k.clone(), v.clone())));
        let (job, work) = (self.job, self.work);
        let rendered = (0..work.poses.len())
            .filter(|&i| work.pose_files(&job.rig, job.depth, i).iter().all(|rel| manifest.files.contains_key(rel)))
            .count() as u32;
        let mut rec = self.record.clone();
        rec.poses_rendered = rendered;
        rec.complete = rendered as usize == work.poses.len();
        if final_save {
            let pose_files = |i: usize| work.pose_files(&job.rig, job.depth, i);
            rec.warnings = warnings(&rec, manifest, &work.name, job.rig.cameras.len(), &pose_files);
        }
        manifest.trajectories.insert(work.name.clone(), rec);
        Ok(manifest.write(&self.path)?)
    }
}

/// Stage 3: renders the poses in `todo` in batches of `job.batch_poses`, writing their images
/// and saving the manifest after each batch. Returns the number of images rendered.
fn render_poses(
    job: &RenderJob<'_>,
    work: &Work,
    todo: &[usize],
    manifest: &mut Manifest,
    files: &mut BTreeMap<String, FileRecord>,
    saver: &Saver<'_>,
    progress: &dyn Progress,
) -> Result<u64, CaptureError> {
    let dir = &job.out_dir;
    let mut rendered = 0u64;
    for chunk in todo.chunks(job.batch_poses.max(1)) {
        let cameras: Vec<(usize, usize, Camera)> = chunk
            .iter()
            .flat_map(|&i| {
                job.rig.cameras(work.poses[i].world_from_body()).into_iter().enumerate().map(move |(k, c)| (i, k, c))
            })
            .collect();
        let speed = job.conditions.viewpoint.speed_m_s;
        let views: Vec<(Camera, glam::DVec3, String)> = cameras
            .iter()
            .map(|&(i, k, c)| {
                let key = image_path(&work.name, &job.rig.camera_name(k), work.indices[i]);
                (c, velocity_m_s(&work.poses[i], speed), key)
            })
            .collect();
        let frames = render_developed(job.scene, &job.raster, &job.conditions, job.procedural, &views)?;
        let written: Vec<Vec<(String, FileRecord)>> = cameras
            .par_iter()
            .zip(frames.par_iter())
            .map(|(&(i, k, _), developed)| -> Result<Vec<(String, FileRecord)>, CaptureError> {
                let cam = job.rig.camera_name(k);
                let idx = work.indices[i];
                let Developed { rgb, depth_m, width, height } = developed;
                let sky = depth_m.iter().filter(|&&d| d <= 0.0).count() as f32 / depth_m.len() as f32;
                let png = ref_dataset_format::image::encode_png_rgb8(rgb, *width, *height)
                    .map_err(|e| CaptureError::invalid("colour image", e))?;
                let mut out = vec![put(dir, &image_path(&work.name, &cam, idx), &png, Some(sky))?];
                if let Some(rel) = depth_path(&work.name, &cam, idx, job.depth) {
                    let bytes = match job.depth {
                        DepthFormat::Png16 => {
                            depth::encode_png16(depth_m, *width, *height, work.unit_m.unwrap_or(0.001))?.0
                        }
                        _ => depth::encode_npy(depth_m, *width, *height),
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
        saver.save(manifest, files, false)?;
    }
    Ok(rendered)
}

/// Renders the job; see the module docs.
pub fn render_trajectory(job: &RenderJob<'_>, progress: &dyn Progress) -> Result<RenderReport, CaptureError> {
    let started = std::time::Instant::now();
    let work = plan_work(job)?;
    let dir = &job.out_dir;
    std::fs::create_dir_all(dir)
        .map_err(|e| CaptureError::io(dir, format!("cannot create the dataset folder: {e}")))?;
    let mut manifest = reconcile(job, &work)?;
    let mut files = write_trajectory_files(job, &work)?;

    // Which of the wanted poses are already done.
    let cams = job.rig.cameras.len();
    let done: Vec<bool> = work
        .wanted
        .par_iter()
        .map(|&i| work.pose_files(&job.rig, job.depth, i).iter().all(|rel| verified(dir, rel, manifest.files.get(rel))))
        .collect();
    let todo: Vec<usize> = work.wanted.iter().zip(&done).filter(|(_, d)| !**d).map(|(&i, _)| i).collect();
    for (&i, _) in work.wanted.iter().zip(&done).filter(|(_, d)| **d) {
        for rel in work.pose_files(&job.rig, job.depth, i) {
            if let Some(r) = manifest.files.get(&rel) {
                files.insert(rel, r.clone());
            }
        }
    }
    let skipped = (work.wanted.len() - todo.len()) as u64 * cams as u64;
    progress.start(work.wanted.len() as u64 * cams as u64, skipped, &work.name);

    let saver = Saver {
        job,
        work: &work,
        record: trajectory_record(job, &work),
        path: match job.shard {
            Some(s) => dir.join(shard_manifest_name(&work.name, s.index, s.count)),
            None => dir.join(MANIFEST),
        },
    };
    saver.save(&mut manifest, &files, false)?;
    let rendered = render_poses(job, &work, &todo, &mut manifest, &mut files, &saver, progress)?;

    // Stage 4: finalise.
    saver.save(&mut manifest, &files, true)?;
    if job.shard.is_none() {
        // The main manifest now lists everything the shard manifests of this trajectory did.
        for path in shard_manifests(dir)? {
            let shard_of_this = path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&format!("manifest.{}.shard", work.name)));
            if shard_of_this {
                std::fs::remove_file(&path).map_err(|e| CaptureError::io(&path, e))?;
            }
        }
    }
    progress.finish();
    let rec = manifest.trajectories.get(&work.name).cloned();
    Ok(RenderReport {
        trajectory: work.name.clone(),
        poses: work.poses.len() as u32,
        images_wanted: work.wanted.len() as u64 * cams as u64,
        images_rendered: rendered,
        images_verified: skipped,
        complete: rec.as_ref().is_some_and(|r| r.complete),
        render_s: started.elapsed().as_secs_f64(),
        warnings: rec.map(|r| r.warnings).unwrap_or_default(),
        manifest: saver.path.clone(),
        tile_cache: job.scene.stream_stats(),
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
        for rel in pose_files(i).into_iter().filter(|r| !layout::is_depth(r)) {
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
