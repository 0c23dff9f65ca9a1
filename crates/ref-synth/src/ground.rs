//! Ground-level geometry: carriageways and junctions (y = 0), lane markings, zebra crossings,
//! parking bays, manholes and drains (a few centimetres above), pavements with kerbs
//! ([`KERB`] = 0.15 m), street trees and parked cars, the river (water at [`WATER_Y`],
//! sloping banks, quay walls and parapets) and the bridges.
//!
//! Ground surfaces are cut into [`GRID`]-metre pieces so the world-space tint (large-scale
//! wear and stains carried by vertex colours) varies smoothly everywhere and never repeats.

use crate::builder::{Category, Cell, Mat, MeshBuilder, SceneBuilder, UvXf, flat, rgb, wall};
use crate::geom::{self, Poly, Rect, clip_rect, grid_split};
use crate::layout::{Block, GRID, KERB, Layout, PARKING, QUAY_FOOT_Y, River, Segment, WATER_Y};
use crate::noise::{Rand, stream, world_fbm};
use crate::props::{self, Car, Tree};
use glam::{Vec2, Vec3, Vec4};

/// Height of paint above the surface it is painted on, metres.
pub(crate) const PAINT: f32 = 0.025;
/// Height of manhole covers and drains above the surface, metres.
const COVER: f32 = 0.01;

/// Large-scale brightness variation of the ground at `p` (never repeats).
pub(crate) fn ground_tint(seed: u32, p: Vec2) -> f32 {
    let a = 0.87 + 0.13 * world_fbm(p.x, p.y, 28.0, 3, seed);
    let b = 0.96 + 0.04 * world_fbm(p.x, p.y, 5.0, 1, seed ^ 0x55);
    (a * b).min(1.0)
}

/// Ground pieces of `poly`: clipped to the city, cut on the grid and (unless it is carried
/// by a bridge) with the river corridor removed.
pub(crate) fn pieces(l: &Layout, poly: &[Vec2], bridge: bool) -> Vec<Poly> {
    let poly = clip_rect(poly, &l.square);
    let mut out = Vec::new();
    for cell in grid_split(&poly, GRID) {
        match (&l.river, bridge) {
            (Some(r), false) => out.extend(r.split_land(&cell)),
            _ => out.push(cell),
        }
    }
    out
}

/// Like [`pieces`] without the grid cut (for small decals).
pub(crate) fn land_clip(l: &Layout, poly: &[Vec2], bridge: bool) -> Vec<Poly> {
    let poly = clip_rect(poly, &l.square);
    if poly.len() < 3 {
        return Vec::new();
    }
    match (&l.river, bridge) {
        (Some(r), false) => r.split_land(&poly),
        _ => vec![poly],
    }
}

/// Outward horizontal normal of edge `a -> b` of a polygon with centroid `c`.
fn outward(a: Vec2, b: Vec2, c: Vec2) -> Vec2 {
    let d = (b - a).normalize_or_zero();
    let n = Vec2::new(-d.y, d.x);
    if n.dot((a + b) * 0.5 - c) < 0.0 { -n } else { n }
}

/// Vertical faces along the polygon edges that lie on the river corridor edge (quay walls).
pub(crate) fn quay_faces(sb: &mut SceneBuilder, l: &Layout, piece: &[Vec2], y_top: f32) {
    let Some(river) = &l.river else { return };
    let c = geom::centroid(piece);
    for i in 0..piece.len() {
        let (a, b) = (piece[i], piece[(i + 1) % piece.len()]);
        if a.distance(b) > 1e-3 && river.on_edge(a) && river.on_edge(b) {
            let out = outward(a, b, c);
            let mb = sb.mesh(Category::Bank, Mat::Concrete, c);
            wall(mb, a, b, QUAY_FOOT_Y, y_top, out, Mat::Concrete.tile_m(), a.x + a.y, 0.0, rgb(0.8, 0.78, 0.75));
        }
    }
}

/// Kerb faces along the polygon edges that lie on the sides of `kerb` (the kerb line).
fn kerb_faces(mb: &mut MeshBuilder, piece: &[Vec2], kerb: &Rect, tint: Vec4) {
    let c = geom::centroid(piece);
    let eps = 2e-3;
    for i in 0..piece.len() {
        let (a, b) = (piece[i], piece[(i + 1) % piece.len()]);
        let on = |v: f32, w: f32, k: f32| (v - k).abs() < eps && (w - k).abs() < eps;
        let hit = on(a.x, b.x, kerb.x0) || on(a.x, b.x, kerb.x1) || on(a.y, b.y, kerb.z0) || on(a.y, b.y, kerb.z1);
        if hit && a.distance(b) > 1e-3 {
            wall(mb, a, b, 0.0, KERB, outward(a, b, c), Mat::Concrete.tile_m(), a.x + a.y, 0.0, tint);
        }
    }
}

fn random_uv(r: &mut Rand, mat: Mat) -> UvXf {
    UvXf::angle(mat.tile_m(), r.f(0.0, std::f32::consts::TAU), Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)))
}

/// Ground surface over `poly` at height `y`, with quay walls where it meets the river (except
/// on a bridge, whose deck continues over the water).
#[allow(clippy::too_many_arguments)]
pub(crate) fn surface(
    sb: &mut SceneBuilder,
    l: &Layout,
    seed: u32,
    cat: Category,
    mat: Mat,
    poly: &[Vec2],
    y: f32,
    uvx: &UvXf,
    tint: Vec4,
    bridge: bool,
) {
    for piece in pieces(l, poly, bridge) {
        flat(sb, cat, mat, &piece, y, |p| uvx.apply(p), |p| (tint * ground_tint(seed, p)).with_w(1.0));
        if !bridge {
            quay_faces(sb, l, &piece, y);
        }
    }
}

/// A decal (paint, cover) on rectangle `r` mapped to atlas `cell`; `u` runs along x when
/// `u_along_x`, else along z.
fn decal(sb: &mut SceneBuilder, l: &Layout, bridge: bool, r: &Rect, y: f32, cell: Cell, u_along_x: bool, tint: Vec4) {
    for piece in land_clip(l, &r.poly(), bridge) {
        flat(
            sb,
            Category::Marking,
            Mat::Props,
            &piece,
            y,
            |p| {
                let fx = (p.x - r.x0) / r.w().max(1e-4);
                let fz = (p.y - r.z0) / r.d().max(1e-4);
                if u_along_x { cell.uv(fx, fz) } else { cell.uv(fz, fx) }
            },
            |_| tint,
        );
    }
}

/// Octagonal manhole cover of radius `rad` at `p`, texture rotated by `angle`.
fn manhole(sb: &mut SceneBuilder, l: &Layout, p: Vec2, y: f32, rad: f32, angle: f32) {
    if l.river.as_ref().is_some_and(|r| r.clearance(p) < rad + 0.2)
        || !l.square.inset(rad).is_some_and(|s| s.contains_pt(p))
    {
        return;
    }
    let poly: Poly = (0..8)
        .map(|k| {
            let a = (k as f32 + 0.5) * std::f32::consts::FRAC_PI_4;
            p + Vec2::new(a.cos(), a.sin()) * rad
        })
        .collect();
    let (s, c) = angle.sin_cos();
    flat(
        sb,
        Category::Marking,
        Mat::Props,
        &poly,
        y,
        |q| {
            let d = (q - p) / (2.0 * rad * 1.04);
            Cell::Manhole.uv(0.5 + c * d.x - s * d.y, 0.5 + s * d.x + c * d.y)
        },
        |_| Vec4::ONE,
    );
}

/// Carriageways, junctions, markings, covers and parked cars.
pub(crate) fn streets(sb: &mut SceneBuilder, l: &Layout, seed: u64, car_density: f32) {
    let tseed = (seed as u32) ^ 0xA5A5;
    for (k, (rect, bridge)) in l.junctions.iter().enumerate() {
        let mut r = Rand::new(seed, stream::STREET, 100_000 + k as u64);
        let uvx = random_uv(&mut r, Mat::Asphalt);
        surface(sb, l, tseed, Category::Road, Mat::Asphalt, &rect.poly(), 0.0, &uvx, Vec4::ONE, *bridge);
        if r.chance(0.4) {
            let p = Vec2::new(r.f(rect.x0 + 1.0, rect.x1 - 1.0), r.f(rect.z0 + 1.0, rect.z1 - 1.0));
            manhole(sb, l, p, COVER, 0.33, r.f(0.0, std::f32::consts::TAU));
        }
    }
    for seg in &l.segments {
        segment(sb, l, seg, seed, tseed, car_density);
    }
}

fn segment(sb: &mut SceneBuilder, l: &Layout, seg: &Segment, seed: u64, tseed: u32, car_density: f32) {
    let mut r = Rand::new(seed, stream::STREET, seg.id as u64);
    let st = &seg.street;
    let bridge = st.bridge;
    let uvx = random_uv(&mut r, Mat::Asphalt);
    let wear = r.f(0.85, 1.0);
    let carriageway = seg.carriageway().poly();
    surface(sb, l, tseed, Category::Road, Mat::Asphalt, &carriageway, 0.0, &uvx, Vec4::splat(wear), bridge);
    let (a0, a1) = (seg.a0, seg.a1);
    let len = a1 - a0;
    let (t0, t1) = (st.lo(), st.hi());
    let tt0 = t0 + if st.park_lo { PARKING } else { 0.0 };
    let tt1 = t1 - if st.park_hi { PARKING } else { 0.0 };
    let tc = (tt0 + tt1) * 0.5;
    let paint_white = Cell::Paint;
    let centre_cell = if st.yellow { Cell::PaintYellow } else { Cell::Paint };
    let ux = !seg.along_z;
    let paint = |sb: &mut SceneBuilder, pa: f32, pb: f32, ta: f32, tb: f32, cell: Cell| {
        if pb > pa && tb > ta {
            decal(sb, l, bridge, &seg.rect(pa, pb, ta, tb), PAINT, cell, ux, Vec4::ONE);
        }
    };
    let zebra = [len > 30.0 && r.chance(0.55), len > 30.0 && r.chance(0.55)];
    let m0 = a0 + if zebra[0] { 6.0 } else { 1.5 };
    let m1 = a1 - if zebra[1] { 6.0 } else { 1.5 };
    let dashed = |sb: &mut SceneBuilder, r: &mut Rand, t: f32, w: f32, dash: f32, gap: f32, cell: Cell| {
        let mut a = m0 + r.f(0.0, gap);
        while a + dash < m1 {
            paint(sb, a, a + dash, t - w * 0.5, t + w * 0.5, cell);
            a += dash + gap;
        }
    };
    if m1 - m0 > 4.0 {
        if st.lanes == 2 {
            let (dash, gap) = if r.chance(0.5) { (3.0, 6.0) } else { (4.5, 4.5) };
            dashed(sb, &mut r, tc, 0.15, dash, gap, centre_cell);
        } else {
            paint(sb, m0, m1, tc - 0.22, tc - 0.08, centre_cell);
            paint(sb, m0, m1, tc + 0.08, tc + 0.22, centre_cell);
            dashed(sb, &mut r, tt0 + 3.5, 0.13, 3.0, 5.0, paint_white);
            dashed(sb, &mut r, tt1 - 3.5, 0.13, 3.0, 5.0, paint_white);
        }
        // Edge lines (separating parking lanes or near the kerb).
        let e0 = if st.park_lo { tt0 } else { t0 + 0.35 };
        let e1 = if st.park_hi { tt1 } else { t1 - 0.35 };
        paint(sb, m0, m1, e0 - 0.06, e0 + 0.06, paint_white);
        paint(sb, m0, m1, e1 - 0.06, e1 + 0.06, paint_white);
    }
    // Zebra crossings and stop lines.
    for (end, on) in zebra.iter().enumerate() {
        if !on {
            continue;
        }
        let (za, zb) = if end == 0 { (a0 + 1.0, a0 + 4.0) } else { (a1 - 4.0, a1 - 1.0) };
        let mut t = t0 + 0.5;
        while t + 0.5 <= t1 - 0.3 {
            paint(sb, za, zb, t, t + 0.5, paint_white);
            t += 1.0;
        }
        let (sa, sb_) = if end == 0 { (zb + 1.0, zb + 1.4) } else { (za - 1.4, za - 1.0) };
        let (ta, tb) = if end == 0 { (tc + 0.3, tt1) } else { (tt0, tc - 0.3) };
        paint(sb, sa, sb_, ta, tb, paint_white);
    }
    // Parking bays and parked cars.
    let dir = seg.dir();
    for (on, lo) in [(st.park_lo, true), (st.park_hi, false)] {
        if !on {
            continue;
        }
        let (pa, pb) = if lo { (t0, tt0) } else { (tt1, t1) };
        let mut a = m0 + r.f(0.0, 2.0);
        let occupancy = (0.62 * car_density).clamp(0.0, 0.97);
        while a + 6.0 <= m1 {
            paint(sb, a - 0.06, a + 0.06, pa + 0.2, pb, paint_white);
            let heading = if lo { -dir } else { dir };
            if r.chance(occupancy) {
                let mid = seg.at(a + 3.0 + r.f(-0.4, 0.4), (pa + pb) * 0.5 + r.f(-0.12, 0.12));
                let clear = l.river.as_ref().is_none_or(|rv| rv.clearance(mid) > 3.0 || bridge);
                if clear && l.square.inset(3.0).is_some_and(|s| s.contains_pt(mid)) {
                    let side = Vec2::new(-heading.y, heading.x);
                    let d = (heading + side * r.f(-0.03, 0.03)).normalize_or_zero();
                    let c = Car::random(&mut r, mid, 0.0, d);
                    props::parked(sb, Some(c), mid, 0.0, d, true);
                }
            } else {
                // An empty bay: only the car changes may fill it.
                let mid = seg.at(a + 3.0, (pa + pb) * 0.5);
                let clear = l.river.as_ref().is_none_or(|rv| rv.clearance(mid) > 3.0 || bridge);
                if clear && l.square.inset(3.0).is_some_and(|s| s.contains_pt(mid)) {
                    props::parked(sb, None, mid, 0.0, heading, true);
                }
            }
            a += 6.0;
        }
    }
    // Manholes in the lanes, drains along the kerbs.
    let n_man = (len / 35.0) as i64 + r.i(0, 2);
    for _ in 0..n_man {
        let lane = r.index(st.lanes as usize) as f32;
        let p = seg.at(r.f(a0 + 2.0, a1 - 2.0), tt0 + (lane + 0.5) * (tt1 - tt0) / st.lanes as f32 + r.f(-0.5, 0.5));
        manhole(sb, l, p, COVER, r.f(0.3, 0.36), r.f(0.0, std::f32::consts::TAU));
    }
    for (t_in, t_out) in [(t0 + 0.05, t0 + 0.5), (t1 - 0.5, t1 - 0.05)] {
        let mut a = a0 + r.f(3.0, 12.0);
        while a + 1.0 < a1 - 2.0 {
            decal(sb, l, bridge, &seg.rect(a, a + 0.9, t_in, t_out), COVER, Cell::Drain, !ux, Vec4::ONE);
            a += r.f(18.0, 32.0);
        }
    }
}

/// Pavements around a block (with kerbs), pavement covers, street trees with grates.
pub(crate) fn pavements(sb: &mut SceneBuilder, l: &Layout, b: &Block, seed: u64, tree_density: f32) {
    let mut r = Rand::new(seed, stream::BLOCK, 10_000 + b.id as u64);
    let o = b.outer;
    let [pw, pe, pn, ps] = b.pave;
    let strips = [
        (Rect { z1: o.z0 + pn, ..o }, 0u32),
        (Rect { z0: o.z1 - ps, ..o }, 0u32),
        (Rect { x1: o.x0 + pw, z0: o.z0 + pn, z1: o.z1 - ps, ..o }, 1u32),
        (Rect { x0: o.x1 - pe, z0: o.z0 + pn, z1: o.z1 - ps, ..o }, 1u32),
    ];
    let tseed = (seed as u32) ^ 0x3C3C;
    let tint = rgb(1.0, 1.0, 1.0) * r.f(0.9, 1.0);
    for (strip, quarter) in strips {
        let uvx = UvXf::quarter(Mat::Pavement.tile_m(), quarter, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
        for piece in pieces(l, &strip.poly(), false) {
            flat(
                sb,
                Category::Pavement,
                Mat::Pavement,
                &piece,
                KERB,
                |p| uvx.apply(p),
                |p| (tint * ground_tint(tseed, p)).with_w(1.0),
            );
            let mb = sb.mesh(Category::Kerb, Mat::Concrete, geom::centroid(&piece));
            kerb_faces(mb, &piece, &o, rgb(0.85, 0.85, 0.85));
            quay_faces(sb, l, &piece, KERB);
        }
    }
    // Street trees near the kerb of wide pavements, with grates; covers elsewhere.
    let sides = [
        (pn, Vec2::new(o.x0, o.z0 + 1.2), Vec2::new(o.x1, o.z0 + 1.2)),
        (ps, Vec2::new(o.x0, o.z1 - 1.2), Vec2::new(o.x1, o.z1 - 1.2)),
        (pw, Vec2::new(o.x0 + 1.2, o.z0), Vec2::new(o.x0 + 1.2, o.z1)),
        (pe, Vec2::new(o.x1 - 1.2, o.z0), Vec2::new(o.x1 - 1.2, o.z1)),
    ];
    for (w, a, e) in sides {
        let len = a.distance(e);
        let dir = (e - a).normalize_or_zero();
        if w >= 2.9 && r.chance(0.6) {
            let spacing = r.f(8.0, 13.0);
            let mut s = r.f(5.0, 8.0);
            let (r0, r1) = (r.f(2.0, 3.0), r.f(3.0, 4.2));
            while s < len - 5.0 {
                let p = a + dir * (s + r.f(-0.6, 0.6));
                let ok = l.square.inset(r1 * props::CROWN_REACH).is_some_and(|q| q.contains_pt(p))
                    && l.river.as_ref().is_none_or(|rv| rv.clearance(p) > 2.0);
                if ok && r.chance((0.8 * tree_density).min(1.0)) {
                    let grate = Rect::centred(p.x, p.y, 0.7, 0.7);
                    decal(sb, l, false, &grate, KERB + PAINT, Cell::TreeGrate, true, Vec4::ONE);
                    let t = Tree::random(&mut r, p, KERB, r0, r1);
                    props::tree(sb, &t);
                }
                s += spacing;
            }
        }
        let covers = (len / 40.0) as i64 + r.i(0, 2);
        for _ in 0..covers {
            let p = a + dir * r.f(2.0, (len - 2.0).max(2.0)) + Vec2::new(dir.y, -dir.x) * r.f(-0.4, 0.4);
            manhole(sb, l, p, KERB + COVER, r.f(0.25, 0.32), r.f(0.0, std::f32::consts::TAU));
        }
    }
}

/// Water, banks, quay parapets and bridges.
pub(crate) fn river(sb: &mut SceneBuilder, l: &Layout, seed: u64) {
    let Some(rv) = &l.river else { return };
    let half = l.half;
    let decks: Vec<(f32, f32)> = l.xs.iter().filter(|s| s.bridge).map(|s| (s.lo() - s.pave, s.hi() + s.pave)).collect();
    let tseed = (seed as u32) ^ 0x7E57;
    let water_uv = UvXf::quarter(Mat::Water.tile_m(), 0, Vec2::ZERO);
    let bank_uv = UvXf::quarter(Mat::Cobble.tile_m() * 3.5, 0, Vec2::new(0.3, 0.6));
    let wh = rv.water_half;
    for i in 0..rv.columns() {
        let xa = rv.x(i).max(-half);
        let xb = rv.x(i + 1).min(half);
        if xb - xa < 1e-3 {
            continue;
        }
        let inside = |z: f32| z.abs() <= half;
        if !(inside(rv.edge(xa, -1.0, rv.half))
            && inside(rv.edge(xb, 1.0, rv.half))
            && inside(rv.edge(xa, 1.0, rv.half))
            && inside(rv.edge(xb, -1.0, rv.half)))
        {
            continue;
        }
        // Water in three strips across.
        let offs = [-(wh + 1.0), -(wh + 1.0) / 3.0, (wh + 1.0) / 3.0, wh + 1.0];
        for k in 0..3 {
            let (da, db) = (offs[k], offs[k + 1]);
            let poly = vec![
                Vec2::new(xa, rv.edge(xa, 1.0, da)),
                Vec2::new(xb, rv.edge(xb, 1.0, da)),
                Vec2::new(xb, rv.edge(xb, 1.0, db)),
                Vec2::new(xa, rv.edge(xa, 1.0, db)),
            ];
            flat(
                sb,
                Category::Water,
                Mat::Water,
                &poly,
                WATER_Y,
                |p| water_uv.apply(p),
                |p| Vec4::splat(0.8 + 0.2 * ground_tint(tseed, p)).with_w(1.0),
            );
        }
        // Sloping banks from the quay foot down below the water line.
        for side in [-1.0, 1.0] {
            let pts = [
                Vec3::new(xa, QUAY_FOOT_Y, rv.edge(xa, side, rv.half)),
                Vec3::new(xb, QUAY_FOOT_Y, rv.edge(xb, side, rv.half)),
                Vec3::new(xb, WATER_Y - 0.3, rv.edge(xb, side, wh)),
                Vec3::new(xa, WATER_Y - 0.3, rv.edge(xa, side, wh)),
            ];
            let uvs = pts.map(|p| bank_uv.apply(Vec2::new(p.x, p.z + p.y)));
            let c = (pts[0] + pts[2]) * 0.5;
            let mb = sb.mesh(Category::Bank, Mat::Cobble, Vec2::new(c.x, c.z));
            let tint = rgb(0.75, 0.78, 0.7) * (0.8 + 0.2 * ground_tint(tseed, Vec2::new(c.x, c.z)));
            mb.quad_out(pts, uvs, Vec3::new(c.x, -20.0, c.z), tint.with_w(1.0));
        }
        // Parapets along both quays, interrupted by bridge decks.
        let mut spans = vec![(xa, xb)];
        for (d0, d1) in &decks {
            spans = spans
                .into_iter()
                .flat_map(|(a, b)| {
                    let mut v = Vec::new();
                    if a < *d0 {
                        v.push((a, b.min(*d0)));
                    }
                    if b > *d1 {
                        v.push((a.max(*d1), b));
                    }
                    v.into_iter().filter(|(a, b)| b - a > 1e-3).collect::<Vec<_>>()
                })
                .collect();
        }
        for (a, b) in spans {
            for side in [-1.0, 1.0] {
                quay_parapet(
                    sb,
                    rv,
                    a,
                    b,
                    side,
                    decks.iter().any(|(d0, d1)| (a - d1).abs() < 1e-3 || (b - d0).abs() < 1e-3),
                );
            }
        }
    }
    for (k, s) in l.xs.iter().filter(|s| s.bridge).enumerate() {
        bridge(sb, l, rv, s.lo(), s.hi(), s.pave, seed, k);
    }
}

fn quay_parapet(sb: &mut SceneBuilder, rv: &River, a: f32, b: f32, side: f32, capped: bool) {
    let (d_out, d_in) = (rv.half + 0.03, rv.half + 0.35);
    let (y0, y1) = (-0.05, 1.05);
    let pa = Vec2::new(a, rv.edge(a, side, d_out));
    let pb = Vec2::new(b, rv.edge(b, side, d_out));
    let qa = Vec2::new(a, rv.edge(a, side, d_in));
    let qb = Vec2::new(b, rv.edge(b, side, d_in));
    let tile = Mat::Concrete.tile_m();
    let col = rgb(0.82, 0.8, 0.78);
    let c = (pa + qb) * 0.5;
    flat(sb, Category::Bank, Mat::Concrete, &[pa, pb, qb, qa], y1, |p| p / tile * 2.0, |_| col);
    let mb = sb.mesh(Category::Bank, Mat::Concrete, c);
    wall(mb, pa, pb, y0, y1, outward(pa, pb, c), tile, a, 0.0, col);
    wall(mb, qa, qb, y0, y1, outward(qa, qb, c), tile, a, 0.0, col);
    if capped {
        wall(mb, pa, qa, y0, y1, outward(pa, qa, c), tile, a, 0.0, col);
        wall(mb, pb, qb, y0, y1, outward(pb, qb, c), tile, b, 0.0, col);
    }
}

fn bridge(sb: &mut SceneBuilder, l: &Layout, rv: &River, lo: f32, hi: f32, pave: f32, seed: u64, k: usize) {
    let mut r = Rand::new(seed, stream::BRIDGE, k as u64);
    let (x0, x1) = (lo - pave, hi + pave);
    let zs = |x: f32| (rv.edge(x, -1.0, rv.half), rv.edge(x, 1.0, rv.half));
    let (za, zb) = zs(x0);
    let (zc, zd) = zs(x1);
    let zmin = za.min(zc) - 1.0;
    let zmax = zb.max(zd) + 1.0;
    let uvx = UvXf::quarter(Mat::Pavement.tile_m(), 1, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
    let tseed = (seed as u32) ^ 0x3C3C;
    let carriage = Rect::new(lo, zmin - 10.0, hi, zmax + 10.0);
    for (a, b) in [(x0, lo), (hi, x1)] {
        let strip = Rect::new(a, zmin, b, zmax);
        for piece in rv.split_inside(&clip_rect(&strip.poly(), &l.square)) {
            for cell in grid_split(&piece, GRID) {
                flat(
                    sb,
                    Category::Pavement,
                    Mat::Pavement,
                    &cell,
                    KERB,
                    |p| uvx.apply(p),
                    |p| Vec4::splat(ground_tint(tseed, p)).with_w(1.0),
                );
                let mb = sb.mesh(Category::Kerb, Mat::Concrete, geom::centroid(&cell));
                kerb_faces(mb, &cell, &carriage, rgb(0.85, 0.85, 0.85));
            }
        }
    }
    let tile = Mat::Concrete.tile_m();
    let col = rgb(0.78, 0.77, 0.75);
    // Parapets on the outer edges of the sidewalks.
    for (pa, pb) in [(x0, x0 + 0.3), (x1 - 0.3, x1)] {
        let (z0, z1) = zs((pa + pb) * 0.5);
        let rect = Rect::new(pa, z0 - 0.5, pb, z1 + 0.5);
        crate::builder::cuboid(
            sb,
            Category::Bridge,
            &rect,
            KERB - 0.05,
            KERB + 1.1,
            (Mat::Concrete, crate::builder::Skin::Tiled { tile, u0: 0.0 }),
            (Mat::Concrete, crate::builder::Skin::Tiled { tile, u0: 0.5 }),
            col,
        );
    }
    // Deck fascias.
    let mb = sb.mesh(Category::Bridge, Mat::Concrete, Vec2::new(x0, zmin));
    for (x, out) in [(x0, Vec2::NEG_X), (x1, Vec2::X)] {
        let (z0, z1) = zs(x);
        wall(mb, Vec2::new(x, z0), Vec2::new(x, z1), QUAY_FOOT_Y - 0.3, KERB, out, tile, z0, 0.0, col);
    }
    // A pier in mid-stream.
    let xm = (x0 + x1) * 0.5;
    let zm = rv.edge(xm, 1.0, 0.0);
    let pier = Rect::new(x0 + 1.0, zm - 1.0, x1 - 1.0, zm + 1.0);
    crate::builder::cuboid(
        sb,
        Category::Bridge,
        &pier,
        WATER_Y - 0.5,
        -0.3,
        (Mat::Concrete, crate::builder::Skin::Tiled { tile, u0: 0.0 }),
        (Mat::Concrete, crate::builder::Skin::Tiled { tile, u0: 0.2 }),
        col,
    );
}
