//! Trajectories: polylines over the ground with altitude, spacing and heading rules.

use glam::{DAffine3, DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::{RigError, load_validated};

/// Height of the drone.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Altitude {
    /// Metres above the ground below the drone (the caller supplies the ground height).
    AboveGround {
        /// Metres.
        altitude_m: f64,
    },
    /// World +Y, metres.
    Absolute {
        /// Metres.
        y_m: f64,
    },
}

/// Most poses a trajectory may have: a 100 km flight sampled every metre. A spacing that
/// asks for more is refused before anything is sampled or rendered.
pub const MAX_POSES: u64 = 100_000;
/// Most waypoints a trajectory may have.
pub const MAX_WAYPOINTS: usize = 100_000;
/// Largest waypoint coordinate or altitude, in metres from the scene's origin (10,000 km).
pub const MAX_COORDINATE_M: f64 = 1e7;

/// Where along the polyline the poses are.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Spacing {
    /// This many poses, evenly spaced by arc length from the first waypoint to the last
    /// (both included).
    Count {
        /// Number of poses (at least 1).
        count: u32,
    },
    /// A pose every `step_m` metres of arc length from the first waypoint.
    Metres {
        /// Metres (positive).
        step_m: f64,
    },
}

/// Which way the drone's body +X points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum HeadingRule {
    /// Along the path (the segment's direction), plus an offset.
    AlongPath {
        /// Added to the path direction, degrees counter-clockwise seen from above.
        #[serde(default)]
        offset_deg: f64,
    },
    /// A fixed heading, degrees from world +X counter-clockwise seen from above.
    Fixed {
        /// Degrees.
        heading_deg: f64,
    },
}

/// A trajectory file: `trajectories/<name>.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// Name (`brown`, `yellow`, ...): the output folder of its images.
    pub name: String,
    /// Polyline vertices `[x, z]` in world metres (at least 2, consecutive ones distinct).
    pub waypoints_m: Vec<[f64; 2]>,
    /// Height rule.
    pub altitude: Altitude,
    /// Spacing rule.
    pub spacing: Spacing,
    /// Heading rule.
    pub heading: HeadingRule,
    /// For a query trajectory: the name of its reference trajectory. The `image_index` of each
    /// pose is then the index of the nearest pose (camera centre) of the reference, so a
    /// query and its ideal reference share an index. Absent: poses are numbered 0, 1, 2, ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index_from: Option<String>,
}

/// One drone pose along a trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DronePose {
    /// Index along the trajectory, from 0: the `image_index` of its images.
    pub index: u32,
    /// Arc length from the first waypoint, metres.
    pub distance_m: f64,
    /// Drone position in the world, metres.
    pub position: DVec3,
    /// Heading: yaw of body +X about world +Y from world +X, radians, counter-clockwise seen
    /// from above.
    pub heading_rad: f64,
    /// Pitch of the body about its +Z (right) axis, radians, nose up positive; 0 as planned.
    pub pitch_rad: f64,
    /// Roll of the body about its +X (forward) axis, radians, right side down positive; 0 as
    /// planned.
    pub roll_rad: f64,
}

impl DronePose {
    /// The body pose: body +X forward (the heading), +Y up, +Z right; yaw (heading), then
    /// pitch, then roll (`world_from_body = T R_y(heading) R_z(pitch) R_x(roll)`).
    pub fn world_from_body(&self) -> DAffine3 {
        let mut r = DMat3::from_rotation_y(self.heading_rad);
        // Exactly the planned pose when level (no rounding from identity rotations).
        if self.pitch_rad != 0.0 {
            r *= DMat3::from_rotation_z(self.pitch_rad);
        }
        if self.roll_rad != 0.0 {
            r *= DMat3::from_rotation_x(self.roll_rad);
        }
        DAffine3::from_mat3_translation(r, self.position)
    }
}

impl Trajectory {
    /// Reads and validates a trajectory file.
    pub fn load(path: &Path) -> Result<Trajectory, RigError> {
        load_validated(path, Trajectory::validate)
    }

    /// Total arc length, metres.
    pub fn length_m(&self) -> f64 {
        self.waypoints_m.windows(2).map(|w| (DVec2::from(w[1]) - DVec2::from(w[0])).length()).sum()
    }

    /// The number of poses [`Trajectory::sample`] gives (infinite for a spacing that cannot be
    /// sampled).
    pub fn pose_count(&self) -> f64 {
        match self.spacing {
            Spacing::Count { count } => f64::from(count),
            Spacing::Metres { step_m } => (self.length_m() / step_m + 1e-9).floor() + 1.0,
        }
    }

    /// Checks waypoints and rules, and that the trajectory has at most [`MAX_POSES`] poses.
    pub fn validate(&self) -> Result<(), RigError> {
        let bad = |what: &str, problem: String| {
            Err(RigError::Invalid { what: format!("trajectory '{}': {what}", self.name), problem })
        };
        if let Some(problem) = crate::unsafe_name(&self.name, &["results"]) {
            return bad("name", format!("{problem} (it names the trajectory's folder)"));
        }
        if self.waypoints_m.len() < 2 {
            return bad("waypoints_m", format!("{} waypoints, need at least 2", self.waypoints_m.len()));
        }
        if self.waypoints_m.len() > MAX_WAYPOINTS {
            return bad("waypoints_m", format!("{} waypoints, more than {MAX_WAYPOINTS}", self.waypoints_m.len()));
        }
        for (i, w) in self.waypoints_m.iter().enumerate() {
            if !(w[0].is_finite() && w[1].is_finite()) {
                return bad("waypoints_m", format!("waypoint {i} is not finite"));
            }
            if w[0].abs() > MAX_COORDINATE_M || w[1].abs() > MAX_COORDINATE_M {
                return bad("waypoints_m", format!("waypoint {i} is more than {MAX_COORDINATE_M} m from the origin"));
            }
            if i > 0 && DVec2::from(*w) == DVec2::from(self.waypoints_m[i - 1]) {
                return bad("waypoints_m", format!("waypoints {} and {i} coincide", i - 1));
            }
        }
        match self.altitude {
            Altitude::AboveGround { altitude_m: v } | Altitude::Absolute { y_m: v } if !v.is_finite() => {
                return bad("altitude", format!("{v} is not finite"));
            }
            Altitude::AboveGround { altitude_m } if altitude_m <= 0.0 => {
                return bad("altitude", format!("altitude_m = {altitude_m} must be positive"));
            }
            Altitude::AboveGround { altitude_m: v } | Altitude::Absolute { y_m: v } if v.abs() > MAX_COORDINATE_M => {
                return bad("altitude", format!("{v} m is more than {MAX_COORDINATE_M} m"));
            }
            _ => {}
        }
        match self.spacing {
            Spacing::Count { count: 0 } => return bad("spacing", "count must be at least 1".into()),
            Spacing::Metres { step_m } if !(step_m.is_finite() && step_m > 0.0) => {
                return bad("spacing", format!("step_m = {step_m} must be positive"));
            }
            _ => {}
        }
        let poses = self.pose_count();
        if poses > MAX_POSES as f64 {
            return bad(
                "spacing",
                format!("gives {poses:.3e} poses over {:.1} m, more than {MAX_POSES}", self.length_m()),
            );
        }
        let h = match self.heading {
            HeadingRule::AlongPath { offset_deg } => offset_deg,
            HeadingRule::Fixed { heading_deg } => heading_deg,
        };
        if !h.is_finite() {
            return bad("heading", format!("{h} is not finite"));
        }
        if let Some(r) = &self.index_from
            && (r.is_empty() || r == &self.name)
        {
            return bad("index_from", format!("'{r}' must name another trajectory"));
        }
        Ok(())
    }

    /// The poses along the trajectory. `ground_y(x, z)` gives the ground height below a point
    /// (used by [`Altitude::AboveGround`]). Call [`Trajectory::validate`] first; an invalid
    /// trajectory yields no poses.
    pub fn sample(&self, ground_y: &dyn Fn(f64, f64) -> f64) -> Vec<DronePose> {
        if self.validate().is_err() {
            return Vec::new();
        }
        let length = self.length_m();
        let distances: Vec<f64> = match self.spacing {
            Spacing::Count { count: 1 } => vec![0.0],
            Spacing::Count { count } => (0..count).map(|i| length * f64::from(i) / f64::from(count - 1)).collect(),
            Spacing::Metres { step_m } => (0..self.pose_count() as u64).map(|i| i as f64 * step_m).collect(),
        };
        let pts: Vec<DVec2> = self.waypoints_m.iter().map(|&w| DVec2::from(w)).collect();
        let mut segment = 0usize;
        let mut start = 0.0f64;
        distances
            .iter()
            .enumerate()
            .map(|(index, &d)| {
                // Advance to the segment holding arc length d (the last one holds the end).
                while segment + 2 < pts.len() && start + (pts[segment + 1] - pts[segment]).length() < d {
                    start += (pts[segment + 1] - pts[segment]).length();
                    segment += 1;
                }
                let (a, b) = (pts[segment], pts[segment + 1]);
                let seg = b - a;
                let t = ((d - start) / seg.length()).clamp(0.0, 1.0);
                let p = a + seg * t;
                let y = match self.altitude {
                    Altitude::AboveGround { altitude_m } => ground_y(p.x, p.y) + altitude_m,
                    Altitude::Absolute { y_m } => y_m,
                };
                // Direction (dx, dz) has heading atan2(-dz, dx) (counter-clockwise from above).
                let heading_rad = match self.heading {
                    HeadingRule::AlongPath { offset_deg } => (-seg.y).atan2(seg.x) + offset_deg.to_radians(),
                    HeadingRule::Fixed { heading_deg } => heading_deg.to_radians(),
                };
                DronePose {
                    index: index as u32,
                    distance_m: d,
                    position: DVec3::new(p.x, y, p.y),
                    heading_rad,
                    pitch_rad: 0.0,
                    roll_rad: 0.0,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn l_path(spacing: Spacing) -> Trajectory {
        Trajectory {
            name: "brown".into(),
            waypoints_m: vec![[0.0, 0.0], [100.0, 0.0], [100.0, -50.0]],
            altitude: Altitude::AboveGround { altitude_m: 120.0 },
            spacing,
            heading: HeadingRule::AlongPath { offset_deg: 0.0 },
            index_from: None,
        }
    }

    #[test]
    fn count_spacing_hits_both_ends_and_follows_the_corner() {
        let poses = l_path(Spacing::Count { count: 7 }).sample(&|_, _| 5.0);
        assert_eq!(poses.len(), 7);
        assert_eq!(poses[0].position, DVec3::new(0.0, 125.0, 0.0));
        assert!((poses[6].position - DVec3::new(100.0, 125.0, -50.0)).length() < 1e-9);
        // 150 m in 6 steps of 25 m: pose 4 is 100 m along, the corner; pose 5 is 25 m up the
        // second leg, flying towards -Z (heading 90 degrees).
        assert!((poses[4].position - DVec3::new(100.0, 125.0, 0.0)).length() < 1e-9);
        assert!((poses[5].position - DVec3::new(100.0, 125.0, -25.0)).length() < 1e-9);
        assert!(poses[1].heading_rad.abs() < 1e-12);
        assert!((poses[5].heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Body +X of pose 5 is world -Z.
        let fwd = poses[5].world_from_body().matrix3.x_axis;
        assert!((fwd - DVec3::NEG_Z).length() < 1e-12, "{fwd:?}");
        assert!(poses.iter().enumerate().all(|(i, p)| p.index as usize == i));
    }

    #[test]
    fn metre_spacing_and_fixed_heading() {
        let mut t = l_path(Spacing::Metres { step_m: 40.0 });
        t.heading = HeadingRule::Fixed { heading_deg: 180.0 };
        t.altitude = Altitude::Absolute { y_m: 300.0 };
        let poses = t.sample(&|_, _| f64::NAN);
        let d: Vec<f64> = poses.iter().map(|p| p.distance_m).collect();
        assert_eq!(d, vec![0.0, 40.0, 80.0, 120.0]);
        assert!(poses.iter().all(|p| p.position.y == 300.0 && (p.heading_rad - std::f64::consts::PI).abs() < 1e-12));
    }

    #[test]
    fn files_round_trip_and_bad_ones_name_the_problem() {
        let t = l_path(Spacing::Count { count: 200 });
        let json = serde_json::to_string_pretty(&t).unwrap_or_default();
        let back: Trajectory = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
        assert_eq!(back, t);
        assert!(json.contains("\"above_ground\"") && json.contains("\"altitude_m\": 120.0"), "{json}");
        let mut bad = t.clone();
        bad.waypoints_m[1] = bad.waypoints_m[0];
        let e = bad.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("coincide"), "{e}");
        let mut bad = t.clone();
        bad.spacing = Spacing::Metres { step_m: 0.0 };
        assert!(bad.validate().is_err());
        for step_m in [1e-300, 1e-6] {
            let mut bad = t.clone();
            bad.spacing = Spacing::Metres { step_m };
            let e = bad.validate().err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("poses") && e.contains("more than 100000"), "{step_m}: {e}");
            assert!(bad.sample(&|_, _| 0.0).is_empty(), "an invalid spacing samples nothing");
        }
        let mut at_cap = t.clone();
        at_cap.spacing = Spacing::Count { count: 100_000 };
        assert!(at_cap.validate().is_ok());
        at_cap.spacing = Spacing::Count { count: 100_001 };
        assert!(at_cap.validate().is_err());
        let mut far = t.clone();
        far.waypoints_m[1] = [2e7, 0.0];
        let e = far.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("from the origin"), "{e}");
        let unknown = json.replacen("\"name\"", "\"nmae\"", 1);
        assert!(serde_json::from_str::<Trajectory>(&unknown).is_err());
    }
}
