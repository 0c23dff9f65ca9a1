//! Sun shadows: one shadow map per view (shared by views that differ only in yaw), drawn by this rasteriser from the sun, depth only,
//! and looked up with percentage-closer filtering while shading.
//!
//! # The shadow camera
//! The rasteriser has pinhole cameras only, so the sun's orthographic view is emulated by a
//! pinhole [`Camera`] [`SUN_DISTANCE_M`] (150 km plus the scene's diagonal) away along the sun
//! direction, with a field of view of a few milliradians. The lookup uses the same projection,
//! so the shadows are those of a point light at that distance: at a lateral distance `s` from
//! the map's centre the light direction is off by at most `s / 150 km` (0.1 mrad for a 150 m
//! wide drone view, moving the tip of a 30 m shadow by 3 mm; 7 mrad at 1 km).
//!
//! Precision (f32): the camera depth of a vertex is about 150 km, so it is rounded to half an
//! ulp, 8 mm, in the vertex transform; the 1/W plane constant, its evaluation and the
//! conversion back to metres each add at most about 1 ulp relative (9 mm); so map depths are
//! within 4 cm of the truth for scenes whose coordinates are within 10 km of the origin. The
//! receiver side is exact to well below that: the lookup maps the view pixel's `(x w, y w, w)`
//! by one affine transform (precomputed in f64) straight to `(fx x, fy y, z - D)` of the
//! shadow camera, so no large offset is ever rounded there. Texel positions are within 0.01
//! texel on both sides. The default constant bias (0.1 m) covers the 4 cm.
//!
//! # Fitting the map to the view
//! A visible point lies in the view frustum and in the scene's bounding box (all chunks).
//! Every point that can shadow it lies on its ray towards the sun, which projects to the same
//! shadow-map point. So the map only has to cover the projection of frustum ∩ box: the
//! frustum's 12 edges are clipped to the box's slab `min.y <= y <= max.y` (the end points of
//! the clipped edges are the vertices of frustum ∩ slab); the map covers the vertical
//! cylinder about the camera centre that holds them (yaw-invariant, so the 8 yawed views of
//! a reference pose share one map, drawn once), projected into the shadow camera, intersected
//! with the projection of the box's 8 corners. A margin of
//! `ceil(shadow_filter_px) + 2` texels keeps every filter tap inside the map. The shadow camera
//! draws everything in the box (near and far planes 1 m outside it).
//!
//! Faces: double-sided materials cast from both sides; single-sided ones (the glTF rule: they
//! bound solids) only from the faces turned towards the sun. That is exact for any surface
//! bounding a solid, heightfield terrain included (a ray from a point towards the sun that is
//! blocked leaves the solid last through a face turned towards the sun), and it drops about
//! a third of the triangles of the procedural city from the shadow pass.
//!
//! # Drawing
//! One sample per texel, depth only (`resolve::resolve_depth` skips colour shading; alpha-MASK
//! materials are still alpha-tested in `raster`, so cut-out leaves cast cut-out shadows).
//! Texels are stored as depth in metres relative to [`SUN_DISTANCE_M`] (+inf where nothing is).
//!
//! # Lookup
//! A point is lit by a texel when `depth - bias <= texel depth`, with `bias` the constant
//! [`crate::SunLight::shadow_bias_m`] plus a slope term (see there). Visibility is the box
//! filter of radius `r` = [`crate::SunLight::shadow_filter_px`] applied to the bilinearly
//! interpolated comparison results (`r = 0` is the 2x2 bilinear compare of hardware PCF):
//! separable weights, the integral of each texel's tent over the box, so edges are smooth and
//! not aliased at any radius. The min and max depth of every 8x8 texel block decide most
//! lookups (all lit, all shadowed) without reading the footprint's texels.

use glam::{DAffine3, DMat3, DVec3, Vec3};

use crate::camera::Camera;
use crate::light::SunLight;

/// Distance of the shadow camera from the scene, before adding the scene's diagonal.
pub(crate) const SUN_DISTANCE_M: f64 = 150_000.0;

/// Side of the min/max blocks, in texels.
const BLOCK: usize = 8;

/// Most filter taps along one axis: `2 * MAX_SHADOW_FILTER_PX + 3`.
const MAX_TAPS: usize = 20;

/// Largest tangent of the angle between normal and sun used by the slope-scaled bias.
const MAX_SLOPE: f32 = 10.0;

/// The shadow camera fitted to one view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ShadowCamera {
    pub camera: Camera,
    /// Depth of the scene's centre along the shadow camera's axis: the offset the stored
    /// depths are relative to.
    pub d0_m: f64,
    /// Largest texel side at depth `d0_m`, metres.
    pub texel_m: f64,
}

/// Fits the shadow camera for `view` to the scene bounds `(min, max)`; `None` when the view
/// sees nothing of the box.
///
/// The region covered is the vertical cylinder about the view's centre that holds frustum ∩
/// slab (its radius rounded up to the centimetre), not the frustum itself: it does not
/// change when the camera turns about the vertical, so the views of a rig that differ only in
/// yaw (the paper's 8 reference cameras) get the same shadow camera, and
/// [`crate::render_views_lit`] draws their map once.
pub(crate) fn fit(bounds: (Vec3, Vec3), view: &Camera, sun: &SunLight, l: Vec3) -> Option<ShadowCamera> {
    let (lo, hi) = (bounds.0.as_dvec3(), bounds.1.as_dvec3());
    let l = l.as_dvec3().normalize();
    // Frustum ∩ slab: the end points of the frustum's edges clipped to the slab.
    let (w, h) = (f64::from(view.width), f64::from(view.height));
    let mut frustum = [DVec3::ZERO; 8];
    for (k, (u, v)) in [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)].into_iter().enumerate() {
        let d = DVec3::new((u - view.cx_px) / view.fx_px, (v - view.cy_px) / view.fy_px, 1.0);
        frustum[k] = view.world_from_camera.transform_point3(d * view.near_m);
        frustum[k + 4] = view.world_from_camera.transform_point3(d * view.far_m);
    }
    let centre_xz = view.world_from_camera.translation;
    let mut radius: f64 = 0.0;
    let mut any = false;
    for k in 0..4 {
        for (a, b) in [(k, (k + 1) % 4), (k + 4, (k + 1) % 4 + 4), (k, k + 4)] {
            if let Some((p, q)) = clip_to_slab(frustum[a], frustum[b], lo.y, hi.y) {
                any = true;
                for e in [p, q] {
                    radius = radius.max((e.x - centre_xz.x).hypot(e.z - centre_xz.z));
                }
            }
        }
    }
    if !any {
        return None;
    }
    // Centimetres, rounded up: yawed copies of a view agree to the last bit.
    let radius = (radius * 100.0).ceil() / 100.0 + 0.01;
    let (cx, cz) = (centre_xz.x, centre_xz.z);
    let corners: [DVec3; 8] = std::array::from_fn(|i| {
        DVec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    });

    // The camera: looking along -l, D away from the box centre, centred on the region's
    // orthographic projection.
    let up = if l.y.abs() < 0.99 { DVec3::Y } else { DVec3::Z };
    let rot = Camera::look_at(DVec3::ZERO, -l, up)?.matrix3;
    let centre = (lo + hi) * 0.5;
    let distance = SUN_DISTANCE_M + (hi - lo).length();
    let plane = |p: DVec3| (p.dot(rot.x_axis), p.dot(rot.y_axis));
    // The cylinder's projection: its two end circles, each the projection of its centre plus
    // the radius times the horizontal length of the projection axis.
    let (hx, hy) = (rot.x_axis.x.hypot(rot.x_axis.z), rot.y_axis.x.hypot(rot.y_axis.z));
    let mut cyl = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for y in [lo.y, hi.y] {
        let (px, py) = plane(DVec3::new(cx, y, cz));
        cyl = [
            cyl[0].min(px - radius * hx),
            cyl[1].min(py - radius * hy),
            cyl[2].max(px + radius * hx),
            cyl[3].max(py + radius * hy),
        ];
    }
    let ortho = intersect(cyl, rect(corners.iter().map(|&p| plane(p))))?;
    let (ax, ay) = ((ortho[0] + ortho[2]) * 0.5, (ortho[1] + ortho[3]) * 0.5);
    let eye = rot.x_axis * ax + rot.y_axis * ay + rot.z_axis * (centre.dot(rot.z_axis) - distance);
    let camera_from_world = DAffine3::from_mat3_translation(rot, eye).inverse();
    let angle = |p: DVec3| {
        let q = camera_from_world.transform_point3(p);
        (q.x / q.z, q.y / q.z)
    };
    let depths = corners.map(|p| camera_from_world.transform_point3(p).z);
    let (dmin, dmax) = (
        depths.iter().copied().fold(f64::INFINITY, f64::min),
        depths.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    // The region's angles: its offsets from the axis over the depth that makes them largest.
    let outward = |o: f64, low: bool| if (o < 0.0) == low { o / dmin } else { o / dmax };
    let region = [
        outward(ortho[0] - ax, true),
        outward(ortho[1] - ay, true),
        outward(ortho[2] - ax, false),
        outward(ortho[3] - ay, false),
    ];
    let a = intersect(region, rect(corners.iter().map(|&p| angle(p))))?;

    let side = f64::from(sun.shadow_map_px);
    let margin = f64::from(sun.shadow_filter_px).ceil() + 2.0;
    let inner = side - 2.0 * margin;
    // At least 1 mm across, so that a region seen edge-on still gets a usable map.
    let min_angle = 1e-3 / distance;
    let (aw, ah) = ((a[2] - a[0]).max(min_angle), (a[3] - a[1]).max(min_angle));
    let (fx, fy) = (inner / aw, inner / ah);
    let camera = Camera {
        width: sun.shadow_map_px,
        height: sun.shadow_map_px,
        fx_px: fx,
        fy_px: fy,
        cx_px: margin - fx * a[0],
        cy_px: margin - fy * a[1],
        near_m: dmin - 1.0,
        far_m: dmax + 1.0,
        world_from_camera: DAffine3::from_mat3_translation(rot, eye),
    };
    Some(ShadowCamera { camera, d0_m: distance, texel_m: aw.max(ah) / inner * distance })
}

/// The part of segment `a b` with `lo <= y <= hi`.
fn clip_to_slab(a: DVec3, b: DVec3, lo: f64, hi: f64) -> Option<(DVec3, DVec3)> {
    let dy = b.y - a.y;
    let (t0, t1) = if dy == 0.0 {
        if !(lo..=hi).contains(&a.y) {
            return None;
        }
        (0.0, 1.0)
    } else {
        let (p, q) = ((lo - a.y) / dy, (hi - a.y) / dy);
        (p.min(q).max(0.0), p.max(q).min(1.0))
    };
    (t0 <= t1).then(|| (a + (b - a) * t0, a + (b - a) * t1))
}

/// Bounding rectangle `[x0, y0, x1, y1]` of points.
fn rect(points: impl Iterator<Item = (f64, f64)>) -> [f64; 4] {
    points.fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |r, (x, y)| {
        [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)]
    })
}

fn intersect(a: [f64; 4], b: [f64; 4]) -> Option<[f64; 4]> {
    let r = [a[0].max(b[0]), a[1].max(b[1]), a[2].min(b[2]), a[3].min(b[3])];
    (r[0] <= r[2] && r[1] <= r[3] && r.iter().all(|v| v.is_finite())).then_some(r)
}

/// A drawn shadow map with its lookup transform.
#[derive(Debug)]
pub(crate) struct ShadowMap {
    side: usize,
    /// Depth in metres relative to `d0`, row-major; +inf where nothing casts.
    depth: Vec<f32>,
    blocks_x: usize,
    block_min: Vec<f32>,
    block_max: Vec<f32>,
    /// Affine map from a view point `(x w, y w, w)` to `(fx x, fy y, z - d0)` of the shadow
    /// camera, row by row `[a, b, c, t]`.
    rows: [[f32; 4]; 3],
    d0: f32,
    /// Principal point minus 0.5: texel `i` has its centre at coordinate `i`.
    cx: f32,
    cy: f32,
    filter_px: f32,
    bias_m: f32,
    /// Slope-scaled bias per unit tangent, metres.
    slope_m: f32,
}

impl ShadowMap {
    /// Wraps the drawn `1 / W` buffer of `shadow` (row-major, 0 where nothing was drawn) for
    /// lookups from `view`.
    pub fn new(view: &Camera, shadow: &ShadowCamera, sun: &SunLight, inv_depth: &[f32]) -> ShadowMap {
        let side = shadow.camera.width as usize;
        let d0 = shadow.d0_m;
        let depth: Vec<f32> = inv_depth
            .iter()
            .map(|&iw| if iw > 0.0 { (1.0 / f64::from(iw) - d0) as f32 } else { f32::INFINITY })
            .collect();
        let blocks_x = side.div_ceil(BLOCK);
        let mut block_min = vec![f32::INFINITY; blocks_x * blocks_x];
        let mut block_max = vec![f32::NEG_INFINITY; blocks_x * blocks_x];
        for (y, row) in depth.chunks_exact(side).enumerate() {
            for (x, &d) in row.iter().enumerate() {
                let b = (y / BLOCK) * blocks_x + x / BLOCK;
                block_min[b] = block_min[b].min(d);
                block_max[b] = block_max[b].max(d);
            }
        }
        // (x w, y w, w) -> view camera frame -> world -> shadow camera frame -> (fx x, fy y, z - d0).
        let k_inv = DMat3::from_cols_array_2d(&view.k()).transpose().inverse();
        let s = shadow.camera.world_from_camera;
        let rot_s = s.matrix3.transpose();
        let scale = DMat3::from_diagonal(DVec3::new(shadow.camera.fx_px, shadow.camera.fy_px, 1.0));
        let m = scale * rot_s * view.world_from_camera.matrix3 * k_inv;
        let t = scale * (rot_s * (view.world_from_camera.translation - s.translation)) - DVec3::new(0.0, 0.0, d0);
        let row = |r: usize| [m.col(0)[r] as f32, m.col(1)[r] as f32, m.col(2)[r] as f32, t[r] as f32];
        ShadowMap {
            side,
            depth,
            blocks_x,
            block_min,
            block_max,
            rows: [row(0), row(1), row(2)],
            d0: d0 as f32,
            cx: (shadow.camera.cx_px - 0.5) as f32,
            cy: (shadow.camera.cy_px - 0.5) as f32,
            filter_px: sun.shadow_filter_px,
            bias_m: sun.shadow_bias_m,
            slope_m: (shadow.texel_m * (f64::from(sun.shadow_filter_px) + 1.0)) as f32,
        }
    }

    /// Fraction of the sun that reaches the view point `(x w, y w, w)` whose clamped cosine
    /// towards the sun is `n_dot_l` (> 0).
    #[inline]
    pub fn visibility(&self, xw: f32, yw: f32, w: f32, n_dot_l: f32) -> f32 {
        let r = &self.rows;
        let a = r[0][0] * xw + r[0][1] * yw + r[0][2] * w + r[0][3];
        let b = r[1][0] * xw + r[1][1] * yw + r[1][2] * w + r[1][3];
        let depth = r[2][0] * xw + r[2][1] * yw + r[2][2] * w + r[2][3];
        let z = depth + self.d0;
        let (s, t) = (a / z + self.cx, b / z + self.cy);
        let tan = ((1.0 - n_dot_l * n_dot_l).max(0.0).sqrt() / n_dot_l).min(MAX_SLOPE);
        let reference = depth - (self.bias_m + self.slope_m * tan);
        if !(s.is_finite() && t.is_finite() && reference.is_finite()) {
            return 1.0;
        }
        let (i0, nx) = axis_span(s, self.filter_px);
        let (j0, ny) = axis_span(t, self.filter_px);
        let n = self.side as i64;
        let inside = i0 >= 0 && j0 >= 0 && i0 + nx as i64 <= n && j0 + ny as i64 <= n;
        if inside {
            let (bx0, bx1) = (i0 as usize / BLOCK, (i0 as usize + nx - 1) / BLOCK);
            let (by0, by1) = (j0 as usize / BLOCK, (j0 as usize + ny - 1) / BLOCK);
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for by in by0..=by1 {
                for bx in bx0..=bx1 {
                    lo = lo.min(self.block_min[by * self.blocks_x + bx]);
                    hi = hi.max(self.block_max[by * self.blocks_x + bx]);
                }
            }
            if reference <= lo {
                return 1.0;
            }
            if reference > hi {
                return 0.0;
            }
        }
        let mut wx = [0f32; MAX_TAPS];
        let mut wy = [0f32; MAX_TAPS];
        axis_weights(s, self.filter_px, i0, nx, &mut wx);
        axis_weights(t, self.filter_px, j0, ny, &mut wy);
        let mut sum = 0.0;
        if inside {
            let (i0, j0) = (i0 as usize, j0 as usize);
            for (dj, &wj) in wy[..ny].iter().enumerate() {
                let at = (j0 + dj) * self.side + i0;
                let row = &self.depth[at..at + nx];
                let mut acc = 0.0;
                for (&d, &wi) in row.iter().zip(&wx[..nx]) {
                    acc += if reference <= d { wi } else { 0.0 };
                }
                sum += wj * acc;
            }
            return sum.clamp(0.0, 1.0);
        }
        // Near the map's border: taps outside it see no caster.
        for (dj, &wj) in wy[..ny].iter().enumerate() {
            let j = j0 + dj as i64;
            if j < 0 || j >= n {
                sum += wj;
                continue;
            }
            let row = &self.depth[j as usize * self.side..(j as usize + 1) * self.side];
            let mut acc = 0.0;
            for (di, &wi) in wx[..nx].iter().enumerate() {
                let i = i0 + di as i64;
                let lit = i < 0 || i >= n || reference <= row[i as usize];
                acc += if lit { wi } else { 0.0 };
            }
            sum += wj * acc;
        }
        sum.clamp(0.0, 1.0)
    }
}

/// Antiderivative of the unit tent `max(0, 1 - |x|)`, branch-free: the rising half
/// contributes `(a + 1)^2 / 2` with `a = clamp(x, -1, 0)`, the falling half `b - b^2 / 2` with
/// `b = clamp(x, 0, 1)`.
#[inline]
fn tent_integral(x: f32) -> f32 {
    let a = x.clamp(-1.0, 0.0) + 1.0;
    let b = x.clamp(0.0, 1.0);
    0.5 * a * a + b - 0.5 * b * b
}

/// Filter weights along one axis at texel coordinate `s` (texel `i` centred at `i`) for a box
/// of radius `r` over the bilinear (tent) reconstruction: writes them to `w` and returns the
/// first texel and the tap count. The weights sum to 1.
#[inline]
#[cfg(test)]
fn axis_taps(s: f32, r: f32, w: &mut [f32; MAX_TAPS]) -> (i64, usize) {
    let (i0, n) = axis_span(s, r);
    axis_weights(s, r, i0, n, w);
    (i0, n)
}

/// The first tap and the number of taps of [`axis_taps`], without the weights (for the
/// block test that decides most lookups).
#[inline]
fn axis_span(s: f32, r: f32) -> (i64, usize) {
    if r < 1e-3 {
        return (s.floor() as i64, 2);
    }
    let i0 = (s - r).floor();
    (i0 as i64, (((s + r).ceil() - i0) as usize + 1).min(MAX_TAPS))
}

/// The weights of the taps `i0 ..i0 + n` (see [`axis_taps`]).
#[inline]
fn axis_weights(s: f32, r: f32, i0: i64, n: usize, w: &mut [f32; MAX_TAPS]) {
    if r < 1e-3 {
        let f = s - s.floor();
        w[0] = 1.0 - f;
        w[1] = f;
        return;
    }
    let inv = 0.5 / r;
    let i0 = i0 as f32;
    for k in 0..n {
        let c = i0 + k as f32;
        w[k] = (tent_integral(s + r - c) - tent_integral(s - r - c)) * inv;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_weights_sum_to_one_and_reduce_to_bilinear() {
        let mut w = [0f32; MAX_TAPS];
        for r in [0.0f32, 0.5, 1.0, 1.5, 3.7, 8.0] {
            for s in [0.0f32, 0.25, 0.5, 7.99, 100.3] {
                let (i0, n) = axis_taps(s, r, &mut w);
                let sum: f32 = w[..n].iter().sum();
                assert!((sum - 1.0).abs() < 1e-5, "r {r} s {s}: {sum}");
                // The filter is centred on s.
                let mean: f32 = w[..n].iter().enumerate().map(|(k, w)| (i0 as f32 + k as f32) * w).sum();
                assert!((mean - s).abs() < 1e-3 * (1.0 + s), "r {r} s {s}: mean {mean}");
            }
        }
        let (i0, n) = axis_taps(3.25, 0.0, &mut w);
        assert_eq!((i0, n), (3, 2));
        assert_eq!(&w[..2], &[0.75, 0.25]);
    }

    #[test]
    fn yawed_views_share_their_shadow_camera() {
        let sun = SunLight::default();
        let l = Vec3::new(0.4, 0.8, -0.3).normalize();
        let bounds = (Vec3::new(-300.0, -2.0, -300.0), Vec3::new(300.0, 65.0, 300.0));
        let eye = glam::DVec3::new(12.5, 120.0, -40.25);
        let view = |yaw_deg: f64| Camera::from_fov(640, 480, 77.3, Camera::nadir_pose(eye, yaw_deg.to_radians()));
        let base = fit(bounds, &view(0.0), &sun, l).unwrap_or_else(|| panic!("no shadow camera"));
        for yaw in [15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 180.0] {
            assert_eq!(fit(bounds, &view(yaw), &sun, l), Some(base), "yaw {yaw}");
        }
        // Negative control: another position gets another camera.
        let moved = Camera::from_fov(640, 480, 77.3, Camera::nadir_pose(eye + glam::DVec3::X, 0.0));
        assert_ne!(fit(bounds, &moved, &sun, l), Some(base));
    }

    #[test]
    fn slab_clipping_keeps_the_part_inside() {
        let (a, b) = (DVec3::new(0.0, 100.0, 0.0), DVec3::new(10.0, -100.0, 0.0));
        let Some((p, q)) = clip_to_slab(a, b, 0.0, 20.0) else { panic!("segment crosses the slab") };
        assert!((p.y - 20.0).abs() < 1e-9 && (q.y - 0.0).abs() < 1e-9);
        assert!((p.x - 4.0).abs() < 1e-9 && (q.x - 5.0).abs() < 1e-9);
        assert!(clip_to_slab(a, DVec3::new(0.0, 50.0, 0.0), 0.0, 20.0).is_none());
    }
}
