//! Ground truth for a query trajectory against its reference: by index and by overlap.
//!
//! For every query: its **true reference** (the reference pose with the nearest camera
//! centre), the **positive set** `true +- tolerance` (the paper's +-2), and the **geometric
//! overlap** with every reference image: the query's pixels (on a grid of `stride_px`) are
//! lifted to 3D with the query's depth, projected into the reference view, and counted when
//! they land inside it and the reference's depth there agrees within `abs_tolerance_m +
//! rel_tolerance * depth` (so occluded points do not count). The overlap is the counted
//! fraction of the query's non-sky grid pixels. Written to `<query>/ground_truth.json`.

use glam::DVec3;
use rayon::prelude::*;
use ref_dataset_format::depth::{DepthFormat, read_depth};
use ref_dataset_format::layout::{self, depth_path};
use ref_dataset_format::manifest::{MANIFEST, Manifest, TrajectoryRecord, file_record};
use ref_dataset_format::write_atomic;
use ref_raster::Camera;
use ref_rig::DronePose;
use std::collections::BTreeMap;
use std::path::Path;

pub use ref_dataset_format::truth::{GroundTruth, OverlapConfig, QueryTruth};

use crate::CaptureError;
use crate::conditions::flown_poses;
use crate::dataset::{ground_distance, load_manifests, nearest_pose};
use crate::surface::SurfaceMap;

/// A view with its depth image.
struct DepthView {
    camera: Camera,
    depth_m: Vec<f32>,
    /// The lens of the flight (images and depth are distorted alike).
    lens: Option<ref_conditions::RadTan>,
}

impl DepthView {
    fn depth_at(&self, u: f64, v: f64) -> Option<f32> {
        let (x, y) = (u.floor(), v.floor());
        if x < 0.0 || y < 0.0 || x >= f64::from(self.camera.width) || y >= f64::from(self.camera.height) {
            return None;
        }
        self.depth_m.get(y as usize * self.camera.width as usize + x as usize).copied()
    }
}

/// World points of the query's grid pixels that show a surface.
fn lift(view: &DepthView, stride: u32) -> Vec<DVec3> {
    let c = &view.camera;
    let mut out = Vec::new();
    let s = stride.max(1);
    for y in (s / 2..c.height).step_by(s as usize) {
        for x in (s / 2..c.width).step_by(s as usize) {
            let d = f64::from(view.depth_m[y as usize * c.width as usize + x as usize]);
            if d > 0.0 && d.is_finite() {
                let (u, v) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                let (mut nx, mut ny) = ((u - c.cx_px) / c.fx_px, (v - c.cy_px) / c.fy_px);
                if let Some(l) = &view.lens {
                    let Some(n) = l.undistort(nx, ny) else { continue };
                    (nx, ny) = n;
                }
                let p = DVec3::new(nx * d, ny * d, d);
                out.push(c.world_from_camera.transform_point3(p));
            }
        }
    }
    out
}

/// Fraction of `points` (lifted from a query) that `reference` sees unoccluded.
fn overlap_fraction(points: &[DVec3], reference: &DepthView, config: &OverlapConfig) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let c = &reference.camera;
    let camera_from_world = c.camera_from_world();
    let seen = points
        .iter()
        .filter(|&&p| {
            let q = camera_from_world.transform_point3(p);
            if q.z <= 0.0 {
                return false;
            }
            let (mut nx, mut ny) = (q.x / q.z, q.y / q.z);
            if let Some(l) = &reference.lens {
                // Far outside the image the polynomial can fold back inside it: only points
                // whose pinhole projection is near the image are distorted.
                let (pu, pv) = (c.fx_px * nx + c.cx_px, c.fy_px * ny + c.cy_px);
                let (w, h) = (f64::from(c.width), f64::from(c.height));
                if pu < -w || pu > 2.0 * w || pv < -h || pv > 2.0 * h {
                    return false;
                }
                (nx, ny) = l.distort(nx, ny);
            }
            let (u, v) = (c.fx_px * nx + c.cx_px, c.fy_px * ny + c.cy_px);
            reference.depth_at(u, v).is_some_and(|d| {
                d > 0.0 && (f64::from(d) - q.z).abs() <= config.abs_tolerance_m + config.rel_tolerance * q.z
            })
        })
        .count();
    seen as f64 / points.len() as f64
}

/// Loads the depth view of camera `k` at one pose of a trajectory (`None` without depth).
fn load_view(
    dir: &Path,
    rec: &TrajectoryRecord,
    pose: &DronePose,
    idx: u32,
    k: usize,
) -> Result<Option<DepthView>, CaptureError> {
    let cam_name = rec.rig.camera_name(k);
    let Some(rel) = depth_path(&rec.trajectory.name, &cam_name, idx, rec.depth_format) else { return Ok(None) };
    let path = dir.join(rel);
    let (w, h, depth_m) = read_depth(&path, rec.depth_format, rec.depth_unit_m.unwrap_or(0.001))?;
    let camera = rec.rig.cameras(pose.world_from_body())[k];
    if (w, h) != (camera.width, camera.height) {
        return Err(CaptureError::io(
            &path,
            format!("is {w}x{h}, the rig's camera is {}x{}", camera.width, camera.height),
        ));
    }
    Ok(Some(DepthView { camera, depth_m, lens: rec.conditions.camera.distortion }))
}

/// The merged manifest and the query and reference records of a dataset whose query
/// trajectory `query_name` and its reference are both completely rendered.
fn complete_pair(dir: &Path, query_name: &str) -> Result<(Manifest, TrajectoryRecord, TrajectoryRecord), CaptureError> {
    let manifest = load_manifests(dir)?
        .ok_or_else(|| CaptureError::io(dir, "no dataset manifest here: render the trajectories first"))?;
    let q = manifest
        .trajectories
        .get(query_name)
        .cloned()
        .ok_or_else(|| CaptureError::io(dir, format!("trajectory '{query_name}' is not rendered here")))?;
    let ref_name = q.trajectory.index_from.clone().ok_or_else(|| {
        CaptureError::invalid(format!("trajectory '{query_name}'"), "is not a query trajectory (it has no index_from)")
    })?;
    let r = manifest
        .trajectories
        .get(&ref_name)
        .cloned()
        .ok_or_else(|| CaptureError::io(dir, format!("reference trajectory '{ref_name}' is not rendered here")))?;
    for t in [&q, &r] {
        if !t.complete {
            return Err(CaptureError::io(
                dir,
                format!("trajectory '{}' is not completely rendered", t.trajectory.name),
            ));
        }
    }
    Ok((manifest, q, r))
}

/// Reach of a view on the ground: the image half-diagonal at the view's depth over the lowest
/// ground, with 5% headroom; a pitched camera looks further out.
fn reach(rec: &TrajectoryRecord, pose: &DronePose, lowest_y: f64) -> f64 {
    let m = &rec.rig.model;
    let half_diag = f64::from(m.width).hypot(f64::from(m.height)) / 2.0 / m.focal_px();
    let pitch = rec.rig.cameras.iter().map(|c| c.pitch_deg.abs()).fold(0.0f64, f64::max).to_radians();
    let drop = (pose.position.y - lowest_y).max(1.0);
    drop * (half_diag + pitch.tan()) / pitch.cos() * 1.05
}

/// Per query: per reference camera, `[reference image_index, overlap]` by index.
type Overlaps = Vec<BTreeMap<String, Vec<(u32, f32)>>>;

/// The overlap of every query with every reference view that can see it.
fn overlaps(
    dir: &Path,
    (q, r): (&TrajectoryRecord, &TrajectoryRecord),
    (q_poses, r_poses): (&[DronePose], &[DronePose]),
    lowest_y: f64,
    config: &OverlapConfig,
) -> Result<Overlaps, CaptureError> {
    // Lift every query (camera 0 of the query rig) to world points.
    let query_points: Vec<Vec<DVec3>> = q_poses
        .par_iter()
        .zip(&q.image_indices)
        .map(|(p, &idx)| Ok(load_view(dir, q, p, idx, 0)?.map(|v| lift(&v, config.stride_px)).unwrap_or_default()))
        .collect::<Result<_, CaptureError>>()?;
    let near =
        |qp: &DronePose, rp: &DronePose| ground_distance(qp, rp) < reach(q, qp, lowest_y) + reach(r, rp, lowest_y);
    // Every (reference pose, camera) pair that can overlap some query.
    let cams = r.rig.cameras.len();
    let pairs: Vec<(usize, usize)> = (0..r_poses.len())
        .flat_map(|i| (0..cams).map(move |k| (i, k)))
        .filter(|&(i, _)| q_poses.iter().any(|qp| near(qp, &r_poses[i])))
        .collect();
    let found: Vec<Vec<(usize, u32, usize, f32)>> = pairs
        .par_iter()
        .map(|&(i, k)| -> Result<Vec<(usize, u32, usize, f32)>, CaptureError> {
            let ridx = r.image_indices[i];
            let Some(view) = load_view(dir, r, &r_poses[i], ridx, k)? else { return Ok(Vec::new()) };
            let mut out = Vec::new();
            for (qi, qp) in q_poses.iter().enumerate() {
                if !near(qp, &r_poses[i]) {
                    continue;
                }
                let f = overlap_fraction(&query_points[qi], &view, config);
                if f >= config.min_fraction {
                    out.push((qi, ridx, k, f as f32));
                }
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let mut per_query: Overlaps = vec![BTreeMap::new(); q_poses.len()];
    for (qi, ridx, k, f) in found.into_iter().flatten() {
        per_query[qi].entry(r.rig.camera_name(k)).or_default().push((ridx, f));
    }
    for m in &mut per_query {
        for v in m.values_mut() {
            v.sort_by_key(|e| e.0);
        }
    }
    Ok(per_query)
}

/// One query's truth by index: its nearest reference, the positive set and the distances.
fn query_truth(
    p: &DronePose,
    idx: u32,
    r: &TrajectoryRecord,
    r_poses: &[DronePose],
    overlap: BTreeMap<String, Vec<(u32, f32)>>,
    tolerance: u32,
) -> QueryTruth {
    let t = nearest_pose(p, r_poses).unwrap_or(0);
    let rp = &r_poses[t as usize];
    let dh = (p.heading_rad - rp.heading_rad).to_degrees();
    let dh = -((-dh + 180.0).rem_euclid(360.0) - 180.0);
    let n_ref = r_poses.len() as u32;
    QueryTruth {
        image_index: idx,
        pose_index: p.index,
        true_reference: r.image_indices[t as usize],
        distance_m: p.position.distance(rp.position),
        ground_distance_m: ground_distance(p, rp),
        heading_difference_deg: dh,
        positives: (t.saturating_sub(tolerance)..=(t + tolerance).min(n_ref - 1))
            .map(|i| r.image_indices[i as usize])
            .collect(),
        overlap,
    }
}

/// Computes and writes `<query>/ground_truth.json` for a dataset in which both trajectories
/// are complete, and records it in the dataset's main manifest. Returns the file's path.
pub fn write_ground_truth(
    dir: &Path,
    query_name: &str,
    surface: &SurfaceMap,
    config: &OverlapConfig,
) -> Result<std::path::PathBuf, CaptureError> {
    let (mut manifest, q, r) = complete_pair(dir, query_name)?;
    let q_poses = flown_poses(&q.trajectory, &q.conditions, surface)?;
    let r_poses = flown_poses(&r.trajectory, &r.conditions, surface)?;
    let with_depth = q.depth_format != DepthFormat::None && r.depth_format != DepthFormat::None;
    let per_query = if with_depth {
        overlaps(dir, (&q, &r), (&q_poses, &r_poses), surface.lowest_y(), config)?
    } else {
        vec![BTreeMap::new(); q_poses.len()]
    };
    let queries = q_poses
        .iter()
        .zip(&q.image_indices)
        .zip(per_query)
        .map(|((p, &idx), overlap)| query_truth(p, idx, &r, &r_poses, overlap, config.index_tolerance))
        .collect();
    let truth = GroundTruth {
        format: ref_dataset_format::truth::FORMAT.into(),
        query: query_name.to_owned(),
        reference: r.trajectory.name.clone(),
        query_camera: q.rig.camera_name(0),
        reference_poses: r_poses.len() as u32,
        overlap_config: with_depth.then(|| config.clone()),
        description: ref_dataset_format::truth::DESCRIPTION.into(),
        queries,
    };
    let rel = layout::ground_truth_json(query_name);
    let bytes = truth.to_json()?;
    let path = dir.join(&rel);
    write_atomic(&path, &bytes)?;
    // The merged manifest (shard manifests included) becomes the main one, listing the file.
    manifest.files.insert(rel, file_record(&bytes, None));
    manifest.write(&dir.join(MANIFEST))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat_view(eye: DVec3, yaw: f64, ground_depth: f32) -> DepthView {
        let camera = Camera::pinhole(64, 48, 40.0, Camera::nadir_pose(eye, yaw));
        DepthView { camera, depth_m: vec![ground_depth; 64 * 48], lens: None }
    }

    #[test]
    fn overlap_of_a_view_with_itself_is_one_and_shrinks_with_distance() {
        let config = OverlapConfig { stride_px: 2, ..OverlapConfig::default() };
        let a = flat_view(DVec3::new(0.0, 100.0, 0.0), 0.0, 100.0);
        let pts = lift(&a, config.stride_px);
        assert_eq!(pts.len(), 32 * 24);
        assert!(pts.iter().all(|p| p.y.abs() < 1e-9), "points on the ground plane");
        assert_eq!(overlap_fraction(&pts, &a, &config), 1.0);
        // The footprint is 160 m wide: shifted by 80 m along x, half of it overlaps.
        let b = flat_view(DVec3::new(80.0, 100.0, 0.0), 0.0, 100.0);
        let f = overlap_fraction(&pts, &b, &config);
        assert!((f - 0.5).abs() < 0.02, "{f}");
        // Rotated by 90 degrees about the same centre: the 160x120 footprints share 120x120.
        let c = flat_view(DVec3::new(0.0, 100.0, 0.0), std::f64::consts::FRAC_PI_2, 100.0);
        let f = overlap_fraction(&pts, &c, &config);
        assert!((f - 0.75).abs() < 0.03, "{f}");
        // An occluder (the reference sees something 5 m closer everywhere) hides all points.
        let d = flat_view(DVec3::new(0.0, 100.0, 0.0), 0.0, 95.0);
        assert_eq!(overlap_fraction(&pts, &d, &config), 0.0);
    }
}
