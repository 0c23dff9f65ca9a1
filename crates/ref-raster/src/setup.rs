//! Triangle setup: snap to fixed point, orient, build edge functions with the top-left rule,
//! the screen bounding box, and the attribute planes for perspective-correct interpolation.
//!
//! Fixed point: positions are snapped to 1/256 pixel ([`SUBPIXEL`]), as hardware does with 8
//! sub-pixel bits. Edge functions are exact 64-bit integers, so a sample on an edge shared by
//! two triangles is decided identically for both, and the top-left rule gives it to exactly
//! one of them: no cracks and no double coverage.
//!
//! Attributes: for every attribute `a`, `a / W` is affine in screen space, as is `1 / W`. Setup
//! stores both as planes `p(x, y) = c + dx (x - ox) + dy (y - oy)` about the first vertex
//! `(ox, oy)`, and the rasteriser recovers `a = p_a / p_{1/W}` (perspective-correct). Depth is
//! `W`, metres along the optical axis, and `1 / W` is what the depth buffer compares.

use crate::clip::{ATTRS, ClipVertex};

/// Sub-pixel steps per pixel (8 bits).
pub(crate) const SUBPIXEL: i64 = 256;

/// Planes: 1/W first, then each attribute divided by W.
pub(crate) const PLANES: usize = ATTRS + 1;

/// A triangle ready for rasterisation.
#[derive(Clone, Debug)]
pub(crate) struct Tri {
    /// Edge functions `E(X, Y) = a X + b Y + c` over fixed-point coordinates; a sample is
    /// inside when all three are >= 0 (the top-left bias is folded into `c`).
    pub edges: [[i64; 3]; 3],
    /// Pixel bounding box: x0, y0 inclusive, x1, y1 exclusive, clamped to the image.
    pub bbox: [i32; 4],
    /// Plane origin in pixels.
    pub origin: [f32; 2],
    /// `[c, dx, dy]` per plane: 1/W, then u/W, v/W, r/W, g/W, b/W, a/W, (n . l)/W.
    pub planes: [[f32; 3]; PLANES],
    /// Source mesh index.
    pub mesh: u32,
}

impl Tri {
    /// Whether the centre of pixel `(px, py)` is inside the triangle (the coverage rule).
    #[inline]
    pub fn covers_centre(&self, px: i32, py: i32) -> bool {
        let (fx, fy) = (i64::from(px) * SUBPIXEL + SUBPIXEL / 2, i64::from(py) * SUBPIXEL + SUBPIXEL / 2);
        self.edges.iter().fold(0i64, |acc, e| acc | (e[0] * fx + e[1] * fy + e[2])) >= 0
    }

    /// Evaluates plane `k` at pixel position `(x, y)`.
    #[inline]
    pub fn plane(&self, k: usize, x: f32, y: f32) -> f32 {
        let p = &self.planes[k];
        p[0] + p[1] * (x - self.origin[0]) + p[2] * (y - self.origin[1])
    }
}

/// Sets up a triangle whose vertices all have `W > 0` and lie inside the guard band, with
/// the first `planes` attribute planes (at most [`PLANES`]; the rest are zero: a depth-only
/// pass needs 1/W only). Returns `None` for triangles with zero area after snapping or no
/// pixel inside the image.
pub(crate) fn setup(v: &[ClipVertex; 3], mesh: u32, width: u32, height: u32, planes: usize) -> Option<Tri> {
    let mut fx = [0i64; 3];
    let mut fy = [0i64; 3];
    let mut inv_w = [0f64; 3];
    let mut ux = [0f64; 3];
    let mut uy = [0f64; 3];
    for k in 0..3 {
        let iw = 1.0 / f64::from(v[k].pos.z);
        inv_w[k] = iw;
        ux[k] = f64::from(v[k].pos.x) * iw;
        uy[k] = f64::from(v[k].pos.y) * iw;
        // Round to nearest, ties to even: one instruction, where `round` (ties away) is not.
        fx[k] = (f64::from(v[k].pos.x) * iw * SUBPIXEL as f64).round_ties_even() as i64;
        fy[k] = (f64::from(v[k].pos.y) * iw * SUBPIXEL as f64).round_ties_even() as i64;
    }
    let area2 = (fx[1] - fx[0]) * (fy[2] - fy[0]) - (fy[1] - fy[0]) * (fx[2] - fx[0]);
    if area2 == 0 {
        return None;
    }
    // Orient so that the area is positive (clockwise on screen, y down); the inside of every
    // edge is then where its function is positive.
    let order = if area2 > 0 { [0, 1, 2] } else { [0, 2, 1] };
    let px = order.map(|k| fx[k]);
    let py = order.map(|k| fy[k]);
    let iw = order.map(|k| inv_w[k]);
    let area2 = area2.abs();

    let to_px = |f: i64| f.div_euclid(SUBPIXEL) as i32;
    let x0 = to_px(*px.iter().min()?).max(0);
    let y0 = to_px(*py.iter().min()?).max(0);
    let x1 = (to_px(*px.iter().max()?) + 1).min(width as i32);
    let y1 = (to_px(*py.iter().max()?) + 1).min(height as i32);
    if x0 >= x1 || y0 >= y1 {
        return None;
    }

    let mut edges = [[0i64; 3]; 3];
    for i in 0..3 {
        let j = (i + 1) % 3;
        let a = py[i] - py[j];
        let b = px[j] - px[i];
        let mut c = -(a * px[i] + b * py[i]);
        // Top-left rule (y down, clockwise): a left edge goes up (a > 0), a top edge is
        // horizontal and goes right (a == 0, b > 0). Samples exactly on other edges are out.
        let top_left = a > 0 || (a == 0 && b > 0);
        if !top_left {
            c -= 1;
        }
        edges[i] = [a, b, c];
    }

    // Attribute planes, in f64 through the exact (unsnapped) projected vertices, so that depth
    // and UVs are those of the true triangle (snapping moves a vertex by up to 1/512 px,
    // which on a grazing surface would be centimetres of depth). Coverage uses the snapped
    // positions. A sliver whose exact area has another sign than the snapped one (or none)
    // takes its planes from the snapped positions instead.
    let (mut sx, mut sy) = (order.map(|k| ux[k]), order.map(|k| uy[k]));
    let mut exact_area = (sx[1] - sx[0]) * (sy[2] - sy[0]) - (sy[1] - sy[0]) * (sx[2] - sx[0]);
    let snapped_area = area2 as f64 / (SUBPIXEL * SUBPIXEL) as f64;
    if !(exact_area.is_finite() && exact_area > 0.25 * snapped_area) {
        sx = px.map(|f| f as f64 / SUBPIXEL as f64);
        sy = py.map(|f| f as f64 / SUBPIXEL as f64);
        exact_area = snapped_area;
    }
    let (e1x, e1y, e2x, e2y) = (sx[1] - sx[0], sy[1] - sy[0], sx[2] - sx[0], sy[2] - sy[0]);
    let inv_area = 1.0 / exact_area;
    let count = planes;
    let mut planes = [[0f32; 3]; PLANES];
    for (k, plane) in planes.iter_mut().enumerate().take(count) {
        let f = |n: usize| -> f64 {
            let src = order[n];
            if k == 0 { iw[n] } else { f64::from(v[src].attr[k - 1]) * iw[n] }
        };
        let (f0, f1, f2) = (f(0), f(1), f(2));
        let (d1, d2) = (f1 - f0, f2 - f0);
        let dx = (d1 * e2y - d2 * e1y) * inv_area;
        let dy = (d2 * e1x - d1 * e2x) * inv_area;
        *plane = [f0 as f32, dx as f32, dy as f32];
    }
    Some(Tri { edges, bbox: [x0, y0, x1, y1], origin: [sx[0] as f32, sy[0] as f32], planes, mesh })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn vert(x: f32, y: f32, w: f32, u: f32) -> ClipVertex {
        ClipVertex { pos: Vec3::new(x * w, y * w, w), attr: [u, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0] }
    }

    #[test]
    fn planes_reproduce_vertex_values() {
        let v = [vert(10.0, 10.0, 2.0, 0.0), vert(50.0, 12.0, 4.0, 1.0), vert(20.0, 60.0, 8.0, 0.5)];
        let Some(t) = setup(&v, 0, 100, 100, PLANES) else { panic!("triangle not visible") };
        for p in &v {
            let (x, y) = (p.pos.x / p.pos.z, p.pos.y / p.pos.z);
            let iw = t.plane(0, x, y);
            assert!((iw - 1.0 / p.pos.z).abs() < 1e-5);
            assert!((t.plane(1, x, y) / iw - p.attr[0]).abs() < 1e-4);
        }
    }

    #[test]
    fn edge_functions_are_positive_inside_for_both_windings() {
        let v = [vert(10.0, 10.0, 1.0, 0.0), vert(50.0, 12.0, 1.0, 0.0), vert(20.0, 60.0, 1.0, 0.0)];
        for tri in [v, [v[0], v[2], v[1]]] {
            let Some(t) = setup(&tri, 0, 100, 100, PLANES) else { panic!("triangle not visible") };
            let (x, y) = (25 * SUBPIXEL, 25 * SUBPIXEL);
            for e in t.edges {
                assert!(e[0] * x + e[1] * y + e[2] > 0);
            }
        }
    }
}
