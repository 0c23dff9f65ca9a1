//! The drone views pairs are rendered from: the downward rig camera at a random place,
//! altitude, heading and small tilt over a city, rendered at the reduced training size.

use glam::{DAffine3, DMat3, DVec3};
use rand::Rng;
use rand_pcg::Pcg64;
use ref_raster::{Camera, Frame, RasterConfig, render};
use ref_rig::{CameraModel, DronePose, RigCamera, body_from_camera};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::city::City;

/// The camera and the range of drone poses of every rendered view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewConfig {
    /// Rendered width, pixels. Default 256.
    pub render_width: u32,
    /// Rendered height, pixels. Default 192.
    pub render_height: u32,
    /// Horizontal field of view, degrees: the rig's ([`CameraModel`]'s default, 77.3196).
    pub fov_x_deg: f64,
    /// Width of the training crops cut from the renders, pixels (at most `render_width`).
    /// Default 192.
    pub crop_width: u32,
    /// Height of the training crops, pixels (at most `render_height`). Default 192.
    pub crop_height: u32,
    /// Rasteriser samples per pixel (1, 2, 4, 8, 16). Default 4, as the datasets.
    pub samples: u32,
    /// Lowest altitude above the ground below the drone, metres. Default 80.
    pub altitude_min_m: f64,
    /// Highest altitude above the ground, metres. Default 160 (the evaluation flies at 120).
    pub altitude_max_m: f64,
    /// Least height above the highest structure within 10 m of the drone, metres; the drone
    /// climbs to keep it. Default 15 (the trajectory planner's).
    pub clearance_m: f64,
    /// Largest tilt of the optical axis from nadir, forward and sideways each (uniform in
    /// `[-t, t]`), degrees, 0 to 30. Default 5.
    pub max_tilt_deg: f64,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            render_width: 256,
            render_height: 192,
            fov_x_deg: CameraModel::default().fov_x_deg,
            crop_width: 192,
            crop_height: 192,
            samples: 4,
            altitude_min_m: 80.0,
            altitude_max_m: 160.0,
            clearance_m: 15.0,
            max_tilt_deg: 5.0,
        }
    }
}

/// Radius around the drone within which structures must stay `clearance_m` below it, metres.
const CLEARANCE_RADIUS_M: f64 = 10.0;

/// Smallest side of a training render and crop, pixels.
pub const MIN_SIDE_PX: u32 = 8;

impl ViewConfig {
    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        let bad = |field: &str, problem: String| Err(TrainError::config(format!("view.{field}"), problem));
        let max_side = ref_raster::MAX_IMAGE_SIDE;
        if self.render_width < MIN_SIDE_PX
            || self.render_height < MIN_SIDE_PX
            || self.render_width > max_side
            || self.render_height > max_side
        {
            return bad(
                "render_width",
                format!("{}x{} is outside {MIN_SIDE_PX}..={max_side}", self.render_width, self.render_height),
            );
        }
        if self.crop_width < MIN_SIDE_PX
            || self.crop_height < MIN_SIDE_PX
            || self.crop_width > self.render_width
            || self.crop_height > self.render_height
        {
            return bad(
                "crop_width",
                format!(
                    "crop {}x{} must be at least {MIN_SIDE_PX}x{MIN_SIDE_PX} and fit the render {}x{}",
                    self.crop_width, self.crop_height, self.render_width, self.render_height
                ),
            );
        }
        if !(self.fov_x_deg.is_finite() && self.fov_x_deg > 1.0 && self.fov_x_deg < 150.0) {
            return bad("fov_x_deg", format!("{} is outside (1, 150)", self.fov_x_deg));
        }
        if !matches!(self.samples, 1 | 2 | 4 | 8 | 16) {
            return bad("samples", format!("{} is not one of 1, 2, 4, 8, 16", self.samples));
        }
        if !(self.altitude_min_m.is_finite()
            && self.altitude_min_m >= 5.0
            && self.altitude_max_m.is_finite()
            && self.altitude_max_m >= self.altitude_min_m)
        {
            return bad(
                "altitude_min_m",
                format!("altitudes {} to {} m: need 5 <= min <= max", self.altitude_min_m, self.altitude_max_m),
            );
        }
        if !(self.clearance_m.is_finite() && self.clearance_m >= 0.0) {
            return bad("clearance_m", format!("{} must be a non-negative number", self.clearance_m));
        }
        if !(self.max_tilt_deg.is_finite() && (0.0..=30.0).contains(&self.max_tilt_deg)) {
            return bad("max_tilt_deg", format!("{} is outside [0, 30]", self.max_tilt_deg));
        }
        Ok(())
    }

    pub(crate) fn model(&self) -> CameraModel {
        CameraModel {
            width: self.render_width,
            height: self.render_height,
            fov_x_deg: self.fov_x_deg,
            near_m: 1.0,
            far_m: 5000.0,
        }
    }

    /// Ground distance from below the drone to the farthest footprint corner, per metre of
    /// altitude, with the largest tilt.
    pub(crate) fn reach_per_m(&self) -> f64 {
        let f = self.model().focal_px();
        let half_diag = (f64::from(self.render_width).hypot(f64::from(self.render_height)) / 2.0) / f;
        (half_diag.atan() + self.max_tilt_deg.to_radians()).tan()
    }

    /// Ground width a crop covers at nadir, per metre of altitude.
    pub(crate) fn crop_width_per_m(&self) -> f64 {
        f64::from(self.crop_width) / self.model().focal_px()
    }

    pub(crate) fn raster(&self) -> RasterConfig {
        RasterConfig { samples: self.samples, ..RasterConfig::default() }
    }
}

/// One drone view: where it is and how it looks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewPose {
    /// Drone position in the world, metres.
    pub position: [f64; 3],
    /// Altitude above the ground below the drone, metres (after any clearance climb).
    pub altitude_m: f64,
    /// Heading (yaw of body +X about world +Y from world +X, counter-clockwise seen from
    /// above), degrees.
    pub heading_deg: f64,
    /// Forward tilt of the optical axis, degrees.
    pub pitch_deg: f64,
    /// Sideways tilt of the optical axis (about the body's forward axis), degrees.
    pub bank_deg: f64,
}

impl ViewPose {
    /// The camera pose: `world_from_body * tilt * nadir` (see `ref-rig`'s frames).
    pub fn world_from_camera(&self) -> DAffine3 {
        let drone = self.drone();
        let tilted = body_from_camera(&RigCamera {
            name: String::new(),
            yaw_deg: 0.0,
            pitch_deg: self.pitch_deg,
            roll_deg: 0.0,
        });
        drone.world_from_body() * DAffine3::from_mat3(DMat3::from_rotation_x(self.bank_deg.to_radians())) * tilted
    }
}

impl ViewPose {
    /// The drone of this view, level (its tilt belongs to the camera, see
    /// [`ViewPose::world_from_camera`]).
    pub(crate) fn drone(&self) -> DronePose {
        DronePose {
            index: 0,
            distance_m: 0.0,
            position: DVec3::from(self.position),
            pitch_rad: 0.0,
            roll_rad: 0.0,
            heading_rad: self.heading_deg.to_radians(),
        }
    }
}

/// Places a drone at horizontal position `(x, z)`, `altitude_m` above the ground, climbing to
/// clear nearby structures.
pub(crate) fn place(
    city: &City,
    view: &ViewConfig,
    x: f64,
    z: f64,
    altitude_m: f64,
    heading_deg: f64,
    rng: &mut Pcg64,
) -> ViewPose {
    let t = view.max_tilt_deg;
    let pitch_deg = if t > 0.0 { rng.random_range(-t..=t) } else { 0.0 };
    let bank_deg = if t > 0.0 { rng.random_range(-t..=t) } else { 0.0 };
    let ground = city.surface.ground(x, z).unwrap_or(0.0);
    let mut y = ground + altitude_m;
    if let Some(top) = city.surface.top_within(x, z, CLEARANCE_RADIUS_M) {
        y = y.max(top + view.clearance_m);
    }
    ViewPose { position: [x, y, z], altitude_m: y - ground, heading_deg, pitch_deg, bank_deg }
}

/// Draws the first view of a pair: altitude uniform in the configured range, heading uniform
/// over the circle, the position uniform over the part of the city where the footprint (and
/// `extra_m` more, room for the second view) stays inside the city.
pub(crate) fn first_view(
    city: &City,
    view: &ViewConfig,
    extra_per_m: f64,
    rng: &mut Pcg64,
) -> Result<ViewPose, TrainError> {
    let altitude_m = if view.altitude_max_m > view.altitude_min_m {
        rng.random_range(view.altitude_min_m..=view.altitude_max_m)
    } else {
        view.altitude_min_m
    };
    let heading_deg: f64 = rng.random_range(0.0..360.0);
    let room = city.half_m - altitude_m * (view.reach_per_m() + extra_per_m);
    if room <= 0.0 {
        return Err(TrainError::config(
            "view.altitude_max_m",
            format!(
                "a view at {altitude_m:.1} m sees {:.1} m around the drone: more than the city's half side {:.1} m",
                altitude_m * (view.reach_per_m() + extra_per_m),
                city.half_m
            ),
        ));
    }
    let x = rng.random_range(-room..=room);
    let z = rng.random_range(-room..=room);
    Ok(place(city, view, x, z, altitude_m, heading_deg, rng))
}

/// The camera of a view at the render size.
pub(crate) fn camera(view: &ViewConfig, pose: &ViewPose) -> Camera {
    view.model().camera(pose.world_from_camera())
}

/// Renders a view: plainly (unlit, as the rasteriser draws it), or under drawn flight
/// conditions ([`crate::data::conditions`]).
pub(crate) fn render_view(
    city: &City,
    view: &ViewConfig,
    pose: &ViewPose,
    camera: &Camera,
    conditions: Option<&ref_conditions::Conditions>,
) -> Result<Frame, TrainError> {
    match conditions {
        None => Ok(render(&city.raster, camera, &view.raster())?),
        Some(c) => crate::data::conditions::render_under(city, view, pose, camera, c),
    }
}

/// The camera of a crop whose top-left pixel is `(x0, y0)` of `camera`'s image.
pub(crate) fn crop_camera(camera: &Camera, x0: u32, y0: u32, width: u32, height: u32) -> Camera {
    Camera { width, height, cx_px: camera.cx_px - f64::from(x0), cy_px: camera.cy_px - f64::from(y0), ..*camera }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_view_looks_straight_down_with_the_image_top_forward() {
        let pose = ViewPose {
            position: [0.0, 100.0, 0.0],
            altitude_m: 100.0,
            heading_deg: 0.0,
            pitch_deg: 0.0,
            bank_deg: 0.0,
        };
        let m = pose.world_from_camera().matrix3;
        assert!((m.z_axis - DVec3::NEG_Y).length() < 1e-12, "optical axis {:?}", m.z_axis);
        // Image up (-y) is the heading, world +X.
        assert!((-m.y_axis - DVec3::X).length() < 1e-12, "image up {:?}", -m.y_axis);
        // Banking tilts the axis sideways (towards body +Z or -Z), not forward.
        let banked = ViewPose { bank_deg: 10.0, ..pose }.world_from_camera().matrix3.z_axis;
        assert!(banked.x.abs() < 1e-12 && banked.z.abs() > 0.17 && banked.z.abs() < 0.18, "{banked:?}");
        let pitched = ViewPose { pitch_deg: 10.0, ..pose }.world_from_camera().matrix3.z_axis;
        assert!(pitched.z.abs() < 1e-12 && pitched.x > 0.17, "forward tilt leans towards the heading: {pitched:?}");
    }
}
