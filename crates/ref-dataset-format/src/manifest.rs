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

use crate::FormatError;
use crate::atomic::write_atomic;
use crate::depth::DepthFormat;
use crate::hash::sha256_file;

/// Version tag of the dataset layout, written into every manifest. Version 2 states units and
/// frames in the `poses.csv` header and gives every JSON file a `format` field; version 1
/// datasets are still read.
pub const FORMAT: &str = "ref-dataset/2";

/// Layout versions this build reads.
pub const READABLE_FORMATS: [&str; 2] = ["ref-dataset/1", FORMAT];

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";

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
    /// Scenes made of tiles: how the scene frame maps to the source's spatial reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<FrameRecord>,
    /// Scenes made of tiles: each tile loaded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tiles: Vec<TileRecord>,
}

/// How a tiled scene's frame relates to its source's spatial reference system, so poses can be
/// turned back into the SRS's coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameRecord {
    /// The SRS (`metadata.xml`'s `<SRS>`, e.g. `EPSG:3879+5773`), when the source states one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub srs: Option<String>,
    /// SRS coordinates of the source frame's origin (`<SRSOrigin>`; zeros when none).
    pub srs_origin: [f64; 3],
    /// Up axis the tiles were read with: `y` or `z`.
    pub source_up: String,
    /// The mapping in words, e.g. `srs = srs_origin + (x, -z, y)`.
    pub srs_from_scene: String,
}

/// One tile of a tiled scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileRecord {
    /// Its name.
    pub name: String,
    /// The files loaded, as given or found.
    pub files: Vec<String>,
    /// The level of detail taken, when the tile has levels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lod: Option<u32>,
    /// Triangles.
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
    /// The conditions the trajectory was flown under (light, camera, air, viewpoint);
    /// manifests made before conditions existed read as `identical`'s.
    #[serde(default)]
    pub conditions: ref_conditions::Conditions,
}

impl TrajectoryRecord {
    /// Whether `other` renders the same images (progress and warnings aside).
    pub fn same_config(&self, other: &TrajectoryRecord) -> bool {
        self.trajectory == other.trajectory
            && self.rig == other.rig
            && self.depth_format == other.depth_format
            && self.depth_unit_m == other.depth_unit_m
            && self.image_indices == other.image_indices
            && self.conditions.same_images(&other.conditions)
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
    /// [`crate::tool`].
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

    /// Why the manifest cannot be trusted to stay inside its dataset folder, or `None`: every
    /// file must be a relative `/`-separated path of plain names (no empty, `.` or `..` part, no
    /// backslash or NUL, not absolute), every trajectory name one such name.
    pub fn unsafe_entry(&self) -> Option<String> {
        for rel in self.files.keys() {
            if let Some(problem) = unsafe_relative_path(rel) {
                return Some(format!("file entry '{rel}' {problem}"));
            }
        }
        for name in self.trajectories.keys() {
            if name.is_empty() || name.starts_with('.') || name.contains(['/', '\\', '\0']) {
                return Some(format!("trajectory '{name}' is not a folder name"));
            }
        }
        None
    }

    /// Parses manifest bytes (`path` names them in errors): the JSON, the layout version and
    /// that every entry stays inside the dataset folder.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Manifest, FormatError> {
        let m: Manifest =
            serde_json::from_slice(bytes).map_err(|e| FormatError::io(path, format!("not a dataset manifest: {e}")))?;
        if !READABLE_FORMATS.contains(&m.format.as_str()) {
            return Err(FormatError::damaged(
                path,
                format!("dataset format `{}`; this build reads {}", m.format, READABLE_FORMATS.join(" and ")),
            ));
        }
        if let Some(problem) = m.unsafe_entry() {
            return Err(FormatError::damaged(path, format!("{problem}: the manifest points outside its dataset")));
        }
        Ok(m)
    }

    /// Writes the manifest atomically.
    pub fn write(&self, path: &Path) -> Result<(), FormatError> {
        let json = serde_json::to_vec_pretty(self).map_err(|e| FormatError::io(path, e))?;
        write_atomic(path, &json)
    }

    /// Reads a manifest.
    pub fn read(path: &Path) -> Result<Manifest, FormatError> {
        let bytes =
            ref_files::read_regular(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| FormatError::io(path, e))?;
        Manifest::parse(&bytes, path)
    }
}

/// Shard manifest name for trajectory `traj`, shard `index` of `count`.
pub fn shard_manifest_name(traj: &str, index: u32, count: u32) -> String {
    format!("manifest.{traj}.shard{index}of{count}.json")
}

/// The shard manifests in a dataset folder, sorted by name.
pub fn shard_manifests(dir: &Path) -> Result<Vec<PathBuf>, FormatError> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(|e| FormatError::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("manifest.") && name.contains(".shard") && name.ends_with(".json") {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

/// Why `rel` is not a safe relative path inside a dataset, or `None`.
pub fn unsafe_relative_path(rel: &str) -> Option<&'static str> {
    if rel.is_empty() || rel.starts_with('/') {
        return Some("is empty or absolute");
    }
    if rel.contains(['\\', '\0']) {
        return Some("contains a backslash or NUL");
    }
    if rel.split('/').any(|part| part.is_empty() || part == "." || part == "..") {
        return Some("has an empty, '.' or '..' component");
    }
    None
}

/// Loads a dataset's manifests (the main one and any shard manifests), merged; `None` when the
/// folder holds none.
pub fn load_merged(dir: &Path) -> Result<Option<Manifest>, FormatError> {
    let main = dir.join(MANIFEST);
    let mut merged = if main.exists() { Some(Manifest::read(&main)?) } else { None };
    for path in shard_manifests(dir)? {
        let shard = Manifest::read(&path)?;
        match &mut merged {
            None => merged = Some(shard),
            Some(m) => {
                if let Some(problem) = m.same_dataset(&shard) {
                    return Err(FormatError::Conflict { path, problem });
                }
                for (name, rec) in shard.trajectories {
                    match m.trajectories.get(&name) {
                        Some(existing) if !existing.same_config(&rec) => {
                            return Err(FormatError::Conflict {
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

/// Whether `dir/rel` is present with the size and sha256 `record` lists.
pub fn verified(dir: &Path, rel: &str, record: Option<&FileRecord>) -> bool {
    let Some(record) = record else { return false };
    let path = dir.join(rel);
    match std::fs::metadata(&path) {
        Ok(m) if m.len() == record.bytes => {
            sha256_file(&path).is_ok_and(|(sha, bytes)| bytes == record.bytes && sha == record.sha256)
        }
        _ => false,
    }
}

/// The record of bytes about to be written as a dataset file.
pub fn file_record(bytes: &[u8], sky_fraction: Option<f32>) -> FileRecord {
    FileRecord { sha256: crate::hash::sha256_hex(bytes), bytes: bytes.len() as u64, sky_fraction }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_outside_the_dataset_are_refused() {
        for ok in ["brown/cam0_yaw0/00000.png", "yellow/ground_truth.json", "a.b/c"] {
            assert_eq!(unsafe_relative_path(ok), None, "{ok}");
        }
        for bad in ["", "/etc/passwd", "../x", "a/../../x", "a//b", "./a", "a\\..\\b", "a/."] {
            assert!(unsafe_relative_path(bad).is_some(), "{bad:?} accepted");
        }
        let manifest = |rel: &str| {
            let text = format!(
                r#"{{"format": "ref-dataset/2", "tool": "ref-dataset 0", "scene": {{"source": "x", "hash": "h", "seed": null,
                "triangles": 0}}, "raster": {raster}, "trajectories": {{}}, "files": {{"{rel}": {{"sha256": "00", "bytes": 1}}}}}}"#,
                raster = serde_json::to_string(&RasterConfig::default()).unwrap_or_default()
            );
            Manifest::parse(text.as_bytes(), Path::new("m.json"))
        };
        assert!(manifest("brown/a.png").is_ok());
        let e = manifest("../../outside.png").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("m.json") && e.contains("../../outside.png") && e.contains("outside its dataset"), "{e}");
        assert!(manifest("/abs/file").is_err());
    }
}
