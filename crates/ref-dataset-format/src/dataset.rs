//! A dataset folder written by `ref-dataset render`, opened for reading: the merged manifest
//! and every trajectory's `poses.csv`, checked against the manifest on request.

use ref_raster::Camera;
use std::path::{Path, PathBuf};

use crate::manifest::{FileRecord, Manifest, TrajectoryRecord, load_merged};
use crate::truth::GroundTruth;
use crate::{FormatError, layout, name_files};

pub use crate::poses::View;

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
    pub fn open(root: &Path) -> Result<Dataset, FormatError> {
        let manifest = load_merged(root)?.ok_or_else(|| {
            FormatError::io(root, "no manifest.json: not a dataset folder written by `ref-dataset render`")
        })?;
        let mut trajectories = Vec::new();
        for (name, record) in &manifest.trajectories {
            let csv = root.join(layout::poses_csv(name));
            let text =
                ref_files::read_text(&csv, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| FormatError::io(&csv, e))?;
            let cameras: Vec<String> = (0..record.rig.cameras.len()).map(|k| record.rig.camera_name(k)).collect();
            let views = crate::poses::parse(&text, &cameras).map_err(|problem| FormatError::damaged(&csv, problem))?;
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
    pub fn verify(&self) -> Result<(), FormatError> {
        use rayon::prelude::*;
        let listed: Vec<(&String, &FileRecord)> = self.manifest.files.iter().collect();
        enum Problem {
            Missing,
            Unreadable(String),
            Altered,
        }
        let problems: Vec<(&String, Problem)> = listed
            .par_iter()
            .filter_map(|&(rel, rec)| {
                let path = self.root.join(rel.as_str());
                if std::fs::symlink_metadata(&path).is_err() {
                    return Some((rel, Problem::Missing));
                }
                match crate::hash::sha256_file(&path) {
                    Err(FormatError::Io { problem, .. }) => Some((rel, Problem::Unreadable(problem))),
                    Err(other) => Some((rel, Problem::Unreadable(other.to_string()))),
                    Ok((sha, bytes)) if sha != rec.sha256 || bytes != rec.bytes => Some((rel, Problem::Altered)),
                    Ok(_) => None,
                }
            })
            .collect();
        let (mut missing, mut unreadable, mut altered) = (Vec::new(), Vec::new(), Vec::new());
        for (rel, problem) in problems {
            match problem {
                Problem::Missing => missing.push(rel.clone()),
                Problem::Unreadable(why) => unreadable.push(format!("{rel} ({why})")),
                Problem::Altered => altered.push(rel.clone()),
            }
        }
        let extra: Vec<String> =
            self.files_on_disk()?.into_iter().filter(|f| !self.manifest.files.contains_key(f)).collect();
        let incomplete: Vec<String> =
            self.trajectories.iter().filter(|t| !t.record.complete).map(|t| t.name.clone()).collect();
        let mut parts = Vec::new();
        if !missing.is_empty() {
            parts.push(format!("{} missing: {}", missing.len(), name_files(&missing)));
        }
        if !unreadable.is_empty() {
            parts.push(format!("{} unreadable: {}", unreadable.len(), name_files(&unreadable)));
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
            Err(FormatError::Damaged { path: self.root.clone(), problem: parts.join("; ") })
        }
    }

    /// Files under the trajectories' folders (relative, `/`-separated, sorted), skipping
    /// temporary files of an interrupted run.
    pub fn files_on_disk(&self) -> Result<Vec<String>, FormatError> {
        let mut out = Vec::new();
        for t in &self.trajectories {
            let mut stack = vec![self.root.join(&t.name)];
            while let Some(dir) = stack.pop() {
                let entries = std::fs::read_dir(&dir).map_err(|e| FormatError::io(&dir, e))?;
                for e in entries {
                    let e = e.map_err(|e| FormatError::io(&dir, e))?;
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

    /// The ground truth of a query trajectory (`<query>/ground_truth.json`).
    pub fn ground_truth(&self, query: &str) -> Result<GroundTruth, FormatError> {
        GroundTruth::read(&self.root.join(layout::ground_truth_json(query)))
    }

    /// The sha256 the manifest lists for a file.
    pub fn sha256(&self, rel: &str) -> Result<&str, FormatError> {
        self.manifest
            .files
            .get(rel)
            .map(|f| f.sha256.as_str())
            .ok_or_else(|| FormatError::damaged(&self.root, format!("{rel} is not in the manifest")))
    }
}
