//! Changes to the flown path: altitude, a sideways offset, attitude jitter, and the drone's
//! speed (for motion blur).

use serde::{Deserialize, Serialize};

use crate::{ConditionsError, range};

/// How a flight departs from its planned trajectory. The default flies it as planned.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Viewpoint {
    /// Height above the ground times this, 0.5 to 2 (a scale change against a flight at 1).
    pub altitude_ratio: f64,
    /// Sideways shift of every pose, metres, positive to the right of the heading, -200 to
    /// 200.
    pub lateral_offset_m: f64,
    /// Standard deviation of a random pitch per pose (nose up positive), degrees, 0 to 15
    /// (drawn from a normal law, clipped at 3 standard deviations).
    pub pitch_jitter_deg: f64,
    /// Standard deviation of a random roll per pose (right side down positive), degrees, 0
    /// to 15.
    pub roll_jitter_deg: f64,
    /// Standard deviation of a random yaw per pose, degrees, 0 to 15.
    pub yaw_jitter_deg: f64,
    /// Ground speed along the path, metres per second, 0 to 40: with the camera's exposure
    /// time it gives the motion blur.
    pub speed_m_s: f64,
    /// The flight crosses the planned path at this angle, degrees, -180 to 180: at every pose
    /// the drone's heading (and so its cameras and its direction of motion) is turned by it,
    /// counter-clockwise seen from above, so a nadir query at 45 degrees is a real drone
    /// crossing the reference path at 45 degrees rather than a reference camera yawed by 45.
    pub heading_offset_deg: f64,
}

impl Default for Viewpoint {
    fn default() -> Self {
        Self {
            altitude_ratio: 1.0,
            lateral_offset_m: 0.0,
            pitch_jitter_deg: 0.0,
            roll_jitter_deg: 0.0,
            yaw_jitter_deg: 0.0,
            speed_m_s: 10.0,
            heading_offset_deg: 0.0,
        }
    }
}

impl Viewpoint {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ConditionsError> {
        let f = |n: &str| format!("{prefix}.{n}");
        range(&f("altitude_ratio"), self.altitude_ratio, 0.5, 2.0)?;
        range(&f("lateral_offset_m"), self.lateral_offset_m, -200.0, 200.0)?;
        range(&f("pitch_jitter_deg"), self.pitch_jitter_deg, 0.0, 15.0)?;
        range(&f("roll_jitter_deg"), self.roll_jitter_deg, 0.0, 15.0)?;
        range(&f("yaw_jitter_deg"), self.yaw_jitter_deg, 0.0, 15.0)?;
        range(&f("speed_m_s"), self.speed_m_s, 0.0, 40.0)?;
        range(&f("heading_offset_deg"), self.heading_offset_deg, -180.0, 180.0)?;
        Ok(())
    }

    /// Whether the path and attitude are flown as planned.
    pub fn is_planned(&self) -> bool {
        self.altitude_ratio == 1.0
            && self.lateral_offset_m == 0.0
            && self.pitch_jitter_deg == 0.0
            && self.roll_jitter_deg == 0.0
            && self.yaw_jitter_deg == 0.0
            && self.heading_offset_deg == 0.0
    }
}
