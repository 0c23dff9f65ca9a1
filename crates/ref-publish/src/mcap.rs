//! A dataset as one MCAP file for Foxglove: images, calibrations, transforms, poses and depth
//! as JSON messages, the dataset's JSON files as attachments and the dataset card as metadata.
//!
//! Topics (T = trajectory, C = camera, in manifest and rig order; JSON encoding, `jsonschema`
//! schemas describing Foxglove's message types):
//!
//! | topic | schema | one message per |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | pose: `map -> world`, `world -> T/body`, `T/body -> T/C` |
//! | `/T/path` | `foxglove.PosesInFrame` | trajectory: every drone pose in `world` |
//! | `/T/pose` | `foxglove.PoseInFrame` | pose: the drone body in `world` |
//! | `/T/C/calibration` | `foxglove.CameraCalibration` | pose |
//! | `/T/C/image` | `foxglove.CompressedImage` | pose: the PNG file's bytes, unchanged |
//! | `/T/C/depth` | `foxglove.RawImage` | pose, when depth is stored and wanted |
//!
//! Frames: `world` is the scene frame (+Y up, metres). `map` is the same frame turned Z-up
//! (Foxglove's 3D panel expects Z up: pick `map` as the display frame). `T/body` is the drone
//! body (+X forward, +Y up, +Z right), `T/C` the camera (OpenCV: x right, y down, z forward,
//! which is also Foxglove's image frame). A transform gives the child frame's pose in the
//! parent frame, so `world -> T/body` is `world_from_body`.
//!
//! Which file an image came from: every `CompressedImage` carries the image's path relative
//! to the dataset root (its key in `manifest.json`) in an optional `message_id` field, and
//! every depth `RawImage` the depth file's. The field is our addition to Foxglove's schemas
//! (declared in the embedded schema, optional; Foxglove and other readers ignore it). [`verify_mcap`] hashes each image's
//! bytes and compares them with that manifest entry, so an MCAP can be checked against the
//! manifest it carries without the dataset folder.
//!
//! Calibration: the dataset's intrinsics put pixel centres at integer + 0.5; Foxglove's
//! `CameraCalibration` follows ROS `CameraInfo`, with pixel centres at integers, so `K` and `P`
//! hold `cx_px - 0.5` and `cy_px - 0.5` (the channel metadata says so).
//!
//! Depth: a 16-bit PNG depth becomes a `16UC1` image of the same values (metres = value *
//! `depth_unit_m` from the channel metadata, 0 = sky, 65535 = beyond range); a `.npy` depth a
//! `32FC1` image of metres (set the Image panel's value range to see it).
//!
//! Time: synthetic and deterministic. Pose `k` of trajectory number `t` is logged and published
//! at `t * 1000 s + k * 0.1 s`; each channel's sequence numbers count its messages from 0.
//!
//! Attachments (log and create time 0): the merged `manifest.json` and every trajectory's
//! `trajectory.json`, `rig.json`, `intrinsics.json`, `poses.csv` and `ground_truth.json`
//! (those the manifest lists). Metadata `dataset_card`: `markdown`, `name`, `tool`,
//! `scene_hash`.
//!
//! The same dataset always gives the same bytes: a fixed library string, single-threaded zstd,
//! a fixed order of channels, messages and records, and no wall-clock time anywhere. The file
//! is written under a temporary name and renamed when complete.

use base64::Engine as _;
use glam::{DAffine3, DQuat};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::PublishError;

/// How the MCAP file is written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct McapOptions {
    /// Zstandard level of the chunks, 1 to 22.
    pub zstd_level: i32,
    /// Target uncompressed chunk size, bytes.
    pub chunk_size: u64,
    /// Whether depth images are written (`/T/C/depth`).
    pub include_depth: bool,
}

impl Default for McapOptions {
    fn default() -> McapOptions {
        McapOptions { zstd_level: 3, chunk_size: 4 << 20, include_depth: true }
    }
}

/// What [`write_mcap`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct McapReport {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// Messages on all channels.
    pub messages: u64,
    /// Channels (topics).
    pub channels: u32,
    /// Attached files.
    pub attachments: u32,
}

/// What [`verify_mcap`] found in a sound file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct McapSummary {
    /// Messages on all channels.
    pub messages: u64,
    /// Channels.
    pub channels: u32,
    /// Attached files.
    pub attachments: u32,
    /// Messages per topic, in channel order.
    pub topics: Vec<(String, u64)>,
    /// `CompressedImage` messages whose bytes matched the attached manifest's sha256 (0 when
    /// the file carries no `manifest.json`).
    pub images_checked: u64,
}

// ---------------------------------------------------------------------------------------------
// Schemas: JSON Schemas of the Foxglove message types, with the fields written here.

const SCHEMA_ENCODING: &str = "jsonschema";
const MESSAGE_ENCODING: &str = "json";

const COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
const RAW_IMAGE: &str = "foxglove.RawImage";
const CAMERA_CALIBRATION: &str = "foxglove.CameraCalibration";
const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
const POSES_IN_FRAME: &str = "foxglove.PosesInFrame";

fn time_schema(description: &str) -> serde_json::Value {
    serde_json::json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
        }
    })
}

fn xyz_schema(title: &str, description: &str, w: bool) -> serde_json::Value {
    let mut properties = serde_json::Map::new();
    let mut required = Vec::new();
    for axis in if w { &["x", "y", "z", "w"][..] } else { &["x", "y", "z"][..] } {
        properties.insert((*axis).into(), serde_json::json!({ "type": "number" }));
        required.push(serde_json::Value::from(*axis));
    }
    serde_json::json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required
    })
}

fn pose_schema(description: &str) -> serde_json::Value {
    serde_json::json!({
        "title": "foxglove.Pose",
        "description": description,
        "type": "object",
        "properties": {
            "position": xyz_schema("foxglove.Vector3", "Position in 3D space", false),
            "orientation": xyz_schema("foxglove.Quaternion", "Orientation in 3D space", true)
        },
        "required": ["position", "orientation"]
    })
}

fn frame_schema(description: &str) -> serde_json::Value {
    serde_json::json!({ "type": "string", "description": description })
}

fn matrix_schema(len: usize, description: &str) -> serde_json::Value {
    serde_json::json!({
        "type": "array",
        "items": { "type": "number" },
        "minItems": len,
        "maxItems": len,
        "description": description
    })
}

fn message_schema(
    name: &str,
    description: &str,
    properties: serde_json::Value,
    required: &[&str],
) -> Result<Vec<u8>, PublishError> {
    let schema = serde_json::json!({
        "title": name,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required
    });
    serde_json::to_vec(&schema)
        .map_err(|e| PublishError::Invalid { what: format!("schema {name}"), problem: e.to_string() })
}

const CAMERA_FRAME: &str = "Camera frame: origin at the optical centre, +x right, +y down, +z into the image";

/// The JSON Schema of a Foxglove message type written here.
fn schema(name: &str) -> Result<Vec<u8>, PublishError> {
    let base64 = |description: &str| serde_json::json!({ "type": "string", "contentEncoding": "base64", "description": description });
    let message_id = serde_json::json!({
        "type": "string",
        "description": "Unique identifier of the message; here the source file, relative to the dataset root"
    });
    match name {
        COMPRESSED_IMAGE => message_schema(
            name,
            "A compressed image",
            serde_json::json!({
                "timestamp": time_schema("Timestamp of the image"),
                "frame_id": frame_schema(CAMERA_FRAME),
                "data": base64("Compressed image data"),
                "format": frame_schema("Image format: jpeg, png, webp or avif"),
                "message_id": message_id
            }),
            &["timestamp", "frame_id", "data", "format"],
        ),
        RAW_IMAGE => message_schema(
            name,
            "A raw image",
            serde_json::json!({
                "timestamp": time_schema("Timestamp of the image"),
                "frame_id": frame_schema(CAMERA_FRAME),
                "width": { "type": "integer", "minimum": 0, "description": "Image width in pixels" },
                "height": { "type": "integer", "minimum": 0, "description": "Image height in pixels" },
                "encoding": frame_schema("Pixel encoding, e.g. 16UC1 (little-endian u16) or 32FC1 (little-endian f32)"),
                "step": { "type": "integer", "minimum": 0, "description": "Bytes per row" },
                "data": base64("Raw pixel data, rows top first"),
                "message_id": message_id
            }),
            &["timestamp", "frame_id", "width", "height", "encoding", "step", "data"],
        ),
        CAMERA_CALIBRATION => message_schema(
            name,
            "Camera calibration parameters",
            serde_json::json!({
                "timestamp": time_schema("Timestamp of the calibration"),
                "frame_id": frame_schema(CAMERA_FRAME),
                "width": { "type": "integer", "minimum": 0, "description": "Image width" },
                "height": { "type": "integer", "minimum": 0, "description": "Image height" },
                "distortion_model": frame_schema("Distortion model: plumb_bob, rational_polynomial or kannala_brandt"),
                "D": { "type": "array", "items": { "type": "number" }, "description": "Distortion parameters" },
                "K": matrix_schema(9, "Intrinsic matrix of the raw image, 3x3 row-major"),
                "R": matrix_schema(9, "Rectification matrix, 3x3 row-major"),
                "P": matrix_schema(12, "Projection matrix of the rectified image, 3x4 row-major")
            }),
            &[],
        ),
        FRAME_TRANSFORMS => {
            let transform = serde_json::json!({
                "title": "foxglove.FrameTransform",
                "description": "The pose of a child frame in a parent frame",
                "type": "object",
                "properties": {
                    "timestamp": time_schema("Timestamp of the transform"),
                    "parent_frame_id": frame_schema("Parent frame"),
                    "child_frame_id": frame_schema("Child frame"),
                    "translation": xyz_schema("foxglove.Vector3", "Child frame origin in the parent frame", false),
                    "rotation": xyz_schema("foxglove.Quaternion", "Child frame orientation in the parent frame", true)
                },
                "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
            });
            message_schema(
                name,
                "An array of FrameTransform messages",
                serde_json::json!({
                    "transforms": { "type": "array", "items": transform, "description": "Array of transforms" }
                }),
                &["transforms"],
            )
        }
        POSE_IN_FRAME => message_schema(
            name,
            "A timestamped pose in a frame",
            serde_json::json!({
                "timestamp": time_schema("Timestamp of the pose"),
                "frame_id": frame_schema("Frame of the pose"),
                "pose": pose_schema("Pose in 3D space")
            }),
            &["timestamp", "frame_id", "pose"],
        ),
        POSES_IN_FRAME => message_schema(
            name,
            "Timestamped poses in a frame",
            serde_json::json!({
                "timestamp": time_schema("Timestamp of the poses"),
                "frame_id": frame_schema("Frame of the poses"),
                "poses": { "type": "array", "items": pose_schema("A pose in 3D space"), "description": "Poses" }
            }),
            &["timestamp", "frame_id", "poses"],
        ),
        other => Err(PublishError::Invalid { what: format!("schema {other}"), problem: "not written here".into() }),
    }
}

// ---------------------------------------------------------------------------------------------
// Messages.

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn from_ns(ns: u64) -> Time {
        Time { sec: ns / 1_000_000_000, nsec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

impl Pose {
    /// The pose of a frame (its origin and orientation) from its `parent_from_frame` transform.
    fn from_affine(parent_from_frame: DAffine3) -> Pose {
        let t = parent_from_frame.translation;
        Pose { position: Vector3 { x: t.x, y: t.y, z: t.z }, orientation: quaternion(parent_from_frame) }
    }
}

/// The rotation of a transform as a unit quaternion with `w >= 0`.
fn quaternion(m: DAffine3) -> Quaternion {
    let q = DQuat::from_mat3(&m.matrix3).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    Quaternion { x: q.x, y: q.y, z: q.z, w: q.w }
}

#[derive(Debug, Serialize)]
struct CompressedImage<'a> {
    timestamp: Time,
    frame_id: &'a str,
    data: String,
    format: &'a str,
    message_id: &'a str,
}

#[derive(Debug, Serialize)]
struct RawImage<'a> {
    timestamp: Time,
    frame_id: &'a str,
    width: u32,
    height: u32,
    encoding: &'a str,
    step: u32,
    data: String,
    message_id: &'a str,
}

#[derive(Debug, Serialize)]
#[allow(non_snake_case)]
struct CameraCalibration<'a> {
    timestamp: Time,
    frame_id: &'a str,
    width: u32,
    height: u32,
    distortion_model: &'a str,
    D: [f64; 5],
    K: [f64; 9],
    R: [f64; 9],
    P: [f64; 12],
}

impl CameraCalibration<'_> {
    /// A distortion-free pinhole camera. `camera` puts pixel centres at integer + 0.5,
    /// Foxglove (like ROS) at integers.
    fn pinhole<'a>(timestamp: Time, frame_id: &'a str, camera: &ref_raster::Camera) -> CameraCalibration<'a> {
        let (fx, fy) = (camera.fx_px, camera.fy_px);
        let (cx, cy) = (camera.cx_px - 0.5, camera.cy_px - 0.5);
        CameraCalibration {
            timestamp,
            frame_id,
            width: camera.width,
            height: camera.height,
            distortion_model: "plumb_bob",
            D: [0.0; 5],
            K: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            P: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }
}

#[derive(Debug, Serialize)]
struct FrameTransform<'a> {
    timestamp: Time,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Vector3,
    rotation: Quaternion,
}

impl FrameTransform<'_> {
    fn new<'a>(timestamp: Time, parent: &'a str, child: &'a str, parent_from_child: DAffine3) -> FrameTransform<'a> {
        let pose = Pose::from_affine(parent_from_child);
        FrameTransform {
            timestamp,
            parent_frame_id: parent,
            child_frame_id: child,
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

#[derive(Debug, Serialize)]
struct FrameTransforms<'a> {
    transforms: Vec<FrameTransform<'a>>,
}

#[derive(Debug, Serialize)]
struct PoseInFrame<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: Pose,
}

#[derive(Debug, Serialize)]
struct PosesInFrame<'a> {
    timestamp: Time,
    frame_id: &'a str,
    poses: Vec<Pose>,
}

/// `map_from_world`: the Y-up world frame seen from a Z-up frame (+90 degrees about X).
fn map_from_world() -> DAffine3 {
    DAffine3::from_rotation_x(std::f64::consts::FRAC_PI_2)
}

fn base64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn to_json(message: &impl Serialize) -> Result<Vec<u8>, PublishError> {
    serde_json::to_vec(message)
        .map_err(|e| PublishError::Invalid { what: "MCAP message".into(), problem: e.to_string() })
}

// ---------------------------------------------------------------------------------------------
// Writing.

use crate::dataset::{Dataset, TrajectoryData, View};
use ref_capture::depth::DepthFormat;

/// Nanoseconds between trajectories on the synthetic clock (1000 s).
const TRAJECTORY_NS: u64 = 1_000_000_000_000;
/// Nanoseconds between poses (10 Hz).
const POSE_NS: u64 = 100_000_000;
/// Poses prepared in parallel before they are written in order.
const BATCH_POSES: usize = 16;

/// Log time of pose `pose_index` of trajectory number `trajectory`.
fn log_time_ns(trajectory: usize, pose_index: u32) -> u64 {
    trajectory as u64 * TRAJECTORY_NS + u64::from(pose_index) * POSE_NS
}

/// The files of a trajectory folder attached to the MCAP (those the manifest lists).
const ATTACHED: [(&str, &str); 5] = [
    ("trajectory.json", "application/json"),
    ("rig.json", "application/json"),
    ("intrinsics.json", "application/json"),
    ("poses.csv", "text/csv"),
    ("ground_truth.json", "application/json"),
];

/// Channel ids of one camera.
#[derive(Clone, Copy, Debug)]
struct CameraChannels {
    calibration: u16,
    image: u16,
    depth: Option<u16>,
}

/// Channel ids of one trajectory.
#[derive(Clone, Debug)]
struct TrajectoryChannels {
    path: u16,
    pose: u16,
    cameras: Vec<CameraChannels>,
}

/// A message ready to be written.
type Prepared = (u16, u64, Vec<u8>);

type FileWriter = mcap::Writer<std::io::BufWriter<std::fs::File>>;

/// The writer with its per-channel sequence numbers.
struct Sink {
    writer: FileWriter,
    path: PathBuf,
    sequences: BTreeMap<u16, u32>,
}

impl Sink {
    fn fail(&self, e: impl std::fmt::Display) -> PublishError {
        PublishError::io(&self.path, format!("cannot write MCAP: {e}"))
    }

    fn channel(&mut self, schema_id: u16, topic: &str, metadata: &[(&str, String)]) -> Result<u16, PublishError> {
        let metadata: BTreeMap<String, String> = metadata.iter().map(|(k, v)| ((*k).to_owned(), v.clone())).collect();
        self.writer.add_channel(schema_id, topic, MESSAGE_ENCODING, &metadata).map_err(|e| self.fail(e))
    }

    fn write(&mut self, (channel_id, log_time, data): &Prepared) -> Result<(), PublishError> {
        let sequence = self.sequences.entry(*channel_id).or_insert(0);
        let header = mcap::records::MessageHeader {
            channel_id: *channel_id,
            sequence: *sequence,
            log_time: *log_time,
            publish_time: *log_time,
        };
        *sequence += 1;
        self.writer.write_to_known_channel(&header, data).map_err(|e| self.fail(e))
    }
}

/// Writes the dataset as MCAP to `out` (see the module documentation for its content).
///
/// Call [`Dataset::verify`] first: this function reads the files as they are. The output is
/// written under a temporary name beside `out` and renamed into place when complete, so on
/// error `out` is left as it was.
pub fn write_mcap(
    dataset: &Dataset,
    card_markdown: &str,
    out: &Path,
    options: &McapOptions,
) -> Result<McapReport, PublishError> {
    if !(1..=22).contains(&options.zstd_level) {
        return Err(PublishError::Invalid {
            what: "MCAP zstd level".into(),
            problem: format!("{} is outside 1..=22", options.zstd_level),
        });
    }
    if options.chunk_size == 0 {
        return Err(PublishError::Invalid { what: "MCAP chunk size".into(), problem: "must be positive".into() });
    }
    let tmp = ref_capture::manifest::temporary_sibling(out)?;
    let result = write_file(dataset, card_markdown, &tmp, options).and_then(|(messages, channels, attachments)| {
        std::fs::rename(&tmp, out).map_err(|e| PublishError::io(out, format!("cannot rename into place: {e}")))?;
        let bytes = std::fs::metadata(out).map_err(|e| PublishError::io(out, e))?.len();
        Ok(McapReport { path: out.to_owned(), bytes, messages, channels, attachments })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes the whole file; returns its message, channel and attachment counts.
fn write_file(
    dataset: &Dataset,
    card_markdown: &str,
    path: &Path,
    options: &McapOptions,
) -> Result<(u64, u32, u32), PublishError> {
    let file = std::fs::File::create(path).map_err(|e| PublishError::io(path, format!("cannot create: {e}")))?;
    let fail = |e: mcap::McapError| PublishError::io(path, format!("cannot write MCAP: {e}"));
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(options.zstd_level.unsigned_abs())
        // One thread: multithreaded zstd may split its work differently from run to run.
        .compression_threads(0)
        .chunk_size(Some(options.chunk_size))
        .library(ref_capture::manifest::tool())
        .create(std::io::BufWriter::new(file))
        .map_err(fail)?;
    let mut sink = Sink { writer, path: path.to_owned(), sequences: BTreeMap::new() };

    write_card(&mut sink, dataset, card_markdown)?;
    write_attachments(&mut sink, dataset)?;
    let mut schema_ids = BTreeMap::new();
    for name in [FRAME_TRANSFORMS, POSES_IN_FRAME, POSE_IN_FRAME, CAMERA_CALIBRATION, COMPRESSED_IMAGE, RAW_IMAGE] {
        let id = sink.writer.add_schema(name, SCHEMA_ENCODING, &schema(name)?).map_err(|e| sink.fail(e))?;
        schema_ids.insert(name, id);
    }
    let id = |name: &str| schema_ids.get(name).copied().unwrap_or(0);
    let tf = sink.channel(
        id(FRAME_TRANSFORMS),
        "/tf",
        &[("frames", "map (Z up) -> world (scene, +Y up) -> T/body -> T/C (OpenCV camera)".into())],
    )?;
    let mut channels = Vec::new();
    for t in &dataset.trajectories {
        channels.push(add_trajectory_channels(&mut sink, t, options, &id)?);
    }
    for (number, (t, ch)) in dataset.trajectories.iter().zip(&channels).enumerate() {
        write_trajectory(&mut sink, dataset, number, t, tf, ch)?;
    }

    let summary = sink.writer.finish().map_err(|e| sink.fail(e))?;
    let Sink { writer, .. } = sink;
    writer.into_inner().into_inner().map_err(|e| PublishError::io(path, format!("cannot write MCAP: {e}")))?;
    let stats = summary.stats.unwrap_or_default();
    Ok((stats.message_count, stats.channel_count, stats.attachment_count))
}

fn write_card(sink: &mut Sink, dataset: &Dataset, card_markdown: &str) -> Result<(), PublishError> {
    let metadata = BTreeMap::from([
        ("markdown".to_owned(), card_markdown.to_owned()),
        ("name".to_owned(), dataset.name.clone()),
        ("tool".to_owned(), dataset.manifest.tool.clone()),
        ("scene_hash".to_owned(), dataset.manifest.scene.hash.clone()),
    ]);
    let card = mcap::records::Metadata { name: "dataset_card".into(), metadata };
    sink.writer.write_metadata(&card).map_err(|e| sink.fail(e))
}

fn write_attachments(sink: &mut Sink, dataset: &Dataset) -> Result<(), PublishError> {
    let manifest = serde_json::to_vec_pretty(&dataset.manifest)
        .map_err(|e| PublishError::Invalid { what: "manifest".into(), problem: e.to_string() })?;
    let mut files = vec![(ref_capture::manifest::MANIFEST.to_owned(), "application/json", manifest)];
    for t in &dataset.trajectories {
        for (file, media_type) in ATTACHED {
            let rel = format!("{}/{file}", t.name);
            if dataset.manifest.files.contains_key(&rel) {
                let path = dataset.root.join(&rel);
                let bytes = std::fs::read(&path).map_err(|e| PublishError::io(&path, e))?;
                files.push((rel, media_type, bytes));
            }
        }
    }
    for (name, media_type, data) in files {
        let attachment = mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name,
            media_type: media_type.into(),
            data: std::borrow::Cow::Owned(data),
        };
        sink.writer.attach(&attachment).map_err(|e| sink.fail(e))?;
    }
    Ok(())
}

fn add_trajectory_channels(
    sink: &mut Sink,
    t: &TrajectoryData,
    options: &McapOptions,
    schema_id: &dyn Fn(&str) -> u16,
) -> Result<TrajectoryChannels, PublishError> {
    let name = &t.name;
    let traj = ("trajectory", name.clone());
    let path = sink.channel(
        schema_id(POSES_IN_FRAME),
        &format!("/{name}/path"),
        &[traj.clone(), ("pose", "drone body in world (body: +X forward, +Y up, +Z right)".into())],
    )?;
    let pose = sink.channel(
        schema_id(POSE_IN_FRAME),
        &format!("/{name}/pose"),
        &[traj.clone(), ("pose", "drone body in world (body: +X forward, +Y up, +Z right)".into())],
    )?;
    let depth = match (options.include_depth, t.record.depth_format) {
        (true, DepthFormat::Png16) => Some((
            "16UC1",
            t.record.depth_unit_m.map_or_else(String::new, |u| u.to_string()),
            "camera-frame z in metres = value * depth_unit_m; 0 = sky; 65535 = beyond range",
        )),
        (true, DepthFormat::Npy) => Some(("32FC1", "1".to_owned(), "camera-frame z in metres; 0 = sky")),
        _ => None,
    };
    let mut cameras = Vec::new();
    for k in 0..t.record.rig.cameras.len() {
        let camera = t.record.rig.camera_name(k);
        let cam = ("camera", camera.clone());
        let calibration = sink.channel(
            schema_id(CAMERA_CALIBRATION),
            &format!("/{name}/{camera}/calibration"),
            &[
                traj.clone(),
                cam.clone(),
                ("pixel_centres", "at integers (ROS, Foxglove): cx, cy = intrinsics.json cx_px, cy_px - 0.5".into()),
            ],
        )?;
        let image = sink.channel(
            schema_id(COMPRESSED_IMAGE),
            &format!("/{name}/{camera}/image"),
            &[traj.clone(), cam.clone(), ("message_id", "the PNG file, relative to the dataset root".into())],
        )?;
        let depth = match &depth {
            Some((encoding, unit, meaning)) => Some(sink.channel(
                schema_id(RAW_IMAGE),
                &format!("/{name}/{camera}/depth"),
                &[
                    traj.clone(),
                    cam.clone(),
                    ("encoding", (*encoding).to_owned()),
                    ("depth_unit_m", unit.clone()),
                    ("meaning", (*meaning).to_owned()),
                    ("message_id", "the depth file, relative to the dataset root".into()),
                ],
            )?),
            None => None,
        };
        cameras.push(CameraChannels { calibration, image, depth });
    }
    Ok(TrajectoryChannels { path, pose, cameras })
}

fn write_trajectory(
    sink: &mut Sink,
    dataset: &Dataset,
    number: usize,
    t: &TrajectoryData,
    tf: u16,
    channels: &TrajectoryChannels,
) -> Result<(), PublishError> {
    use rayon::prelude::*;
    let poses: Vec<&[View]> = t.views.chunk_by(|a, b| a.pose_index == b.pose_index).collect();
    let Some(first) = poses.first().and_then(|p| p.first()) else { return Ok(()) };
    let path_time = log_time_ns(number, first.pose_index);
    let path = PosesInFrame {
        timestamp: Time::from_ns(path_time),
        frame_id: "world",
        poses: poses.iter().filter_map(|p| p.first()).map(|v| Pose::from_affine(v.world_from_body())).collect(),
    };
    sink.write(&(channels.path, path_time, to_json(&path)?))?;
    for batch in poses.chunks(BATCH_POSES) {
        let prepared: Vec<Vec<Prepared>> = batch
            .par_iter()
            .map(|views| pose_messages(dataset, number, t, tf, channels, views))
            .collect::<Result<_, _>>()?;
        for message in prepared.iter().flatten() {
            sink.write(message)?;
        }
    }
    Ok(())
}

/// The messages of one pose, in the order they are written.
fn pose_messages(
    dataset: &Dataset,
    number: usize,
    t: &TrajectoryData,
    tf: u16,
    channels: &TrajectoryChannels,
    views: &[View],
) -> Result<Vec<Prepared>, PublishError> {
    let Some(first) = views.first() else { return Ok(Vec::new()) };
    let log_time = log_time_ns(number, first.pose_index);
    let timestamp = Time::from_ns(log_time);
    let world_from_body = first.world_from_body();
    let body = format!("{}/body", t.name);
    let frames: Vec<String> = views.iter().map(|v| format!("{}/{}", t.name, v.camera)).collect();

    let mut transforms = vec![
        FrameTransform::new(timestamp, "map", "world", map_from_world()),
        FrameTransform::new(timestamp, "world", &body, world_from_body),
    ];
    let body_from_world = world_from_body.inverse();
    for (v, frame) in views.iter().zip(&frames) {
        transforms.push(FrameTransform::new(timestamp, &body, frame, body_from_world * v.world_from_camera));
    }
    let mut out = vec![(tf, log_time, to_json(&FrameTransforms { transforms })?)];
    let pose = PoseInFrame { timestamp, frame_id: "world", pose: Pose::from_affine(world_from_body) };
    out.push((channels.pose, log_time, to_json(&pose)?));

    for (v, frame) in views.iter().zip(&frames) {
        let ch = channels.cameras.get(v.camera_index).ok_or_else(|| PublishError::Invalid {
            what: format!("{} pose {}", t.name, v.pose_index),
            problem: format!("camera {} is not in the rig", v.camera),
        })?;
        let camera = t.camera(v);
        out.push((ch.calibration, log_time, to_json(&CameraCalibration::pinhole(timestamp, frame, &camera))?));
        let path = dataset.root.join(&v.image);
        let png = std::fs::read(&path).map_err(|e| PublishError::io(&path, e))?;
        let image =
            CompressedImage { timestamp, frame_id: frame, data: base64(&png), format: "png", message_id: &v.image };
        out.push((ch.image, log_time, to_json(&image)?));
        if let (Some(channel), Some(rel)) = (ch.depth, &v.depth) {
            let depth = depth_image(&dataset.root, rel, t.record.depth_format, &camera)?;
            let message = RawImage { timestamp, frame_id: frame, message_id: rel, ..depth };
            out.push((channel, log_time, to_json(&message)?));
        }
    }
    Ok(out)
}

/// A depth file as a raw image (timestamp, frame and message id left to fill).
fn depth_image(
    root: &Path,
    rel: &str,
    format: DepthFormat,
    camera: &ref_raster::Camera,
) -> Result<RawImage<'static>, PublishError> {
    let path = root.join(rel);
    let damaged = |problem: String| PublishError::Damaged { path: path.clone(), problem };
    let (width, height, encoding, bytes_per_px, data) = match format {
        DepthFormat::Png16 => {
            let bytes = std::fs::read(&path).map_err(|e| PublishError::io(&path, e))?;
            let (w, h, values) = ref_import::png::decode_gray16(&bytes).map_err(damaged)?;
            (w, h, "16UC1", 2, values.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
        }
        DepthFormat::Npy => {
            let (w, h, metres) = ref_capture::depth::read_depth(&path, DepthFormat::Npy, 1.0)?;
            (w, h, "32FC1", 4, metres.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
        }
        DepthFormat::None => return Err(damaged("the manifest says the dataset stores no depth".into())),
    };
    if (width, height) != (camera.width, camera.height) {
        return Err(damaged(format!("{width}x{height} pixels, the camera has {}x{}", camera.width, camera.height)));
    }
    Ok(RawImage {
        timestamp: Time::from_ns(0),
        frame_id: "",
        width,
        height,
        encoding,
        step: width * bytes_per_px,
        data: base64(&data),
        message_id: "",
    })
}

// ---------------------------------------------------------------------------------------------
// Verifying.

/// An image message seen while reading.
#[derive(Debug)]
struct ImageSeen {
    channel_id: u16,
    sequence: u32,
    message_id: Option<String>,
    sha256: String,
    bytes: u64,
}

/// What one pass over every record found.
#[derive(Debug, Default)]
struct Scan {
    /// Schema id -> (name, top-level fields its JSON Schema requires).
    schemas: BTreeMap<u16, (String, Vec<String>)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    counts: BTreeMap<u16, u64>,
    images: Vec<ImageSeen>,
    /// Attachment name -> (sha256, bytes).
    attachments: Vec<(String, String, u64)>,
    manifest: Option<Vec<u8>>,
    metadata: Vec<String>,
    problems: Vec<String>,
    /// The last message read (channel, sequence), to say where a damaged record is.
    last: Option<(u16, u32)>,
}

impl Scan {
    fn problem(&mut self, problem: String) {
        self.problems.push(problem);
    }

    fn position(&self) -> String {
        match self.last {
            Some((channel, sequence)) => format!("after {} message {sequence}", self.topic(channel)),
            None => "before the first message".into(),
        }
    }

    fn topic(&self, channel_id: u16) -> String {
        self.channels.get(&channel_id).map_or_else(|| format!("channel {channel_id}"), |c| c.topic.clone())
    }
}

/// Largest record the verifier will load: the file's size, but at least 256 MiB, because a
/// chunk's uncompressed length can exceed the whole compressed file (depth compresses well).
fn record_limit(file_size: u64) -> usize {
    usize::try_from(file_size).unwrap_or(usize::MAX).max(256 << 20)
}

/// Checks an MCAP file written by [`write_mcap`] (or any MCAP with JSON messages):
///
/// - magic, header, footer and the summary (statistics, channels, chunk, attachment and
///   metadata indexes) are readable, and every chunk index points at its chunk and its
///   message indexes;
/// - every record reads, with chunk, data section, summary section and attachment CRCs
///   checked; every JSON message parses and has the fields its JSON Schema requires;
///   `CompressedImage` and `RawImage` data decode from base64 (a raw image to `step * height`
///   bytes);
/// - message counts per channel, the total and the channel, attachment and metadata counts
///   match the statistics and indexes;
/// - if a `manifest.json` is attached: every `CompressedImage` names a manifest file in its
///   `message_id` and its bytes have that file's size and sha256, every colour image of the
///   manifest is on its camera's channel, and every other attachment the manifest lists
///   matches it.
///
/// Errors name what is damaged ([`PublishError::Damaged`] with the file's path).
pub fn verify_mcap(path: &Path) -> Result<McapSummary, PublishError> {
    let damaged = |problem: String| PublishError::Damaged { path: path.to_owned(), problem };
    let mut file = std::fs::File::open(path).map_err(|e| PublishError::io(path, e))?;
    let size = file.metadata().map_err(|e| PublishError::io(path, e))?.len();
    let summary = read_summary(&mut file, size)
        .map_err(|e| match e {
            mcap::McapError::BadMagic => damaged("no MCAP magic at its start or end (truncated, or not MCAP)".into()),
            e => damaged(format!("summary section unreadable: {e}")),
        })?
        .ok_or_else(|| damaged("no summary section (file not finished?)".into()))?;
    let stats = summary.stats.clone().ok_or_else(|| damaged("no statistics record in the summary".into()))?;
    let mut problems = check_chunk_indexes(&mut file, &summary, size);

    use std::io::Seek as _;
    file.rewind().map_err(|e| PublishError::io(path, e))?;
    let mut scan = Scan::default();
    read_records(&mut std::io::BufReader::new(file), size, &mut scan).map_err(damaged)?;
    problems.append(&mut scan.problems);

    // Counts against the summary.
    let messages: u64 = scan.counts.values().sum();
    if messages != stats.message_count {
        problems.push(format!("{messages} messages, the statistics say {}", stats.message_count));
    }
    for (id, channel) in &scan.channels {
        let (seen, said) = (scan.counts.get(id).copied().unwrap_or(0), stats.channel_message_counts.get(id).copied());
        if said.unwrap_or(0) != seen {
            problems.push(format!("{}: {seen} messages, the statistics say {}", channel.topic, said.unwrap_or(0)));
        }
        if summary.channels.get(id).is_none_or(|c| c.topic != channel.topic) {
            problems.push(format!("{}: channel {id} missing from the summary or differs", channel.topic));
        }
    }
    if summary.channels.len() != scan.channels.len() || stats.channel_count as usize != scan.channels.len() {
        problems.push(format!(
            "{} channels in the data, {} in the summary, statistics say {}",
            scan.channels.len(),
            summary.channels.len(),
            stats.channel_count
        ));
    }
    let attachments = scan.attachments.len();
    if summary.attachment_indexes.len() != attachments || stats.attachment_count as usize != attachments {
        problems.push(format!(
            "{attachments} attachments, {} attachment indexes, statistics say {}",
            summary.attachment_indexes.len(),
            stats.attachment_count
        ));
    }
    for index in &summary.attachment_indexes {
        if !scan.attachments.iter().any(|(name, _, bytes)| *name == index.name && *bytes == index.data_size) {
            problems.push(format!("attachment index {} ({} bytes) names no attachment", index.name, index.data_size));
        }
    }
    let indexed_metadata: Vec<&str> = summary.metadata_indexes.iter().map(|m| m.name.as_str()).collect();
    if indexed_metadata != scan.metadata.iter().map(String::as_str).collect::<Vec<_>>()
        || stats.metadata_count as usize != scan.metadata.len()
    {
        problems.push(format!(
            "metadata records {:?}, indexes {indexed_metadata:?}, statistics say {}",
            scan.metadata, stats.metadata_count
        ));
    }

    let images_checked = match scan.manifest.take() {
        Some(bytes) => check_against_manifest(&scan, &bytes, &mut problems),
        None => 0,
    };
    if !problems.is_empty() {
        let n = problems.len();
        let mut text = problems.into_iter().take(20).collect::<Vec<_>>().join("; ");
        if n > 20 {
            text.push_str(&format!("; and {} more problems", n - 20));
        }
        return Err(damaged(text));
    }
    let topics =
        scan.channels.iter().map(|(id, c)| (c.topic.clone(), scan.counts.get(id).copied().unwrap_or(0))).collect();
    Ok(McapSummary {
        messages,
        channels: scan.channels.len() as u32,
        attachments: attachments as u32,
        topics,
        images_checked,
    })
}

/// The summary section, read by seeking from the footer.
fn read_summary(file: &mut std::fs::File, size: u64) -> Result<Option<mcap::Summary>, mcap::McapError> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read as _, Seek as _};
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(size).with_record_length_limit(record_limit(size)),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Every chunk index must point at a chunk record of its length and time range, and each of
/// its message index offsets at a message index record.
fn check_chunk_indexes(file: &mut std::fs::File, summary: &mcap::Summary, size: u64) -> Vec<String> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut problems = Vec::new();
    if let Some(stats) = &summary.stats
        && stats.chunk_count as usize != summary.chunk_indexes.len()
    {
        problems.push(format!(
            "{} chunk indexes, the statistics say {} chunks",
            summary.chunk_indexes.len(),
            stats.chunk_count
        ));
    }
    let mut read_at = |offset: u64, buf: &mut [u8]| -> bool {
        offset.checked_add(buf.len() as u64).is_some_and(|end| end <= size)
            && file.seek(SeekFrom::Start(offset)).is_ok()
            && file.read_exact(buf).is_ok()
    };
    for (n, index) in summary.chunk_indexes.iter().enumerate() {
        // Opcode, record length, message start and end time.
        let mut head = [0u8; 25];
        let le = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
        if !read_at(index.chunk_start_offset, &mut head)
            || head[0] != mcap::records::op::CHUNK
            || le(&head[1..9]).checked_add(9) != Some(index.chunk_length)
            || le(&head[9..17]) != index.message_start_time
            || le(&head[17..25]) != index.message_end_time
        {
            problems.push(format!("chunk index {n} does not point at its chunk (offset {})", index.chunk_start_offset));
            continue;
        }
        for (channel, offset) in &index.message_index_offsets {
            let mut op = [0u8; 1];
            if !read_at(*offset, &mut op) || op[0] != mcap::records::op::MESSAGE_INDEX {
                problems.push(format!("chunk index {n}: message index of channel {channel} not at offset {offset}"));
            }
        }
    }
    problems
}

/// Reads every record from start to end with every CRC checked, recording what [`Scan`]
/// holds. A record that cannot be read ends the pass with an error.
fn read_records(file: &mut impl std::io::Read, size: u64, scan: &mut Scan) -> Result<(), String> {
    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(record_limit(size)),
    );
    let mut data_end = false;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(|e| format!("{e} ({})", scan.position()))? {
            LinearReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n)).map_err(|e| format!("reading: {e}"))?;
                reader.notify_read(read);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        let record = mcap::parse_record(opcode, data).map_err(|e| match opcode {
            mcap::records::op::ATTACHMENT => format!("attachment {}: {e}", attachment_name(data)),
            _ => format!("record with opcode {opcode:#04x}: {e} ({})", scan.position()),
        })?;
        match record {
            // The summary section repeats schemas and channels; they were compared with the
            // summary reader's.
            _ if data_end => {}
            Record::DataEnd(_) => data_end = true,
            Record::Schema { header, data } => {
                let required = if header.encoding == SCHEMA_ENCODING {
                    match serde_json::from_slice::<serde_json::Value>(&data) {
                        Ok(v) => v
                            .get("required")
                            .and_then(|r| r.as_array())
                            .map(|r| r.iter().filter_map(|f| f.as_str().map(str::to_owned)).collect())
                            .unwrap_or_default(),
                        Err(e) => {
                            scan.problem(format!("schema {}: not JSON: {e}", header.name));
                            Vec::new()
                        }
                    }
                } else {
                    Vec::new()
                };
                scan.schemas.insert(header.id, (header.name, required));
            }
            Record::Channel(channel) => {
                if channel.schema_id != 0 && !scan.schemas.contains_key(&channel.schema_id) {
                    scan.problem(format!("{}: unknown schema {}", channel.topic, channel.schema_id));
                }
                scan.channels.insert(channel.id, channel);
            }
            Record::Message { header, data } => check_message(scan, &header, &data),
            Record::Attachment { header, data, crc } => {
                // A non-zero CRC was checked by the reader.
                if crc == 0 {
                    scan.problem(format!("attachment {} has no CRC", header.name));
                }
                if header.name == ref_capture::manifest::MANIFEST {
                    scan.manifest = Some(data.to_vec());
                }
                scan.attachments.push((header.name, ref_capture::hash::sha256_hex(&data), data.len() as u64));
            }
            Record::Metadata(m) => scan.metadata.push(m.name),
            _ => {}
        }
    }
    if !data_end {
        return Err("no data end record".into());
    }
    Ok(())
}

/// The name in an attachment record's body (log time, create time, then the name).
fn attachment_name(body: &[u8]) -> String {
    let len = body.get(16..20).and_then(|b| b.try_into().ok()).map_or(0, u32::from_le_bytes) as usize;
    body.get(20..20 + len).map_or_else(|| "(unreadable name)".into(), |n| String::from_utf8_lossy(n).into_owned())
}

/// Counts a message and checks that it decodes.
fn check_message(scan: &mut Scan, header: &mcap::records::MessageHeader, data: &[u8]) {
    let Some(channel) = scan.channels.get(&header.channel_id) else {
        scan.problem(format!("message {} on unknown channel {}", header.sequence, header.channel_id));
        return;
    };
    *scan.counts.entry(header.channel_id).or_insert(0) += 1;
    scan.last = Some((header.channel_id, header.sequence));
    if channel.message_encoding != MESSAGE_ENCODING {
        return;
    }
    let (schema, required) = scan.schemas.get(&channel.schema_id).cloned().unwrap_or_default();
    let at = || format!("{} message {}", scan.topic(header.channel_id), header.sequence);
    let value: serde_json::Value = match serde_json::from_slice(data) {
        Ok(v) => v,
        Err(e) => return scan.problem(format!("{}: not JSON: {e}", at())),
    };
    let missing: Vec<&String> = required.iter().filter(|f| value.get(f.as_str()).is_none()).collect();
    if !missing.is_empty() {
        return scan.problem(format!("{}: no {missing:?}", at()));
    }
    if schema != COMPRESSED_IMAGE && schema != RAW_IMAGE {
        return;
    }
    let decoded = value
        .get("data")
        .and_then(|d| d.as_str())
        .ok_or_else(|| "data is not a string".to_owned())
        .and_then(|d| base64::engine::general_purpose::STANDARD.decode(d).map_err(|e| format!("data: {e}")));
    let bytes = match decoded {
        Ok(b) => b,
        Err(e) => return scan.problem(format!("{}: {e}", at())),
    };
    let message_id = value.get("message_id").and_then(|m| m.as_str()).map(str::to_owned);
    if schema == RAW_IMAGE {
        let field = |f: &str| value.get(f).and_then(|v| v.as_u64()).unwrap_or(0);
        let (width, height, step) = (field("width"), field("height"), field("step"));
        let bytes_per_px = match value.get("encoding").and_then(|e| e.as_str()) {
            Some("16UC1" | "mono16") => 2,
            Some("32FC1") => 4,
            _ => 1,
        };
        if step < width * bytes_per_px || bytes.len() as u64 != step * height {
            scan.problem(format!("{}: {} data bytes for {width}x{height}, step {step}", at(), bytes.len()));
        }
        return;
    }
    let sha256 = ref_capture::hash::sha256_hex(&bytes);
    scan.images.push(ImageSeen {
        channel_id: header.channel_id,
        sequence: header.sequence,
        message_id,
        sha256,
        bytes: bytes.len() as u64,
    });
}

/// Images and attachments against the attached manifest; returns the images that match.
fn check_against_manifest(scan: &Scan, bytes: &[u8], problems: &mut Vec<String>) -> u64 {
    let manifest: ref_capture::manifest::Manifest = match serde_json::from_slice(bytes) {
        Ok(m) => m,
        Err(e) => {
            problems.push(format!("attached manifest.json is not a dataset manifest: {e}"));
            return 0;
        }
    };
    let (mut unnamed, mut unknown, mut altered, mut matched) = (Vec::new(), Vec::new(), Vec::new(), 0u64);
    let mut on_channel: BTreeMap<u16, std::collections::BTreeSet<&str>> = BTreeMap::new();
    for image in &scan.images {
        let Some(id) = image.message_id.as_deref() else {
            unnamed.push(format!("{} message {}", scan.topic(image.channel_id), image.sequence));
            continue;
        };
        match manifest.files.get(id) {
            None => unknown.push(id.to_owned()),
            Some(f) if f.sha256 != image.sha256 || f.bytes != image.bytes => altered.push(id.to_owned()),
            Some(_) => matched += 1,
        }
        on_channel.entry(image.channel_id).or_default().insert(id);
    }
    if !unnamed.is_empty() {
        problems.push(format!("{} images name no file (message_id): {}", unnamed.len(), crate::name_files(&unnamed)));
    }
    if !unknown.is_empty() {
        problems.push(format!("{} images not in the manifest: {}", unknown.len(), crate::name_files(&unknown)));
    }
    if !altered.is_empty() {
        problems.push(format!(
            "{} images differ from the manifest (sha256 or size): {}",
            altered.len(),
            crate::name_files(&altered)
        ));
    }
    // Every colour image of the manifest on its camera's channel.
    let mut absent = Vec::new();
    for (id, channel) in &scan.channels {
        let schema = scan.schemas.get(&channel.schema_id).map(|s| s.0.as_str());
        let (Some(t), Some(c)) = (channel.metadata.get("trajectory"), channel.metadata.get("camera")) else { continue };
        if schema != Some(COMPRESSED_IMAGE) || !manifest.trajectories.contains_key(t) {
            continue;
        }
        let folder = format!("{t}/{c}/");
        let seen = on_channel.get(id);
        absent.extend(
            manifest
                .files
                .keys()
                .filter(|f| f.strip_prefix(&folder).is_some_and(|name| !name.contains('/') && name.ends_with(".png")))
                .filter(|f| !seen.is_some_and(|s| s.contains(f.as_str())))
                .cloned(),
        );
    }
    if !absent.is_empty() {
        problems.push(format!("{} images of the manifest are missing: {}", absent.len(), crate::name_files(&absent)));
    }
    let mut bad_attachments = Vec::new();
    for (name, sha256, bytes) in &scan.attachments {
        if let Some(f) = manifest.files.get(name)
            && (f.sha256 != *sha256 || f.bytes != *bytes)
        {
            bad_attachments.push(name.clone());
        }
    }
    if !bad_attachments.is_empty() {
        problems.push(format!(
            "{} attachments differ from the manifest: {}",
            bad_attachments.len(),
            crate::name_files(&bad_attachments)
        ));
    }
    matched
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{TrajectoryData, View};
    use ref_capture::manifest::{FileRecord, Manifest, SceneRecord, TrajectoryRecord};
    use ref_rig::{CameraModel, Rig, RigCamera, Trajectory};

    const POSES: u32 = 3;

    fn depth_values(pose: u32, camera: usize) -> Vec<u16> {
        (0..12u16).map(|k| k * 1000 + pose as u16 * 10 + camera as u16).chain([0, u16::MAX]).skip(2).collect()
    }

    /// A dataset of 3 poses x 2 cameras of 4x3 pixels with 16-bit PNG or `.npy` depth, written
    /// into `dir`.
    fn tiny_with(dir: &Path, depth_format: DepthFormat) -> Dataset {
        let camera = |yaw_deg: f64| RigCamera { name: String::new(), yaw_deg, pitch_deg: 0.0, roll_deg: 0.0 };
        let rig = Rig {
            model: CameraModel { width: 4, height: 3, fov_x_deg: 90.0, near_m: 1.0, far_m: 1000.0 },
            cameras: vec![camera(0.0), camera(90.0)],
        };
        let trajectory: Trajectory = serde_json::from_value(serde_json::json!({
            "name": "t",
            "waypoints_m": [[0.0, 0.0], [10.0, 0.0]],
            "altitude": { "above_ground": { "altitude_m": 50.0 } },
            "spacing": { "count": { "count": POSES } },
            "heading": { "along_path": { "offset_deg": 0.0 } }
        }))
        .unwrap_or_else(|e| panic!("{e}"));
        let mut files = BTreeMap::new();
        let mut put = |rel: &str, bytes: &[u8]| {
            let path = dir.join(rel);
            std::fs::create_dir_all(path.parent().unwrap_or(dir)).unwrap_or_else(|e| panic!("{e}"));
            std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("{e}"));
            let record = FileRecord {
                sha256: ref_capture::hash::sha256_hex(bytes),
                bytes: bytes.len() as u64,
                sky_fraction: None,
            };
            files.insert(rel.to_owned(), record);
        };
        let mut views = Vec::new();
        for pose in 0..POSES {
            let heading_deg = 30.0 * f64::from(pose);
            let drone_position = glam::DVec3::new(5.0 * f64::from(pose), 50.0, 1.0);
            for (k, c) in rig.cameras.iter().enumerate() {
                let name = rig.camera_name(k);
                let mut view = View {
                    image_index: pose,
                    pose_index: pose,
                    camera: name.clone(),
                    camera_index: k,
                    image: format!("t/{name}/{pose:05}.png"),
                    depth: depth_format.suffix().map(|suffix| format!("t/depth/{name}/{pose:05}{suffix}")),
                    world_from_camera: DAffine3::IDENTITY,
                    drone_position,
                    heading_deg,
                };
                view.world_from_camera = view.world_from_body() * ref_rig::body_from_camera(c);
                let rgb: Vec<u8> = (0..36u32).map(|i| (i * 7 + pose * 31 + k as u32 * 101) as u8).collect();
                put(&view.image, &ref_import::png::encode_rgb8(&rgb, 4, 3).unwrap_or_else(|e| panic!("{e}")));
                let values = depth_values(pose, k);
                let depth = match depth_format {
                    DepthFormat::Png16 => {
                        ref_import::png::encode_gray16(&values, 4, 3).unwrap_or_else(|e| panic!("{e}"))
                    }
                    _ => ref_capture::depth::encode_npy(&depth_metres(&values), 4, 3),
                };
                if let Some(rel) = &view.depth {
                    put(rel, &depth);
                }
                views.push(view);
            }
        }
        put("t/trajectory.json", b"{\"name\": \"t\"}");
        put("t/rig.json", b"{}");
        put("t/intrinsics.json", b"{}");
        put("t/poses.csv", b"image_index\n");
        let record = TrajectoryRecord {
            trajectory,
            rig,
            depth_format,
            depth_unit_m: (depth_format == DepthFormat::Png16).then_some(0.01),
            image_indices: (0..POSES).collect(),
            poses_rendered: POSES,
            complete: true,
            warnings: Vec::new(),
        };
        let manifest = Manifest {
            format: ref_capture::manifest::FORMAT.into(),
            tool: ref_capture::manifest::tool(),
            scene: SceneRecord { source: "test".into(), hash: "0123abcd".into(), seed: None, triangles: 0 },
            raster: ref_raster::RasterConfig::default(),
            trajectories: BTreeMap::from([("t".to_owned(), record.clone())]),
            files,
        };
        let trajectories = vec![TrajectoryData { name: "t".into(), record, views }];
        Dataset { root: dir.to_owned(), name: "tiny".into(), manifest, trajectories }
    }

    fn tiny(dir: &Path) -> Dataset {
        tiny_with(dir, DepthFormat::Png16)
    }

    fn depth_metres(values: &[u16]) -> Vec<f32> {
        values.iter().map(|&v| f32::from(v) * 0.01).collect()
    }

    fn tempdir() -> tempfile::TempDir {
        tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
    }

    fn write(dataset: &Dataset, out: &Path, options: &McapOptions) -> McapReport {
        write_mcap(dataset, "# Tiny\n", out, options).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Every message of a file: (topic, sequence, log time, JSON).
    fn messages(path: &Path) -> Vec<(String, u32, u64, serde_json::Value)> {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
        mcap::MessageStream::new(&bytes)
            .unwrap_or_else(|e| panic!("{e}"))
            .map(|m| {
                let m = m.unwrap_or_else(|e| panic!("{e}"));
                let json = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
                (m.channel.topic.clone(), m.sequence, m.log_time, json)
            })
            .collect()
    }

    fn affine(translation: &serde_json::Value, rotation: &serde_json::Value) -> DAffine3 {
        let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let q = DQuat::from_xyzw(f(rotation, "x"), f(rotation, "y"), f(rotation, "z"), f(rotation, "w"));
        let t = glam::DVec3::new(f(translation, "x"), f(translation, "y"), f(translation, "z"));
        DAffine3::from_rotation_translation(q, t)
    }

    #[test]
    fn quaternions_are_unit_with_w_positive_and_rotate_like_their_matrix() {
        for (axis, angle) in
            [(glam::DVec3::Y, 0.3), (glam::DVec3::new(1.0, 2.0, -0.5).normalize(), 3.0), (glam::DVec3::X, -2.9)]
        {
            let m = DAffine3::from_axis_angle(axis, angle);
            let q = quaternion(m);
            let back = DQuat::from_xyzw(q.x, q.y, q.z, q.w);
            assert!((back.length() - 1.0).abs() < 1e-12 && q.w >= 0.0, "{q:?}");
            for v in [glam::DVec3::X, glam::DVec3::Y, glam::DVec3::new(0.3, -1.0, 2.0)] {
                assert!((back * v - m.transform_vector3(v)).length() < 1e-12);
            }
        }
        // The world's +Y (up) is the Z-up map's +Z.
        assert!((map_from_world().transform_vector3(glam::DVec3::Y) - glam::DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn calibration_puts_the_principal_point_at_integer_pixel_centres() {
        let camera = ref_raster::Camera::pinhole(64, 48, 40.0, DAffine3::IDENTITY);
        let c = CameraCalibration::pinhole(Time::from_ns(1_500_000_000), "t/c", &camera);
        assert_eq!(c.K, [40.0, 0.0, 31.5, 0.0, 40.0, 23.5, 0.0, 0.0, 1.0]);
        assert_eq!(c.P, [40.0, 0.0, 31.5, 0.0, 0.0, 40.0, 23.5, 0.0, 0.0, 0.0, 1.0, 0.0]);
        assert_eq!((c.timestamp.sec, c.timestamp.nsec), (1, 500_000_000));
    }

    #[test]
    fn schemas_describe_the_messages_written() {
        let dir = tempdir();
        let dataset = tiny(dir.path());
        let out = dir.path().join("t.mcap");
        write(&dataset, &out, &McapOptions::default());
        let bytes = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
        let summary =
            mcap::Summary::read(&bytes).unwrap_or_else(|e| panic!("{e}")).unwrap_or_else(|| panic!("no summary"));
        for (topic, _, _, message) in messages(&out) {
            let channel = summary.channels.values().find(|c| c.topic == topic).unwrap_or_else(|| panic!("{topic}"));
            let schema = channel.schema.as_ref().unwrap_or_else(|| panic!("{topic}: no schema"));
            assert_eq!((schema.encoding.as_str(), channel.message_encoding.as_str()), ("jsonschema", "json"));
            let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap_or_else(|e| panic!("{e}"));
            let properties = schema["properties"].as_object().unwrap_or_else(|| panic!("{topic}: no properties"));
            let fields = message.as_object().unwrap_or_else(|| panic!("{topic}: not an object"));
            for field in fields.keys() {
                assert!(properties.contains_key(field), "{topic}: {field} is not in the schema");
            }
            for field in schema["required"].as_array().into_iter().flatten() {
                assert!(fields.contains_key(field.as_str().unwrap_or_default()), "{topic}: no {field}");
            }
        }
    }

    #[test]
    fn the_file_holds_every_image_pose_and_transform_and_verifies() {
        let dir = tempdir();
        let dataset = tiny(dir.path());
        let out = dir.path().join("out/tiny.mcap");
        let report = write(&dataset, &out, &McapOptions::default());
        // Per pose: /tf, pose, and per camera calibration, image, depth; plus the path.
        let per_pose = 2 + 2 * 3;
        assert_eq!(report.messages, u64::from(POSES) * per_pose + 1);
        assert_eq!((report.channels, report.attachments), (1 + 2 + 2 * 3, 5));
        assert_eq!(report.bytes, std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0));

        let summary = verify_mcap(&out).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((summary.messages, summary.channels, summary.attachments), (report.messages, 9, 5));
        assert_eq!(summary.images_checked, 6);
        assert!(summary.topics.contains(&("/t/cam1_yaw90/depth".to_owned(), 3)), "{:?}", summary.topics);

        let all = messages(&out);
        let on = |topic: &'static str| all.iter().filter(move |m| m.0 == topic);
        for (n, (_, sequence, log_time, m)) in on("/t/cam1_yaw90/image").enumerate() {
            assert_eq!((*sequence, *log_time), (n as u32, n as u64 * 100_000_000));
            let view = &dataset.trajectories[0].views[2 * n + 1];
            assert_eq!(m["message_id"], view.image.as_str());
            assert_eq!((m["frame_id"].as_str(), m["format"].as_str()), (Some("t/cam1_yaw90"), Some("png")));
            let png = std::fs::read(dir.path().join(&view.image)).unwrap_or_else(|e| panic!("{e}"));
            let data = base64::engine::general_purpose::STANDARD.decode(m["data"].as_str().unwrap_or_default());
            assert_eq!(data.ok(), Some(png));
        }
        for (n, (_, _, _, m)) in on("/t/cam1_yaw90/depth").enumerate() {
            assert_eq!((m["width"].as_u64(), m["height"].as_u64(), m["step"].as_u64()), (Some(4), Some(3), Some(8)));
            assert_eq!(m["encoding"], "16UC1");
            let data = base64::engine::general_purpose::STANDARD.decode(m["data"].as_str().unwrap_or_default());
            let values: Vec<u16> =
                data.unwrap_or_default().chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
            assert_eq!(values, depth_values(n as u32, 1));
        }
        // Composing the published transforms gives back each camera's pose.
        for (n, (_, _, _, m)) in on("/tf").enumerate() {
            let transforms = m["transforms"].as_array().cloned().unwrap_or_default();
            let find = |child: &str| {
                let t = transforms.iter().find(|t| t["child_frame_id"] == child).unwrap_or_else(|| panic!("{child}"));
                affine(&t["translation"], &t["rotation"])
            };
            assert_eq!(transforms[1]["parent_frame_id"], "world");
            for view in dataset.trajectories[0].views.iter().filter(|v| v.pose_index == n as u32) {
                let world_from_camera = find("t/body") * find(&format!("t/{}", view.camera));
                assert!(world_from_camera.abs_diff_eq(view.world_from_camera, 1e-9), "pose {n} {}", view.camera);
            }
        }
        let path = on("/t/path").next().map(|m| m.3.clone()).unwrap_or_default();
        assert_eq!(path["poses"].as_array().map(Vec::len), Some(POSES as usize));
        let bytes = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
        let summary = mcap::Summary::read(&bytes).ok().flatten().unwrap_or_else(|| panic!("no summary"));
        let card = summary.metadata_indexes.iter().find(|m| m.name == "dataset_card").unwrap_or_else(|| panic!("card"));
        let card = mcap::read::metadata(&bytes, card).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(card.metadata.get("markdown").map(String::as_str), Some("# Tiny\n"));
        assert_eq!(card.metadata.get("scene_hash").map(String::as_str), Some("0123abcd"));
        let names: Vec<&str> = summary.attachment_indexes.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(names, ["manifest.json", "t/trajectory.json", "t/rig.json", "t/intrinsics.json", "t/poses.csv"]);
    }

    #[test]
    fn the_same_dataset_gives_the_same_bytes() {
        let dir = tempdir();
        let dataset = tiny(dir.path());
        // Small chunks, so that several chunks are written and compared.
        let options = McapOptions { chunk_size: 2048, ..McapOptions::default() };
        let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
        write(&dataset, &a, &options);
        write(&dataset, &b, &options);
        let read = |p: &Path| std::fs::read(p).unwrap_or_else(|e| panic!("{e}"));
        assert!(read(&a) == read(&b), "two writes of one dataset differ");
        let bytes = read(&a);
        let summary = mcap::Summary::read(&bytes).ok().flatten().unwrap_or_else(|| panic!("no summary"));
        assert!(summary.chunk_indexes.len() > 2, "{} chunks", summary.chunk_indexes.len());
        verify_mcap(&a).unwrap_or_else(|e| panic!("{e}"));
    }

    #[test]
    fn depth_can_be_left_out() {
        let dir = tempdir();
        let dataset = tiny(dir.path());
        let out = dir.path().join("t.mcap");
        let report = write(&dataset, &out, &McapOptions { include_depth: false, ..McapOptions::default() });
        assert_eq!((report.messages, report.channels), (u64::from(POSES) * (2 + 2 * 2) + 1, 7));
        let summary = verify_mcap(&out).unwrap_or_else(|e| panic!("{e}"));
        assert!(summary.topics.iter().all(|(t, _)| !t.ends_with("/depth")), "{:?}", summary.topics);
    }

    #[test]
    fn npy_depth_is_written_as_float_metres() {
        let dir = tempdir();
        let dataset = tiny_with(dir.path(), DepthFormat::Npy);
        let out = dir.path().join("t.mcap");
        write(&dataset, &out, &McapOptions::default());
        verify_mcap(&out).unwrap_or_else(|e| panic!("{e}"));
        let all = messages(&out);
        let depth: Vec<_> = all.iter().filter(|m| m.0 == "/t/cam0_yaw0/depth").collect();
        assert_eq!(depth.len(), POSES as usize);
        for (n, (_, _, _, m)) in depth.into_iter().enumerate() {
            assert_eq!((m["encoding"].as_str(), m["step"].as_u64()), (Some("32FC1"), Some(16)));
            let data = base64::engine::general_purpose::STANDARD.decode(m["data"].as_str().unwrap_or_default());
            let metres: Vec<f32> = data
                .unwrap_or_default()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            assert_eq!(metres, depth_metres(&depth_values(n as u32, 0)));
        }
    }

    #[test]
    fn verify_names_images_that_differ_from_the_manifest_or_are_missing() {
        let dir = tempdir();
        let mut dataset = tiny(dir.path());
        // An image altered after the manifest was written, and one left out.
        let altered = dataset.trajectories[0].views[3].image.clone();
        let other = std::fs::read(dir.path().join(&dataset.trajectories[0].views[0].image)).unwrap_or_default();
        std::fs::write(dir.path().join(&altered), other).unwrap_or_else(|e| panic!("{e}"));
        let dropped = dataset.trajectories[0].views.remove(4).image;
        let out = dir.path().join("t.mcap");
        write(&dataset, &out, &McapOptions::default());
        let e = verify_mcap(&out).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("1 images differ from the manifest") && e.contains(&altered), "{e}");
        assert!(e.contains("1 images of the manifest are missing") && e.contains(&dropped), "{e}");
    }

    #[test]
    fn verify_names_damaged_and_truncated_files() {
        let dir = tempdir();
        let dataset = tiny(dir.path());
        let out = dir.path().join("t.mcap");
        write(&dataset, &out, &McapOptions::default());
        let good = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
        let damaged = dir.path().join("damaged.mcap");
        let check = |bytes: &[u8], want: &str| {
            std::fs::write(&damaged, bytes).unwrap_or_else(|e| panic!("{e}"));
            match verify_mcap(&damaged) {
                Err(PublishError::Damaged { path, problem }) => {
                    assert_eq!(path, damaged);
                    assert!(problem.contains(want), "wanted '{want}' in: {problem}");
                }
                other => panic!("wanted a damaged file, got {other:?}"),
            }
        };
        check(&good[..good.len() - 50], "no MCAP magic");
        check(&good[..good.len() / 2], "no MCAP magic");
        // A byte of every attachment and chunk in turn (the summary tells where they are).
        let summary = mcap::Summary::read(&good).ok().flatten().unwrap_or_else(|| panic!("no summary"));
        for a in &summary.attachment_indexes {
            let mut bytes = good.clone();
            bytes[(a.offset + a.length - 10) as usize] ^= 0x20;
            check(&bytes, &format!("attachment {}", a.name));
        }
        for c in &summary.chunk_indexes {
            let mut bytes = good.clone();
            bytes[(c.chunk_start_offset + c.chunk_length - 3) as usize] ^= 0x01;
            check(&bytes, "");
        }
        // The summary section's CRC covers the statistics.
        let mut bytes = good.clone();
        let footer_crc = bytes.len() - 8 - 4;
        bytes[footer_crc] ^= 0x01;
        check(&bytes, "Summary section CRC");
    }

    #[test]
    fn a_failed_write_leaves_no_file() {
        let dir = tempdir();
        let dataset = tiny(dir.path());
        let missing = dataset.trajectories[0].views[5].image.clone();
        std::fs::remove_file(dir.path().join(&missing)).unwrap_or_else(|e| panic!("{e}"));
        let out_dir = dir.path().join("out");
        let out = out_dir.join("t.mcap");
        let e =
            write_mcap(&dataset, "", &out, &McapOptions::default()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(&missing), "{e}");
        let left: Vec<_> = std::fs::read_dir(&out_dir).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        let e = write_mcap(&dataset, "", &out, &McapOptions { zstd_level: 0, ..McapOptions::default() })
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("zstd level"), "{e}");
    }

    /// Writes and verifies `DIR.mcap` from a dataset rendered into `DIR` (`$MCAP_DATASET`,
    /// default `/tmp/mcap-ds`: `ref-dataset render --traj brown --size 32x24 --samples 1 --out
    /// /tmp/mcap-ds`, then yellow); run with `--ignored --nocapture`.
    #[test]
    #[ignore = "needs a dataset rendered into $MCAP_DATASET or /tmp/mcap-ds"]
    fn writes_a_rendered_dataset() {
        let root = PathBuf::from(std::env::var("MCAP_DATASET").unwrap_or_else(|_| "/tmp/mcap-ds".into()));
        let dataset = Dataset::open(&root).unwrap_or_else(|e| panic!("{e}"));
        let start = std::time::Instant::now();
        let out = root.with_extension("mcap");
        let report = write_mcap(&dataset, "# card\n", &out, &McapOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        println!("{report:?} in {:.2} s", start.elapsed().as_secs_f64());
        let start = std::time::Instant::now();
        let summary = verify_mcap(&report.path).unwrap_or_else(|e| panic!("{e}"));
        println!(
            "{} messages, {} images checked in {:.2} s",
            summary.messages,
            summary.images_checked,
            start.elapsed().as_secs_f64()
        );
    }
}
