//! Plans the reference ("brown") and query ("yellow") trajectories for any scene.
//!
//! From the scene's [`SurfaceMap`]: the region that has content is shrunk by a margin so the
//! rig's views stay inside it at the flight altitude; brown is a survey pattern (parallel
//! legs along the region's longer side joined by half-circle turns) sampled into
//! `reference_positions` poses; yellow follows brown offset sideways by `query_offset_m` with
//! its heading turned by `query_heading_offset_deg`, so that every query has a true
//! reference but is never the same picture, and takes `query_positions` poses, each indexed
//! by its nearest brown pose ([`Trajectory::index_from`]).

use glam::DVec2;
use ref_rig::{Altitude, CameraModel, HeadingRule, Spacing, Trajectory};
use serde::{Deserialize, Serialize};

use crate::CaptureError;
use crate::surface::SurfaceMap;

/// Planner settings. Distances in metres, angles in degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanConfig {
    /// Flight height above the ground; lowered for small scenes so the views stay inside,
    /// raised to clear the tallest structure by `clearance_m`.
    pub altitude_m: f64,
    /// Smallest height above the highest surface under the path.
    pub clearance_m: f64,
    /// Reference poses along brown.
    pub reference_positions: u32,
    /// Query poses along yellow.
    pub query_positions: u32,
    /// Sideways offset of yellow from brown (to the left of the direction of flight).
    pub query_offset_m: f64,
    /// Heading offset of yellow relative to its path.
    pub query_heading_offset_deg: f64,
    /// Fraction of brown's length left out at each end of yellow.
    pub query_trim: f64,
    /// The camera model the margins are computed for.
    pub camera: CameraModel,
    /// Names of the two trajectories.
    pub reference_name: String,
    /// Name of the query trajectory.
    pub query_name: String,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            altitude_m: 120.0,
            clearance_m: 15.0,
            reference_positions: 200,
            query_positions: 20,
            query_offset_m: 4.0,
            query_heading_offset_deg: 3.0,
            query_trim: 0.025,
            camera: CameraModel::default(),
            reference_name: "brown".into(),
            query_name: "yellow".into(),
        }
    }
}

/// The planned pair and what the planner chose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plan {
    /// The reference trajectory.
    pub reference: Trajectory,
    /// The query trajectory (`index_from` = the reference).
    pub query: Trajectory,
    /// Altitude above ground used, metres.
    pub altitude_m: f64,
    /// Margin kept between the path and the edge of the content, metres.
    pub margin_m: f64,
    /// Number of survey legs.
    pub legs: usize,
}

/// Fraction of the rig's widest half-extent (the image half-diagonal on the ground) kept as
/// margin: views yawed by any angle then show at most a sliver beyond the content.
const MARGIN_OF_HALF_DIAGONAL: f64 = 0.9;

/// Plans both trajectories over the content of `surface`.
pub fn plan(surface: &SurfaceMap, config: &PlanConfig) -> Result<Plan, CaptureError> {
    let what = "trajectory plan";
    if config.reference_positions < 5 || config.query_positions < 1 {
        return Err(CaptureError::invalid(what, "need at least 5 reference and 1 query positions"));
    }
    if config.query_positions * 5 > config.reference_positions {
        return Err(CaptureError::invalid(
            what,
            format!(
                "{} queries for {} references: queries must be at least 5 reference poses apart so their +-2 \
                 positive sets do not overlap",
                config.query_positions, config.reference_positions
            ),
        ));
    }
    if !(config.altitude_m.is_finite() && config.altitude_m > 0.0) {
        return Err(CaptureError::invalid(what, format!("altitude_m = {} must be positive", config.altitude_m)));
    }
    // The content's extent: cells that show a surface.
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for j in 0..surface.nz {
        for i in 0..surface.nx {
            if surface.top_y[j * surface.nx + i].is_finite() {
                let c = surface.cell_centre(i, j);
                lo = lo.min(DVec2::new(f64::from(c.x), f64::from(c.z)));
                hi = hi.max(DVec2::new(f64::from(c.x), f64::from(c.z)));
            }
        }
    }
    if !(lo.x < hi.x && lo.y < hi.y) {
        return Err(CaptureError::invalid(what, "the scene shows no surface from above"));
    }
    let extent = hi - lo;
    let model = &config.camera;
    let half_diag_per_m = (f64::from(model.width).hypot(f64::from(model.height)) / 2.0) / model.focal_px();
    let half_short_per_m = f64::from(model.width.min(model.height)) / 2.0 / model.focal_px();
    // Lower the altitude until the margin leaves at least half of the shorter side for paths.
    let max_altitude = 0.5 * extent.min_element() / (2.0 * MARGIN_OF_HALF_DIAGONAL * half_diag_per_m);
    let mut altitude_m = config.altitude_m.min(max_altitude);
    let margin_m = MARGIN_OF_HALF_DIAGONAL * half_diag_per_m * altitude_m;
    let (inner_lo, inner_hi) = (lo + margin_m, hi - margin_m);
    // Clear the tallest structure in the flight area.
    let mut tallest = 0.0f64;
    for j in 0..surface.nz {
        for i in 0..surface.nx {
            let c = surface.cell_centre(i, j);
            let p = DVec2::new(f64::from(c.x), f64::from(c.z));
            let g = f64::from(surface.ground_y[j * surface.nx + i]);
            if p.cmpge(inner_lo).all() && p.cmple(inner_hi).all() && c.y.is_finite() && g.is_finite() {
                tallest = tallest.max(f64::from(c.y) - g);
            }
        }
    }
    altitude_m = altitude_m.max(tallest + config.clearance_m);

    // Survey legs along the longer axis, spaced by about one footprint's short side.
    let long_x = extent.x >= extent.y;
    let (inner_long, inner_short) = if long_x {
        (inner_hi.x - inner_lo.x, inner_hi.y - inner_lo.y)
    } else {
        (inner_hi.y - inner_lo.y, inner_hi.x - inner_lo.x)
    };
    let footprint_short = 2.0 * half_short_per_m * altitude_m;
    let legs = ((inner_short / footprint_short).floor() as usize + 1).clamp(2, 6);
    let spacing = inner_short / (legs - 1) as f64;
    // Half circles where the legs are long enough, else tighter turns with a crossing.
    let radius = (spacing / 2.0).min(inner_long / 4.0);
    if inner_long < 4.0 {
        return Err(CaptureError::invalid(
            what,
            format!("the scene's content ({:.0} x {:.0} m) is too small to plan a survey", extent.x, extent.y),
        ));
    }
    // In (along, across) coordinates from the inner corner, then mapped to world (x, z).
    let mut pts: Vec<DVec2> = Vec::new();
    for leg in 0..legs {
        let across = leg as f64 * spacing;
        let forward = leg % 2 == 0;
        let start = if leg == 0 { 0.0 } else { radius };
        let end = if leg == legs - 1 { inner_long } else { inner_long - radius };
        let (a, b) = if forward { (start, end) } else { (inner_long - start, inner_long - end) };
        pts.push(DVec2::new(a, across));
        pts.push(DVec2::new(b, across));
        if leg + 1 < legs {
            // Turn: a quarter circle, a straight crossing (none when the radius is half the
            // spacing: a half circle), a quarter circle; bulging outwards past the leg's end.
            let s = if forward { 1.0 } else { -1.0 };
            let steps = 6;
            let quarter = |k: u32| std::f64::consts::FRAC_PI_2 * f64::from(k) / f64::from(steps);
            let c1 = DVec2::new(b, across + radius);
            for k in 1..=steps {
                pts.push(c1 + DVec2::new(s * radius * quarter(k).sin(), -radius * quarter(k).cos()));
            }
            let c2 = DVec2::new(b, across + spacing - radius);
            if spacing - 2.0 * radius > 1e-9 {
                pts.push(c2 + DVec2::new(s * radius, 0.0));
            }
            for k in 1..steps {
                pts.push(c2 + DVec2::new(s * radius * quarter(k).cos(), radius * quarter(k).sin()));
            }
        }
    }
    let to_world = |p: DVec2| -> [f64; 2] {
        let w = if long_x {
            DVec2::new(inner_lo.x + p.x, inner_lo.y + p.y)
        } else {
            DVec2::new(inner_lo.x + p.y, inner_lo.y + p.x)
        };
        [round_mm(w.x), round_mm(w.y)]
    };
    let brown_pts: Vec<[f64; 2]> = pts.iter().map(|&p| to_world(p)).collect();
    let reference = Trajectory {
        name: config.reference_name.clone(),
        waypoints_m: brown_pts.clone(),
        altitude: Altitude::AboveGround { altitude_m: round_mm(altitude_m) },
        spacing: Spacing::Count { count: config.reference_positions },
        heading: HeadingRule::AlongPath { offset_deg: 0.0 },
        index_from: None,
    };
    reference.validate()?;

    // Yellow: brown offset to the left, trimmed at both ends.
    let offset = offset_left(&brown_pts, config.query_offset_m);
    let length: f64 = offset.windows(2).map(|w| (w[1] - w[0]).length()).sum();
    let trimmed = cut(&offset, length * config.query_trim, length * (1.0 - config.query_trim));
    let query = Trajectory {
        name: config.query_name.clone(),
        waypoints_m: trimmed.iter().map(|p| [round_mm(p.x), round_mm(p.y)]).collect(),
        altitude: Altitude::AboveGround { altitude_m: round_mm(altitude_m) },
        spacing: Spacing::Count { count: config.query_positions },
        heading: HeadingRule::AlongPath { offset_deg: config.query_heading_offset_deg },
        index_from: Some(config.reference_name.clone()),
    };
    query.validate()?;
    Ok(Plan { reference, query, altitude_m, margin_m, legs })
}

/// Millimetre rounding keeps the planned files short and exact in JSON.
fn round_mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The polyline moved `d` metres to the left of its direction (seen from above, in the
/// Y-up world with points `[x, z]`: left of direction (dx, dz) is (dz, -dx)), with mitred
/// corners.
fn offset_left(pts: &[[f64; 2]], d: f64) -> Vec<DVec2> {
    let p: Vec<DVec2> = pts.iter().map(|&q| DVec2::from(q)).collect();
    let left = |a: DVec2, b: DVec2| {
        let t = (b - a).normalize_or_zero();
        DVec2::new(t.y, -t.x)
    };
    (0..p.len())
        .map(|i| {
            let n = match (i.checked_sub(1), p.get(i + 1)) {
                (Some(h), Some(&next)) => {
                    let (n0, n1) = (left(p[h], p[i]), left(p[i], next));
                    let m = (n0 + n1).normalize_or_zero();
                    m / m.dot(n1).max(0.5)
                }
                (None, Some(&next)) => left(p[i], next),
                (Some(h), None) => left(p[h], p[i]),
                (None, None) => DVec2::ZERO,
            };
            p[i] + n * d
        })
        .collect()
}

/// The part of a polyline between arc lengths `s0 < s1`.
fn cut(p: &[DVec2], s0: f64, s1: f64) -> Vec<DVec2> {
    let mut out = Vec::new();
    let mut s = 0.0;
    for w in p.windows(2) {
        let len = (w[1] - w[0]).length();
        let (a, b) = (s, s + len);
        if b >= s0 && a <= s1 && len > 0.0 {
            let from = w[0] + (w[1] - w[0]) * ((s0 - a).max(0.0) / len);
            let to = w[0] + (w[1] - w[0]) * ((s1.min(b) - a) / len);
            if out.last().is_none_or(|l: &DVec2| (*l - from).length() > 1e-6) {
                out.push(from);
            }
            if (to - from).length() > 1e-6 {
                out.push(to);
            }
        }
        s = b;
    }
    out
}

/// A trajectory as pretty JSON with each `[x, z]` waypoint on one line, newline-terminated.
pub fn to_json(t: &Trajectory) -> Result<String, CaptureError> {
    let pretty = serde_json::to_string_pretty(t).map_err(|e| CaptureError::invalid("trajectory", e.to_string()))?;
    let lines: Vec<&str> = pretty.lines().collect();
    let mut out = String::with_capacity(pretty.len());
    let mut i = 0;
    while i < lines.len() {
        let is_num = |s: &str| s.trim().trim_end_matches(',').parse::<f64>().is_ok();
        if lines[i].trim() == "["
            && i + 3 < lines.len()
            && is_num(lines[i + 1])
            && is_num(lines[i + 2])
            && lines[i + 3].trim().trim_end_matches(',') == "]"
        {
            let indent = &lines[i][..lines[i].len() - lines[i].trim_start().len()];
            let tail = if lines[i + 3].trim().ends_with(',') { "," } else { "" };
            out.push_str(&format!("{indent}[{} {}]{tail}\n", lines[i + 1].trim(), lines[i + 2].trim()));
            i += 4;
        } else {
            out.push_str(lines[i]);
            out.push('\n');
            i += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_and_cut_keep_distances() {
        let pts = [[0.0, 0.0], [100.0, 0.0], [100.0, -100.0]];
        let o = offset_left(&pts, 4.0);
        // Flying +X, left is -Z; at the corner (turning left towards -Z) the mitre is inside.
        assert!((o[0] - DVec2::new(0.0, -4.0)).length() < 1e-9, "{o:?}");
        assert!((o[1] - DVec2::new(96.0, -4.0)).length() < 1e-9, "{o:?}");
        assert!((o[2] - DVec2::new(96.0, -100.0)).length() < 1e-9, "{o:?}");
        let p: Vec<DVec2> = pts.iter().map(|&q| DVec2::from(q)).collect();
        let c = cut(&p, 50.0, 150.0);
        assert_eq!(c, vec![DVec2::new(50.0, 0.0), DVec2::new(100.0, 0.0), DVec2::new(100.0, -50.0)]);
    }

    #[test]
    fn json_puts_each_waypoint_on_one_line_and_parses_back() {
        let t = Trajectory {
            name: "t".into(),
            waypoints_m: vec![[0.0, -1.5], [2.25, 3.0]],
            altitude: Altitude::Absolute { y_m: 100.0 },
            spacing: Spacing::Count { count: 2 },
            heading: HeadingRule::AlongPath { offset_deg: 0.0 },
            index_from: None,
        };
        let json = to_json(&t).unwrap_or_else(|e| panic!("{e}"));
        assert!(json.contains("    [0.0, -1.5],\n    [2.25, 3.0]\n"), "{json}");
        assert_eq!(serde_json::from_str::<Trajectory>(&json).ok(), Some(t));
    }
}
