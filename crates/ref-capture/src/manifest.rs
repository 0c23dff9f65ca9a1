//! `manifest.json`: what a dataset folder holds, how it was made, and the sha256 of every file.
//!
//! One manifest at the dataset root covers every trajectory rendered into it. A sharded run
//! (`--shard I/N`) writes `manifest.<traj>.shard<I>of<N>.json` instead, so machines sharing a
//! folder never write the same file; loading a dataset merges all of them, and the next
//! unsharded run (or `ref-dataset render --merge`) folds them into `manifest.json`.

use ref_raster::RasterConfig;
use ref_rig::{Rig, Trajectory};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::depth::DepthFormat;

/// Version tag of the manifest layout.
pub const FORMAT: &str = "ref-dataset/1";

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";

/// The tool that writes datasets (checked on resume: another version may render differently).
pub fn tool() -> String {
    format!("ref-dataset {}", env!("CARGO_PKG_VERSION"))
}

/// The scene a dataset was rendered from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRecord {
    /// What was given (`city`, `city:SEED` or a path).
    pub source: String,
    /// [`crate::hash::scene_hash`] of the loaded scene.
    pub hash: String,
    /// Generator seed of a procedural scene.
    pub seed: Option<u64>,
    /// Triangles in the scene.
    pub triangles: u64,
}

/// How a trajectory was rendered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryRecord {
    /// The trajectory, as resolved.
    pub trajectory: Trajectory,
    /// The rig, as resolved (image size included).
    pub rig: Rig,
    /// Depth storage.
    pub depth_format: DepthFormat,
    /// Metres per step of 16-bit depth (`None` for other formats).
    pub depth_unit_m: Option<f64>,
    /// `image_index` of every pose, in pose order.
    pub image_indices: Vec<u32>,
    /// Poses whose files are all present, in this manifest.
    pub poses_rendered: u32,
    /// Whether every pose is rendered.
    pub complete: bool,
    /// Problems found in the rendered images (views that show sky, depth beyond range).
    #[serde(default)]
    pub warnings: Vec<String>,
}

impl TrajectoryRecord {
    /// Whether `other` renders the same images (progress and warnings aside).
    pub fn same_config(&self, other: &TrajectoryRecord) -> bool {
        self.trajectory == other.trajectory
            && self.rig == other.rig
            && self.depth_format == other.depth_format
            && self.depth_unit_m == other.depth_unit_m
            && self.image_indices == other.image_indices
    }
}

/// One file of the dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileRecord {
    /// Lower-case hex SHA-256.
    pub sha256: String,
    /// Length in bytes.
    pub bytes: u64,
    /// For colour images: fraction of pixels that show sky.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sky_fraction: Option<f32>,
}

/// The manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// [`tool`].
    pub tool: String,
    /// The scene.
    pub scene: SceneRecord,
    /// The rasteriser settings.
    pub raster: RasterConfig,
    /// Rendered trajectories by name.
    pub trajectories: BTreeMap<String, TrajectoryRecord>,
    /// Every file by path relative to the dataset root (`/`-separated).
    pub files: BTreeMap<String, FileRecord>,
}

impl Manifest {
    /// Whether `other` was made from the same scene with the same tool and rasteriser.
    pub fn same_dataset(&self, other: &Manifest) -> Option<String> {
        if self.format != other.format {
            return Some(format!("manifest format {} (this tool writes {})", other.format, self.format));
        }
        if self.tool != other.tool {
            return Some(format!("made by {} (this is {})", other.tool, self.tool));
        }
        if self.scene.hash != other.scene.hash {
            return Some(format!(
                "made from another scene ({}, hash {}) than {} (hash {})",
                other.scene.source,
                &other.scene.hash[..12.min(other.scene.hash.len())],
                self.scene.source,
                &self.scene.hash[..12.min(self.scene.hash.len())]
            ));
        }
        if self.raster != other.raster {
            return Some("made with other rasteriser settings".into());
        }
        None
    }

    /// Writes the manifest atomically.
    pub fn write(&self, path: &Path) -> Result<(), CaptureError> {
        let json = serde_json::to_vec_pretty(self).map_err(|e| CaptureError::io(path, e))?;
        write_atomic(path, &json)
    }

    /// Reads a manifest.
    pub fn read(path: &Path) -> Result<Manifest, CaptureError> {
        let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| CaptureError::io(path, format!("not a dataset manifest: {e}")))
    }
}

/// Shard manifest name for trajectory `traj`, shard `index` of `count`.
pub fn shard_manifest_name(traj: &str, index: u32, count: u32) -> String {
    format!("manifest.{traj}.shard{index}of{count}.json")
}

/// The shard manifests in a dataset folder, sorted by name.
pub fn shard_manifests(dir: &Path) -> Result<Vec<PathBuf>, CaptureError> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(|e| CaptureError::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("manifest.") && name.contains(".shard") && name.ends_with(".json") {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

/// A fresh temporary name beside `path` (`.<name>.<pid>.<nanos>.<n>.tmp`, ignored by
/// dataset listings), its folder created. Unique per process, call and moment, so shards on
/// machines sharing a folder (where process ids can repeat) never write the same temporary
/// file. Write there, then rename onto `path`.
pub fn temporary_sibling(path: &Path) -> Result<PathBuf, CaptureError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| CaptureError::io(dir, format!("cannot create folder: {e}")))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_owned());
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    Ok(dir.join(format!(".{name}.{}.{nanos}.{n}.tmp", std::process::id())))
}

/// Writes `bytes` to `path` through a temporary sibling renamed into place, so `path` is
/// either absent, the old file or the complete new one. The folder is created if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CaptureError> {
    let tmp = temporary_sibling(path)?;
    let result =
        std::fs::write(&tmp, bytes).map_err(|e| CaptureError::io(&tmp, format!("cannot write: {e}"))).and_then(|()| {
            std::fs::rename(&tmp, path).map_err(|e| CaptureError::io(path, format!("cannot rename into place: {e}")))
        });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_the_file_and_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        // The destination is a folder, so the final rename fails after the data was written.
        let target = dir.path().join("taken");
        std::fs::create_dir(&target).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(target.join("inside"), b"x").unwrap_or_else(|e| panic!("{e}"));
        let e = write_atomic(&target, b"data").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("taken") && e.contains("cannot rename"), "{e}");
        let left: Vec<_> =
            std::fs::read_dir(dir.path()).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
        assert_eq!(left.len(), 1, "temporary file left behind: {left:?}");
        // A complete write replaces the old file in one step.
        let file = dir.path().join("f.json");
        write_atomic(&file, b"old").unwrap_or_else(|e| panic!("{e}"));
        write_atomic(&file, b"new").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(std::fs::read(&file).unwrap_or_default(), b"new");
    }
}
