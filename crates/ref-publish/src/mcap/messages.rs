//! The Foxglove messages written, as serde structs.

use super::*;

// ---------------------------------------------------------------------------------------------
// Messages.

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(super) struct Time {
    pub(super) sec: u64,
    pub(super) nsec: u32,
}

impl Time {
    pub(super) fn from_ns(ns: u64) -> Time {
        Time { sec: ns / 1_000_000_000, nsec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(super) struct Vector3 {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(super) struct Quaternion {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
    pub(super) w: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub(super) struct Pose {
    pub(super) position: Vector3,
    pub(super) orientation: Quaternion,
}

impl Pose {
    /// The pose of a frame (its origin and orientation) from its `parent_from_frame` transform.
    pub(super) fn from_affine(parent_from_frame: DAffine3) -> Pose {
        let t = parent_from_frame.translation;
        Pose { position: Vector3 { x: t.x, y: t.y, z: t.z }, orientation: quaternion(parent_from_frame) }
    }
}

/// The rotation of a transform as a unit quaternion with `w >= 0`.
pub(super) fn quaternion(m: DAffine3) -> Quaternion {
    let q = DQuat::from_mat3(&m.matrix3).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    Quaternion { x: q.x, y: q.y, z: q.z, w: q.w }
}

#[derive(Debug, Serialize)]
pub(super) struct CompressedImage<'a> {
    pub(super) timestamp: Time,
    pub(super) frame_id: &'a str,
    pub(super) data: String,
    pub(super) format: &'a str,
    pub(super) message_id: &'a str,
}

#[derive(Debug, Serialize)]
pub(super) struct RawImage<'a> {
    pub(super) timestamp: Time,
    pub(super) frame_id: &'a str,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) encoding: &'a str,
    pub(super) step: u32,
    pub(super) data: String,
    pub(super) message_id: &'a str,
}

#[derive(Debug, Serialize)]
#[allow(non_snake_case)]
pub(super) struct CameraCalibration<'a> {
    pub(super) timestamp: Time,
    pub(super) frame_id: &'a str,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) distortion_model: &'a str,
    pub(super) D: [f64; 5],
    pub(super) K: [f64; 9],
    pub(super) R: [f64; 9],
    pub(super) P: [f64; 12],
}

impl CameraCalibration<'_> {
    /// A distortion-free pinhole camera. `camera` puts pixel centres at integer + 0.5,
    /// Foxglove (like ROS) at integers.
    pub(super) fn pinhole<'a>(
        timestamp: Time,
        frame_id: &'a str,
        camera: &ref_raster::Camera,
    ) -> CameraCalibration<'a> {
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
pub(super) struct FrameTransform<'a> {
    pub(super) timestamp: Time,
    pub(super) parent_frame_id: &'a str,
    pub(super) child_frame_id: &'a str,
    pub(super) translation: Vector3,
    pub(super) rotation: Quaternion,
}

impl FrameTransform<'_> {
    pub(super) fn new<'a>(
        timestamp: Time,
        parent: &'a str,
        child: &'a str,
        parent_from_child: DAffine3,
    ) -> FrameTransform<'a> {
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
pub(super) struct FrameTransforms<'a> {
    pub(super) transforms: Vec<FrameTransform<'a>>,
}

#[derive(Debug, Serialize)]
pub(super) struct PoseInFrame<'a> {
    pub(super) timestamp: Time,
    pub(super) frame_id: &'a str,
    pub(super) pose: Pose,
}

#[derive(Debug, Serialize)]
pub(super) struct PosesInFrame<'a> {
    pub(super) timestamp: Time,
    pub(super) frame_id: &'a str,
    pub(super) poses: Vec<Pose>,
}

/// `map_from_world`: the Y-up world frame seen from a Z-up frame (+90 degrees about X).
pub(super) fn map_from_world() -> DAffine3 {
    DAffine3::from_rotation_x(std::f64::consts::FRAC_PI_2)
}

pub(super) fn base64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

pub(super) fn to_json(message: &impl Serialize) -> Result<Vec<u8>, PublishError> {
    serde_json::to_vec(message)
        .map_err(|e| PublishError::Invalid { what: "MCAP message".into(), problem: e.to_string() })
}
