//! Homogeneous clipping. Vertices are `(X, Y, W)` with `X = fx * x + cx * z`,
//! `Y = fy * y + cy * z`, `W = z` for a camera-frame point `(x, y, z)`, so the pixel position
//! is `(X / W, Y / W)` and depth is `W`. Triangles are clipped against the near and far
//! planes and against a guard band around the image (so that fixed-point coordinates stay in
//! range); triangles wholly outside the image or the depth range are rejected first.

use glam::Vec3;

/// Guard band around the image, in pixels: geometry inside it is rasterised without clipping.
pub(crate) const GUARD_BAND_PX: f32 = 4096.0;

/// Interpolated attributes: u, v, r, g, b, a, and the clamped cosine `max(0, n . l)` of a
/// lit render (0 otherwise; see `crate::light`).
pub(crate) const ATTRS: usize = 7;

/// A clip-space vertex with its attributes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ClipVertex {
    pub pos: Vec3,
    pub attr: [f32; ATTRS],
}

/// The six planes as `(a, b, c, d)` with distance `a X + b Y + c W + d` (inside >= 0).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Planes {
    /// Near, far, then the guard band's left, right, top, bottom.
    clip: [[f32; 4]; 6],
    /// Near, far, then the image's left, right, top, bottom.
    reject: [[f32; 4]; 6],
}

impl Planes {
    pub fn new(width: u32, height: u32, near: f32, far: f32) -> Planes {
        let (w, h, g) = (width as f32, height as f32, GUARD_BAND_PX);
        Planes {
            clip: [
                [0.0, 0.0, 1.0, -near],
                [0.0, 0.0, -1.0, far],
                [1.0, 0.0, g, 0.0],
                [-1.0, 0.0, w + g, 0.0],
                [0.0, 1.0, g, 0.0],
                [0.0, -1.0, h + g, 0.0],
            ],
            reject: [
                [0.0, 0.0, 1.0, -near],
                [0.0, 0.0, -1.0, far],
                [1.0, 0.0, 0.0, 0.0],
                [-1.0, 0.0, w, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, -1.0, h, 0.0],
            ],
        }
    }

    #[inline]
    fn distance(p: &[f32; 4], v: Vec3) -> f32 {
        p[0] * v.x + p[1] * v.y + p[2] * v.z + p[3]
    }

    /// Outcodes of a vertex: bits 0-5 are the clip planes it is outside of, bits 8-13 the
    /// reject planes.
    #[inline]
    pub fn outcode(&self, v: Vec3) -> u16 {
        let mut code = 0u16;
        for i in 0..6 {
            if Self::distance(&self.clip[i], v) < 0.0 {
                code |= 1 << i;
            }
            if Self::distance(&self.reject[i], v) < 0.0 {
                code |= 1 << (8 + i);
            }
        }
        code
    }

    /// Whether all eight corners of a box (given as clip-space points) lie outside one of the
    /// reject planes.
    pub fn rejects_all(&self, points: &[Vec3]) -> bool {
        self.reject.iter().any(|p| points.iter().all(|&v| Self::distance(p, v) < 0.0))
    }

    /// Clips a triangle against the clip planes named in `planes_mask` (bits 0-5), writing the
    /// resulting convex polygon into `out` (cleared first). Intersections are always computed
    /// from the inside vertex of an edge, so an edge shared by two triangles is cut at the
    /// same point in both (no cracks along clip planes).
    pub fn clip(&self, tri: &[ClipVertex; 3], planes_mask: u16, out: &mut Vec<ClipVertex>) {
        out.clear();
        out.extend_from_slice(tri);
        let mut scratch: Vec<ClipVertex> = Vec::with_capacity(12);
        for (i, plane) in self.clip.iter().enumerate() {
            if planes_mask & (1 << i) == 0 {
                continue;
            }
            scratch.clear();
            let n = out.len();
            for k in 0..n {
                let cur = out[k];
                let next = out[(k + 1) % n];
                let dc = Self::distance(plane, cur.pos);
                let dn = Self::distance(plane, next.pos);
                if dc >= 0.0 {
                    scratch.push(cur);
                }
                if (dc >= 0.0) != (dn >= 0.0) {
                    let (inside, outside, di, dout) = if dc >= 0.0 { (cur, next, dc, dn) } else { (next, cur, dn, dc) };
                    let t = di / (di - dout);
                    let mut v = ClipVertex { pos: inside.pos + (outside.pos - inside.pos) * t, attr: inside.attr };
                    for a in 0..ATTRS {
                        v.attr[a] += (outside.attr[a] - inside.attr[a]) * t;
                    }
                    scratch.push(v);
                }
            }
            std::mem::swap(out, &mut scratch);
            if out.len() < 3 {
                out.clear();
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f32, y: f32, w: f32) -> ClipVertex {
        ClipVertex { pos: Vec3::new(x, y, w), attr: [w; ATTRS] }
    }

    #[test]
    fn near_plane_cuts_a_triangle_into_a_quad() {
        let planes = Planes::new(100, 100, 1.0, 100.0);
        let tri = [v(10.0, 10.0, -1.0), v(500.0, 10.0, 5.0), v(10.0, 500.0, 5.0)];
        let mut out = Vec::new();
        planes.clip(&tri, 1, &mut out);
        assert_eq!(out.len(), 4);
        for p in &out {
            assert!(p.pos.z >= 1.0 - 1e-6);
            // Attributes are interpolated with the position: attr == W here.
            assert!((p.attr[0] - p.pos.z).abs() < 1e-5);
        }
    }

    #[test]
    fn shared_edge_is_cut_at_the_same_point_from_both_sides() {
        let planes = Planes::new(100, 100, 1.0, 100.0);
        let a = v(3.0, 7.0, -2.0);
        let b = v(90.0, 40.0, 9.0);
        let mut o1 = Vec::new();
        let mut o2 = Vec::new();
        planes.clip(&[a, b, v(100.0, 5.0, 9.0)], 1, &mut o1);
        planes.clip(&[b, a, v(-50.0, 80.0, 9.0)], 1, &mut o2);
        let on_plane = |o: &Vec<ClipVertex>| {
            o.iter().filter(|p| p.pos.z == 1.0 || (p.pos.z - 1.0).abs() < 1e-6).map(|p| p.pos).collect::<Vec<_>>()
        };
        let p1 = on_plane(&o1);
        let p2 = on_plane(&o2);
        assert!(p1.iter().any(|p| p2.contains(p)), "{p1:?} vs {p2:?}");
    }
}
