//! Synthetic single-image pairs (R2D2's): `a` is a crop of one rendered view, `b` the same
//! view warped by a random homography with photometric jitter; the flow is the homography.
//!
//! The homography acts about the centre of `a`'s crop: scale (log-uniform), a small rotation,
//! shear, perspective (the `w` term reaches `1 +- max_perspective` at the crop's edges) and a
//! translation. `b` samples the whole render, so zooming out shows the view's surroundings,
//! not black borders. Pixels of `a` showing sky have no flow, as in rendered pairs.

use rand::Rng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::city::City;
use crate::data::flow::{FlowCounts, NO_FLOW};
use crate::data::photometric::{JitterConfig, TintConfig, apply_linear_gains};
use crate::data::view::{ViewConfig, ViewPose, camera, first_view, render_view};
use crate::data::warp::{Homography, crop, inside, warp};
use ref_features::RgbImage;

/// The random homography and photometric change of synthetic pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticConfig {
    /// Largest scale change (log-uniform in `[1 / s, s]`), 1 to 4. Default 1.3.
    pub max_scale: f64,
    /// Largest rotation, degrees (uniform in `[-r, r]`), 0 to 180. Default 15 (no large
    /// rotations, as for rendered pairs).
    pub max_rotation_deg: f64,
    /// Largest shear (uniform in `[-s, s]`), 0 to 0.5. Default 0.1.
    pub max_shear: f64,
    /// Largest perspective: the homogeneous `w` varies by up to this much across half the
    /// crop, per axis, 0 to 0.5. Default 0.15.
    pub max_perspective: f64,
    /// Largest translation, as a fraction of the crop side (uniform per axis), 0 to 1.
    /// Default 0.1.
    pub max_translation: f64,
    /// Photometric jitter of `b`.
    pub jitter: JitterConfig,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            max_scale: 1.3,
            max_rotation_deg: 15.0,
            max_shear: 0.1,
            max_perspective: 0.15,
            max_translation: 0.1,
            jitter: JitterConfig::default(),
        }
    }
}

impl SyntheticConfig {
    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        let check = |field: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(TrainError::config(format!("synthetic.{field}"), format!("{v} is outside [{lo}, {hi}]")))
            }
        };
        check("max_scale", self.max_scale, 1.0, 4.0)?;
        check("max_rotation_deg", self.max_rotation_deg, 0.0, 180.0)?;
        check("max_shear", self.max_shear, 0.0, 0.5)?;
        check("max_perspective", self.max_perspective, 0.0, 0.5)?;
        check("max_translation", self.max_translation, 0.0, 1.0)?;
        self.jitter.validate("synthetic.jitter")
    }
}

/// What a synthetic pair is made of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SyntheticInfo {
    /// The city's seed.
    pub city_seed: u64,
    /// The rendered view.
    pub pose: ViewPose,
    /// Top-left pixel of `a`'s crop in the render.
    pub crop_a: [u32; 2],
    /// `b_from_a`: maps `a`'s pixel-index coordinates to `b`'s (the flow, before any rotation
    /// augmentation).
    pub b_from_a: Homography,
    /// Linear per-channel light gains of the view (its time-of-day tint; 1 when disabled).
    pub tint: [f32; 3],
    /// The flight conditions the view was rendered under (`None`: plain, unlit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conditions: Option<ref_conditions::Conditions>,
}

pub(crate) struct Synthetic {
    pub(crate) a: RgbImage,
    pub(crate) b: RgbImage,
    pub(crate) flow: Vec<[f32; 2]>,
    pub(crate) counts: FlowCounts,
    pub(crate) info: SyntheticInfo,
}

fn symmetric(rng: &mut Pcg64, max: f64) -> f64 {
    if max > 0.0 { rng.random_range(-max..=max) } else { 0.0 }
}

/// Draws the homography of a `width x height` crop: `b_from_centred_a`, mapping coordinates
/// relative to `a`'s crop centre onto `b`'s pixel-index coordinates.
pub(crate) fn draw_homography(cfg: &SyntheticConfig, width: u32, height: u32, rng: &mut Pcg64) -> Homography {
    let ln_scale = cfg.max_scale.ln();
    let scale = symmetric(rng, ln_scale).exp();
    let angle = symmetric(rng, cfg.max_rotation_deg);
    let shear = symmetric(rng, cfg.max_shear);
    let (half_w, half_h) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
    let px = symmetric(rng, cfg.max_perspective) / half_w;
    let py = symmetric(rng, cfg.max_perspective) / half_h;
    let tx = symmetric(rng, cfg.max_translation) * f64::from(width);
    let ty = symmetric(rng, cfg.max_translation) * f64::from(height);
    let centre_b = [(f64::from(width) - 1.0) / 2.0, (f64::from(height) - 1.0) / 2.0];
    Homography::translation(centre_b[0] + tx, centre_b[1] + ty)
        .then_after(&Homography::perspective(px, py))
        .then_after(&Homography::rotation_ccw(angle))
        .then_after(&Homography::linear(1.0, shear, 0.0, 1.0))
        .then_after(&Homography::linear(scale, 0.0, 0.0, scale))
}

/// The random streams of a synthetic pair.
pub(crate) struct SyntheticStreams {
    pub(crate) view: Pcg64,
    pub(crate) homography: Pcg64,
    pub(crate) jitter: Pcg64,
}

pub(crate) fn synthetic_pair(
    city: &City,
    city_seed: u64,
    view: &ViewConfig,
    cfg: &SyntheticConfig,
    tint: &TintConfig,
    look: Option<&ref_conditions::Conditions>,
    streams: &mut SyntheticStreams,
) -> Result<Synthetic, TrainError> {
    let view_rng = &mut streams.view;
    let pose = first_view(city, view, 0.0, view_rng)?;
    let gains = tint.draw(view_rng);
    let (cw, ch) = (view.crop_width, view.crop_height);
    let crop_a =
        [view_rng.random_range(0..=view.render_width - cw), view_rng.random_range(0..=view.render_height - ch)];
    let frame = render_view(city, view, &pose, &camera(view, &pose), look)?;
    let sky: Vec<bool> = frame.depth_m.iter().map(|&d| d <= 0.0 || d.is_nan()).collect();
    let mut source = RgbImage { width: frame.width, height: frame.height, data: frame.rgb };
    apply_linear_gains(&mut source, gains);

    // Source pixel-index coordinates of a's crop centre.
    let centre_a =
        [f64::from(crop_a[0]) + (f64::from(cw) - 1.0) / 2.0, f64::from(crop_a[1]) + (f64::from(ch) - 1.0) / 2.0];
    let b_from_centred = draw_homography(cfg, cw, ch, &mut streams.homography);
    let b_from_source = b_from_centred.then_after(&Homography::translation(-centre_a[0], -centre_a[1]));
    let source_from_b = b_from_source
        .inverse()
        .ok_or_else(|| TrainError::config("synthetic", format!("drew a singular homography {b_from_source:?}")))?;
    let mut b = warp(&source, cw, ch, &source_from_b);
    cfg.jitter.apply(&mut b, &mut streams.jitter);
    let a = crop(&source, crop_a[0], crop_a[1], cw, ch);

    let b_from_a = b_from_source.then_after(&Homography::translation(f64::from(crop_a[0]), f64::from(crop_a[1])));
    let mut counts = FlowCounts::default();
    let mut flow = Vec::with_capacity(cw as usize * ch as usize);
    for y in 0..ch {
        for x in 0..cw {
            if sky[(y + crop_a[1]) as usize * view.render_width as usize + (x + crop_a[0]) as usize] {
                counts.sky += 1;
                flow.push(NO_FLOW);
                continue;
            }
            match b_from_a.apply([f64::from(x), f64::from(y)]) {
                Some(q) if inside(q, cw, ch) => {
                    counts.valid += 1;
                    flow.push([q[0] as f32, q[1] as f32]);
                }
                _ => {
                    counts.out_of_view += 1;
                    flow.push(NO_FLOW);
                }
            }
        }
    }
    let info = SyntheticInfo { city_seed, pose, crop_a, b_from_a, tint: gains, conditions: look.cloned() };
    Ok(Synthetic { a, b, flow, counts, info })
}
