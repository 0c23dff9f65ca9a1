//! Plan-view (x, z) geometry: axis-aligned rectangles and convex polygon clipping.
//!
//! A [`Vec2`] here is a point on the ground plane: `.x` is world x, `.y` is world z.

use glam::Vec2;

/// Convex polygon in plan view, any winding.
pub(crate) type Poly = Vec<Vec2>;

/// Axis-aligned rectangle in plan view, `x0 <= x1`, `z0 <= z1`, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rect {
    pub x0: f32,
    pub z0: f32,
    pub x1: f32,
    pub z1: f32,
}

impl Rect {
    /// The rectangle spanning two corners (any order).
    pub(crate) fn new(xa: f32, za: f32, xb: f32, zb: f32) -> Self {
        Self { x0: xa.min(xb), z0: za.min(zb), x1: xa.max(xb), z1: za.max(zb) }
    }

    /// Rectangle from centre and half extents.
    pub(crate) fn centred(cx: f32, cz: f32, hx: f32, hz: f32) -> Self {
        Self::new(cx - hx, cz - hz, cx + hx, cz + hz)
    }

    /// Extent along x.
    pub(crate) fn w(&self) -> f32 {
        self.x1 - self.x0
    }

    /// Extent along z.
    pub(crate) fn d(&self) -> f32 {
        self.z1 - self.z0
    }

    /// Area in square metres.
    pub(crate) fn area(&self) -> f32 {
        self.w().max(0.0) * self.d().max(0.0)
    }

    /// Centre point.
    pub(crate) fn centre(&self) -> Vec2 {
        Vec2::new((self.x0 + self.x1) * 0.5, (self.z0 + self.z1) * 0.5)
    }

    /// Shrinks every side by `m` (grows for negative `m`); `None` when nothing is left.
    pub(crate) fn inset(&self, m: f32) -> Option<Rect> {
        let r = Rect { x0: self.x0 + m, z0: self.z0 + m, x1: self.x1 - m, z1: self.z1 - m };
        (r.x1 > r.x0 && r.z1 > r.z0).then_some(r)
    }

    /// Common part; `None` when the overlap has no area.
    pub(crate) fn intersect(&self, o: &Rect) -> Option<Rect> {
        let r = Rect { x0: self.x0.max(o.x0), z0: self.z0.max(o.z0), x1: self.x1.min(o.x1), z1: self.z1.min(o.z1) };
        (r.x1 > r.x0 && r.z1 > r.z0).then_some(r)
    }

    /// Whether the two rectangles come closer than `gap` (overlap when `gap == 0`).
    pub(crate) fn near(&self, o: &Rect, gap: f32) -> bool {
        self.x0 < o.x1 + gap && o.x0 < self.x1 + gap && self.z0 < o.z1 + gap && o.z0 < self.z1 + gap
    }

    /// Whether `o` lies inside this rectangle.
    pub(crate) fn contains(&self, o: &Rect) -> bool {
        o.x0 >= self.x0 && o.x1 <= self.x1 && o.z0 >= self.z0 && o.z1 <= self.z1
    }

    /// Whether the point is inside (closed).
    pub(crate) fn contains_pt(&self, p: Vec2) -> bool {
        p.x >= self.x0 && p.x <= self.x1 && p.y >= self.z0 && p.y <= self.z1
    }

    /// Distance from the point to the rectangle (0 inside).
    pub(crate) fn dist(&self, p: Vec2) -> f32 {
        let dx = (self.x0 - p.x).max(p.x - self.x1).max(0.0);
        let dz = (self.z0 - p.y).max(p.y - self.z1).max(0.0);
        (dx * dx + dz * dz).sqrt()
    }

    /// Corners, counter-clockwise seen from +Y (x right, z down on a map).
    pub(crate) fn poly(&self) -> Poly {
        vec![
            Vec2::new(self.x0, self.z0),
            Vec2::new(self.x0, self.z1),
            Vec2::new(self.x1, self.z1),
            Vec2::new(self.x1, self.z0),
        ]
    }

    /// Splits at fraction `t` of the x extent (`along_x`) or of the z extent.
    pub(crate) fn split(&self, along_x: bool, t: f32) -> (Rect, Rect) {
        if along_x {
            let m = self.x0 + self.w() * t;
            (Rect { x1: m, ..*self }, Rect { x0: m, ..*self })
        } else {
            let m = self.z0 + self.d() * t;
            (Rect { z1: m, ..*self }, Rect { z0: m, ..*self })
        }
    }

    /// Points along the outline and inside, at most `step` metres apart (for clearance tests).
    pub(crate) fn samples(&self, step: f32) -> Vec<Vec2> {
        let nx = ((self.w() / step).ceil() as usize).clamp(1, 200);
        let nz = ((self.d() / step).ceil() as usize).clamp(1, 200);
        let mut out = Vec::with_capacity((nx + 1) * (nz + 1));
        for i in 0..=nx {
            for j in 0..=nz {
                out.push(Vec2::new(
                    self.x0 + self.w() * i as f32 / nx as f32,
                    self.z0 + self.d() * j as f32 / nz as f32,
                ));
            }
        }
        out
    }
}

/// Keeps the part of convex `poly` where `n . p <= c`.
pub(crate) fn clip(poly: &[Vec2], n: Vec2, c: f32) -> Poly {
    let mut out = Vec::with_capacity(poly.len() + 2);
    let len = poly.len();
    for i in 0..len {
        let a = poly[i];
        let b = poly[(i + 1) % len];
        let da = n.dot(a) - c;
        let db = n.dot(b) - c;
        if da <= 0.0 {
            out.push(a);
        }
        if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
            let t = da / (da - db);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// Keeps the part of convex `poly` inside `r`.
pub(crate) fn clip_rect(poly: &[Vec2], r: &Rect) -> Poly {
    let p = clip(poly, Vec2::new(-1.0, 0.0), -r.x0);
    let p = clip(&p, Vec2::new(1.0, 0.0), r.x1);
    let p = clip(&p, Vec2::new(0.0, -1.0), -r.z0);
    clip(&p, Vec2::new(0.0, 1.0), r.z1)
}

/// Signed area (positive when counter-clockwise with x right and z up the page).
pub(crate) fn signed_area(poly: &[Vec2]) -> f32 {
    let mut a = 0.0;
    for i in 0..poly.len() {
        let p = poly[i];
        let q = poly[(i + 1) % poly.len()];
        a += p.x * q.y - q.x * p.y;
    }
    a * 0.5
}

/// Absolute area.
pub(crate) fn area(poly: &[Vec2]) -> f32 {
    signed_area(poly).abs()
}

/// Centroid of the vertices (good enough for convex pieces).
pub(crate) fn centroid(poly: &[Vec2]) -> Vec2 {
    if poly.is_empty() {
        return Vec2::ZERO;
    }
    poly.iter().copied().sum::<Vec2>() / poly.len() as f32
}

/// Axis-aligned bounds of a polygon.
pub(crate) fn bounds(poly: &[Vec2]) -> Rect {
    let mut r = Rect { x0: f32::MAX, z0: f32::MAX, x1: f32::MIN, z1: f32::MIN };
    for p in poly {
        r.x0 = r.x0.min(p.x);
        r.z0 = r.z0.min(p.y);
        r.x1 = r.x1.max(p.x);
        r.z1 = r.z1.max(p.y);
    }
    r
}

/// Rectangle of length `2 * half_len` along unit `dir` and width `2 * half_w`, centred at `c`.
pub(crate) fn oriented_rect(c: Vec2, dir: Vec2, half_len: f32, half_w: f32) -> Poly {
    let side = Vec2::new(-dir.y, dir.x);
    let a = dir * half_len;
    let b = side * half_w;
    vec![c - a - b, c + a - b, c + a + b, c - a + b]
}

/// Splits convex `poly` into pieces on a square grid of cell `g` metres (grid lines at
/// integer multiples of `g`), dropping slivers.
pub(crate) fn grid_split(poly: &[Vec2], g: f32) -> Vec<Poly> {
    let b = bounds(poly);
    if b.x1 <= b.x0 || b.z1 <= b.z0 {
        return Vec::new();
    }
    let ix0 = (b.x0 / g).floor() as i32;
    let ix1 = (b.x1 / g).ceil() as i32;
    let iz0 = (b.z0 / g).floor() as i32;
    let iz1 = (b.z1 / g).ceil() as i32;
    let mut out = Vec::new();
    for ix in ix0..ix1 {
        let col = clip(poly, Vec2::new(-1.0, 0.0), -(ix as f32 * g));
        let col = clip(&col, Vec2::new(1.0, 0.0), (ix + 1) as f32 * g);
        if col.len() < 3 {
            continue;
        }
        for iz in iz0..iz1 {
            let cell = clip(&col, Vec2::new(0.0, -1.0), -(iz as f32 * g));
            let cell = clip(&cell, Vec2::new(0.0, 1.0), (iz + 1) as f32 * g);
            if cell.len() >= 3 && area(&cell) > 1e-4 {
                out.push(cell);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_area() {
        let r = Rect::new(-3.0, -2.0, 5.0, 7.0);
        let pieces = grid_split(&r.poly(), 4.0);
        let total: f32 = pieces.iter().map(|p| area(p)).sum();
        assert!((total - r.area()).abs() < 1e-3, "{total}");
        let half = clip(&r.poly(), Vec2::new(1.0, 0.0), 1.0);
        assert!((area(&half) - 4.0 * 9.0).abs() < 1e-4);
    }
}
