//! Dense ground-truth flow (R2D2's `aflow`): for every pixel of `a`, where it is in `b`.
//!
//! Positions are pixel-index coordinates (the centre of the top-left pixel is `(0, 0)`);
//! `[NaN, NaN]` marks a pixel without a correspondence. A position counts as inside an image
//! of `w x h` pixels when it lies on the area the pixels cover, `[-0.5, w - 0.5) x
//! [-0.5, h - 0.5)`.

use glam::DVec3;
use ref_features::RgbImage;
use ref_raster::{Camera, Frame};
use serde::{Deserialize, Serialize};

use crate::data::warp::{Homography, inside, sample_bilinear};

/// The flow value of a pixel without a correspondence.
pub const NO_FLOW: [f32; 2] = [f32::NAN, f32::NAN];

/// Why pixels of `a` have or lack a correspondence; the four counts add up to the pixels of `a`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlowCounts {
    /// Pixels with a position in `b`.
    pub valid: u64,
    /// Pixels showing sky (no geometry).
    pub sky: u64,
    /// Pixels whose surface point falls outside `b` (or behind its camera).
    pub out_of_view: u64,
    /// Pixels whose surface point is inside `b` but hidden there by something nearer.
    pub occluded: u64,
}

impl FlowCounts {
    /// All pixels.
    pub fn total(&self) -> u64 {
        self.valid + self.sky + self.out_of_view + self.occluded
    }

    /// Fraction of pixels with a correspondence.
    pub fn valid_fraction(&self) -> f64 {
        self.valid as f64 / self.total().max(1) as f64
    }
}

/// When a point seen in `a` counts as visible in `b`: its depth in `b` is within
/// `abs_m + rel * depth` of the depth `b` rendered at the pixel it falls on (as the dataset's
/// overlap ground truth).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthTolerance {
    /// Absolute part, metres.
    pub abs_m: f64,
    /// Relative part, a fraction of `b`'s depth.
    pub rel: f64,
}

impl Default for DepthTolerance {
    fn default() -> Self {
        DepthTolerance { abs_m: 0.25, rel: 0.005 }
    }
}

/// What one pixel of `a` maps to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Hit {
    /// Pixel-index position in `b`'s full image.
    At([f64; 2]),
    Sky,
    OutOfView,
    Occluded,
}

/// Maps pixels of the window of `a`'s render whose top-left is `(x0, y0)` into `b`'s full
/// render, from `a`'s depth and both cameras, checking visibility against `b`'s depth. Row-major
/// over the window.
pub(crate) fn depth_flow(
    cam_a: &Camera,
    frame_a: &Frame,
    cam_b: &Camera,
    frame_b: &Frame,
    window: [u32; 4],
    tolerance: DepthTolerance,
) -> Vec<Hit> {
    let [x0, y0, w, h] = window;
    let b_from_a = cam_b.camera_from_world() * cam_a.world_from_camera;
    let mut out = Vec::with_capacity(w as usize * h as usize);
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            let d = f64::from(frame_a.depth_m[y as usize * frame_a.width as usize + x as usize]);
            if !(d > 0.0 && d.is_finite()) {
                out.push(Hit::Sky);
                continue;
            }
            // The pixel centre (camera convention: + 0.5) lifted to the camera frame.
            let (u, v) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
            let p_in_a = DVec3::new((u - cam_a.cx_px) / cam_a.fx_px * d, (v - cam_a.cy_px) / cam_a.fy_px * d, d);
            let p_in_b = b_from_a.transform_point3(p_in_a);
            if p_in_b.z <= cam_b.near_m {
                out.push(Hit::OutOfView);
                continue;
            }
            let ub = cam_b.fx_px * p_in_b.x / p_in_b.z + cam_b.cx_px;
            let vb = cam_b.fy_px * p_in_b.y / p_in_b.z + cam_b.cy_px;
            let q = [ub - 0.5, vb - 0.5];
            if !inside(q, frame_b.width, frame_b.height) {
                out.push(Hit::OutOfView);
                continue;
            }
            // The pixel of b the point falls on (continuous coordinates: floor).
            let (bx, by) = (ub.floor() as usize, vb.floor() as usize);
            let db = f64::from(frame_b.depth_m[by * frame_b.width as usize + bx]);
            let visible = db > 0.0 && (p_in_b.z - db).abs() <= tolerance.abs_m + tolerance.rel * db;
            out.push(if visible { Hit::At(q) } else { Hit::Occluded });
        }
    }
    out
}

/// Turns hits into flow for a `b` crop whose top-left is `(bx0, by0)` of its render and which
/// is `bw x bh` pixels: positions shift into the crop, those off it become out of view.
pub(crate) fn hits_to_flow(hits: &[Hit], bx0: u32, by0: u32, bw: u32, bh: u32) -> (Vec<[f32; 2]>, FlowCounts) {
    let mut counts = FlowCounts::default();
    let flow = hits
        .iter()
        .map(|hit| match *hit {
            Hit::At(q) => {
                let q = [q[0] - f64::from(bx0), q[1] - f64::from(by0)];
                if inside(q, bw, bh) {
                    counts.valid += 1;
                    [q[0] as f32, q[1] as f32]
                } else {
                    counts.out_of_view += 1;
                    NO_FLOW
                }
            }
            Hit::Sky => {
                counts.sky += 1;
                NO_FLOW
            }
            Hit::OutOfView => {
                counts.out_of_view += 1;
                NO_FLOW
            }
            Hit::Occluded => {
                counts.occluded += 1;
                NO_FLOW
            }
        })
        .collect();
    (flow, counts)
}

/// Moves every valid flow position through `h` (a map of `b`'s pixel-index coordinates onto a
/// new `width x height` image); positions leaving it become out of view.
pub(crate) fn transform_flow(flow: &mut [[f32; 2]], counts: &mut FlowCounts, h: &Homography, width: u32, height: u32) {
    for f in flow.iter_mut() {
        if f[0].is_nan() {
            continue;
        }
        match h.apply([f64::from(f[0]), f64::from(f[1])]) {
            Some(q) if inside(q, width, height) => *f = [q[0] as f32, q[1] as f32],
            _ => {
                *f = NO_FLOW;
                counts.valid -= 1;
                counts.out_of_view += 1;
            }
        }
    }
}

/// How well `b` sampled at the flow reproduces `a`: over valid pixels, the mean and the 90th
/// percentile of the absolute difference per channel (8-bit levels, bilinear sampling of `b`),
/// and the number of pixels compared. `None` when no pixel is valid.
pub fn flow_colour_error(a: &RgbImage, b: &RgbImage, flow: &[[f32; 2]]) -> Option<ColourError> {
    let mut errors: Vec<f64> = Vec::new();
    for (i, f) in flow.iter().enumerate() {
        if f[0].is_nan() || f[1].is_nan() {
            continue;
        }
        let (x, y) = ((i % a.width as usize) as u32, (i / a.width as usize) as u32);
        let pa = a.pixel(x, y);
        let pb = sample_bilinear(b, [f64::from(f[0]), f64::from(f[1])]);
        errors.push((0..3).map(|c| (f64::from(pa[c]) - pb[c]).abs()).sum::<f64>() / 3.0);
    }
    if errors.is_empty() {
        return None;
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    errors.sort_by(f64::total_cmp);
    let p90 = errors[(errors.len() * 9 / 10).min(errors.len() - 1)];
    let median = errors[errors.len() / 2];
    Some(ColourError { mean, median, p90, pixels: errors.len() as u64 })
}

/// See [`flow_colour_error`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourError {
    /// Mean absolute difference, 8-bit levels (averaged over the channels).
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Pixels compared.
    pub pixels: u64,
}
