//! A dataset folder written by `ref-dataset render`, opened for publishing.

use glam::{DAffine3, DMat3, DVec3};
use ref_capture::manifest::{Manifest, TrajectoryRecord};
use ref_raster::Camera;
use std::path::{Path, PathBuf};

use crate::{PublishError, name_files};

/// One image of a trajectory, as listed in its `poses.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// The image's index (the file name).
    pub image_index: u32,
    /// Pose index along the trajectory.
    pub pose_index: u32,
    /// Camera (folder) name.
    pub camera: String,
    /// Index of the camera in the rig.
    pub camera_index: usize,
    /// Colour image, relative to the dataset root.
    pub image: String,
    /// Depth image, relative to the dataset root (if depth is stored).
    pub depth: Option<String>,
    /// Camera pose, OpenCV camera frame.
    pub world_from_camera: DAffine3,
    /// Drone position, world metres.
    pub drone_position: DVec3,
    /// Drone heading, degrees (yaw of body +X from world +X, counter-clockwise from above).
    pub heading_deg: f64,
}

impl View {
    /// The drone body pose (body +X forward, +Y up, +Z right).
    pub fn world_from_body(&self) -> DAffine3 {
        DAffine3::from_mat3_translation(DMat3::from_rotation_y(self.heading_deg.to_radians()), self.drone_position)
    }
}

/// A rendered trajectory.
#[derive(Clone, Debug)]
pub struct TrajectoryData {
    /// Its name (folder).
    pub name: String,
    /// What the manifest says of it.
    pub record: TrajectoryRecord,
    /// Every image, in `poses.csv` order (by pose, then camera).
    pub views: Vec<View>,
}

impl TrajectoryData {
    /// The camera (intrinsics and pose) of a view.
    pub fn camera(&self, view: &View) -> Camera {
        self.record.rig.model.camera(view.world_from_camera)
    }
}

/// An opened dataset.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The folder.
    pub root: PathBuf,
    /// Its name (the folder's name).
    pub name: String,
    /// The merged manifest.
    pub manifest: Manifest,
    /// Rendered trajectories, by name.
    pub trajectories: Vec<TrajectoryData>,
}

impl Dataset {
    /// Opens a dataset folder: reads the manifest and every trajectory's `poses.csv`.
    pub fn open(root: &Path) -> Result<Dataset, PublishError> {
        let manifest = ref_capture::dataset::load_manifests(root)?.ok_or_else(|| PublishError::Damaged {
            path: root.to_owned(),
            problem: "no manifest.json: not a dataset folder written by `ref-dataset render`".into(),
        })?;
        let mut trajectories = Vec::new();
        for (name, record) in &manifest.trajectories {
            let csv = root.join(name).join("poses.csv");
            let text = std::fs::read_to_string(&csv).map_err(|e| PublishError::io(&csv, e))?;
            let views =
                parse_poses(&text, record).map_err(|problem| PublishError::Damaged { path: csv.clone(), problem })?;
            trajectories.push(TrajectoryData { name: name.clone(), record: record.clone(), views });
        }
        let name = root
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "dataset".into());
        Ok(Dataset { root: root.to_owned(), name, manifest, trajectories })
    }

    /// Every file the manifest lists must be present with its size and sha256, every trajectory
    /// complete, and no file the manifest does not list may sit among the dataset's files.
    /// The error names every missing, altered or extra file.
    pub fn verify(&self) -> Result<(), PublishError> {
        use rayon::prelude::*;
        let listed: Vec<(&String, &ref_capture::manifest::FileRecord)> = self.manifest.files.iter().collect();
        let problems: Vec<(String, bool)> = listed
            .par_iter()
            .filter_map(|(rel, rec)| {
                let path = self.root.join(rel.as_str());
                match ref_capture::hash::sha256_file(&path) {
                    Err(_) => Some(((*rel).clone(), true)),
                    Ok((sha, bytes)) if sha != rec.sha256 || bytes != rec.bytes => Some(((*rel).clone(), false)),
                    Ok(_) => None,
                }
            })
            .collect();
        let missing: Vec<String> = problems.iter().filter(|p| p.1).map(|p| p.0.clone()).collect();
        let altered: Vec<String> = problems.iter().filter(|p| !p.1).map(|p| p.0.clone()).collect();
        let extra: Vec<String> =
            self.files_on_disk()?.into_iter().filter(|f| !self.manifest.files.contains_key(f)).collect();
        let incomplete: Vec<String> =
            self.trajectories.iter().filter(|t| !t.record.complete).map(|t| t.name.clone()).collect();
        let mut parts = Vec::new();
        if !missing.is_empty() {
            parts.push(format!("{} missing: {}", missing.len(), name_files(&missing)));
        }
        if !altered.is_empty() {
            parts.push(format!(
                "{} altered (sha256 or size differ from the manifest): {}",
                altered.len(),
                name_files(&altered)
            ));
        }
        if !extra.is_empty() {
            parts.push(format!("{} not in the manifest: {}", extra.len(), name_files(&extra)));
        }
        if !incomplete.is_empty() {
            parts.push(format!(
                "trajectories not completely rendered: {} (run `ref-dataset render` again)",
                incomplete.join(", ")
            ));
        }
        if parts.is_empty() {
            Ok(())
        } else {
            Err(PublishError::Damaged { path: self.root.clone(), problem: parts.join("; ") })
        }
    }

    /// Files under the trajectories' folders (relative, `/`-separated, sorted), skipping
    /// temporary files of an interrupted run.
    pub fn files_on_disk(&self) -> Result<Vec<String>, PublishError> {
        let mut out = Vec::new();
        for t in &self.trajectories {
            let mut stack = vec![self.root.join(&t.name)];
            while let Some(dir) = stack.pop() {
                let entries = std::fs::read_dir(&dir).map_err(|e| PublishError::io(&dir, e))?;
                for e in entries {
                    let e = e.map_err(|e| PublishError::io(&dir, e))?;
                    let path = e.path();
                    if path.is_dir() {
                        stack.push(path);
                    } else if !e.file_name().to_string_lossy().ends_with(".tmp") {
                        let rel = path.strip_prefix(&self.root).unwrap_or(&path);
                        out.push(
                            rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/"),
                        );
                    }
                }
            }
        }
        out.sort();
        Ok(out)
    }

    /// The trajectory of that name.
    pub fn trajectory(&self, name: &str) -> Option<&TrajectoryData> {
        self.trajectories.iter().find(|t| t.name == name)
    }

    /// The query trajectories (those indexed by a reference) with their references.
    pub fn query_pairs(&self) -> Vec<(&TrajectoryData, &TrajectoryData)> {
        self.trajectories
            .iter()
            .filter_map(|q| q.record.trajectory.index_from.as_deref().and_then(|r| self.trajectory(r)).map(|r| (q, r)))
            .collect()
    }
}

fn parse_poses(text: &str, record: &TrajectoryRecord) -> Result<Vec<View>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).ok_or(format!("no column '{name}'"));
    let idx = [
        "image_index",
        "pose_index",
        "camera",
        "image",
        "depth",
        "r00",
        "r01",
        "r02",
        "tx",
        "r10",
        "r11",
        "r12",
        "ty",
        "r20",
        "r21",
        "r22",
        "tz",
        "drone_x",
        "drone_y",
        "drone_z",
        "heading_deg",
    ]
    .iter()
    .map(|n| col(n))
    .collect::<Result<Vec<usize>, String>>()?;
    let names: Vec<String> = (0..record.rig.cameras.len()).map(|k| record.rig.camera_name(k)).collect();
    let mut views = Vec::new();
    for (n, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let get = |i: usize| f.get(idx[i]).copied().ok_or(format!("line {}: too few fields", n + 2));
        let num = |i: usize| -> Result<f64, String> {
            get(i)?.parse::<f64>().map_err(|e| format!("line {}: field {}: {e}", n + 2, header[idx[i]]))
        };
        let m: Vec<f64> = (5..17).map(num).collect::<Result<_, _>>()?;
        let world_from_camera = DAffine3::from_cols(
            DVec3::new(m[0], m[4], m[8]),
            DVec3::new(m[1], m[5], m[9]),
            DVec3::new(m[2], m[6], m[10]),
            DVec3::new(m[3], m[7], m[11]),
        );
        let camera = get(2)?.to_owned();
        let camera_index = names
            .iter()
            .position(|c| *c == camera)
            .ok_or(format!("line {}: camera '{camera}' is not in the rig", n + 2))?;
        let depth = get(4)?;
        views.push(View {
            image_index: num(0)? as u32,
            pose_index: num(1)? as u32,
            camera,
            camera_index,
            image: get(3)?.to_owned(),
            depth: (!depth.is_empty()).then(|| depth.to_owned()),
            world_from_camera,
            drone_position: DVec3::new(num(17)?, num(18)?, num(19)?),
            heading_deg: num(20)?,
        });
    }
    Ok(views)
}
