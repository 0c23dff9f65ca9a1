//! Plans the reference ("brown") and query ("yellow") trajectories for any scene.
//!
//! From the scene's [`SurfaceMap`]: the region that has content is shrunk by a margin so the
//! rig's views stay inside it at the flight altitude; brown is a survey pattern (parallel
//! legs along the region's longer side joined by half-circle turns) sampled into
//! `reference_positions` poses; yellow follows brown offset sideways by `query_offset_m` with
//! its heading turned by `query_heading_offset_deg`, so that every query has a true
//! reference but is never the same picture, and takes `query_positions` poses, each indexed
//! by its nearest brown pose ([`Trajectory::index_from`]).
//!
//! Where brown flies ([`Prefer`]): `cover` surveys the content's whole bounding box (the
//! behaviour for a scene whose content fills it); `content` searches survey windows (position,
//! size and direction of the legs) and keeps the one whose poses see the most texture and
//! structure, with every pose's footprint over content (no void); `straight` does the same
//! with one straight leg; `auto` (the default) keeps `cover` when it sees content everywhere
//! (the procedural city: the committed trajectories) and takes `content` otherwise. A cell's
//! content score is `t * (0.2 + 0.8 s)`: `t = min(1, texture / 0.03)`, the luminance gradient
//! of the top-down render, and `s = min(1, relief / 1.5 m)`, the standard deviation of the
//! surface height over 9 m; so texture on relief (buildings, rocks, trees) counts fully and
//! texture on flat ground (water with waves in its photo texture, roads) a fifth. A pose's
//! score is the mean over its footprint (the square the rig's
//! yawed views can reach, half side the planner's margin); a path's is the mean over its
//! poses. Of the windows whose poses all keep 95 % of their footprint over content and whose
//! path is long enough to put the reference poses 2 m apart (or the longest where none is),
//! the one with the best mean score is flown.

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
    /// Where the reference path flies.
    pub prefer: Prefer,
}

/// Where the planner puts the reference path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Prefer {
    /// `cover` when that sees content everywhere, `content` otherwise.
    #[default]
    Auto,
    /// The survey window (and leg direction) whose poses see the most texture and structure.
    Content,
    /// A survey of the content's whole bounding box.
    Cover,
    /// One straight leg over the most content.
    Straight,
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
            prefer: Prefer::Auto,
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
    /// What the planner chose (`auto` resolved).
    pub prefer: Prefer,
    /// Mean content score of the reference poses' footprints (0..1, see the module docs).
    pub content_score: f64,
    /// Smallest fraction of a reference pose's footprint over content.
    pub min_coverage: f64,
}

/// Fraction of the rig's widest half-extent (the image half-diagonal on the ground) kept as
/// margin: views yawed by any angle then show at most a sliver beyond the content.
const MARGIN_OF_HALF_DIAGONAL: f64 = 0.9;

/// Highest planned flight, metres above ground: the default camera's far plane is 5 km.
pub const MAX_PLAN_ALTITUDE_M: f64 = 5000.0;
/// Largest sideways offset of the query path, metres.
pub const MAX_QUERY_OFFSET_M: f64 = 10_000.0;

impl PlanConfig {
    /// Every number in range: positions 5..=[`ref_rig::MAX_POSES`] and 1..=, at least 5
    /// references per query (their +-2 positive sets must not overlap), an altitude in
    /// (0, [`MAX_PLAN_ALTITUDE_M`]], a clearance in [0, 5000], an offset within
    /// +-[`MAX_QUERY_OFFSET_M`], a heading offset within +-360 degrees and a trim in [0, 0.5).
    pub fn validate(&self) -> Result<(), CaptureError> {
        let bad =
            |field: &str, problem: String| Err(CaptureError::invalid("trajectory plan", format!("{field}: {problem}")));
        let max = ref_rig::MAX_POSES;
        if self.reference_positions < 5 || self.query_positions < 1 {
            return Err(CaptureError::invalid(
                "trajectory plan",
                format!(
                    "reference_positions {} and query_positions {}: need at least 5 and 1",
                    self.reference_positions, self.query_positions
                ),
            ));
        }
        if u64::from(self.reference_positions) > max {
            return bad("reference_positions", format!("{} is more than {max}", self.reference_positions));
        }
        if u64::from(self.query_positions) > max {
            return bad("query_positions", format!("{} is more than {max}", self.query_positions));
        }
        if u64::from(self.query_positions) * 5 > u64::from(self.reference_positions) {
            return Err(CaptureError::invalid(
                "trajectory plan",
                format!(
                    "{} queries for {} references: queries must be at least 5 reference poses apart so their +-2 \
                     positive sets do not overlap",
                    self.query_positions, self.reference_positions
                ),
            ));
        }
        if !(self.altitude_m.is_finite() && self.altitude_m > 0.0) {
            return bad("altitude_m", format!("{} must be positive", self.altitude_m));
        }
        if self.altitude_m > MAX_PLAN_ALTITUDE_M {
            return bad("altitude_m", format!("{} m is above {MAX_PLAN_ALTITUDE_M} m", self.altitude_m));
        }
        if !(self.clearance_m.is_finite() && (0.0..=MAX_PLAN_ALTITUDE_M).contains(&self.clearance_m)) {
            return bad("clearance_m", format!("{} is outside [0, {MAX_PLAN_ALTITUDE_M}]", self.clearance_m));
        }
        if !(self.query_offset_m.is_finite() && self.query_offset_m.abs() <= MAX_QUERY_OFFSET_M) {
            return bad("query_offset_m", format!("{} is outside +-{MAX_QUERY_OFFSET_M}", self.query_offset_m));
        }
        if !(self.query_heading_offset_deg.is_finite() && self.query_heading_offset_deg.abs() <= 360.0) {
            return bad("query_heading_offset_deg", format!("{} is outside +-360", self.query_heading_offset_deg));
        }
        if !(self.query_trim.is_finite() && (0.0..0.5).contains(&self.query_trim)) {
            return bad("query_trim", format!("{} is outside [0, 0.5)", self.query_trim));
        }
        Ok(())
    }
}

/// Plans both trajectories over the content of `surface`.
pub fn plan(surface: &SurfaceMap, config: &PlanConfig) -> Result<Plan, CaptureError> {
    config.validate()?;
    let what = "trajectory plan";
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

    let footprint_short = 2.0 * half_short_per_m * altitude_m;
    let content = ContentMap::new(surface);
    let whole = Window { lo: inner_lo, hi: inner_hi, long_x: extent.x >= extent.y, straight: false };
    let cover = content.evaluate(&whole, footprint_short, margin_m, config.reference_positions)?;
    let candidate = |prefer: Prefer| -> Result<Candidate, CaptureError> {
        match prefer {
            Prefer::Cover | Prefer::Auto => Ok(cover.clone()),
            Prefer::Content | Prefer::Straight => content.search(
                lo,
                hi,
                margin_m,
                footprint_short,
                config.reference_positions,
                prefer == Prefer::Straight,
            ),
        }
    };
    let (prefer, chosen) = match config.prefer {
        Prefer::Auto if cover.sees_content_everywhere() => (Prefer::Cover, cover.clone()),
        // Where no window keeps its views over content, the survey of the whole box (whose
        // poses `render` checks) is what is left.
        Prefer::Auto => match candidate(Prefer::Content) {
            Ok(c) => (Prefer::Content, c),
            Err(_) => (Prefer::Cover, cover.clone()),
        },
        p => (p, candidate(p)?),
    };
    let legs = chosen.legs;
    let brown_pts: Vec<[f64; 2]> = chosen.points.iter().map(|p| [round_mm(p.x), round_mm(p.y)]).collect();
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
    Ok(Plan {
        reference,
        query,
        altitude_m,
        margin_m,
        legs,
        prefer,
        content_score: chosen.content,
        min_coverage: chosen.min_coverage,
    })
}

/// A survey window: the rectangle the legs fill (already inside the margin), the direction
/// of the legs, and whether it is one straight leg.
#[derive(Clone, Copy, Debug)]
struct Window {
    lo: DVec2,
    hi: DVec2,
    long_x: bool,
    straight: bool,
}

/// A candidate reference path and how it scores.
#[derive(Clone, Debug)]
struct Candidate {
    points: Vec<DVec2>,
    legs: usize,
    length_m: f64,
    /// Mean content score of the poses' footprints.
    content: f64,
    /// Smallest fraction of a footprint over content.
    min_coverage: f64,
    /// Fraction of poses whose footprint scores below [`POOR_POSE`].
    poor_fraction: f64,
}

/// A pose whose footprint scores below this sees little a detector can use.
const POOR_POSE: f64 = 0.2;
/// `content` and `straight` fly paths long enough to put the reference poses this far apart
/// (where the content allows), so that neighbours beyond +-2 indices are other places.
const MIN_POSE_SPACING_M: f64 = 2.0;
/// A pose's footprint must be over content by at least this fraction (`content`, `straight`).
const MIN_COVERAGE: f64 = 0.95;
/// Texture (luminance gradient per map cell) that scores 1.
const TEXTURE_FULL: f64 = 0.03;
/// Relief (standard deviation of the surface height over a window of this side) that counts
/// as full structure, and the window.
const RELIEF_FULL_M: f64 = 1.5;
const RELIEF_WINDOW_M: f64 = 9.0;
/// Weight of texture on flat ground (water with waves painted on it, roads, fields) relative
/// to texture on relief (buildings, rocks, trees).
const FLAT_WEIGHT: f64 = 0.2;

impl Candidate {
    /// Every pose over content and at most 5 % of them poor.
    fn sees_content_everywhere(&self) -> bool {
        self.min_coverage >= MIN_COVERAGE && self.poor_fraction <= 0.05
    }
}

/// The content score of every cell of a height map (row-major, `nx * nz`, 0..1; see the
/// module docs): what `content` planning maximises and `traj show --content` draws.
pub fn content_scores(surface: &SurfaceMap) -> Vec<f32> {
    let (nx, nz) = (surface.nx, surface.nz);
    let w = nx + 1;
    // Prefix sums of height and squared height over covered cells, for the local relief.
    let mut hs = vec![0.0f64; w * (nz + 1)];
    let mut hs2 = vec![0.0f64; w * (nz + 1)];
    let mut hn = vec![0.0f64; w * (nz + 1)];
    for j in 0..nz {
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for i in 0..nx {
            let h = f64::from(surface.top_y[j * nx + i]);
            if h.is_finite() {
                a += h;
                b += h * h;
                c += 1.0;
            }
            hs[(j + 1) * w + i + 1] = hs[j * w + i + 1] + a;
            hs2[(j + 1) * w + i + 1] = hs2[j * w + i + 1] + b;
            hn[(j + 1) * w + i + 1] = hn[j * w + i + 1] + c;
        }
    }
    let r = ((RELIEF_WINDOW_M / 2.0) / surface.cell_m).round().max(1.0) as usize;
    let relief = |i: usize, j: usize| -> f64 {
        let (i0, i1) = (i.saturating_sub(r), (i + r + 1).min(nx));
        let (j0, j1) = (j.saturating_sub(r), (j + r + 1).min(nz));
        let sum = |t: &[f64]| t[j1 * w + i1] - t[j0 * w + i1] - t[j1 * w + i0] + t[j0 * w + i0];
        let n = sum(&hn);
        if n < 2.0 {
            return 0.0;
        }
        let mean = sum(&hs) / n;
        (sum(&hs2) / n - mean * mean).max(0.0).sqrt()
    };
    let cell_score = |i: usize, j: usize| -> f64 {
        let k = j * nx + i;
        if !surface.top_y[k].is_finite() {
            return 0.0;
        }
        let tex = (f64::from(surface.texture.get(k).copied().unwrap_or(0.0)) / TEXTURE_FULL).min(1.0);
        let structure = (relief(i, j) / RELIEF_FULL_M).min(1.0);
        tex * (FLAT_WEIGHT + (1.0 - FLAT_WEIGHT) * structure)
    };
    (0..nz).flat_map(|j| (0..nx).map(move |i| (i, j))).map(|(i, j)| cell_score(i, j) as f32).collect()
}

/// Content score and coverage of the height map's cells, as prefix sums for square means.
struct ContentMap<'a> {
    surface: &'a SurfaceMap,
    /// `(nx + 1) x (nz + 1)` prefix sums of the score and of coverage.
    score: Vec<f64>,
    covered: Vec<f64>,
}

impl<'a> ContentMap<'a> {
    fn new(surface: &'a SurfaceMap) -> ContentMap<'a> {
        let (nx, nz) = (surface.nx, surface.nz);
        let w = nx + 1;
        let cells = content_scores(surface);
        let mut score = vec![0.0; w * (nz + 1)];
        let mut covered = vec![0.0; w * (nz + 1)];
        for j in 0..nz {
            let (mut rs, mut rc) = (0.0, 0.0);
            for i in 0..nx {
                rs += f64::from(cells[j * nx + i]);
                rc += if surface.top_y[j * nx + i].is_finite() { 1.0 } else { 0.0 };
                score[(j + 1) * w + i + 1] = score[j * w + i + 1] + rs;
                covered[(j + 1) * w + i + 1] = covered[j * w + i + 1] + rc;
            }
        }
        ContentMap { surface, score, covered }
    }

    /// Mean score and coverage of the square of half side `r` around world `(x, z)`; cells
    /// outside the map count as uncovered.
    fn footprint(&self, p: DVec2, r: f64) -> (f64, f64) {
        let s = self.surface;
        let to_i = |x: f64, o: f64, n: usize| (((x - o) / s.cell_m).floor().max(0.0) as usize).min(n);
        let (i0, i1) = (to_i(p.x - r, s.origin_x, s.nx), to_i(p.x + r, s.origin_x, s.nx));
        let (j0, j1) = (to_i(p.y - r, s.origin_z, s.nz), to_i(p.y + r, s.origin_z, s.nz));
        let cells = ((2.0 * r / s.cell_m).max(1.0)).powi(2);
        let w = s.nx + 1;
        let sum = |t: &[f64]| t[j1 * w + i1] - t[j0 * w + i1] - t[j1 * w + i0] + t[j0 * w + i0];
        ((sum(&self.score) / cells).min(1.0), (sum(&self.covered) / cells).min(1.0))
    }

    /// The path of a window and its score over `poses` poses spread evenly along it.
    fn evaluate(
        &self,
        window: &Window,
        footprint_short: f64,
        margin_m: f64,
        poses: u32,
    ) -> Result<Candidate, CaptureError> {
        let (points, legs) = survey(window, footprint_short)?;
        let length_m: f64 = points.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        let n = poses.max(2);
        let (mut total, mut min_cov, mut poor) = (0.0, f64::INFINITY, 0u32);
        for k in 0..n {
            let at = length_m * f64::from(k) / f64::from(n - 1);
            let p = point_at(&points, at);
            let (score, cov) = self.footprint(p, margin_m);
            total += score;
            min_cov = min_cov.min(cov);
            if score < POOR_POSE {
                poor += 1;
            }
        }
        Ok(Candidate {
            points,
            legs,
            length_m,
            content: total / f64::from(n),
            min_coverage: min_cov,
            poor_fraction: f64::from(poor) / f64::from(n),
        })
    }

    /// The best window over the content's extent `lo..hi` (see the module docs).
    fn search(
        &self,
        lo: DVec2,
        hi: DVec2,
        margin_m: f64,
        footprint_short: f64,
        poses: u32,
        straight: bool,
    ) -> Result<Candidate, CaptureError> {
        // Window sizes from the smallest that leaves a 4 m leg inside the margin up to the
        // whole extent, and positions across what is left, in even steps.
        const SIZES: usize = 10;
        const STEPS: usize = 9;
        let extent = hi - lo;
        let smallest = 2.0 * margin_m + 5.0;
        let sizes = |full: f64| -> Vec<f64> {
            if full <= smallest {
                return vec![full];
            }
            (0..SIZES).map(|k| smallest + (full - smallest) * k as f64 / (SIZES - 1) as f64).collect()
        };
        let mut all = Vec::new();
        for &sx_m in &sizes(extent.x) {
            for &sz_m in &sizes(extent.y) {
                let size = DVec2::new(sx_m, sz_m);
                let inner = size - 2.0 * margin_m;
                if inner.x < 0.0 || inner.y < 0.0 {
                    continue;
                }
                for sx in 0..STEPS {
                    for sz in 0..STEPS {
                        let (tx, tz) = (sx as f64 / (STEPS - 1) as f64, sz as f64 / (STEPS - 1) as f64);
                        if (size.x >= extent.x && sx > 0) || (size.y >= extent.y && sz > 0) {
                            continue;
                        }
                        let outer_lo = lo + DVec2::new((extent.x - size.x) * tx, (extent.y - size.y) * tz);
                        let w_lo = outer_lo + margin_m;
                        let w_hi = outer_lo + size - margin_m;
                        for long_x in [true, false] {
                            let long = if long_x { inner.x } else { inner.y };
                            if long < 4.0 {
                                continue;
                            }
                            if straight {
                                // One leg along the window's middle.
                                let mid = 0.5 * (w_lo + w_hi);
                                let (a, b) = if long_x {
                                    (DVec2::new(w_lo.x, mid.y), DVec2::new(w_hi.x, mid.y))
                                } else {
                                    (DVec2::new(mid.x, w_lo.y), DVec2::new(mid.x, w_hi.y))
                                };
                                let win = Window { lo: a.min(b), hi: a.max(b), long_x, straight: true };
                                all.extend(self.evaluate(&win, footprint_short, margin_m, poses).ok());
                            } else {
                                let win = Window { lo: w_lo, hi: w_hi, long_x, straight: false };
                                all.extend(self.evaluate(&win, footprint_short, margin_m, poses).ok());
                            }
                        }
                    }
                }
            }
        }
        // The richest path among those long enough to spread the poses MIN_POSE_SPACING_M
        // apart (or, where no path is, the longest ones); ties to the longer.
        let feasible: Vec<Candidate> = all.into_iter().filter(|c| c.min_coverage >= MIN_COVERAGE).collect();
        let longest = feasible.iter().map(|c| c.length_m).fold(0.0, f64::max);
        let required = longest.min(f64::from(poses) * MIN_POSE_SPACING_M);
        feasible
            .into_iter()
            .filter(|c| c.length_m >= required)
            .fold(None, |best: Option<Candidate>, c| match best {
                Some(b) if (b.content, b.length_m) >= (c.content, c.length_m) => Some(b),
                _ => Some(c),
            })
            .ok_or_else(|| {
                CaptureError::invalid(
                    "trajectory plan",
                    format!(
                        "no survey window keeps every view over the scene's content ({:.0} x {:.0} m, margin {margin_m:.0} m at this altitude); lower --altitude-m or use --prefer cover",
                        extent.x, extent.y
                    ),
                )
            })
    }
}

/// The point at arc length `s` along a polyline.
fn point_at(p: &[DVec2], s: f64) -> DVec2 {
    let mut acc = 0.0;
    for w in p.windows(2) {
        let len = (w[1] - w[0]).length();
        if acc + len >= s && len > 0.0 {
            return w[0] + (w[1] - w[0]) * ((s - acc) / len);
        }
        acc += len;
    }
    p.last().copied().unwrap_or(DVec2::ZERO)
}

/// The survey path of a window (world `(x, z)` points) and its number of legs: parallel legs
/// along the window's long direction spaced by about one footprint's short side, joined by
/// half circles (tighter turns with a crossing where the legs are short); one leg when
/// `straight`.
fn survey(window: &Window, footprint_short: f64) -> Result<(Vec<DVec2>, usize), CaptureError> {
    let (inner_lo, inner_hi) = (window.lo, window.hi);
    let long_x = window.long_x;
    let (inner_long, inner_short) = if long_x {
        (inner_hi.x - inner_lo.x, inner_hi.y - inner_lo.y)
    } else {
        (inner_hi.y - inner_lo.y, inner_hi.x - inner_lo.x)
    };
    if inner_long < 4.0 {
        return Err(CaptureError::invalid(
            "trajectory plan",
            format!("the survey area ({inner_long:.0} m long) is too small to plan a survey"),
        ));
    }
    // One leg where a second would fly almost the same line back.
    let legs = if window.straight || inner_short < 0.5 * footprint_short {
        1
    } else {
        ((inner_short / footprint_short).floor() as usize + 1).clamp(2, 6)
    };
    let spacing = if legs > 1 { inner_short / (legs - 1) as f64 } else { 0.0 };
    // Half circles where the legs are long enough, else tighter turns with a crossing.
    let radius = (spacing / 2.0).min(inner_long / 4.0);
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
    let to_world = |p: DVec2| -> DVec2 {
        if long_x {
            DVec2::new(inner_lo.x + p.x, inner_lo.y + p.y)
        } else {
            DVec2::new(inner_lo.x + p.y, inner_lo.y + p.x)
        }
    };
    Ok((pts.into_iter().map(to_world).collect(), legs))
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

    /// A 600 x 300 m map of 2 m cells: west half "land" (relief and texture), east half "water"
    /// (flat, as textured as the land: waves in a photo texture), a void strip along the
    /// north edge of the water.
    fn harbour() -> SurfaceMap {
        let (nx, nz, cell) = (300usize, 150usize, 2.0);
        let mut top_y = vec![0.0f32; nx * nz];
        let mut texture = vec![0.05f32; nx * nz];
        for j in 0..nz {
            for i in 0..nx {
                let k = j * nx + i;
                if i < nx / 2 {
                    // Houses: 8 m blocks every 10 cells.
                    top_y[k] = if (i / 5) % 2 == 0 && (j / 5) % 2 == 0 { 8.0 } else { 0.0 };
                } else if j < 10 {
                    top_y[k] = f32::NAN;
                    texture[k] = 0.0;
                }
            }
        }
        SurfaceMap {
            origin_x: 0.0,
            origin_z: 0.0,
            cell_m: cell,
            nx,
            nz,
            ground_y: vec![0.0; nx * nz],
            top_y,
            ground_radius_m: 30.0,
            texture,
        }
    }

    #[test]
    fn content_planning_flies_over_land_and_cover_over_everything() {
        let surface = harbour();
        let base =
            PlanConfig { altitude_m: 40.0, reference_positions: 100, query_positions: 10, ..PlanConfig::default() };
        let run = |prefer| plan(&surface, &PlanConfig { prefer, ..base.clone() }).unwrap_or_else(|e| panic!("{e}"));
        let xs = |p: &Plan| -> (f64, f64) {
            let x: Vec<f64> = p.reference.waypoints_m.iter().map(|w| w[0]).collect();
            (x.iter().copied().fold(f64::INFINITY, f64::min), x.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        };
        let content = run(Prefer::Content);
        let (lo, hi) = xs(&content);
        // The land is x < 300 m: the path stays over it (its views may reach a little water).
        assert!(hi <= 300.0, "content path reaches x = {hi}: {:?}", content.reference);
        assert!(lo >= content.margin_m - 1.0, "{lo}");
        let auto = run(Prefer::Auto);
        assert_eq!((auto.prefer, auto.reference.waypoints_m.clone()), (Prefer::Content, content.reference.waypoints_m));
        let straight = run(Prefer::Straight);
        assert_eq!(straight.legs, 1);
        assert!(xs(&straight).1 <= 300.0, "{:?}", xs(&straight));
        // A negative control: `cover` spans the whole extent, water included, and scores less.
        let cover = run(Prefer::Cover);
        assert!(xs(&cover).1 > 400.0, "{:?}", xs(&cover));
        assert!(cover.content_score < content.content_score, "{} vs {}", cover.content_score, content.content_score);
        assert!(cover.min_coverage < MIN_COVERAGE, "the cover survey's views reach the void: {}", cover.min_coverage);
    }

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
