//! The pinhole camera: intrinsics in pixels, pose in the OpenCV camera frame.

use glam::{DAffine3, DVec3, Vec3};
use serde::{Deserialize, Serialize};

use crate::error::RasterError;

/// Largest image side the rasteriser accepts, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// A pinhole camera. The camera frame is OpenCV's: x right, y down, z forward along the
/// optical axis. Pixel `(u, v)` of a point `p_in_camera = (x, y, z)` is
/// `(fx_px * x / z + cx_px, fy_px * y / z + cy_px)`, with pixel centres at integer + 0.5
/// (so the centre of the top-left pixel is `(0.5, 0.5)` and a centred principal point is
/// `(width / 2, height / 2)`). Depth is `z`, metres along the optical axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, in pixels.
    pub fx_px: f64,
    /// Focal length along y, in pixels.
    pub fy_px: f64,
    /// Principal point x, in pixels from the left image edge.
    pub cx_px: f64,
    /// Principal point y, in pixels from the top image edge.
    pub cy_px: f64,
    /// Near clipping distance along the optical axis, metres.
    pub near_m: f64,
    /// Far clipping distance along the optical axis, metres.
    pub far_m: f64,
    /// Pose: maps points from the camera frame to the world frame.
    pub world_from_camera: DAffine3,
}

impl Camera {
    /// A camera with square pixels of focal length `focal_px`, a centred principal point and
    /// clip range 0.1 m to 10 km.
    pub fn pinhole(width: u32, height: u32, focal_px: f64, world_from_camera: DAffine3) -> Camera {
        Camera {
            width,
            height,
            fx_px: focal_px,
            fy_px: focal_px,
            cx_px: f64::from(width) / 2.0,
            cy_px: f64::from(height) / 2.0,
            near_m: 0.1,
            far_m: 10_000.0,
            world_from_camera,
        }
    }

    /// A [`Camera::pinhole`] with the given horizontal field of view.
    pub fn from_fov(width: u32, height: u32, fov_x_deg: f64, world_from_camera: DAffine3) -> Camera {
        let focal_px = f64::from(width) / 2.0 / (fov_x_deg.to_radians() / 2.0).tan();
        Camera::pinhole(width, height, focal_px, world_from_camera)
    }

    /// A pose at `eye` looking at `target`, with image "up" (camera -y) as close as possible
    /// to `up`. Returns `None` when the view direction is parallel to `up` or zero.
    pub fn look_at(eye: DVec3, target: DVec3, up: DVec3) -> Option<DAffine3> {
        let z = (target - eye).try_normalize()?;
        let x = z.cross(up).try_normalize()?;
        let y = z.cross(x);
        Some(DAffine3::from_cols(x, y, z, eye))
    }

    /// A nadir (straight-down) pose at `eye` in the Y-up world: the optical axis is world -y;
    /// at `yaw_rad = 0` image x is world +x and image y (down the image) is world +z; a
    /// positive yaw turns the camera counter-clockwise seen from above (about world +y).
    pub fn nadir_pose(eye: DVec3, yaw_rad: f64) -> DAffine3 {
        let down = glam::DMat3::from_cols(DVec3::X, DVec3::Z, DVec3::NEG_Y);
        DAffine3::from_mat3_translation(glam::DMat3::from_rotation_y(yaw_rad) * down, eye)
    }

    /// The inverse pose: maps world points into the camera frame.
    pub fn camera_from_world(&self) -> DAffine3 {
        self.world_from_camera.inverse()
    }

    /// Pixel coordinates and depth of a world point, `None` behind the camera.
    pub fn project(&self, p_in_world: Vec3) -> Option<(f64, f64, f64)> {
        let p = self.camera_from_world().transform_point3(p_in_world.as_dvec3());
        (p.z > 0.0).then(|| (self.fx_px * p.x / p.z + self.cx_px, self.fy_px * p.y / p.z + self.cy_px, p.z))
    }

    /// The 3x3 intrinsic matrix K, row-major.
    pub fn k(&self) -> [[f64; 3]; 3] {
        [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
    }

    /// Checks sizes, intrinsics, clip distances and the pose.
    pub fn validate(&self) -> Result<(), RasterError> {
        let bad = |problem: String| Err(RasterError::Camera { problem });
        if self.width == 0 || self.height == 0 || self.width > MAX_IMAGE_SIDE || self.height > MAX_IMAGE_SIDE {
            return bad(format!("image size {}x{} is outside 1..={MAX_IMAGE_SIDE}", self.width, self.height));
        }
        for (name, v) in [("fx_px", self.fx_px), ("fy_px", self.fy_px)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} is not a positive number"));
            }
        }
        for (name, v) in [("cx_px", self.cx_px), ("cy_px", self.cy_px)] {
            if !v.is_finite() || v.abs() > 4.0 * f64::from(MAX_IMAGE_SIDE) {
                return bad(format!("{name} = {v} is not a usable principal point"));
            }
        }
        if !(self.near_m.is_finite() && self.near_m > 0.0 && self.far_m.is_finite() && self.far_m > self.near_m) {
            return bad(format!("clip range near {} m, far {} m: need 0 < near < far", self.near_m, self.far_m));
        }
        let m = self.world_from_camera.matrix3;
        if !(m.is_finite() && self.world_from_camera.translation.is_finite()) {
            return bad("pose is not finite".into());
        }
        let orthonormal = (m.transpose() * m - glam::DMat3::IDENTITY).to_cols_array().iter().all(|v| v.abs() < 1e-6)
            && (m.determinant() - 1.0).abs() < 1e-6;
        if !orthonormal {
            return bad("pose rotation is not a proper rotation (orthonormal, determinant +1)".into());
        }
        Ok(())
    }
}
