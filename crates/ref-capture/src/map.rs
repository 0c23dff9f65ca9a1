//! A top-down map of the scene with the trajectories drawn on it, like the paper's trajectory
//! figure: the scene rendered from above with [`top_down_camera`] and lightened, each track as
//! an outlined polyline with a dot per pose, a start marker with an arrow along the first
//! heading, image indices of every n-th pose (DejaVu Sans, through `ref-figures`), and a
//! legend with a scale bar. Image x is world +X, image y is world +Z (up on the map = world
//! -Z). Drawing uses tiny-skia and resvg and is deterministic: the same inputs give the same
//! PNG bytes.

use glam::{DVec2, DVec3};
use ref_raster::{Camera, MAX_IMAGE_SIDE, RasterConfig};

use crate::stream::Scenery;
use ref_rig::DronePose;
use ref_scene::Bounds;
use tiny_skia::{FillRule, IntSize, LineCap, LineJoin, Paint, Path, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::CaptureError;
use crate::surface::top_down_camera;

/// One trajectory drawn on the map.
#[derive(Clone, Copy, Debug)]
pub struct MapTrack<'a> {
    /// Name shown in the legend (e.g. "brown (reference)").
    pub name: &'a str,
    /// Line colour, sRGB.
    pub rgb: [u8; 3],
    /// Poses in order.
    pub poses: &'a [DronePose],
    /// The image_index shown for each pose (same length as poses).
    pub image_indices: &'a [u32],
    /// Label every n-th pose (and the first and last); 0 = label none.
    pub label_every: u32,
}

/// Map options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapConfig {
    /// Longer side of the picture, pixels (default 1600).
    pub max_side_px: u32,
    /// Samples per pixel for the scene render: 1, 2, 4, 8 or 16 (default 4).
    pub samples: u32,
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig { max_side_px: 1600, samples: 4 }
    }
}

const DARK: [u8; 3] = [25, 25, 25];
const WHITE: [u8; 3] = [255, 255, 255];
const SKY: [u8; 3] = [215, 215, 215];
/// Percent of the way from each background pixel towards white.
const LIGHTEN_PERCENT: u32 = 35;
/// Font pixels per glyph pixel.
const TEXT_SCALE_PX: f32 = 2.0;
/// Where each track's labels go from their pose (image x, y), cycled over the tracks:
/// above-left, below-right, above-right, below-left.
const LABEL_DIRECTIONS: [(f32, f32); 4] = [(-1.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0)];

/// Renders the scene from above and draws the tracks; returns PNG bytes (8-bit RGBA).
pub fn draw_map(
    scene: &Scenery,
    bounds: &Bounds,
    tracks: &[MapTrack<'_>],
    config: &MapConfig,
) -> Result<Vec<u8>, CaptureError> {
    draw_map_over(scene, bounds, tracks, config, None)
}

/// A per-cell score drawn under the tracks: `nx * nz` values in 0..1 over the scene's bounds
/// (as [`crate::plan::content_scores`] gives for a height map), tinted from magenta (0)
/// through grey to green (1).
#[derive(Clone, Copy, Debug)]
pub struct ScoreLayer<'a> {
    /// The scores, row-major (rows along +Z).
    pub scores: &'a [f32],
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub nz: usize,
}

/// Weight of the score tint over the scene.
const SCORE_TINT_PERCENT: f32 = 45.0;

fn score_tint(score: f32) -> [f32; 3] {
    let t = score.clamp(0.0, 1.0);
    // magenta (poor) -> green (rich)
    [200.0 * (1.0 - t) + 40.0 * t, 40.0 * (1.0 - t) + 190.0 * t, 200.0 * (1.0 - t) + 60.0 * t]
}

/// [`draw_map`] with an optional score drawn under the tracks.
pub fn draw_map_over(
    scene: &Scenery,
    bounds: &Bounds,
    tracks: &[MapTrack<'_>],
    config: &MapConfig,
    layer: Option<ScoreLayer<'_>>,
) -> Result<Vec<u8>, CaptureError> {
    validate(tracks, config)?;
    if let Some(l) = layer
        && (l.nx == 0 || l.nz == 0 || l.scores.len() != l.nx * l.nz)
    {
        return Err(CaptureError::invalid(
            "map",
            format!("score layer of {} values for {}x{}", l.scores.len(), l.nx, l.nz),
        ));
    }
    let camera = top_down_camera(bounds, config.max_side_px);
    let frame = scene.render_picture(&camera, &RasterConfig { samples: config.samples, ..RasterConfig::default() })?;
    let mut rgba = Vec::with_capacity(frame.rgb.len() / 3 * 4);
    let (w, h) = (frame.width as usize, frame.height as usize);
    for (k, (px, &depth_m)) in frame.rgb.chunks_exact(3).zip(&frame.depth_m).enumerate() {
        let lit = |v: u8| (u32::from(v) + ((255 - u32::from(v)) * LIGHTEN_PERCENT + 50) / 100) as u8;
        let mut rgb = if depth_m > 0.0 { [lit(px[0]), lit(px[1]), lit(px[2])] } else { SKY };
        if let Some(l) = layer
            && depth_m > 0.0
        {
            let (x, y) = (k % w, k / w);
            let (i, j) = ((x * l.nx / w.max(1)).min(l.nx - 1), (y * l.nz / h.max(1)).min(l.nz - 1));
            let tint = score_tint(l.scores[j * l.nx + i]);
            let a = SCORE_TINT_PERCENT / 100.0;
            for c in 0..3 {
                rgb[c] = (f32::from(rgb[c]) * (1.0 - a) + tint[c] * a).round().clamp(0.0, 255.0) as u8;
            }
        }
        rgba.extend_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
    }
    let mut pixmap = IntSize::from_wh(frame.width, frame.height)
        .and_then(|size| Pixmap::from_vec(rgba, size))
        .ok_or_else(|| CaptureError::invalid("map", format!("{}x{} picture", frame.width, frame.height)))?;
    let mut points = Vec::with_capacity(tracks.len());
    for track in tracks {
        points.push(project_track(&camera, track)?);
    }
    // Lines of every track first, then start markers, then labels, so text stays readable.
    for (track, pts) in tracks.iter().zip(&points) {
        draw_line(&mut pixmap, pts, track.rgb);
        for &(x, y) in pts {
            fill_and_stroke(&mut pixmap, PathBuilder::from_circle(x, y, 2.5), track.rgb, 1.0);
        }
    }
    for (track, pts) in tracks.iter().zip(&points) {
        if let (Some(first), Some(&start)) = (track.poses.first(), pts.first()) {
            draw_start(&mut pixmap, &camera, first, start, track.rgb);
        }
    }
    for (k, (track, pts)) in tracks.iter().zip(&points).enumerate() {
        draw_labels(&mut pixmap, track, pts, LABEL_DIRECTIONS[k % LABEL_DIRECTIONS.len()]);
    }
    let px_per_m = f64::from(camera.width) / f64::from(bounds.size().x).max(1e-3);
    draw_legend(&mut pixmap, tracks, px_per_m);
    pixmap.encode_png().map_err(|e| CaptureError::invalid("map", format!("PNG encoding failed: {e}")))
}

fn validate(tracks: &[MapTrack<'_>], config: &MapConfig) -> Result<(), CaptureError> {
    if config.max_side_px == 0 || config.max_side_px > MAX_IMAGE_SIDE {
        let problem = format!("max_side_px {} is outside 1..={MAX_IMAGE_SIDE}", config.max_side_px);
        return Err(CaptureError::invalid("map config", problem));
    }
    if !matches!(config.samples, 1 | 2 | 4 | 8 | 16) {
        let problem = format!("samples {} is not one of 1, 2, 4, 8, 16", config.samples);
        return Err(CaptureError::invalid("map config", problem));
    }
    for track in tracks {
        let what = format!("map track {}", track.name);
        if track.image_indices.len() != track.poses.len() {
            let problem = format!("{} image indices for {} poses", track.image_indices.len(), track.poses.len());
            return Err(CaptureError::invalid(what, problem));
        }
        if let Some(i) = track.poses.iter().position(|p| !(p.position.is_finite() && p.heading_rad.is_finite())) {
            return Err(CaptureError::invalid(what, format!("pose {i} has a non-finite position or heading")));
        }
    }
    Ok(())
}

/// Pixel positions of the track's poses.
fn project_track(camera: &Camera, track: &MapTrack<'_>) -> Result<Vec<(f32, f32)>, CaptureError> {
    let mut pts = Vec::with_capacity(track.poses.len());
    for (i, pose) in track.poses.iter().enumerate() {
        let (u_px, v_px, _) = camera.project(pose.position.as_vec3()).ok_or_else(|| {
            CaptureError::invalid(format!("map track {}", track.name), format!("pose {i} is above the map camera"))
        })?;
        pts.push((u_px as f32, v_px as f32));
    }
    Ok(pts)
}

fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    paint.anti_alias = true;
    paint
}

fn stroke(pixmap: &mut Pixmap, path: &Path, rgb: [u8; 3], width_px: f32) {
    let stroke = Stroke { width: width_px, line_cap: LineCap::Round, line_join: LineJoin::Round, ..Stroke::default() };
    pixmap.stroke_path(path, &paint(rgb, 255), &stroke, Transform::identity(), None);
}

/// Fills a closed shape in `rgb` and outlines it in dark.
fn fill_and_stroke(pixmap: &mut Pixmap, path: Option<Path>, rgb: [u8; 3], outline_px: f32) {
    if let Some(path) = path {
        pixmap.fill_path(&path, &paint(rgb, 255), FillRule::Winding, Transform::identity(), None);
        stroke(pixmap, &path, DARK, outline_px);
    }
}

fn fill_rect(pixmap: &mut Pixmap, x: f32, y: f32, w: f32, h: f32, rgb: [u8; 3], alpha: u8) {
    if let Some(rect) = Rect::from_xywh(x, y, w, h) {
        let mut paint = paint(rgb, alpha);
        paint.anti_alias = false;
        pixmap.fill_rect(rect, &paint, Transform::identity(), None);
    }
}

/// A 3 px line in `rgb` over a 5 px dark outline.
fn draw_line(pixmap: &mut Pixmap, pts: &[(f32, f32)], rgb: [u8; 3]) {
    let mut builder = PathBuilder::new();
    for (i, &(x, y)) in pts.iter().enumerate() {
        if i == 0 { builder.move_to(x, y) } else { builder.line_to(x, y) }
    }
    if let Some(path) = builder.finish() {
        stroke(pixmap, &path, DARK, 5.0);
        stroke(pixmap, &path, rgb, 3.0);
    }
}

/// A ringed circle at the first pose and an arrow along its heading.
fn draw_start(pixmap: &mut Pixmap, camera: &Camera, pose: &DronePose, start: (f32, f32), rgb: [u8; 3]) {
    let forward_in_world = DVec3::new(pose.heading_rad.cos(), 0.0, -pose.heading_rad.sin());
    let ahead = camera.project((pose.position + forward_in_world).as_vec3());
    let s = DVec2::new(f64::from(start.0), f64::from(start.1));
    if let Some(d) = ahead.and_then(|(u, v, _)| (DVec2::new(u, v) - s).try_normalize()) {
        let at = |along: f64, across: f64| {
            let p = s + d * along + d.perp() * across;
            (p.x as f32, p.y as f32)
        };
        let (shaft, base) = (at(6.0, 0.0), at(13.0, 0.0));
        draw_line(pixmap, &[shaft, base], rgb);
        let mut arrow = PathBuilder::new();
        let (tip, left, right) = (at(26.0, 0.0), at(12.0, -7.0), at(12.0, 7.0));
        arrow.move_to(tip.0, tip.1);
        arrow.line_to(left.0, left.1);
        arrow.line_to(right.0, right.1);
        arrow.close();
        fill_and_stroke(pixmap, arrow.finish(), rgb, 1.5);
    }
    fill_and_stroke(pixmap, PathBuilder::from_circle(start.0, start.1, 6.5), rgb, 2.0);
    fill_and_stroke(pixmap, PathBuilder::from_circle(start.0, start.1, 2.5), WHITE, 1.0);
}

/// Image indices of every `label_every`-th pose and the last, on white boxes, offset along
/// `direction` from the pose.
fn draw_labels(pixmap: &mut Pixmap, track: &MapTrack<'_>, pts: &[(f32, f32)], direction: (f32, f32)) {
    if track.label_every == 0 {
        return;
    }
    let last = pts.len().saturating_sub(1);
    for (i, (&(u, v), index)) in pts.iter().zip(track.image_indices).enumerate() {
        if i % track.label_every as usize != 0 && i != last {
            continue;
        }
        let text = index.to_string();
        let (w, h) = (text_width_px(&text), 7.0 * TEXT_SCALE_PX);
        let x = if direction.0 < 0.0 { u - 7.0 - w } else { u + 7.0 };
        let y = if direction.1 < 0.0 { v - 7.0 - h } else { v + 7.0 };
        let x = x.min(pixmap.width() as f32 - w - 3.0).max(3.0);
        let y = y.min(pixmap.height() as f32 - h - 3.0).max(3.0);
        fill_rect(pixmap, x - 2.0, y - 2.0, w + 4.0, h + 4.0, WHITE, 220);
        draw_text(pixmap, x, y, &text, DARK);
    }
}

/// The legend in the top-left corner: a swatch and name per track, a scale bar, "up = -Z".
fn draw_legend(pixmap: &mut Pixmap, tracks: &[MapTrack<'_>], px_per_m: f64) {
    let (pad, row_h, swatch_w) = (6.0, 7.0 * TEXT_SCALE_PX + 6.0, 24.0);
    let bar_m = round_length_m(f64::from(pixmap.width()) / px_per_m / 5.0);
    let bar_px = (bar_m * px_per_m) as f32;
    let bar_label = format!("{} m", format!("{bar_m:.3}").trim_end_matches('0').trim_end_matches('.'));
    let note = "up = -Z";
    let names: Vec<String> = tracks.iter().map(|t| t.name.to_owned()).collect();
    let inner_w = names
        .iter()
        .map(|n| swatch_w + 6.0 + text_width_px(n))
        .fold(bar_px + 8.0 + text_width_px(&bar_label), f32::max)
        .max(text_width_px(note));
    let rows = names.len() as f32 + 2.0;
    let (x0, y0) = (8.0, 8.0);
    let (w, h) = (inner_w + 2.0 * pad, rows * row_h - 6.0 + 2.0 * pad);
    fill_rect(pixmap, x0, y0, w, h, DARK, 255);
    fill_rect(pixmap, x0 + 1.0, y0 + 1.0, w - 2.0, h - 2.0, WHITE, 240);
    let (x, mut y) = (x0 + pad, y0 + pad);
    for (track, name) in tracks.iter().zip(&names) {
        fill_rect(pixmap, x, y + 2.0, swatch_w, 10.0, DARK, 255);
        fill_rect(pixmap, x + 1.0, y + 3.0, swatch_w - 2.0, 8.0, track.rgb, 255);
        draw_text(pixmap, x + swatch_w + 6.0, y, name, DARK);
        y += row_h;
    }
    fill_rect(pixmap, x, y + 4.0, bar_px, 6.0, DARK, 255);
    fill_rect(pixmap, x + bar_px / 2.0, y + 5.0, bar_px / 2.0 - 1.0, 4.0, WHITE, 255);
    draw_text(pixmap, x + bar_px + 8.0, y, &bar_label, DARK);
    draw_text(pixmap, x, y + row_h, note, DARK);
}

/// The length of 1, 2 or 5 times a power of ten nearest (in ratio) to `target_m`.
fn round_length_m(target_m: f64) -> f64 {
    let target_m = target_m.max(1e-3);
    let decade_m = 10f64.powf(target_m.log10().floor());
    let off = |l: &f64| (l / target_m).ln().abs();
    [1.0, 2.0, 5.0, 10.0].map(|f| f * decade_m).into_iter().min_by(|a, b| off(a).total_cmp(&off(b))).unwrap_or(decade_m)
}

fn text_width_px(text: &str) -> f32 {
    ref_figures::text_width_px(text, TEXT_SCALE_PX)
}

/// Draws `text` with the 5x7 font at the map's text scale, top-left corner at `(x, y)`.
fn draw_text(pixmap: &mut Pixmap, x: f32, y: f32, text: &str, rgb: [u8; 3]) {
    ref_figures::draw_text(pixmap, x, y, text, TEXT_SCALE_PX, rgb);
}

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use ref_scene::{Material, Mesh, Scene};

    use super::*;

    /// A 100 m green ground quad at y = 0 and its bounds.
    fn ground() -> (Scenery, Bounds) {
        let mut scene = Scene::default();
        scene.materials.push(Material {
            unlit: true,
            base_color_factor: glam::Vec4::new(0.1, 0.5, 0.1, 1.0),
            ..Material::default()
        });
        scene.meshes.push(Mesh {
            positions: vec![
                Vec3::new(-50.0, 0.0, -50.0),
                Vec3::new(50.0, 0.0, -50.0),
                Vec3::new(50.0, 0.0, 50.0),
                Vec3::new(-50.0, 0.0, 50.0),
            ],
            triangles: vec![[0, 2, 1], [0, 3, 2]],
            ..Mesh::default()
        });
        let bounds = Bounds { min: Vec3::new(-50.0, 0.0, -50.0), max: Vec3::new(50.0, 0.0, 50.0) };
        (ref_raster::RasterScene::new(&scene).unwrap_or_else(|e| panic!("scene: {e}")).into(), bounds)
    }

    /// Poses along +X in the lower half of the map (away from the legend), heading +X.
    fn poses() -> Vec<DronePose> {
        (0..9u32)
            .map(|i| DronePose {
                index: i,
                distance_m: f64::from(i) * 5.0,
                position: DVec3::new(-20.0 + f64::from(i) * 5.0, 30.0, 25.0),
                pitch_rad: 0.0,
                roll_rad: 0.0,
                heading_rad: 0.0,
            })
            .collect()
    }

    fn track<'a>(poses: &'a [DronePose], indices: &'a [u32], label_every: u32) -> MapTrack<'a> {
        MapTrack { name: "red (test)", rgb: [220, 30, 30], poses, image_indices: indices, label_every }
    }

    fn config() -> MapConfig {
        MapConfig { max_side_px: 256, samples: 1 }
    }

    #[test]
    fn map_decodes_with_size_and_shows_the_track_colour_at_a_pose() {
        let (scene, bounds) = ground();
        let (poses, indices) = (poses(), (0..9).collect::<Vec<u32>>());
        let png =
            draw_map(&scene, &bounds, &[track(&poses, &indices, 0)], &config()).unwrap_or_else(|e| panic!("map: {e}"));
        let image = tiny_skia::Pixmap::decode_png(&png).unwrap_or_else(|e| panic!("decode: {e}"));
        assert_eq!((image.width(), image.height()), (256, 256));
        let pixel = |x: u32, y: u32| {
            let p = image.pixel(x, y).unwrap_or_else(|| panic!("({x}, {y}) outside")).demultiply();
            [p.red(), p.green(), p.blue()]
        };
        let camera = top_down_camera(&bounds, 256);
        let (u, v, _) = camera.project(poses[5].position.as_vec3()).unwrap_or_else(|| panic!("pose not projected"));
        assert_eq!(pixel(u as u32, v as u32), [220, 30, 30]);
        // Far from the track and the legend: the lightened ground.
        let ground = pixel(200, 40);
        assert!(ground[1] > ground[0] + 40 && ground[0] > 80, "ground {ground:?}");
    }

    #[test]
    fn invalid_tracks_and_configs_are_errors() {
        let (scene, bounds) = ground();
        let poses = poses();
        let short = [0u32, 1];
        let result = draw_map(&scene, &bounds, &[track(&poses, &short, 1)], &config());
        assert!(matches!(result, Err(CaptureError::Invalid { ref what, .. }) if what == "map track red (test)"));
        for bad in [MapConfig { max_side_px: 0, samples: 1 }, MapConfig { max_side_px: 64, samples: 3 }] {
            assert!(matches!(draw_map(&scene, &bounds, &[], &bad), Err(CaptureError::Invalid { .. })));
        }
        // No poses: legend only.
        assert!(draw_map(&scene, &bounds, &[track(&[], &[], 1)], &config()).is_ok());
    }

    #[test]
    fn same_inputs_give_identical_bytes() {
        let (scene, bounds) = ground();
        let (poses, indices) = (poses(), (100..109).collect::<Vec<u32>>());
        let other: Vec<DronePose> =
            poses.iter().map(|p| DronePose { position: p.position - DVec3::Z * 10.0, ..*p }).collect();
        let tracks = [
            track(&poses, &indices, 3),
            MapTrack { name: "yellow", rgb: [240, 200, 0], poses: &other, ..track(&poses, &indices, 2) },
        ];
        let a = draw_map(&scene, &bounds, &tracks, &config()).unwrap_or_else(|e| panic!("map: {e}"));
        let b = draw_map(&scene, &bounds, &tracks, &config()).unwrap_or_else(|e| panic!("map: {e}"));
        assert!(a == b, "two renders differ");
    }

    #[test]
    fn glyphs_differ_and_are_not_blank() {
        let draw = |text: &str| {
            let mut pixmap = Pixmap::new(24, 20).unwrap_or_else(|| panic!("pixmap"));
            pixmap.fill(tiny_skia::Color::WHITE);
            draw_text(&mut pixmap, 2.0, 2.0, text, DARK);
            pixmap.data().to_vec()
        };
        let (zero, one) = (draw("0"), draw("1"));
        let dark = |d: &[u8]| d.chunks(4).filter(|p| p[0] < 128).count();
        assert!(dark(&zero) > 0 && dark(&one) > 0);
        assert_ne!(zero, one);
        // Real letters: lower case is not upper case.
        assert_ne!(draw("a"), draw("A"));
    }

    #[test]
    fn scale_bar_lengths_are_round() {
        for (target, want) in
            [(20.0, 20.0), (120.0, 100.0), (160.0, 200.0), (350.0, 500.0), (800.0, 1000.0), (0.3, 0.2)]
        {
            assert!((round_length_m(target) - want).abs() < 1e-9, "{target} -> {}", round_length_m(target));
        }
    }
}
