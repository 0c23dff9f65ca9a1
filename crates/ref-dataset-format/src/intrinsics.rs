//! `intrinsics.json`: the pinhole model and mounting of every camera of a trajectory's rig,
//! and how its depth is stored.

use ref_rig::Rig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::FormatError;
use crate::depth::DepthFormat;
use crate::poses::rows3x4;

/// The `format` of the file.
pub const FORMAT: &str = "ref-dataset.intrinsics/1";

/// One camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraIntrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels (pixel centres at integer + 0.5).
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// `K` row-major.
    pub k: [[f64; 3]; 3],
    /// Horizontal field of view, degrees.
    pub fov_x_deg: f64,
    /// Near plane, metres.
    pub near_m: f64,
    /// Far plane, metres.
    pub far_m: f64,
    /// Mounting yaw on the drone body, degrees.
    pub yaw_deg: f64,
    /// Mounting pitch, degrees.
    pub pitch_deg: f64,
    /// Mounting roll, degrees.
    pub roll_deg: f64,
    /// Camera (OpenCV frame) to drone body, row-major 3x4, metres.
    pub body_from_camera: [[f64; 4]; 3],
    /// Lens distortion (absent for a pinhole): OpenCV's radial-tangential model, so
    /// `cv2.undistortPoints(pts, K, opencv)` gives the pinhole coordinates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<Distortion>,
}

/// Lens distortion coefficients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distortion {
    /// `opencv_radtan` (OpenCV's default model, COLMAP's `OPENCV` camera).
    pub model: String,
    /// `[k1, k2, p1, p2, k3]`, OpenCV's `distCoeffs` order.
    pub opencv: [f64; 5],
}

/// How depth is stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthInfo {
    /// The encoding.
    pub format: DepthFormat,
    /// Metres per step of a 16-bit PNG.
    pub unit_m: Option<f64>,
    /// The encoding in words.
    pub meaning: String,
}

/// The file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsFile {
    /// [`FORMAT`].
    pub format: String,
    /// The conventions in words.
    pub conventions: String,
    /// Depth storage.
    pub depth: DepthInfo,
    /// Every camera by name.
    pub cameras: BTreeMap<String, CameraIntrinsics>,
}

/// The conventions every dataset states.
pub const CONVENTIONS: &str = "World: the scene frame, right-handed, +Y up, metres. Camera: OpenCV (x right, y down, \
                               z forward). Pixel centres at integer + 0.5: the top-left pixel's centre is (0.5, \
                               0.5). poses.csv holds world_from_camera, row-major 3x4. Depth is camera-frame z in \
                               metres.";

impl IntrinsicsFile {
    /// The file for a rig whose depth is stored as `format` with `unit_m`.
    pub fn for_rig(
        rig: &Rig,
        format: DepthFormat,
        unit_m: Option<f64>,
        lens: Option<&ref_conditions::RadTan>,
    ) -> IntrinsicsFile {
        let mut cameras = BTreeMap::new();
        for (k, c) in rig.cameras.iter().enumerate() {
            let body_from_camera = ref_rig::body_from_camera(c);
            let cam = rig.model.camera(body_from_camera);
            cameras.insert(
                rig.camera_name(k),
                CameraIntrinsics {
                    width: cam.width,
                    height: cam.height,
                    fx_px: cam.fx_px,
                    fy_px: cam.fy_px,
                    cx_px: cam.cx_px,
                    cy_px: cam.cy_px,
                    k: cam.k(),
                    fov_x_deg: rig.model.fov_x_deg,
                    near_m: cam.near_m,
                    far_m: cam.far_m,
                    yaw_deg: c.yaw_deg,
                    pitch_deg: c.pitch_deg,
                    roll_deg: c.roll_deg,
                    body_from_camera: rows3x4(body_from_camera),
                    distortion: lens.map(|l| Distortion { model: "opencv_radtan".into(), opencv: l.opencv() }),
                },
            );
        }
        let meaning = match format {
            DepthFormat::Png16 => "16-bit PNG: depth_m = value * unit_m; 0 = sky; 65535 = beyond range",
            DepthFormat::Npy => "float32 .npy of shape (height, width): depth in metres; 0 = sky",
            DepthFormat::None => "no depth stored",
        };
        IntrinsicsFile {
            format: FORMAT.into(),
            conventions: CONVENTIONS.into(),
            depth: DepthInfo { format, unit_m, meaning: meaning.into() },
            cameras,
        }
    }

    /// The file's bytes.
    pub fn to_json(&self) -> Result<Vec<u8>, FormatError> {
        serde_json::to_vec_pretty(self).map_err(|e| FormatError::invalid("intrinsics", e.to_string()))
    }

    /// Parses the file's bytes.
    pub fn parse(bytes: &[u8], path: &std::path::Path) -> Result<IntrinsicsFile, FormatError> {
        serde_json::from_slice(bytes).map_err(|e| FormatError::damaged(path, format!("not an intrinsics file: {e}")))
    }
}
