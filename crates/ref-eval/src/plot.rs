//! The recall-versus-angle plot: Recall@1 of one or several methods per yaw angle with its
//! 95 % interval as an error bar (each method's points shifted a few pixels sideways so the
//! bars of several methods do not cover each other), axes, grid, legend (with each method's
//! mean) and labels in the project's bitmap font.

use std::path::Path;

use ref_figures::font::{draw_text, text_width_px};
use tiny_skia::{Color, LineCap, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::EvalError;
use crate::run::EvalResult;

const W: u32 = 1000;
const H: u32 = 620;
const LEFT: f32 = 90.0;
const RIGHT: f32 = 260.0;
const TOP: f32 = 70.0;
const BOTTOM: f32 = 90.0;
const TEXT: f32 = 2.0;
const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

fn paint(rgb: [u8; 3]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
    p.anti_alias = true;
    p
}

fn line(pm: &mut Pixmap, pts: &[(f32, f32)], rgb: [u8; 3], width: f32) {
    let mut b = PathBuilder::new();
    for (i, &(x, y)) in pts.iter().enumerate() {
        if i == 0 { b.move_to(x, y) } else { b.line_to(x, y) }
    }
    if let Some(path) = b.finish() {
        let s = Stroke { width, line_cap: LineCap::Round, ..Stroke::default() };
        pm.stroke_path(&path, &paint(rgb), &s, Transform::identity(), None);
    }
}

fn dot(pm: &mut Pixmap, x: f32, y: f32, r: f32, rgb: [u8; 3]) {
    if let Some(c) = PathBuilder::from_circle(x, y, r) {
        pm.fill_path(&c, &paint(rgb), tiny_skia::FillRule::Winding, Transform::identity(), None);
    }
}

/// A vertical error bar from `y_lo` to `y_hi` with caps.
fn error_bar(pm: &mut Pixmap, x: f32, y_lo: f32, y_hi: f32, rgb: [u8; 3]) {
    line(pm, &[(x, y_lo), (x, y_hi)], rgb, 1.5);
    for y in [y_lo, y_hi] {
        line(pm, &[(x - 4.0, y), (x + 4.0, y)], rgb, 1.5);
    }
}

/// Sideways shift of method `m` of `count`, pixels: 5 px apart, centred on the tick.
fn dodge(m: usize, count: usize) -> f32 {
    (m as f32 - (count.saturating_sub(1)) as f32 / 2.0) * 5.0
}

/// Draws Recall@1 against yaw for each result, with 95 % intervals where the results have
/// them; returns PNG bytes.
pub fn recall_plot(results: &[EvalResult], title: &str) -> Result<Vec<u8>, EvalError> {
    let mut pm = Pixmap::new(W, H).ok_or_else(|| EvalError::Config("plot size".into()))?;
    pm.fill(Color::WHITE);
    let mut angles: Vec<f64> =
        results.iter().flat_map(|r| r.rows.iter().filter_map(|x| x.label.parse::<f64>().ok())).collect();
    angles.sort_by(f64::total_cmp);
    angles.dedup();
    if angles.is_empty() {
        return Err(EvalError::Config("no per-angle results to plot (pooled protocol?)".into()));
    }
    let (x0, x1, y0, y1) = (LEFT, W as f32 - RIGHT, TOP, H as f32 - BOTTOM);
    let xs = |k: usize| {
        if angles.len() == 1 {
            (x0 + x1) / 2.0
        } else {
            x0 + 20.0 + (x1 - x0 - 40.0) * k as f32 / (angles.len() - 1) as f32
        }
    };
    let ys = |v: f64| y1 - (y1 - y0) * (v as f32 / 100.0);
    let dark = [30, 30, 30];
    for t in (0..=100).step_by(20) {
        let y = ys(t as f64);
        line(&mut pm, &[(x0, y), (x1, y)], [225, 225, 225], 1.0);
        let label = format!("{t}");
        draw_text(&mut pm, x0 - 12.0 - text_width_px(&label, TEXT), y - 7.0, &label, TEXT, dark);
    }
    line(&mut pm, &[(x0, y0), (x0, y1), (x1, y1)], dark, 2.0);
    for (k, a) in angles.iter().enumerate() {
        let x = xs(k);
        line(&mut pm, &[(x, y1), (x, y1 + 6.0)], dark, 2.0);
        let label = format!("{a}");
        draw_text(&mut pm, x - text_width_px(&label, TEXT) / 2.0, y1 + 14.0, &label, TEXT, dark);
    }
    let xl = "YAW OFFSET OF THE REFERENCE CAMERA (DEGREES)";
    draw_text(&mut pm, (x0 + x1 - text_width_px(xl, TEXT)) / 2.0, y1 + 50.0, xl, TEXT, dark);
    let yl = if results.iter().any(|r| r.rows.iter().any(|x| x.recall_at_ci95.contains_key(&1))) {
        "RECALL@1 (%), BARS: 95% INTERVAL"
    } else {
        "RECALL@1 (%)"
    };
    draw_text(&mut pm, 12.0, y0 - 30.0, yl, TEXT, dark);
    draw_text(&mut pm, (W as f32 - text_width_px(title, 3.0)) / 2.0, 14.0, title, 3.0, dark);
    for (m, r) in results.iter().enumerate() {
        let rgb = PALETTE[m % PALETTE.len()];
        let shift = dodge(m, results.len());
        let mut pts: Vec<(f32, f32)> = Vec::new();
        for row in &r.rows {
            let Some(k) = row.label.parse::<f64>().ok().and_then(|a| angles.iter().position(|&b| b == a)) else {
                continue;
            };
            let Some(&v) = row.recall_at.get(&1) else { continue };
            let x = xs(k) + shift;
            if let Some(ci) = row.recall_at_ci95.get(&1) {
                error_bar(&mut pm, x, ys(ci.lo), ys(ci.hi), rgb);
            }
            pts.push((x, ys(v)));
        }
        line(&mut pm, &pts, rgb, 3.0);
        for &(x, y) in &pts {
            dot(&mut pm, x, y, 5.0, rgb);
        }
        let ly = y0 + 10.0 + 34.0 * m as f32;
        let lx = x1 + 24.0;
        line(&mut pm, &[(lx, ly + 7.0), (lx + 30.0, ly + 7.0)], rgb, 3.0);
        dot(&mut pm, lx + 15.0, ly + 7.0, 5.0, rgb);
        let mean = r
            .rows
            .iter()
            .find(|x| x.label == "mean")
            .and_then(|x| x.recall_at.get(&1))
            .map_or(String::new(), |v| format!(" {v:.1}"));
        let name: String = r.method.chars().take(12).collect();
        draw_text(&mut pm, lx + 40.0, ly, &format!("{name}{mean}"), TEXT, dark);
    }
    if let Some(rect) = Rect::from_xywh(x1 + 14.0, y0 - 4.0, RIGHT - 24.0, 34.0 * results.len() as f32 + 14.0) {
        let path = PathBuilder::from_rect(rect);
        pm.stroke_path(
            &path,
            &paint([160, 160, 160]),
            &Stroke { width: 1.0, ..Stroke::default() },
            Transform::identity(),
            None,
        );
    }
    let rgb: Vec<u8> = pm.data().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    ref_dataset_format::image::encode_png_rgb8(&rgb, W, H).map_err(EvalError::Config)
}

/// Writes the plot of `results` to `path`.
pub fn write_recall_plot(path: &Path, results: &[EvalResult], title: &str) -> Result<(), EvalError> {
    crate::report::write_atomic(path, &recall_plot(results, title)?)
}
