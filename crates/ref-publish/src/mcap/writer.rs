//! Writing a dataset as MCAP.

use super::*;

// ---------------------------------------------------------------------------------------------
// Writing.

use ref_dataset_format::dataset::{Dataset, TrajectoryData, View};
use ref_dataset_format::depth::DepthFormat;

/// Nanoseconds between trajectories on the synthetic clock (1000 s).
pub(super) const TRAJECTORY_NS: u64 = 1_000_000_000_000;
/// Nanoseconds between poses (10 Hz).
pub(super) const POSE_NS: u64 = 100_000_000;
/// Poses prepared in parallel before they are written in order.
pub(super) const BATCH_POSES: usize = 16;

/// Log time of pose `pose_index` of trajectory number `trajectory`.
pub(super) fn log_time_ns(trajectory: usize, pose_index: u32) -> u64 {
    trajectory as u64 * TRAJECTORY_NS + u64::from(pose_index) * POSE_NS
}

/// The files of a trajectory folder attached to the MCAP (those the manifest lists).
pub(super) const ATTACHED: [(&str, &str); 5] = [
    ("trajectory.json", "application/json"),
    ("rig.json", "application/json"),
    ("intrinsics.json", "application/json"),
    ("poses.csv", "text/csv"),
    ("ground_truth.json", "application/json"),
];

/// Channel ids of one camera.
#[derive(Clone, Copy, Debug)]
pub(super) struct CameraChannels {
    pub(super) calibration: u16,
    pub(super) image: u16,
    pub(super) depth: Option<u16>,
}

/// Channel ids of one trajectory.
#[derive(Clone, Debug)]
pub(super) struct TrajectoryChannels {
    pub(super) path: u16,
    pub(super) pose: u16,
    pub(super) cameras: Vec<CameraChannels>,
}

/// A message ready to be written.
pub(super) type Prepared = (u16, u64, Vec<u8>);

pub(super) type FileWriter = mcap::Writer<ref_dataset_format::AtomicFile>;

/// The writer with its per-channel sequence numbers.
pub(super) struct Sink {
    pub(super) writer: FileWriter,
    pub(super) path: PathBuf,
    pub(super) sequences: BTreeMap<u16, u32>,
}

impl Sink {
    pub(super) fn fail(&self, e: impl std::fmt::Display) -> PublishError {
        PublishError::io(&self.path, format!("cannot write MCAP: {e}"))
    }

    pub(super) fn channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        metadata: &[(&str, String)],
    ) -> Result<u16, PublishError> {
        let metadata: BTreeMap<String, String> = metadata.iter().map(|(k, v)| ((*k).to_owned(), v.clone())).collect();
        self.writer.add_channel(schema_id, topic, MESSAGE_ENCODING, &metadata).map_err(|e| self.fail(e))
    }

    pub(super) fn write(&mut self, (channel_id, log_time, data): &Prepared) -> Result<(), PublishError> {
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
    let (messages, channels, attachments) = write_file(dataset, card_markdown, out, options)?;
    let bytes = std::fs::metadata(out).map_err(|e| PublishError::io(out, e))?.len();
    Ok(McapReport { path: out.to_owned(), bytes, messages, channels, attachments })
}

/// Writes the whole file; returns its message, channel and attachment counts.
pub(super) fn write_file(
    dataset: &Dataset,
    card_markdown: &str,
    path: &Path,
    options: &McapOptions,
) -> Result<(u64, u32, u32), PublishError> {
    // Written under a temporary name, synced and renamed into place by the commit at the end;
    // an error on the way drops the file and removes the temporary.
    let file = ref_dataset_format::AtomicFile::create(path)?;
    let fail = |e: mcap::McapError| PublishError::io(path, format!("cannot write MCAP: {e}"));
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(options.zstd_level.unsigned_abs())
        // One thread: multithreaded zstd may split its work differently from run to run.
        .compression_threads(0)
        .chunk_size(Some(options.chunk_size))
        .library(ref_dataset_format::tool())
        .create(file)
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
    writer.into_inner().commit()?;
    let stats = summary.stats.unwrap_or_default();
    Ok((stats.message_count, stats.channel_count, stats.attachment_count))
}

pub(super) fn write_card(sink: &mut Sink, dataset: &Dataset, card_markdown: &str) -> Result<(), PublishError> {
    let metadata = BTreeMap::from([
        ("markdown".to_owned(), card_markdown.to_owned()),
        ("name".to_owned(), dataset.name.clone()),
        ("tool".to_owned(), dataset.manifest.tool.clone()),
        ("scene_hash".to_owned(), dataset.manifest.scene.hash.clone()),
    ]);
    let card = mcap::records::Metadata { name: "dataset_card".into(), metadata };
    sink.writer.write_metadata(&card).map_err(|e| sink.fail(e))
}

pub(super) fn write_attachments(sink: &mut Sink, dataset: &Dataset) -> Result<(), PublishError> {
    let manifest = serde_json::to_vec_pretty(&dataset.manifest)
        .map_err(|e| PublishError::Invalid { what: "manifest".into(), problem: e.to_string() })?;
    let mut files = vec![(ref_dataset_format::manifest::MANIFEST.to_owned(), "application/json", manifest)];
    for t in &dataset.trajectories {
        for (file, media_type) in ATTACHED {
            let rel = format!("{}/{file}", t.name);
            if dataset.manifest.files.contains_key(&rel) {
                let path = dataset.root.join(&rel);
                let bytes = ref_files::read_regular(&path, ref_files::MAX_DATASET_FILE_BYTES)
                    .map_err(|e| PublishError::io(&path, e))?;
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

pub(super) fn add_trajectory_channels(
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

pub(super) fn write_trajectory(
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
pub(super) fn pose_messages(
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
        let png = ref_files::read_regular(&path, ref_files::MAX_DATASET_FILE_BYTES)
            .map_err(|e| PublishError::io(&path, e))?;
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
pub(super) fn depth_image(
    root: &Path,
    rel: &str,
    format: DepthFormat,
    camera: &ref_raster::Camera,
) -> Result<RawImage<'static>, PublishError> {
    let path = root.join(rel);
    let damaged = |problem: String| PublishError::Damaged { path: path.clone(), problem };
    let (width, height, encoding, bytes_per_px, data) = match format {
        DepthFormat::Png16 => {
            let bytes = ref_files::read_regular(&path, ref_files::MAX_DATASET_FILE_BYTES)
                .map_err(|e| PublishError::io(&path, e))?;
            let (w, h, values) = ref_dataset_format::image::decode_png_gray16(&bytes).map_err(damaged)?;
            (w, h, "16UC1", 2, values.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
        }
        DepthFormat::Npy => {
            let (w, h, metres) = ref_dataset_format::depth::read_depth(&path, DepthFormat::Npy, 1.0)?;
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
