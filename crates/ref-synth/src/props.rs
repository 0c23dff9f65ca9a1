//! Small objects: trees (lumpy icosphere crowns on trunks, or stacked cones), cars and vans,
//! roof equipment (AC units, skylights, solar panels, stair housings, tanks, chimneys) and
//! street furniture (benches, hedges, play equipment).
//!
//! Dimensions (metres): cars 4.1-4.8 x 1.7-1.85 x 1.45, vans 5.2 x 2.0 x 2.3; tree crowns
//! 2-6 m radius, 5-16 m tall; AC units 0.9-2.2 m; solar panels 1.0 x 1.7 tilted 20 degrees.

use crate::builder::{Category, Cell, Mat, SceneBuilder, Skin, cuboid, rgb};
use crate::geom::Rect;
use crate::noise::{Rand, hash01};
use glam::{Vec2, Vec3, Vec4};
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// Unit icosphere with one subdivision: 42 vertices, 80 faces.
fn icosphere() -> &'static (Vec<Vec3>, Vec<[usize; 3]>) {
    static SPHERE: OnceLock<(Vec<Vec3>, Vec<[usize; 3]>)> = OnceLock::new();
    SPHERE.get_or_init(|| {
        let t = 1.618_034_f32;
        let mut v: Vec<Vec3> = [
            (-1.0, t, 0.0),
            (1.0, t, 0.0),
            (-1.0, -t, 0.0),
            (1.0, -t, 0.0),
            (0.0, -1.0, t),
            (0.0, 1.0, t),
            (0.0, -1.0, -t),
            (0.0, 1.0, -t),
            (t, 0.0, -1.0),
            (t, 0.0, 1.0),
            (-t, 0.0, -1.0),
            (-t, 0.0, 1.0),
        ]
        .iter()
        .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
        .collect();
        let faces: [[usize; 3]; 20] = [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        let mut mid: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        let mut out = Vec::with_capacity(80);
        let mut midpoint = |a: usize, b: usize, v: &mut Vec<Vec3>| -> usize {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                v.push(((v[a] + v[b]) * 0.5).normalize());
                v.len() - 1
            })
        };
        for [a, b, c] in faces {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            out.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        (v, out)
    })
}

/// Texture coordinate by dominant-axis projection of a face with normal `n`.
fn project_uv(p: Vec3, n: Vec3, tile: f32, off: Vec2) -> Vec2 {
    let q = if n.y.abs() > 0.55 {
        Vec2::new(p.x, p.z)
    } else if n.x.abs() > n.z.abs() {
        Vec2::new(p.z, -p.y)
    } else {
        Vec2::new(p.x, -p.y)
    };
    q / tile + off
}

/// How far a crown can reach from the trunk, in crown radii (main blob, lumps, side blobs).
pub(crate) const CROWN_REACH: f32 = 1.5;

/// A tree to place.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tree {
    /// Trunk position.
    pub p: Vec2,
    /// Ground height.
    pub y: f32,
    /// Crown radius, metres.
    pub r: f32,
    /// Height of the top above the ground, metres.
    pub h: f32,
    /// Cone-shaped conifer instead of a broadleaf crown.
    pub conifer: bool,
    /// Per-tree randomness.
    pub seed: u64,
}

impl Tree {
    /// A random tree with crown radius in `[r0, r1]`.
    pub(crate) fn random(rng: &mut Rand, p: Vec2, y: f32, r0: f32, r1: f32) -> Self {
        let r = rng.f(r0, r1);
        let conifer = rng.chance(0.12);
        let h = if conifer { r * rng.f(2.8, 3.6) } else { r * rng.f(1.6, 2.4) + rng.f(0.5, 2.0) };
        Self { p, y, r, h: h.min(18.0), conifer, seed: rng.u64() }
    }
}

fn foliage_tint(r: &mut Rand, conifer: bool) -> Vec4 {
    if conifer {
        return rgb(r.f(0.35, 0.5), r.f(0.5, 0.65), r.f(0.4, 0.55));
    }
    match r.weighted(&[0.45, 0.25, 0.15, 0.08, 0.04, 0.03]) {
        0 => rgb(r.f(0.6, 0.8), r.f(0.75, 0.95), r.f(0.55, 0.75)),
        1 => rgb(r.f(0.45, 0.6), r.f(0.6, 0.75), r.f(0.4, 0.55)),
        2 => rgb(r.f(0.8, 1.0), r.f(0.85, 1.0), r.f(0.45, 0.6)),
        3 => rgb(r.f(0.35, 0.45), r.f(0.5, 0.6), r.f(0.45, 0.6)),
        4 => rgb(1.0, r.f(0.6, 0.75), r.f(0.2, 0.3)),
        _ => rgb(1.0, r.f(0.3, 0.4), r.f(0.2, 0.3)),
    }
}

/// Lumpy ellipsoid blob of foliage.
fn blob(sb: &mut SceneBuilder, at: Vec2, c: Vec3, radii: Vec3, lump: f32, seed: u32, tint: Vec4, uv_off: Vec2) {
    let (verts, faces) = icosphere();
    let bumped: Vec<Vec3> = verts
        .iter()
        .enumerate()
        .map(|(i, d)| c + *d * radii * (1.0 + lump * (hash01(i as i32, 7, seed) * 2.0 - 1.0)))
        .collect();
    let inv = Vec3::new(1.0 / radii.x, 1.0 / radii.y, 1.0 / radii.z);
    let mb = sb.mesh(Category::Tree, Mat::Foliage, at);
    for f in faces {
        let p = [bumped[f[0]], bumped[f[1]], bumped[f[2]]];
        let fc = (p[0] + p[1] + p[2]) / 3.0;
        let gn = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        let facing = if gn.dot(fc - c) < 0.0 { -gn } else { gn };
        let mut idx = [0u32; 3];
        for k in 0..3 {
            let n = (verts[f[k]] * inv).normalize_or_zero();
            // Blend the smooth normal with the face normal so shading stays lumpy.
            let n = (n + facing).normalize_or_zero();
            let shade = 0.85 + 0.3 * hash01(f[k] as i32, 3, seed);
            idx[k] = mb.vert(
                p[k],
                n,
                project_uv(p[k], facing, Mat::Foliage.tile_m(), uv_off),
                tint * Vec4::new(shade, shade, shade, 1.0).min(Vec4::ONE),
            );
        }
        mb.tri(idx[0], idx[1], idx[2], facing);
    }
}

/// Vertical prism with `sides` faces around `(p, y0..y1)`, radius `r`, bark texture.
fn trunk(sb: &mut SceneBuilder, p: Vec2, y0: f32, y1: f32, r: f32, sides: usize) {
    let mb = sb.mesh(Category::Tree, Mat::Props, p);
    let centre = Vec3::new(p.x, (y0 + y1) * 0.5, p.y);
    for k in 0..sides {
        let a0 = k as f32 / sides as f32 * std::f32::consts::TAU;
        let a1 = (k + 1) as f32 / sides as f32 * std::f32::consts::TAU;
        let (p0, p1) = (p + Vec2::new(a0.cos(), a0.sin()) * r, p + Vec2::new(a1.cos(), a1.sin()) * r);
        let u0 = k as f32 / sides as f32;
        let u1 = (k + 1) as f32 / sides as f32;
        let pts = [
            Vec3::new(p0.x, y0, p0.y),
            Vec3::new(p1.x, y0, p1.y),
            Vec3::new(p1.x, y1, p1.y),
            Vec3::new(p0.x, y1, p0.y),
        ];
        let uvs = [Cell::Bark.uv(u0, 1.0), Cell::Bark.uv(u1, 1.0), Cell::Bark.uv(u1, 0.0), Cell::Bark.uv(u0, 0.0)];
        mb.quad_out(pts, uvs, centre, Vec4::ONE);
    }
}

/// Cone of foliage (conifer layer).
fn cone(sb: &mut SceneBuilder, p: Vec2, y0: f32, y1: f32, r: f32, tint: Vec4, uv_off: Vec2, seed: u32) {
    let sides = 9;
    let mb = sb.mesh(Category::Tree, Mat::Foliage, p);
    let apex = Vec3::new(p.x, y1, p.y);
    let axis = Vec3::new(p.x, y0, p.y);
    let ring: Vec<Vec3> = (0..sides)
        .map(|k| {
            let a = k as f32 / sides as f32 * std::f32::consts::TAU;
            let rr = r * (0.85 + 0.3 * hash01(k, 1, seed));
            Vec3::new(p.x + a.cos() * rr, y0 + 0.3 * r * (hash01(k, 2, seed) - 0.5), p.y + a.sin() * rr)
        })
        .collect();
    for k in 0..sides as usize {
        let a = ring[k];
        let b = ring[(k + 1) % sides as usize];
        let gn = (b - a).cross(apex - a).normalize_or_zero();
        let mid = (a + b) * 0.5;
        let facing = if gn.dot(mid - axis) < 0.0 { -gn } else { gn };
        let tile = Mat::Foliage.tile_m();
        let uvs = [
            project_uv(a, Vec3::Y, tile, uv_off),
            project_uv(b, Vec3::Y, tile, uv_off),
            project_uv(apex, Vec3::Y, tile, uv_off),
        ];
        mb.poly(&[a, b, apex], &uvs, facing, &[tint; 3]);
    }
}

/// Emits a tree.
pub(crate) fn tree(sb: &mut SceneBuilder, t: &Tree) {
    let mut r = Rand::new(t.seed, 0, 0);
    let tint = foliage_tint(&mut r, t.conifer);
    let uv_off = Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0));
    let seed = (t.seed >> 20) as u32;
    if t.conifer {
        let base = t.y + t.h * 0.15;
        trunk(sb, t.p, t.y - 0.1, base + 0.5, 0.18, 5);
        cone(sb, t.p, base, t.y + t.h * 0.75, t.r, tint, uv_off, seed);
        cone(sb, t.p, t.y + t.h * 0.45, t.y + t.h, t.r * 0.68, tint, uv_off, seed ^ 1);
        return;
    }
    let ry = (t.h - 1.5).min(t.r * r.f(0.7, 0.95)).max(1.0);
    let cy = t.y + t.h - ry;
    trunk(sb, t.p, t.y - 0.1, cy, 0.1 + 0.04 * t.r, 6);
    blob(sb, t.p, Vec3::new(t.p.x, cy, t.p.y), Vec3::new(t.r, ry, t.r), 0.14, seed, tint, uv_off);
    let subs = r.weighted(&[0.35, 0.35, 0.3]);
    for k in 0..subs {
        let a = r.f(0.0, std::f32::consts::TAU);
        let d = t.r * r.f(0.4, 0.65);
        let sr = t.r * r.f(0.5, 0.7);
        let c = Vec3::new(t.p.x + a.cos() * d, cy + ry * r.f(-0.35, 0.15), t.p.y + a.sin() * d);
        blob(sb, t.p, c, Vec3::new(sr, sr * 0.85, sr), 0.18, seed.wrapping_add(k as u32 + 1), tint, uv_off);
    }
}

/// A parked car or van.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Car {
    /// Centre in plan.
    pub p: Vec2,
    /// Ground height.
    pub y: f32,
    /// Unit heading in plan.
    pub dir: Vec2,
    /// Length, metres.
    pub len: f32,
    /// Width, metres.
    pub wid: f32,
    /// Linear paint colour.
    pub paint: Vec4,
    /// Delivery van instead of a car.
    pub van: bool,
}

impl Car {
    /// A random car or van at `p` heading along `dir` (unit).
    pub(crate) fn random(r: &mut Rand, p: Vec2, y: f32, dir: Vec2) -> Self {
        let palette = [
            (0.22, rgb(0.75, 0.75, 0.74)),
            (0.16, rgb(0.45, 0.46, 0.48)),
            (0.14, rgb(0.17, 0.17, 0.18)),
            (0.16, rgb(0.03, 0.03, 0.035)),
            (0.06, rgb(0.03, 0.06, 0.2)),
            (0.06, rgb(0.06, 0.16, 0.45)),
            (0.07, rgb(0.5, 0.04, 0.03)),
            (0.03, rgb(0.25, 0.02, 0.02)),
            (0.03, rgb(0.05, 0.2, 0.08)),
            (0.02, rgb(0.7, 0.5, 0.05)),
            (0.02, rgb(0.7, 0.2, 0.02)),
            (0.03, rgb(0.5, 0.42, 0.3)),
        ];
        let w: Vec<f32> = palette.iter().map(|p| p.0).collect();
        let paint = palette[r.weighted(&w)].1 * Vec4::new(r.f(0.9, 1.1), r.f(0.9, 1.1), r.f(0.9, 1.1), 1.0);
        let van = r.chance(0.08);
        let (len, wid) = if van { (r.f(5.0, 5.6), 2.0) } else { (r.f(4.1, 4.8), r.f(1.7, 1.85)) };
        Self { p, y, dir, len, wid, paint: paint.min(Vec4::ONE), van }
    }
}

/// Stream of the parked-car changes (see [`crate::CarChanges`]).
const CAR_CHANGES_STREAM: u64 = 0xca75;

/// A parking place: the base city's car (`base`, already drawn from the city's stream) or an
/// empty bay at `slot` heading `dir`, with the car changes applied. `can_add`: whether an
/// empty bay may receive a new car (street parking and car parks, whose bays nothing else
/// uses).
pub(crate) fn parked(sb: &mut SceneBuilder, base: Option<Car>, slot: Vec2, y: f32, dir: Vec2, can_add: bool) {
    let Some(ch) = sb.car_changes else {
        if let Some(c) = base {
            car(sb, &c);
        }
        return;
    };
    let id = (u64::from(slot.x.to_bits()) << 32) | u64::from(slot.y.to_bits());
    let mut r = Rand::new(ch.seed, CAR_CHANGES_STREAM, id);
    let u = r.f(0.0, 1.0);
    match base {
        Some(_) if u < ch.removed_fraction => {}
        Some(c) if u < ch.removed_fraction + ch.moved_fraction => {
            let f = c.dir.normalize_or_zero();
            let turn = r.f(-6.0, 6.0).to_radians();
            let (sn, cs) = turn.sin_cos();
            let moved =
                Car { p: c.p + f * r.f(-0.8, 0.8), dir: Vec2::new(f.x * cs - f.y * sn, f.x * sn + f.y * cs), ..c };
            car(sb, &moved);
        }
        Some(c) => car(sb, &c),
        None if can_add && r.chance(ch.added_fraction) => {
            let c = Car::random(&mut r, slot, y, dir);
            car(sb, &c);
        }
        None => {}
    }
}

/// Emits a car: body box plus a tapered cabin (or a van box).
pub(crate) fn car(sb: &mut SceneBuilder, c: &Car) {
    let f = c.dir.normalize_or_zero();
    let s = Vec2::new(-f.y, f.x);
    let w = |lx: f32, lz: f32, y: f32| -> Vec3 {
        let q = c.p + f * lx + s * lz;
        Vec3::new(q.x, c.y + y, q.y)
    };
    let (hl, hw) = (c.len * 0.5, c.wid * 0.5);
    let glass = Vec4::ONE;
    let paint = c.paint;
    let top_uv = |a: f32, b: f32| Cell::CarPaint.uv(a * 0.3, b * 0.6);
    let body_top = if c.van { 2.25 } else { 0.8 };
    let centre = w(0.0, 0.0, body_top * 0.5);
    let mb = sb.mesh(Category::Car, Mat::Props, c.p);
    // Body top and sides.
    let b0 = 0.14;
    mb.quad_out(
        [w(-hl, -hw, body_top), w(hl, -hw, body_top), w(hl, hw, body_top), w(-hl, hw, body_top)],
        [top_uv(0.0, 0.0), top_uv(1.0, 0.0), top_uv(1.0, 1.0), top_uv(0.0, 1.0)],
        centre - Vec3::Y * 5.0,
        paint,
    );
    let side = |u: f32, v: f32| Cell::CarPaint.uv(0.3 + 0.7 * u, v);
    for sz in [-hw, hw] {
        mb.quad_out(
            [w(-hl, sz, b0), w(hl, sz, b0), w(hl, sz, body_top), w(-hl, sz, body_top)],
            [side(0.0, 1.0), side(1.0, 1.0), side(1.0, 0.0), side(0.0, 0.0)],
            centre,
            paint,
        );
    }
    for sx in [-hl, hl] {
        let front = sx > 0.0;
        let (cell, col) = if c.van && front { (Cell::CarGlass, glass) } else { (Cell::CarPaint, paint) };
        let uv = |u: f32, v: f32| {
            if cell == Cell::CarGlass { cell.uv(u, v) } else { Cell::CarPaint.uv(u * 0.3, 0.6 + 0.4 * v) }
        };
        mb.quad_out(
            [w(sx, -hw, b0), w(sx, hw, b0), w(sx, hw, body_top), w(sx, -hw, body_top)],
            [uv(0.0, 1.0), uv(1.0, 1.0), uv(1.0, 0.0), uv(0.0, 0.0)],
            centre,
            col,
        );
    }
    if c.van {
        return;
    }
    // Cabin: bottom rectangle at the body top, smaller top rectangle.
    let (bx0, bx1, bz) = (-0.3 * c.len, 0.2 * c.len, hw * 0.92);
    let (tx0, tx1, tz) = (-0.22 * c.len, 0.06 * c.len, hw * 0.76);
    let (y0, y1) = (body_top, 1.45);
    let cab_c = w((bx0 + bx1) * 0.5, 0.0, (y0 + y1) * 0.5);
    let g = |u: f32, v: f32| Cell::CarGlass.uv(u, v);
    let full = [g(0.0, 1.0), g(1.0, 1.0), g(1.0, 0.0), g(0.0, 0.0)];
    mb.quad_out(
        [w(tx0, -tz, y1), w(tx1, -tz, y1), w(tx1, tz, y1), w(tx0, tz, y1)],
        [top_uv(0.0, 0.0), top_uv(1.0, 0.0), top_uv(1.0, 1.0), top_uv(0.0, 1.0)],
        cab_c - Vec3::Y * 5.0,
        paint,
    );
    mb.quad_out([w(bx1, -bz, y0), w(bx1, bz, y0), w(tx1, tz, y1), w(tx1, -tz, y1)], full, cab_c, glass);
    mb.quad_out([w(bx0, -bz, y0), w(bx0, bz, y0), w(tx0, tz, y1), w(tx0, -tz, y1)], full, cab_c, glass);
    for sg in [-1.0, 1.0] {
        mb.quad_out(
            [w(bx0, sg * bz, y0), w(bx1, sg * bz, y0), w(tx1, sg * tz, y1), w(tx0, sg * tz, y1)],
            full,
            cab_c,
            glass,
        );
    }
}

/// Box textured with atlas cells (top and sides).
pub(crate) fn atlas_box(
    sb: &mut SceneBuilder,
    cat: Category,
    r: &Rect,
    y0: f32,
    y1: f32,
    top: Cell,
    side: Cell,
    col: Vec4,
) {
    cuboid(sb, cat, r, y0, y1, (Mat::Props, Skin::Cell(top)), (Mat::Props, Skin::Cell(side)), col);
}

/// Solar panel 1.0 m wide (x) and 1.7 m long, tilted 20 degrees to face +z, lowest edge
/// 0.25 m above `y`, front edge at `z_front`.
pub(crate) fn tilted_panel(sb: &mut SceneBuilder, x0: f32, z_front: f32, y: f32) {
    let (sin, cos) = (0.342_f32, 0.94_f32);
    let x1 = x0 + 1.0;
    let z_back = z_front - 1.7 * cos;
    let (yf, yb) = (y + 0.25, y + 0.25 + 1.7 * sin);
    let inside = Vec3::new((x0 + x1) * 0.5, y - 1.0, z_front - 2.0);
    let at = Vec2::new(x0, z_front);
    let mb = sb.mesh(Category::RoofObject, Mat::Props, at);
    let s = |u: f32, v: f32| Cell::Solar.uv(u, v);
    mb.quad_out(
        [Vec3::new(x0, yf, z_front), Vec3::new(x1, yf, z_front), Vec3::new(x1, yb, z_back), Vec3::new(x0, yb, z_back)],
        [s(0.0, 1.0), s(1.0, 1.0), s(1.0, 0.0), s(0.0, 0.0)],
        inside,
        Vec4::ONE,
    );
    let m = |u: f32, v: f32| Cell::SheetMetal.uv(u, v);
    let back_in = Vec3::new((x0 + x1) * 0.5, y, z_front);
    mb.quad_out(
        [Vec3::new(x0, y, z_back), Vec3::new(x1, y, z_back), Vec3::new(x1, yb, z_back), Vec3::new(x0, yb, z_back)],
        [m(0.0, 1.0), m(1.0, 1.0), m(1.0, 0.0), m(0.0, 0.0)],
        back_in,
        Vec4::ONE,
    );
    for x in [x0, x1] {
        let inside_side = Vec3::new((x0 + x1) * 0.5, y + 0.5, (z_front + z_back) * 0.5);
        mb.quad_out(
            [Vec3::new(x, y, z_front), Vec3::new(x, yf, z_front), Vec3::new(x, yb, z_back), Vec3::new(x, y, z_back)],
            [m(0.0, 1.0), m(0.0, 0.8), m(1.0, 0.0), m(1.0, 1.0)],
            inside_side,
            Vec4::ONE,
        );
    }
}

/// Octagonal prism (water tank, fountain column), metal sheet texture, with a top.
pub(crate) fn octa_prism(
    sb: &mut SceneBuilder,
    cat: Category,
    p: Vec2,
    y0: f32,
    y1: f32,
    r: f32,
    top: Cell,
    col: Vec4,
) {
    let mb = sb.mesh(cat, Mat::Props, p);
    let centre = Vec3::new(p.x, (y0 + y1) * 0.5, p.y);
    let ring: Vec<Vec2> = (0..8)
        .map(|k| {
            let a = (k as f32 + 0.5) * std::f32::consts::FRAC_PI_4;
            p + Vec2::new(a.cos(), a.sin()) * r
        })
        .collect();
    for k in 0..8 {
        let (a, b) = (ring[k], ring[(k + 1) % 8]);
        let (u0, u1) = (k as f32 / 8.0, (k + 1) as f32 / 8.0);
        mb.quad_out(
            [Vec3::new(a.x, y0, a.y), Vec3::new(b.x, y0, b.y), Vec3::new(b.x, y1, b.y), Vec3::new(a.x, y1, a.y)],
            [
                Cell::SheetMetal.uv(u0, 1.0),
                Cell::SheetMetal.uv(u1, 1.0),
                Cell::SheetMetal.uv(u1, 0.0),
                Cell::SheetMetal.uv(u0, 0.0),
            ],
            centre,
            col,
        );
    }
    let pts: Vec<Vec3> = ring.iter().map(|q| Vec3::new(q.x, y1, q.y)).collect();
    let uvs: Vec<Vec2> =
        ring.iter().map(|q| top.uv(0.5 + (q.x - p.x) / (2.0 * r), 0.5 + (q.y - p.y) / (2.0 * r))).collect();
    mb.poly(&pts, &uvs, Vec3::Y, &[col; 8]);
}

/// Park bench (wooden box) centred at `p`, long side along `along_x` or z.
pub(crate) fn bench(sb: &mut SceneBuilder, p: Vec2, y: f32, along_x: bool) {
    let r = if along_x { Rect::centred(p.x, p.y, 0.9, 0.25) } else { Rect::centred(p.x, p.y, 0.25, 0.9) };
    atlas_box(sb, Category::Furniture, &r, y, y + 0.45, Cell::Wood, Cell::Wood, Vec4::ONE);
}

/// Hedge: a box of foliage.
pub(crate) fn hedge(sb: &mut SceneBuilder, r: &Rect, y: f32, h: f32, tint: Vec4) {
    let tile = Mat::Foliage.tile_m();
    cuboid(
        sb,
        Category::Tree,
        r,
        y - 0.05,
        y + h,
        (Mat::Foliage, Skin::Tiled { tile, u0: 0.0 }),
        (Mat::Foliage, Skin::Tiled { tile, u0: 0.3 }),
        tint,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_is_closed() {
        let (v, f) = icosphere();
        assert_eq!(v.len(), 42);
        assert_eq!(f.len(), 80);
    }

    #[test]
    fn props_face_outward() {
        let mut sb = SceneBuilder::new(100.0, None);
        let mut r = Rand::new(1, 0, 0);
        for i in 0..20 {
            let t = Tree::random(&mut r, Vec2::new(i as f32 * 10.0 - 90.0, 0.0), 0.15, 2.0, 5.0);
            tree(&mut sb, &t);
            let c = Car::random(&mut r, Vec2::new(i as f32 * 6.0 - 60.0, 20.0), 0.0, Vec2::new(0.6, 0.8));
            car(&mut sb, &c);
        }
        tilted_panel(&mut sb, 0.0, 0.0, 10.0);
        assert!(sb.triangles() > 20 * 100);
    }
}
