//! Rendered pairs: two drone views of a city with ground truth from depth and poses.
//!
//! View `a` is drawn by [`crate::data::view`]; view `b` is the same downward rig moved
//! horizontally by up to `max_offset` of `a`'s crop footprint, at an altitude up to
//! `max_altitude_ratio` times higher or lower, turned by at most `max_yaw_diff_deg` (the ReF
//! recipe sees no large rotations: those are the RoRD-style augmentation's job), with its own
//! small tilt and time of day. Both are rendered at the reduced size; `a`'s crop is uniform
//! over its render, `b`'s is centred on where `a`'s crop lands, with a jitter.

use rand::Rng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::city::City;
use crate::data::flow::{DepthTolerance, FlowCounts, Hit, depth_flow, hits_to_flow};
use crate::data::photometric::{TintConfig, apply_linear_gains};
use crate::data::view::{ViewConfig, ViewPose, camera, crop_camera, first_view, place, render_view};
use crate::data::warp::crop;
use ref_features::RgbImage;

/// How the second view of a rendered pair differs from the first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderedConfig {
    /// Largest heading difference between the views, degrees (uniform in `[-d, d]`), 0 to 180.
    /// Default 15: ReF is trained without large rotations.
    pub max_yaw_diff_deg: f64,
    /// Largest altitude ratio between the views (log-uniform in `[1 / r, r]`), 1 to 4.
    /// Default 1.25.
    pub max_altitude_ratio: f64,
    /// Largest horizontal offset of `b` from `a`, as a fraction of the ground width of `a`'s
    /// crop (uniform length and direction), 0 to 1. Default 0.25.
    pub max_offset: f64,
    /// Largest random shift of `b`'s crop from being centred on `a`'s, pixels. Default 16.
    pub crop_jitter_px: u32,
    /// Visibility test against `b`'s depth.
    pub depth_tolerance: DepthTolerance,
    /// Views are redrawn (up to 8 times) while fewer than this fraction of `a`'s pixels have a
    /// correspondence, 0 to 1. Default 0.3.
    pub min_valid_fraction: f64,
}

impl Default for RenderedConfig {
    fn default() -> Self {
        RenderedConfig {
            max_yaw_diff_deg: 15.0,
            max_altitude_ratio: 1.25,
            max_offset: 0.25,
            crop_jitter_px: 16,
            depth_tolerance: DepthTolerance::default(),
            min_valid_fraction: 0.3,
        }
    }
}

/// Attempts at drawing views before the best one is kept.
const ATTEMPTS: usize = 8;

impl RenderedConfig {
    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        let bad = |field: &str, problem: String| Err(TrainError::config(format!("rendered.{field}"), problem));
        if !(self.max_yaw_diff_deg.is_finite() && (0.0..=180.0).contains(&self.max_yaw_diff_deg)) {
            return bad("max_yaw_diff_deg", format!("{} is outside [0, 180]", self.max_yaw_diff_deg));
        }
        if !(self.max_altitude_ratio.is_finite() && (1.0..=4.0).contains(&self.max_altitude_ratio)) {
            return bad("max_altitude_ratio", format!("{} is outside [1, 4]", self.max_altitude_ratio));
        }
        if !(self.max_offset.is_finite() && (0.0..=1.0).contains(&self.max_offset)) {
            return bad("max_offset", format!("{} is outside [0, 1]", self.max_offset));
        }
        let t = self.depth_tolerance;
        if !(t.abs_m.is_finite() && t.abs_m >= 0.0 && t.rel.is_finite() && t.rel >= 0.0) {
            return bad("depth_tolerance", format!("{t:?} must be non-negative"));
        }
        if !(self.min_valid_fraction.is_finite() && (0.0..=1.0).contains(&self.min_valid_fraction)) {
            return bad("min_valid_fraction", format!("{} is outside [0, 1]", self.min_valid_fraction));
        }
        Ok(())
    }

    /// Ground the second view may be away from the first, per metre of altitude (its offset
    /// and its larger footprint).
    pub(crate) fn extra_per_m(&self, view: &ViewConfig) -> f64 {
        self.max_offset * view.crop_width_per_m() + (self.max_altitude_ratio - 1.0) * view.reach_per_m()
    }
}

/// What a rendered pair is made of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderedInfo {
    /// The city's seed.
    pub city_seed: u64,
    /// View `a`.
    pub pose_a: ViewPose,
    /// View `b`.
    pub pose_b: ViewPose,
    /// The cameras of the crops (pose in the OpenCV frame, intrinsics of the crop: the
    /// principal point moved by the crop's offset).
    pub camera_a: ref_raster::Camera,
    /// See `camera_a`.
    pub camera_b: ref_raster::Camera,
    /// Top-left pixel of each crop in its render.
    pub crop_a: [u32; 2],
    /// See `crop_a`.
    pub crop_b: [u32; 2],
    /// Linear per-channel light gains of each view (the time-of-day tint; 1 when disabled).
    pub tint_a: [f32; 3],
    /// See `tint_a`.
    pub tint_b: [f32; 3],
    /// The flight conditions view `a` was rendered under (`None`: plain, unlit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conditions_a: Option<ref_conditions::Conditions>,
    /// See `conditions_a`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conditions_b: Option<ref_conditions::Conditions>,
}

pub(crate) struct Rendered {
    pub(crate) a: RgbImage,
    pub(crate) b: RgbImage,
    pub(crate) flow: Vec<[f32; 2]>,
    pub(crate) counts: FlowCounts,
    pub(crate) info: RenderedInfo,
}

/// Draws and renders one pair of views, under `looks` (the conditions of `a` and `b`, drawn
/// once per pair) when given; the attempt with the most correspondences is kept, the first
/// that reaches `min_valid_fraction` ends the search.
pub(crate) fn rendered_pair(
    city: &City,
    city_seed: u64,
    view: &ViewConfig,
    cfg: &RenderedConfig,
    tint: &TintConfig,
    looks: [Option<&ref_conditions::Conditions>; 2],
    rng: &mut Pcg64,
) -> Result<Rendered, TrainError> {
    let mut best: Option<Rendered> = None;
    for _ in 0..ATTEMPTS {
        let attempt = attempt(city, city_seed, view, cfg, tint, looks, rng)?;
        let fraction = attempt.counts.valid_fraction();
        if best.as_ref().is_none_or(|b| attempt.counts.valid > b.counts.valid) {
            best = Some(attempt);
        }
        if fraction >= cfg.min_valid_fraction {
            break;
        }
    }
    best.ok_or_else(|| TrainError::config("rendered", "no attempt"))
}

fn attempt(
    city: &City,
    city_seed: u64,
    view: &ViewConfig,
    cfg: &RenderedConfig,
    tint: &TintConfig,
    looks: [Option<&ref_conditions::Conditions>; 2],
    rng: &mut Pcg64,
) -> Result<Rendered, TrainError> {
    let pose_a = first_view(city, view, cfg.extra_per_m(view), rng)?;
    let ratio = cfg.max_altitude_ratio.ln();
    let altitude_b = view
        .altitude_min_m
        .max(pose_a.altitude_m * if ratio > 0.0 { rng.random_range(-ratio..=ratio).exp() } else { 1.0 });
    let yaw = cfg.max_yaw_diff_deg;
    let heading_b = pose_a.heading_deg + if yaw > 0.0 { rng.random_range(-yaw..=yaw) } else { 0.0 };
    let offset_m = cfg.max_offset * view.crop_width_per_m() * pose_a.altitude_m * rng.random_range(0.0..=1.0);
    let (sin, cos) = rng.random_range(0.0..std::f64::consts::TAU).sin_cos();
    let (xb, zb) = (pose_a.position[0] + offset_m * cos, pose_a.position[2] + offset_m * sin);
    let pose_b = place(city, view, xb, zb, altitude_b, heading_b, rng);
    let tint_a = tint.draw(rng);
    let tint_b = tint.draw(rng);
    let (cw, ch) = (view.crop_width, view.crop_height);
    let crop_a = [rng.random_range(0..=view.render_width - cw), rng.random_range(0..=view.render_height - ch)];
    let j = i64::from(cfg.crop_jitter_px);
    let jitter = [rng.random_range(-j..=j), rng.random_range(-j..=j)];

    let (cam_a, cam_b) = (camera(view, &pose_a), camera(view, &pose_b));
    let (frame_a, frame_b) = rayon::join(
        || render_view(city, view, &pose_a, &cam_a, looks[0]),
        || render_view(city, view, &pose_b, &cam_b, looks[1]),
    );
    let (frame_a, frame_b) = (frame_a?, frame_b?);
    let hits = depth_flow(&cam_a, &frame_a, &cam_b, &frame_b, [crop_a[0], crop_a[1], cw, ch], cfg.depth_tolerance);

    // b's crop: centred on the mean position of a's crop in b, plus the jitter.
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for hit in &hits {
        if let Hit::At(q) = hit {
            sx += q[0];
            sy += q[1];
            n += 1;
        }
    }
    let (mx, my) = if n > 0 {
        (sx / n as f64, sy / n as f64)
    } else {
        (f64::from(view.render_width - 1) / 2.0, f64::from(view.render_height - 1) / 2.0)
    };
    let place_crop = |centre: f64, jitter: i64, size: u32, render: u32| -> u32 {
        let start = (centre - f64::from(size - 1) / 2.0).round() as i64 + jitter;
        start.clamp(0, i64::from(render - size)) as u32
    };
    let crop_b = [place_crop(mx, jitter[0], cw, view.render_width), place_crop(my, jitter[1], ch, view.render_height)];
    let (flow, counts) = hits_to_flow(&hits, crop_b[0], crop_b[1], cw, ch);

    let image = |f: &ref_raster::Frame, c: [u32; 2], gains: [f32; 3]| {
        let full = RgbImage { width: f.width, height: f.height, data: f.rgb.clone() };
        let mut img = crop(&full, c[0], c[1], cw, ch);
        apply_linear_gains(&mut img, gains);
        img
    };
    let a = image(&frame_a, crop_a, tint_a);
    let b = image(&frame_b, crop_b, tint_b);
    let info = RenderedInfo {
        city_seed,
        pose_a,
        pose_b,
        camera_a: crop_camera(&cam_a, crop_a[0], crop_a[1], cw, ch),
        camera_b: crop_camera(&cam_b, crop_b[0], crop_b[1], cw, ch),
        crop_a,
        crop_b,
        tint_a,
        tint_b,
        conditions_a: looks[0].cloned(),
        conditions_b: looks[1].cloned(),
    };
    Ok(Rendered { a, b, flow, counts, info })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::city::{CitiesConfig, CityCache};
    use crate::data::flow::flow_colour_error;
    use crate::data::streams::{Stream, stream};

    /// Pixels the depth test calls occluded really show something else in `b`: their colour
    /// at the projected position differs far more than that of the pixels kept.
    #[test]
    fn the_occlusion_test_removes_wrong_correspondences() {
        let cities =
            CityCache::new(CitiesConfig { seeds: vec![5], size_m: 300.0, texture_px: 64, ..CitiesConfig::default() })
                .unwrap_or_else(|e| panic!("{e}"));
        let city = cities.get(0).unwrap_or_else(|e| panic!("{e}"));
        let view =
            ViewConfig { altitude_min_m: 40.0, altitude_max_m: 60.0, max_tilt_deg: 10.0, ..ViewConfig::default() };
        let cfg = RenderedConfig { max_offset: 0.5, ..RenderedConfig::default() };
        let (mut kept, mut removed) = (Vec::new(), Vec::new());
        for i in 0..6 {
            let mut rng = stream(9, i, Stream::View);
            let pose_a = first_view(&city, &view, cfg.extra_per_m(&view), &mut rng).unwrap_or_else(|e| panic!("{e}"));
            let (dx, dz) = (rng.random_range(-20.0..=20.0), rng.random_range(-20.0..=20.0));
            let pose_b = place(
                &city,
                &view,
                pose_a.position[0] + dx,
                pose_a.position[2] + dz,
                pose_a.altitude_m,
                pose_a.heading_deg,
                &mut rng,
            );
            let (cam_a, cam_b) = (camera(&view, &pose_a), camera(&view, &pose_b));
            let fa = render_view(&city, &view, &pose_a, &cam_a, None).unwrap_or_else(|e| panic!("{e}"));
            let fb = render_view(&city, &view, &pose_b, &cam_b, None).unwrap_or_else(|e| panic!("{e}"));
            let window = [0, 0, fa.width, fa.height];
            let strict = depth_flow(&cam_a, &fa, &cam_b, &fb, window, cfg.depth_tolerance);
            let none = DepthTolerance { abs_m: f64::INFINITY, rel: 0.0 };
            let loose = depth_flow(&cam_a, &fa, &cam_b, &fb, window, none);
            let img = |f: &ref_raster::Frame| RgbImage { width: f.width, height: f.height, data: f.rgb.clone() };
            let (a, b) = (img(&fa), img(&fb));
            let flows = |keep: &dyn Fn(&Hit, &Hit) -> bool| -> Vec<[f32; 2]> {
                strict
                    .iter()
                    .zip(&loose)
                    .map(|(s, l)| match (keep(s, l), l) {
                        (true, Hit::At(q)) => [q[0] as f32, q[1] as f32],
                        _ => crate::data::flow::NO_FLOW,
                    })
                    .collect()
            };
            let valid = flows(&|s, _| matches!(s, Hit::At(_)));
            let occluded = flows(&|s, _| matches!(s, Hit::Occluded));
            if let (Some(k), Some(r)) = (flow_colour_error(&a, &b, &valid), flow_colour_error(&a, &b, &occluded))
                && r.pixels >= 50
            {
                kept.push(k.mean);
                removed.push(r.mean);
            }
        }
        assert!(kept.len() >= 3, "too few views with occlusions: {kept:?}");
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(
            mean(&removed) > 2.0 * mean(&kept),
            "occluded pixels {removed:.2?} should match far worse than kept ones {kept:.2?}"
        );
        println!("colour error of kept pixels {kept:.2?}, of pixels marked occluded {removed:.2?}");
    }
}
