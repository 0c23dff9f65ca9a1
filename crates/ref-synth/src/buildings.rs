//! Buildings: unions of axis-aligned box parts (rectangles, L shapes, courtyard rings,
//! podium + tower setbacks), each with a facade texture and a flat, gable or hip roof.
//! Flat roofs get a parapet and equipment (AC units, skylights, stair housings, tanks,
//! vents, tilted solar arrays); pitched roofs get chimneys, flush solar panels and roof
//! windows. Every building has its own wall tint, roof material and tint, and texture
//! offsets, so repeated textures never line up between neighbours.

use crate::builder::{Category, Cell, Mat, SceneBuilder, Skin, UvXf, cuboid, rgb, wall};
use crate::geom::{Rect, grid_split};
use crate::noise::{Rand, world_fbm};
use crate::props::{atlas_box, octa_prism, tilted_panel};
use glam::{Vec2, Vec3, Vec4};

/// Roof shape of a part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Roof {
    /// Flat roof with parapet and equipment.
    Flat,
    /// Two slopes meeting at a ridge, gable walls at the ends.
    Gable,
    /// Four slopes.
    Hip,
}

/// One box of a building.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Part {
    /// Footprint.
    pub r: Rect,
    /// Height of the top of the walls (eaves or roof deck) above the base, metres.
    pub h: f32,
    /// Roof shape.
    pub roof: Roof,
    /// Whether the ridge runs along x (else along z).
    pub ridge_x: bool,
    /// Roof slope (rise over run).
    pub pitch: f32,
}

impl Part {
    /// A part with a flat roof.
    pub(crate) fn flat(r: Rect, h: f32) -> Self {
        Self { r, h, roof: Roof::Flat, ridge_x: r.w() >= r.d(), pitch: 0.0 }
    }

    /// A part with a pitched roof, ridge along the longer side.
    pub(crate) fn pitched(r: Rect, h: f32, roof: Roof, pitch: f32) -> Self {
        Self { r, h, roof, ridge_x: r.w() >= r.d(), pitch }
    }
}

/// A building ready to emit.
#[derive(Clone, Debug)]
pub(crate) struct Building {
    /// Parts; they may touch, and a taller part may stand on a lower one (setback).
    pub parts: Vec<Part>,
    /// Ground height at the footprint.
    pub base: f32,
    /// Facade material.
    pub facade: Mat,
    /// Linear wall tint.
    pub wall_tint: Vec4,
    /// Roof material.
    pub roof_mat: Mat,
    /// Linear roof tint.
    pub roof_tint: Vec4,
    /// Parapet height on flat roofs (0 for none), metres.
    pub parapet: f32,
    /// Roof equipment density (0-1).
    pub equip: f32,
    /// Probability of solar panels on a roof part.
    pub solar: f32,
    /// Per-building randomness.
    pub seed: u64,
}

/// Facade material and tint for a building of the given style.
pub(crate) fn facade_style(r: &mut Rand, office: bool) -> (Mat, Vec4) {
    if office {
        let tints = [
            rgb(0.9, 0.95, 1.0),
            rgb(0.8, 0.9, 0.85),
            rgb(1.0, 0.9, 0.75),
            rgb(0.7, 0.75, 0.85),
            rgb(0.95, 0.95, 0.95),
        ];
        let t = r.pick(&tints);
        return (Mat::FacadeB, t * r.f(0.85, 1.0));
    }
    let tints = [
        rgb(0.9, 0.88, 0.82),
        rgb(0.92, 0.8, 0.58),
        rgb(0.85, 0.62, 0.35),
        rgb(0.88, 0.58, 0.48),
        rgb(0.62, 0.62, 0.64),
        rgb(0.68, 0.76, 0.85),
        rgb(0.62, 0.34, 0.24),
        rgb(0.72, 0.8, 0.64),
        rgb(0.95, 0.92, 0.9),
    ];
    let t = r.pick(&tints);
    (Mat::FacadeA, jitter(r, t, 0.9, 1.05))
}

/// A tint with each colour channel scaled by a random factor in `[lo, hi)`, at most 1.
fn jitter(r: &mut Rand, c: Vec4, lo: f32, hi: f32) -> Vec4 {
    (c * Vec4::new(r.f(lo, hi), r.f(lo, hi), r.f(lo, hi), 1.0)).min(Vec4::ONE)
}

/// Roof material and tint.
pub(crate) fn roof_style(r: &mut Rand, pitched: bool) -> (Mat, Vec4) {
    let j = |r: &mut Rand, c: Vec4| jitter(r, c, 0.88, 1.08);
    if pitched {
        if r.chance(0.75) {
            let tints = [
                rgb(0.75, 0.3, 0.16),
                rgb(0.5, 0.25, 0.14),
                rgb(0.2, 0.2, 0.22),
                rgb(0.85, 0.25, 0.12),
                rgb(0.38, 0.4, 0.46),
                rgb(0.65, 0.45, 0.3),
            ];
            let t = r.pick(&tints);
            (Mat::RoofTiles, j(r, t))
        } else {
            let tints = [rgb(0.6, 0.62, 0.65), rgb(0.2, 0.32, 0.24), rgb(0.45, 0.18, 0.12), rgb(0.22, 0.23, 0.25)];
            let t = r.pick(&tints);
            (Mat::Metal, j(r, t))
        }
    } else {
        match r.weighted(&[0.42, 0.22, 0.2, 0.08, 0.08]) {
            0 => (Mat::Gravel, j(r, rgb(0.95, 0.95, 0.92))),
            1 => (Mat::Membrane, j(r, rgb(0.35, 0.35, 0.37))),
            2 => (Mat::Membrane, j(r, rgb(0.95, 0.95, 0.95))),
            3 => (Mat::Grass, j(r, rgb(0.95, 0.75, 0.55))),
            _ => (Mat::Metal, j(r, rgb(0.7, 0.72, 0.75))),
        }
    }
}

const SIDES: [(char, Vec2); 4] = [('w', Vec2::NEG_X), ('e', Vec2::X), ('n', Vec2::NEG_Y), ('s', Vec2::Y)];

/// Whether a sibling part touches side `side` of `p` along its full length and is at least
/// `height` tall (measured to its wall top).
fn side_covered(parts: &[Part], me: usize, side: char, height: f32) -> bool {
    let p = &parts[me].r;
    let eps = 1e-3;
    parts.iter().enumerate().any(|(i, q)| {
        if i == me || q.h < height - 0.01 {
            return false;
        }
        let o = &q.r;
        match side {
            'w' => (o.x1 - p.x0).abs() < eps && o.z0 <= p.z0 + eps && o.z1 >= p.z1 - eps,
            'e' => (o.x0 - p.x1).abs() < eps && o.z0 <= p.z0 + eps && o.z1 >= p.z1 - eps,
            'n' => (o.z1 - p.z0).abs() < eps && o.x0 <= p.x0 + eps && o.x1 >= p.x1 - eps,
            _ => (o.z0 - p.z1).abs() < eps && o.x0 <= p.x0 + eps && o.x1 >= p.x1 - eps,
        }
    })
}

fn side_edge(r: &Rect, side: char) -> (Vec2, Vec2) {
    match side {
        'w' => (Vec2::new(r.x0, r.z0), Vec2::new(r.x0, r.z1)),
        'e' => (Vec2::new(r.x1, r.z0), Vec2::new(r.x1, r.z1)),
        'n' => (Vec2::new(r.x0, r.z0), Vec2::new(r.x1, r.z0)),
        _ => (Vec2::new(r.x0, r.z1), Vec2::new(r.x1, r.z1)),
    }
}

/// Emits a building.
pub(crate) fn emit(sb: &mut SceneBuilder, b: &Building) {
    let mut r = Rand::new(b.seed, 0, 0);
    let tile = b.facade.tile_m();
    let u_off = r.f(0.0, tile);
    let v0 = b.base / tile;
    let roof_angle = r.index(2) as u32;
    let roof_uv = UvXf::quarter(b.roof_mat.tile_m(), roof_angle, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
    let at = b.parts.first().map(|p| p.r.centre()).unwrap_or(Vec2::ZERO);
    let y_ground = b.base - 0.15;
    for (pi, part) in b.parts.iter().enumerate() {
        let flat = part.roof == Roof::Flat;
        let parapet = if flat { b.parapet } else { 0.0 };
        let wall_top = part.h + parapet;
        // Walls.
        for (side, out) in SIDES {
            if side_covered(&b.parts, pi, side, wall_top) {
                continue;
            }
            let (a, e) = side_edge(&part.r, side);
            let u0 = if side == 'w' || side == 'e' { a.y } else { a.x } + u_off;
            let mb = sb.mesh(Category::Wall, b.facade, at);
            wall(mb, a, e, y_ground, b.base + wall_top, out, tile, u0, v0, b.wall_tint);
        }
        match part.roof {
            Roof::Flat => flat_roof(sb, b, pi, parapet, &roof_uv, &mut r),
            Roof::Gable | Roof::Hip => pitched_roof(sb, b, part, u_off, &mut r),
        }
    }
}

fn flat_roof(sb: &mut SceneBuilder, b: &Building, pi: usize, parapet: f32, uvx: &UvXf, r: &mut Rand) {
    let part = &b.parts[pi];
    let y = b.base + part.h;
    let t = 0.3;
    let has = |side: char| parapet > 0.0 && !side_covered(&b.parts, pi, side, part.h);
    let (pw, pe, pn, ps) = (has('w'), has('e'), has('n'), has('s'));
    let pr = &part.r;
    let inner = Rect {
        x0: pr.x0 + if pw { t } else { 0.0 },
        x1: pr.x1 - if pe { t } else { 0.0 },
        z0: pr.z0 + if pn { t } else { 0.0 },
        z1: pr.z1 - if ps { t } else { 0.0 },
    };
    let seed = (b.seed >> 7) as u32;
    let at = pr.centre();
    // Roof deck, subdivided so the tint can vary (dirt, wear).
    for piece in grid_split(&inner.poly(), 6.0) {
        crate::builder::flat(
            sb,
            Category::Roof,
            b.roof_mat,
            &piece,
            y,
            |p| uvx.apply(p),
            |p| b.roof_tint * (0.84 + 0.16 * world_fbm(p.x, p.y, 7.0, 2, seed)).min(1.0),
        );
    }
    if parapet > 0.0 {
        let ctile = Mat::Concrete.tile_m();
        let grey = rgb(0.85, 0.85, 0.85);
        let top = y + parapet;
        // Parapet caps (concrete, facing up) and inner faces.
        let caps = [
            (pn, Rect { z1: pr.z0 + t, ..*pr }),
            (ps, Rect { z0: pr.z1 - t, ..*pr }),
            (pw, Rect { x1: pr.x0 + t, z0: inner.z0, z1: inner.z1, ..*pr }),
            (pe, Rect { x0: pr.x1 - t, z0: inner.z0, z1: inner.z1, ..*pr }),
        ];
        for (on, cap) in caps {
            if on && cap.w() > 0.0 && cap.d() > 0.0 {
                crate::builder::flat(sb, Category::Roof, Mat::Concrete, &cap.poly(), top, |p| p / ctile, |_| grey);
            }
        }
        let mb = sb.mesh(Category::Wall, Mat::Concrete, at);
        let inner_faces = [
            (pn, Vec2::new(inner.x0, inner.z0), Vec2::new(inner.x1, inner.z0), Vec2::Y),
            (ps, Vec2::new(inner.x0, inner.z1), Vec2::new(inner.x1, inner.z1), Vec2::NEG_Y),
            (pw, Vec2::new(inner.x0, inner.z0), Vec2::new(inner.x0, inner.z1), Vec2::X),
            (pe, Vec2::new(inner.x1, inner.z0), Vec2::new(inner.x1, inner.z1), Vec2::NEG_X),
        ];
        for (on, a, e, out) in inner_faces {
            if on {
                wall(mb, a, e, y, top, out, ctile, a.x + a.y, 0.0, grey);
            }
        }
    }
    // Equipment.
    let Some(avail) = inner.inset(0.6) else { return };
    let mut occ: Vec<Rect> = Vec::new();
    for (i, q) in b.parts.iter().enumerate() {
        if i != pi
            && q.h > part.h + 0.01
            && let Some(o) = q.r.intersect(&pr.inset(-0.01).unwrap_or(*pr))
        {
            occ.push(o.inset(-0.8).unwrap_or(o));
        }
    }
    let area = avail.area();
    if r.chance(b.solar) && area > 60.0 {
        solar_array(sb, &avail, y, &mut occ, r);
    }
    if area > 120.0 && r.chance(0.7) {
        let (w, d) = (r.f(2.6, 3.6), r.f(2.6, 4.2));
        if let Some(rr) = place(r, &avail, w, d, &mut occ, 1.0) {
            let h = r.f(2.5, 3.0);
            let ctile = Mat::Concrete.tile_m();
            cuboid(
                sb,
                Category::RoofObject,
                &rr,
                y - 0.05,
                y + h,
                (Mat::Membrane, Skin::Tiled { tile: Mat::Membrane.tile_m(), u0: 0.3 }),
                (Mat::Concrete, Skin::Tiled { tile: ctile, u0: 0.0 }),
                rgb(0.8, 0.8, 0.8),
            );
        }
    }
    if area > 200.0 && r.chance(0.25) {
        let rad = r.f(1.0, 1.6);
        if let Some(rr) = place(r, &avail, rad * 2.0, rad * 2.0, &mut occ, 0.8) {
            octa_prism(
                sb,
                Category::RoofObject,
                rr.centre(),
                y - 0.05,
                y + r.f(2.0, 3.2),
                rad,
                Cell::SheetMetal,
                rgb(0.8, 0.82, 0.85),
            );
        }
    }
    let n_ac = ((area * b.equip / 35.0) as i64 + r.i(0, 3)).clamp(0, 16);
    for _ in 0..n_ac {
        let (w, d) = if r.chance(0.5) { (r.f(0.9, 2.2), r.f(0.8, 1.4)) } else { (r.f(0.8, 1.4), r.f(0.9, 2.2)) };
        if let Some(rr) = place(r, &avail, w, d, &mut occ, 0.4) {
            atlas_box(
                sb,
                Category::RoofObject,
                &rr,
                y - 0.05,
                y + r.f(0.7, 1.5),
                Cell::AcTop,
                Cell::SheetMetal,
                rgb(0.9, 0.9, 0.9),
            );
        }
    }
    let n_sky = ((area / 140.0) as i64 + r.i(-1, 2)).clamp(0, 8);
    for _ in 0..n_sky {
        let (w, d) = (r.f(1.2, 3.0), r.f(1.0, 2.4));
        if let Some(rr) = place(r, &avail, w, d, &mut occ, 0.6) {
            atlas_box(
                sb,
                Category::RoofObject,
                &rr,
                y - 0.05,
                y + r.f(0.3, 0.6),
                Cell::Skylight,
                Cell::SheetMetal,
                Vec4::ONE,
            );
        }
    }
    let n_vent = ((area / 90.0) as i64 + r.i(0, 3)).clamp(0, 10);
    for _ in 0..n_vent {
        let s = r.f(0.35, 0.7);
        if let Some(rr) = place(r, &avail, s, s, &mut occ, 0.3) {
            atlas_box(
                sb,
                Category::RoofObject,
                &rr,
                y - 0.05,
                y + r.f(0.4, 0.9),
                Cell::SheetMetal,
                Cell::SheetMetal,
                rgb(0.75, 0.75, 0.78),
            );
        }
    }
}

/// Places a `w x d` rectangle inside `avail`, clear of `occ` by `gap`; records it.
pub(crate) fn place(r: &mut Rand, avail: &Rect, w: f32, d: f32, occ: &mut Vec<Rect>, gap: f32) -> Option<Rect> {
    if avail.w() < w || avail.d() < d {
        return None;
    }
    for _ in 0..24 {
        let x = r.f(avail.x0, avail.x1 - w);
        let z = r.f(avail.z0, avail.z1 - d);
        let cand = Rect::new(x, z, x + w, z + d);
        if occ.iter().all(|o| !o.near(&cand, gap)) {
            occ.push(cand);
            return Some(cand);
        }
    }
    None
}

fn solar_array(sb: &mut SceneBuilder, avail: &Rect, y: f32, occ: &mut Vec<Rect>, r: &mut Rand) {
    let pitch_z = 2.3;
    for _ in 0..4 {
        let cols = r.i(3, 12).min((avail.w() / 1.05) as i64);
        let rows = r.i(2, 7).min(((avail.d() + 0.6) / pitch_z) as i64);
        if cols < 2 || rows < 1 {
            return;
        }
        let (w, d) = (cols as f32 * 1.05, rows as f32 * pitch_z - 0.6);
        if let Some(a) = place(r, avail, w, d, occ, 0.8) {
            for k in 0..rows {
                let zf = a.z1 - k as f32 * pitch_z;
                for j in 0..cols {
                    tilted_panel(sb, a.x0 + j as f32 * 1.05, zf, y);
                }
            }
            return;
        }
    }
}

fn pitched_roof(sb: &mut SceneBuilder, b: &Building, part: &Part, u_off: f32, r: &mut Rand) {
    let pr = &part.r;
    let (l0, l1, c0, c1) = if part.ridge_x { (pr.x0, pr.x1, pr.z0, pr.z1) } else { (pr.z0, pr.z1, pr.x0, pr.x1) };
    let w = |l: f32, c: f32, y: f32| if part.ridge_x { Vec3::new(l, y, c) } else { Vec3::new(c, y, l) };
    let hd = (c1 - c0) * 0.5;
    let cm = (c0 + c1) * 0.5;
    let top = b.base + part.h;
    let ridge_y = top + hd * part.pitch;
    let o = 0.35;
    let ye = top - o * part.pitch;
    let slope_k = (1.0 + part.pitch * part.pitch).sqrt();
    let tile = b.roof_mat.tile_m();
    let off = Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0));
    // UV on a slope: u along the eave, v = distance down the slope from the ridge line.
    let uv_long = |l: f32, c: f32| Vec2::new(l / tile, (c - cm).abs() * slope_k / tile) + off;
    let inside = w((l0 + l1) * 0.5, cm, top - 1.0);
    let at = pr.centre();
    let tint = b.roof_tint;
    let (rl0, rl1) = if part.roof == Roof::Hip {
        let a = (l0 + hd).min((l0 + l1) * 0.5);
        let e = (l1 - hd).max((l0 + l1) * 0.5);
        (a, e)
    } else {
        (l0 - o, l1 + o)
    };
    {
        let mb = sb.mesh(Category::Roof, b.roof_mat, at);
        for (ce, l_lo, l_hi) in [(c0 - o, l0 - o, l1 + o), (c1 + o, l0 - o, l1 + o)] {
            let pts = [w(l_lo, ce, ye), w(l_hi, ce, ye), w(rl1, cm, ridge_y), w(rl0, cm, ridge_y)];
            let uvs = [uv_long(l_lo, ce), uv_long(l_hi, ce), uv_long(rl1, cm), uv_long(rl0, cm)];
            mb.quad_out(pts, uvs, inside, tint);
        }
        if part.roof == Roof::Hip {
            for (le, lr) in [(l0 - o, rl0), (l1 + o, rl1)] {
                let uv_end = |l: f32, c: f32| Vec2::new(c / tile, (l - lr).abs() * slope_k / tile) + off;
                let pts = [w(le, c0 - o, ye), w(le, c1 + o, ye), w(lr, cm, ridge_y)];
                mb.tri_out(pts, [uv_end(le, c0 - o), uv_end(le, c1 + o), uv_end(lr, cm)], inside, tint);
            }
        }
    }
    if part.roof == Roof::Gable {
        // Gable end walls.
        let ftile = b.facade.tile_m();
        let mb = sb.mesh(Category::Wall, b.facade, at);
        for l in [l0, l1] {
            let pts = [w(l, c0, top), w(l, c1, top), w(l, cm, ridge_y)];
            let uv = |c: f32, y: f32| Vec2::new((c + u_off) / ftile, (b.base - y) / ftile);
            mb.tri_out(pts, [uv(c0, top), uv(c1, top), uv(cm, ridge_y)], inside, b.wall_tint);
        }
    }
    // Chimneys.
    let chimneys = r.weighted(&[0.35, 0.45, 0.2]);
    for _ in 0..chimneys {
        if l1 - l0 < 3.0 {
            break;
        }
        let l = r.f(l0 + 1.0, l1 - 1.0);
        let c = cm + r.f(-0.4, 0.4) * hd;
        let p = w(l, c, 0.0);
        let s = r.f(0.25, 0.4);
        let rect = Rect::centred(p.x, p.z, s, s);
        atlas_box(
            sb,
            Category::RoofObject,
            &rect,
            top,
            ridge_y + r.f(0.5, 1.0),
            Cell::SheetMetal,
            Cell::Brick,
            Vec4::ONE,
        );
    }
    if part.roof != Roof::Gable {
        return;
    }
    // Flush solar panels on the high-c slope, roof windows on the other one.
    let run = 1.7 / slope_k;
    let lift = 0.07 * slope_k;
    let slope_y = |c: f32| ridge_y - (c - cm).abs() * part.pitch + lift;
    if r.chance(b.solar) {
        let cols = (((l1 - l0) - 1.2) / 1.05).floor() as i64;
        let rows = ((hd - 0.6) / (run + 0.05)).floor().min(3.0) as i64;
        let used = r.i(cols / 2, cols + 1);
        let start = l0 + 0.6 + r.f(0.0, (cols - used).max(0) as f32 * 1.05);
        let mb = sb.mesh(Category::RoofObject, Mat::Props, at);
        for k in 0..rows.max(0) {
            let ca = cm + 0.35 + k as f32 * (run + 0.05);
            let cb = ca + run;
            for j in 0..used.max(0) {
                let la = start + j as f32 * 1.05;
                let lb = la + 1.0;
                let pts =
                    [w(la, ca, slope_y(ca)), w(lb, ca, slope_y(ca)), w(lb, cb, slope_y(cb)), w(la, cb, slope_y(cb))];
                let s = |u: f32, v: f32| Cell::Solar.uv(u, v);
                mb.quad_out(pts, [s(0.0, 0.0), s(1.0, 0.0), s(1.0, 1.0), s(0.0, 1.0)], inside, Vec4::ONE);
            }
        }
    }
    let windows = r.weighted(&[0.5, 0.25, 0.25]);
    let mb = sb.mesh(Category::RoofObject, Mat::Props, at);
    for _ in 0..windows {
        if l1 - l0 < 3.0 || hd < 2.5 {
            break;
        }
        let la = r.f(l0 + 0.8, l1 - 1.6);
        let ca = cm - r.f(0.8, hd - 1.6);
        let (lb, cb) = (la + 0.8, ca - 1.1);
        let pts = [w(la, ca, slope_y(ca)), w(lb, ca, slope_y(ca)), w(lb, cb, slope_y(cb)), w(la, cb, slope_y(cb))];
        let s = |u: f32, v: f32| Cell::Skylight.uv(u, v);
        mb.quad_out(pts, [s(0.0, 0.0), s(1.0, 0.0), s(1.0, 1.0), s(0.0, 1.0)], inside, Vec4::ONE);
    }
}
