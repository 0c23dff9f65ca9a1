//! The benchmark's images: queries with their ground truth, and reference candidates per yaw
//! angle, resolved from a rendered dataset.

use std::path::{Path, PathBuf};

use ref_dataset_format::Dataset;
use ref_dataset_format::truth::QueryTruth;

use crate::{EvalConfig, EvalError};

/// One image of the benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub image_index: u32,
    /// Camera folder.
    pub camera: String,
    /// Path relative to the dataset root.
    pub path: String,
    /// sha256 from the manifest (the feature cache key).
    pub sha256: String,
    /// The camera's centre (the translation of `poses.csv`'s `world_from_camera`), world
    /// metres, +Y up: what recall within ground distances measures between.
    pub camera_in_world: glam::DVec3,
}

impl Image {
    /// Distance in metres between the camera centres of two images on the ground (x and z).
    pub fn ground_distance_m(&self, other: &Image) -> f64 {
        let d = self.camera_in_world - other.camera_in_world;
        d.x.hypot(d.z)
    }
}

/// A query with its ground truth.
#[derive(Debug, Clone)]
pub struct Query {
    pub image: Image,
    pub truth: QueryTruth,
}

/// The reference candidates of one yaw angle.
#[derive(Debug, Clone)]
pub struct AngleSet {
    pub yaw_deg: f64,
    pub camera: String,
    pub references: Vec<Image>,
}

/// A dataset resolved for evaluation.
#[derive(Debug, Clone)]
pub struct Benchmark {
    pub root: PathBuf,
    pub name: String,
    pub query_trajectory: String,
    pub reference_trajectory: String,
    pub queries: Vec<Query>,
    pub angles: Vec<AngleSet>,
}

fn damaged(path: &Path, problem: impl Into<String>) -> EvalError {
    EvalError::Dataset { path: path.to_path_buf(), problem: problem.into() }
}

impl Benchmark {
    /// Opens the dataset at `root` for the settings' trajectories and angles.
    pub fn open(root: &Path, cfg: &EvalConfig) -> Result<Benchmark, EvalError> {
        Benchmark::from_dataset(&Dataset::open(root)?, cfg)
    }

    /// The benchmark of an opened dataset (for example one just verified) for the settings'
    /// trajectories and angles.
    pub fn from_dataset(ds: &Dataset, cfg: &EvalConfig) -> Result<Benchmark, EvalError> {
        let root = ds.root.as_path();
        let (q, r) = match (&cfg.query, &cfg.reference) {
            (Some(q), r) => {
                let qt = ds
                    .trajectory(q)
                    .ok_or_else(|| damaged(root, format!("no trajectory `{q}` (has: {})", names(ds))))?;
                let rname = r.clone().or_else(|| qt.record.trajectory.index_from.clone()).ok_or_else(|| {
                    damaged(
                        root,
                        format!("trajectory `{q}` is not indexed from a reference; give the reference trajectory"),
                    )
                })?;
                let rt = ds
                    .trajectory(&rname)
                    .ok_or_else(|| damaged(root, format!("no trajectory `{rname}` (has: {})", names(ds))))?;
                (qt, rt)
            }
            (None, _) => *ds.query_pairs().first().ok_or_else(|| {
                damaged(
                    root,
                    format!(
                        "no query trajectory (one with `index_from`) has been rendered (has: {}); render yellow too",
                        names(ds)
                    ),
                )
            })?,
        };
        for t in [q, r] {
            if !t.record.complete {
                return Err(damaged(
                    &root.join(&t.name),
                    "is not completely rendered; run `ref-dataset render` again to finish it",
                ));
            }
        }
        let gt_path = root.join(ref_dataset_format::layout::ground_truth_json(&q.name));
        let gt = ds.ground_truth(&q.name)?;
        if gt.reference != r.name {
            return Err(damaged(&gt_path, format!("is ground truth against `{}`, not `{}`", gt.reference, r.name)));
        }
        let sha = |path: &str| -> Result<String, EvalError> { Ok(ds.sha256(path)?.to_owned()) };
        let mut queries = Vec::new();
        for truth in gt.queries.iter().take(cfg.max_queries.unwrap_or(usize::MAX)) {
            let v =
                q.views.iter().find(|v| v.camera == gt.query_camera && v.image_index == truth.image_index).ok_or_else(
                    || damaged(&gt_path, format!("query {} has no image in {}", truth.image_index, q.name)),
                )?;
            queries.push(Query {
                image: Image {
                    image_index: v.image_index,
                    camera: v.camera.clone(),
                    path: v.image.clone(),
                    sha256: sha(&v.image)?,
                    camera_in_world: v.world_from_camera.translation,
                },
                truth: truth.clone(),
            });
        }
        if queries.is_empty() {
            return Err(damaged(&gt_path, "lists no queries"));
        }
        let mut angles = Vec::new();
        for &yaw in &cfg.angles_deg {
            let k = r.record.rig.cameras.iter().position(|c| (c.yaw_deg - yaw).abs() < 1e-6).ok_or_else(|| {
                let yaws: Vec<String> = r.record.rig.cameras.iter().map(|c| format!("{}", c.yaw_deg)).collect();
                damaged(
                    &root.join(&r.name),
                    format!("no camera yawed {yaw} degrees in its rig (yaws: {})", yaws.join(", ")),
                )
            })?;
            let mut references = Vec::new();
            for v in r.views.iter().filter(|v| v.camera_index == k) {
                references.push(Image {
                    image_index: v.image_index,
                    camera: v.camera.clone(),
                    path: v.image.clone(),
                    sha256: sha(&v.image)?,
                    camera_in_world: v.world_from_camera.translation,
                });
            }
            if references.is_empty() {
                return Err(damaged(&root.join(&r.name), format!("camera {k} (yaw {yaw}) has no images")));
            }
            references.sort_by_key(|i| i.image_index);
            let camera = references[0].camera.clone();
            angles.push(AngleSet { yaw_deg: yaw, camera, references });
        }
        Ok(Benchmark {
            root: root.to_path_buf(),
            name: ds.name.clone(),
            query_trajectory: q.name.clone(),
            reference_trajectory: r.name.clone(),
            queries,
            angles,
        })
    }

    /// Every image the benchmark reads, queries first, without repeats.
    pub fn all_images(&self) -> Vec<&Image> {
        let mut out: Vec<&Image> = self.queries.iter().map(|q| &q.image).collect();
        for a in &self.angles {
            out.extend(a.references.iter());
        }
        let mut seen = std::collections::HashSet::new();
        out.retain(|i| seen.insert(i.path.clone()));
        out
    }
}

fn names(ds: &Dataset) -> String {
    let n: Vec<&str> = ds.trajectories.iter().map(|t| t.name.as_str()).collect();
    if n.is_empty() { "none".into() } else { n.join(", ") }
}
