//! Camera rigs: cameras fixed to the drone body.

use glam::{DAffine3, DMat3, DVec3};
use ref_raster::Camera;
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::{RigError, load_validated};

/// The intrinsics every camera of a rig shares: a pinhole with square pixels and a centred
/// principal point, from the image size and the horizontal field of view.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModel {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal field of view, degrees (0, 180).
    pub fov_x_deg: f64,
    /// Near clipping distance, metres.
    pub near_m: f64,
    /// Far clipping distance, metres.
    pub far_m: f64,
}

impl Default for CameraModel {
    fn default() -> Self {
        Self { width: 640, height: 480, fov_x_deg: 77.3196, near_m: 1.0, far_m: 5000.0 }
    }
}

impl CameraModel {
    /// Focal length in pixels (`fx = fy`).
    pub fn focal_px(&self) -> f64 {
        f64::from(self.width) / 2.0 / (self.fov_x_deg.to_radians() / 2.0).tan()
    }

    /// The camera at a pose.
    pub fn camera(&self, world_from_camera: DAffine3) -> Camera {
        let mut c = Camera::pinhole(self.width, self.height, self.focal_px(), world_from_camera);
        c.near_m = self.near_m;
        c.far_m = self.far_m;
        c
    }

    fn validate(&self) -> Result<(), RigError> {
        let bad = |problem: String| Err(RigError::Invalid { what: "camera model".into(), problem });
        if self.width == 0
            || self.height == 0
            || self.width > ref_raster::MAX_IMAGE_SIDE
            || self.height > ref_raster::MAX_IMAGE_SIDE
        {
            return bad(format!(
                "image size {}x{} is outside 1..={}",
                self.width,
                self.height,
                ref_raster::MAX_IMAGE_SIDE
            ));
        }
        if !(self.fov_x_deg.is_finite() && self.fov_x_deg > 0.0 && self.fov_x_deg < 180.0) {
            return bad(format!("fov_x_deg = {} is outside (0, 180)", self.fov_x_deg));
        }
        if !(self.near_m.is_finite() && self.near_m > 0.0 && self.far_m.is_finite() && self.far_m > self.near_m) {
            return bad(format!("near_m {} and far_m {}: need 0 < near < far", self.near_m, self.far_m));
        }
        Ok(())
    }
}

/// One camera of a rig, relative to the nadir camera of the body (see the crate docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigCamera {
    /// Name, used for output folders (`cam<k>_yaw<deg>` when empty).
    #[serde(default)]
    pub name: String,
    /// Yaw about the body's vertical axis, degrees, counter-clockwise seen from above.
    pub yaw_deg: f64,
    /// Forward tilt of the optical axis from nadir, degrees.
    #[serde(default)]
    pub pitch_deg: f64,
    /// Rotation of the image about the optical axis, degrees.
    #[serde(default)]
    pub roll_deg: f64,
}

/// A rig: the shared camera model and the cameras.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// Intrinsics shared by the cameras.
    #[serde(default)]
    pub model: CameraModel,
    /// The cameras, in output order.
    pub cameras: Vec<RigCamera>,
}

/// Most cameras a rig may have.
pub const MAX_CAMERAS: usize = 64;

/// The paper's reference rig yaws, degrees.
pub const PAPER_YAWS_DEG: [f64; 8] = [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 180.0];

impl Rig {
    /// The paper's reference ("brown") rig: 8 nadir cameras yawed 0, 15, 30, 45, 60, 75, 90
    /// and 180 degrees.
    pub fn reference() -> Rig {
        let cameras = PAPER_YAWS_DEG
            .iter()
            .map(|&yaw_deg| RigCamera { name: String::new(), yaw_deg, pitch_deg: 0.0, roll_deg: 0.0 })
            .collect();
        Rig { model: CameraModel::default(), cameras }
    }

    /// The query ("yellow") rig: one nadir camera facing the direction of flight.
    pub fn query() -> Rig {
        Rig {
            model: CameraModel::default(),
            cameras: vec![RigCamera { name: String::new(), yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0 }],
        }
    }

    /// Reads and validates a rig file (JSON, or TOML when the name ends in `.toml`).
    pub fn load(path: &Path) -> Result<Rig, RigError> {
        load_validated(path, Rig::validate)
    }

    /// Checks the model and every camera's angles; names must be unique.
    pub fn validate(&self) -> Result<(), RigError> {
        self.model.validate()?;
        if self.cameras.is_empty() {
            return Err(RigError::Invalid { what: "rig".into(), problem: "has no cameras".into() });
        }
        if self.cameras.len() > MAX_CAMERAS {
            return Err(RigError::Invalid {
                what: "rig".into(),
                problem: format!("has {} cameras, more than {MAX_CAMERAS}", self.cameras.len()),
            });
        }
        let mut names = std::collections::BTreeSet::new();
        for (k, c) in self.cameras.iter().enumerate() {
            for (field, v) in [("yaw_deg", c.yaw_deg), ("pitch_deg", c.pitch_deg), ("roll_deg", c.roll_deg)] {
                if !v.is_finite() || v.abs() > 360.0 {
                    return Err(RigError::Invalid {
                        what: format!("camera {k}"),
                        problem: format!("{field} = {v} is outside [-360, 360]"),
                    });
                }
            }
            if c.pitch_deg.abs() >= 90.0 {
                return Err(RigError::Invalid {
                    what: format!("camera {k}"),
                    problem: format!("pitch_deg = {} would look at or above the horizon", c.pitch_deg),
                });
            }
            if let Some(problem) = crate::unsafe_name(&self.camera_name(k), &["depth"]) {
                return Err(RigError::Invalid {
                    what: format!("camera {k}"),
                    problem: format!("name {problem} (it names the camera's folder)"),
                });
            }
            if !names.insert(self.camera_name(k)) {
                return Err(RigError::Invalid {
                    what: format!("camera {k}"),
                    problem: format!("name '{}' is used twice", self.camera_name(k)),
                });
            }
        }
        Ok(())
    }

    /// The output name of camera `k`: its `name`, or `cam<k>_yaw<deg>`.
    pub fn camera_name(&self, k: usize) -> String {
        match self.cameras.get(k) {
            Some(c) if !c.name.is_empty() => c.name.clone(),
            Some(c) => format!("cam{k}_yaw{}", format_deg(c.yaw_deg)),
            None => format!("cam{k}"),
        }
    }

    /// The rig's cameras for a drone pose.
    pub fn cameras(&self, world_from_body: DAffine3) -> Vec<Camera> {
        self.cameras.iter().map(|c| self.model.camera(world_from_body * body_from_camera(c))).collect()
    }
}

/// Degrees as written in names: integers without a fraction, else up to 3 decimals.
fn format_deg(v: f64) -> String {
    if v.fract() == 0.0 { format!("{v:.0}") } else { format!("{v:.3}").trim_end_matches('0').to_owned() }
}

/// Pose of a rig camera in the body frame (see the crate docs for the conventions).
pub fn body_from_camera(c: &RigCamera) -> DAffine3 {
    // Nadir camera, image top towards body +X: camera z = body -Y (down), camera -y = body +X
    // (so camera y = body -X), camera x = y x z = body +Z (right).
    let z = DVec3::NEG_Y;
    let y = DVec3::NEG_X;
    let x = y.cross(z);
    let nadir = DMat3::from_cols(x, y, z);
    let yaw = DMat3::from_rotation_y(c.yaw_deg.to_radians());
    // Pitch forward: turns the optical axis from body -Y towards body +X (about body +Z).
    let pitch = DMat3::from_rotation_z(c.pitch_deg.to_radians());
    let roll = DMat3::from_rotation_z(c.roll_deg.to_radians());
    DAffine3::from_mat3(yaw * pitch * nadir * roll)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-12
    }

    #[test]
    fn nadir_camera_looks_down_with_the_image_top_forward() {
        let c = RigCamera { name: String::new(), yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0 };
        let m = body_from_camera(&c).matrix3;
        assert!(close(m.z_axis, DVec3::NEG_Y), "optical axis down");
        assert!(close(-m.y_axis, DVec3::X), "image up = forward");
        assert!(close(m.x_axis, DVec3::Z), "image right = body right (+Z)");
        assert!((m.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn yaw_turns_counter_clockwise_seen_from_above() {
        let c = RigCamera { name: String::new(), yaw_deg: 90.0, pitch_deg: 0.0, roll_deg: 0.0 };
        let m = body_from_camera(&c).matrix3;
        // Image up turns from +X (forward) to -Z (left, counter-clockwise from above).
        assert!(close(-m.y_axis, DVec3::NEG_Z), "{:?}", -m.y_axis);
        assert!(close(m.z_axis, DVec3::NEG_Y));
    }

    #[test]
    fn pitch_tilts_forward() {
        let c = RigCamera { name: String::new(), yaw_deg: 0.0, pitch_deg: 30.0, roll_deg: 0.0 };
        let z = body_from_camera(&c).matrix3.z_axis;
        assert!(z.x > 0.49 && z.y < -0.86, "{z:?}");
    }

    #[test]
    fn reference_rig_has_the_paper_yaws_and_names() {
        let rig = Rig::reference();
        rig.validate().unwrap_or_else(|e| panic!("{e}"));
        let names: Vec<String> = (0..8).map(|k| rig.camera_name(k)).collect();
        assert_eq!(names[0], "cam0_yaw0");
        assert_eq!(names[7], "cam7_yaw180");
        assert_eq!(rig.cameras(DAffine3::IDENTITY).len(), 8);
        assert!((rig.model.focal_px() - 400.0).abs() < 1e-3);
    }

    #[test]
    fn bad_rigs_are_rejected() {
        let mut rig = Rig::reference();
        rig.cameras[2].pitch_deg = 95.0;
        assert!(rig.validate().is_err());
        let mut rig = Rig::reference();
        rig.cameras[1].name = "cam0_yaw0".into();
        assert!(rig.validate().is_err());
        let mut rig = Rig::reference();
        rig.model.fov_x_deg = 180.0;
        assert!(rig.validate().is_err());
        assert!(Rig { cameras: vec![], ..Rig::reference() }.validate().is_err());
    }
}
