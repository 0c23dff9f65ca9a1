//! JSON Schemas of the Foxglove message types, with the fields written here.

use super::*;

// ---------------------------------------------------------------------------------------------
// Schemas: JSON Schemas of the Foxglove message types, with the fields written here.

pub(super) const SCHEMA_ENCODING: &str = "jsonschema";
pub(super) const MESSAGE_ENCODING: &str = "json";

pub(super) const COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
pub(super) const RAW_IMAGE: &str = "foxglove.RawImage";
pub(super) const CAMERA_CALIBRATION: &str = "foxglove.CameraCalibration";
pub(super) const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
pub(super) const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
pub(super) const POSES_IN_FRAME: &str = "foxglove.PosesInFrame";

pub(super) fn time_schema(description: &str) -> serde_json::Value {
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

pub(super) fn xyz_schema(title: &str, description: &str, w: bool) -> serde_json::Value {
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

pub(super) fn pose_schema(description: &str) -> serde_json::Value {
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

pub(super) fn frame_schema(description: &str) -> serde_json::Value {
    serde_json::json!({ "type": "string", "description": description })
}

pub(super) fn matrix_schema(len: usize, description: &str) -> serde_json::Value {
    serde_json::json!({
        "type": "array",
        "items": { "type": "number" },
        "minItems": len,
        "maxItems": len,
        "description": description
    })
}

pub(super) fn message_schema(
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

pub(super) const CAMERA_FRAME: &str =
    "Camera frame: origin at the optical centre, +x right, +y down, +z into the image";

/// The JSON Schema of a Foxglove message type written here.
pub(super) fn schema(name: &str) -> Result<Vec<u8>, PublishError> {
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
