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

mod messages;
mod schemas;
mod verify;
mod writer;

pub use verify::verify_mcap;
pub use writer::write_mcap;

#[allow(unused_imports)]
use {messages::*, schemas::*, verify::*, writer::*};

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

#[cfg(test)]
mod tests {
    use super::*;
    use ref_dataset_format::dataset::Dataset;
    use ref_dataset_format::dataset::{TrajectoryData, View};
    use ref_dataset_format::depth::DepthFormat;
    use ref_dataset_format::manifest::{FileRecord, Manifest, SceneRecord, TrajectoryRecord};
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
                sha256: ref_dataset_format::hash::sha256_hex(bytes),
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
                    distance_m: 5.0 * f64::from(pose),
                };
                view.world_from_camera = view.world_from_body() * ref_rig::body_from_camera(c);
                let rgb: Vec<u8> = (0..36u32).map(|i| (i * 7 + pose * 31 + k as u32 * 101) as u8).collect();
                put(
                    &view.image,
                    &ref_dataset_format::image::encode_png_rgb8(&rgb, 4, 3).unwrap_or_else(|e| panic!("{e}")),
                );
                let values = depth_values(pose, k);
                let depth = match depth_format {
                    DepthFormat::Png16 => {
                        ref_dataset_format::image::encode_png_gray16(&values, 4, 3).unwrap_or_else(|e| panic!("{e}"))
                    }
                    _ => ref_dataset_format::depth::encode_npy(&depth_metres(&values), 4, 3),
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
            conditions: Default::default(),
        };
        let manifest = Manifest {
            format: ref_dataset_format::manifest::FORMAT.into(),
            tool: ref_dataset_format::tool(),
            scene: SceneRecord {
                source: "test".into(),
                hash: "0123abcd".into(),
                seed: None,
                triangles: 0,
                frame: None,
                tiles: Vec::new(),
            },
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
