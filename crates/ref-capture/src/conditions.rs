//! A flight under its conditions: the poses actually flown (altitude, offset, attitude
//! jitter) and the images developed through the light, the air and the camera.
//!
//! [`flown_poses`] is the one place a trajectory and its conditions become poses: rendering,
//! `poses.csv` and the ground truth all call it, so the truth uses the query's real camera.

use glam::{DMat3, DVec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use ref_conditions::Conditions;
use ref_raster::{Camera, Illumination, RasterConfig, SunLight, render_views, render_views_lit};

use crate::stream::Scenery;
use ref_rig::{DronePose, Trajectory};
use ref_sensor::{Exposure, Pinhole};

use crate::CaptureError;
use crate::dataset::sample_checked;
use crate::surface::SurfaceMap;

/// A standard normal draw clipped at 3 standard deviations (Box-Muller).
fn normal3(rng: &mut Pcg64Mcg) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()).clamp(-3.0, 3.0)
}

/// FNV-1a of a text, to key random streams by name.
pub(crate) fn key_of(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The poses of `trajectory` as flown under `conditions`: the planned poses
/// ([`sample_checked`]) shifted sideways by `lateral_offset_m` (to the right of the heading),
/// their height above the ground scaled by `altitude_ratio`, their heading turned by
/// `heading_offset_deg` (a crossing), and turned by random pitch, roll and yaw drawn per pose from `(seed, trajectory name, pose index)`. The same checks apply:
/// every flown pose must be inside the scene and above its surface.
pub fn flown_poses(
    trajectory: &Trajectory,
    conditions: &Conditions,
    surface: &SurfaceMap,
) -> Result<Vec<DronePose>, CaptureError> {
    let planned = sample_checked(trajectory, surface)?;
    let v = conditions.viewpoint;
    if v.is_planned() {
        return Ok(planned);
    }
    let what = format!("trajectory '{}' under conditions '{}'", trajectory.name, conditions.name);
    let stream = conditions.seed ^ key_of(&trajectory.name);
    planned
        .iter()
        .map(|p| {
            let h = p.heading_rad;
            let right = DVec3::new(h.sin(), 0.0, h.cos());
            let ground = |x: f64, z: f64| surface.ground(x, z);
            let g0 = ground(p.position.x, p.position.z).unwrap_or(0.0);
            let mut pos = p.position + right * v.lateral_offset_m;
            let g1 = ground(pos.x, pos.z).ok_or_else(|| {
                CaptureError::invalid(
                    &what,
                    format!("pose {} shifted by {} m leaves the scene's content", p.index, v.lateral_offset_m),
                )
            })?;
            pos.y = g1 + (p.position.y - g0) * v.altitude_ratio;
            if let Some(top) = surface.top_within(pos.x, pos.z, 2.0)
                && pos.y < top + 1.0
            {
                return Err(CaptureError::invalid(
                    &what,
                    format!("pose {} at ({:.1}, {:.1}, {:.1}) is inside the scene", p.index, pos.x, pos.y, pos.z),
                ));
            }
            let mut rng = Pcg64Mcg::seed_from_u64(stream ^ u64::from(p.index).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            let (dp, dr, dy) = (normal3(&mut rng), normal3(&mut rng), normal3(&mut rng));
            Ok(DronePose {
                position: pos,
                heading_rad: h + (v.heading_offset_deg + v.yaw_jitter_deg * dy).to_radians(),
                pitch_rad: (v.pitch_jitter_deg * dp).to_radians(),
                roll_rad: (v.roll_jitter_deg * dr).to_radians(),
                ..*p
            })
        })
        .collect()
}

/// The rasteriser's sunlight for `conditions` over a scene (`procedural`: the procedural
/// city), or `None` when the scene is not shaded.
pub fn sun_light(conditions: &Conditions, procedural: bool) -> Result<Option<SunLight>, CaptureError> {
    let light = &conditions.light;
    if !light.shades(procedural) {
        return Ok(None);
    }
    let d = light.direction_to_sun().map_err(|e| CaptureError::invalid("conditions", e.to_string()))?;
    let (sun_rgb, sky_rgb) = light.sun_and_sky_rgb();
    Ok(Some(SunLight {
        direction_to_sun: [d[0] as f32, d[1] as f32, d[2] as f32],
        sun_rgb,
        sky_rgb,
        shadows: light.shadows,
        ..SunLight::default()
    }))
}

/// One rendered view, developed: the stored 8-bit sRGB and the depth.
#[derive(Debug)]
pub struct Developed {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 8-bit sRGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis, metres (0 = sky); with lens distortion, warped with the
    /// colour.
    pub depth_m: Vec<f32>,
}

/// Renders `cameras` (one per view, with the drone's `velocity_m_s` in the world frame and a
/// noise key per view) and develops them under `conditions`. Plain conditions give the
/// rasteriser's frames unchanged. With lens distortion each view is rendered as a larger
/// pinhole canvas and warped (`ref_sensor::lens`).
pub fn render_developed(
    scene: &Scenery,
    raster: &RasterConfig,
    conditions: &Conditions,
    procedural: bool,
    views: &[(Camera, DVec3, String)],
) -> Result<Vec<Developed>, CaptureError> {
    let what = || format!("conditions '{}'", conditions.name);
    if conditions.renders_plain() {
        let cameras: Vec<Camera> = views.iter().map(|v| v.0).collect();
        return Ok(render_views(&*scene.view(&cameras)?, &cameras, raster)?
            .into_iter()
            .map(|f| Developed { width: f.width, height: f.height, rgb: f.rgb, depth_m: f.depth_m })
            .collect());
    }
    // The cameras rendered: the views', or their pinhole canvases (one warp map per camera
    // model: the views of a rig share theirs).
    let mut maps: Vec<ref_sensor::lens::WarpMap> = Vec::new();
    let mut rendered = Vec::with_capacity(views.len());
    let mut targets = Vec::with_capacity(views.len());
    for (camera, _, _) in views {
        let pin = Pinhole::of(camera);
        match &conditions.camera.distortion {
            None => {
                rendered.push(*camera);
                targets.push(None);
            }
            Some(l) => {
                let k = match maps
                    .iter()
                    .position(|m| m.pinhole == pin && (m.width, m.height) == (camera.width, camera.height))
                {
                    Some(k) => k,
                    None => {
                        maps.push(
                            ref_sensor::lens::WarpMap::new(&pin, camera.width, camera.height, l)
                                .map_err(|e| CaptureError::invalid(what(), e.to_string()))?,
                        );
                        maps.len() - 1
                    }
                };
                let (m, cpin) = (&maps[k], maps[k].canvas_pinhole);
                rendered.push(Camera {
                    width: m.canvas.0,
                    height: m.canvas.1,
                    cx_px: cpin.cx_px,
                    cy_px: cpin.cy_px,
                    ..*camera
                });
                targets.push(Some(k));
            }
        }
    }
    let sun = sun_light(conditions, procedural)?;
    let illum = Illumination { sun: sun.as_ref(), keep_linear: true };
    let frames = render_views_lit(&*scene.view(&rendered)?, &rendered, raster, &illum)?;
    use rayon::prelude::*;
    frames
        .into_par_iter()
        .zip(views.par_iter().zip(rendered.par_iter().zip(targets.par_iter())))
        .map(|(frame, ((_, velocity_m_s, key), (camera, target)))| {
            let Some(linear) = &frame.linear_rgb else {
                return Err(CaptureError::invalid("render", "the rasteriser returned no linear image"));
            };
            let camera_from_world: DMat3 = camera.world_from_camera.matrix3.transpose();
            let v = camera_from_world * *velocity_m_s;
            let exposure = Exposure {
                width: frame.width,
                height: frame.height,
                linear_rgb: linear,
                depth_m: &frame.depth_m,
                pinhole: Pinhole::of(camera),
                velocity_in_camera_m_s: [v.x, v.y, v.z],
                noise_seed: conditions.seed ^ key_of(key),
                lens: target.map(|k| &maps[k]),
            };
            let d = ref_sensor::develop(&exposure, &conditions.camera, &conditions.atmosphere)
                .map_err(|e| CaptureError::invalid(what(), e.to_string()))?;
            let depth_m = d.depth_m.unwrap_or_else(|| frame.depth_m.clone());
            Ok(Developed { width: d.width, height: d.height, rgb: d.rgb, depth_m })
        })
        .collect()
}

/// The drone's velocity at a pose: `speed_m_s` along its heading (body +X), world frame.
pub fn velocity_m_s(pose: &DronePose, speed_m_s: f64) -> DVec3 {
    DVec3::new(pose.heading_rad.cos(), 0.0, -pose.heading_rad.sin()) * speed_m_s
}
