//! Block content: each block is split into parcels by land use (perimeter ring of town
//! houses, detached houses with gardens, office towers, courtyard buildings, parks, car
//! parks, plazas), and each parcel gets its ground surface and objects.
//!
//! Everything in a block comes from the block's own random stream, so blocks are
//! independent of each other.

use crate::builder::{Category, Cell, Mat, SceneBuilder, UvXf, flat, rgb, wall};
use crate::buildings::{self, Building, Part, Roof, facade_style, roof_style};
use crate::geom::{Poly, Rect, oriented_rect};
use crate::ground::{self, PAINT, ground_tint, land_clip, pieces, surface};
use crate::layout::{Block, KERB, Kind, Layout, RIVER_BUFFER};
use crate::noise::{Rand, stream};
use crate::props::{self, Car, Tree, atlas_box, bench, hedge, octa_prism};
use glam::{Vec2, Vec4};

/// Densities from the configuration.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Density {
    pub trees: f32,
    pub cars: f32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Use {
    Perimeter,
    /// Detached houses; the street side when the parcel is one row deep.
    Houses(Option<char>),
    Towers,
    Courtyard,
    Park,
    Parking,
    Plaza,
}

/// Placement bookkeeping of one block.
struct Site<'a> {
    l: &'a Layout,
    occ: Vec<Rect>,
    trees: Vec<(Vec2, f32)>,
}

impl Site<'_> {
    /// Whether a building footprint fits: inside the city, away from the river, free.
    fn free(&self, r: &Rect, gap: f32) -> bool {
        let inside = self.l.square.inset(0.5).is_some_and(|s| s.contains(r));
        let dry = self.l.river.as_ref().is_none_or(|rv| rv.min_clearance(&r.samples(3.0)) > RIVER_BUFFER);
        inside && dry && self.occ.iter().all(|o| !o.near(r, gap))
    }

    /// Whether a tree of crown radius `rad` fits at `p`.
    fn tree_ok(&self, p: Vec2, rad: f32, spacing: f32) -> bool {
        let inside = self.l.square.inset(rad * props::CROWN_REACH).is_some_and(|s| s.contains_pt(p));
        let dry = self.l.river.as_ref().is_none_or(|rv| rv.clearance(p) > rad * 0.6 + 0.5);
        inside
            && dry
            && self.occ.iter().all(|o| o.dist(p) > rad * 0.8 + 0.3)
            && self.trees.iter().all(|(q, r)| q.distance(p) > (r + rad) * spacing)
    }

    /// Whether `p` is on land inside the city with `margin` metres to spare.
    fn dry(&self, p: Vec2, margin: f32) -> bool {
        self.l.square.inset(margin).is_some_and(|s| s.contains_pt(p))
            && self.l.river.as_ref().is_none_or(|rv| rv.clearance(p) > margin)
    }

    /// A bench, if its spot is dry.
    fn bench(&self, sb: &mut SceneBuilder, p: Vec2, along_x: bool) {
        if self.dry(p, 1.2) {
            bench(sb, p, KERB, along_x);
        }
    }

    fn tree(&mut self, sb: &mut SceneBuilder, t: &Tree) {
        self.trees.push((t.p, t.r));
        props::tree(sb, t);
    }
}

/// Emits a block: pavements, parcels and their content.
pub(crate) fn block(sb: &mut SceneBuilder, l: &Layout, b: &Block, seed: u64, dens: Density) {
    ground::pavements(sb, l, b, seed, dens.trees);
    let mut r = Rand::new(seed, stream::BLOCK, b.id as u64);
    let mut site = Site { l, occ: Vec::new(), trees: Vec::new() };
    let tseed = (seed as u32) ^ 0x6B6B;
    for (rect, use_) in plan(b, &mut r) {
        let mut pr = Rand::new(r.u64(), 0, 0);
        let base = parcel_ground(sb, l, &rect, use_, tseed, &mut pr);
        match use_ {
            Use::Perimeter => perimeter(sb, &mut site, &rect, b, &mut pr, dens, base),
            Use::Houses(front) => houses(sb, &mut site, &rect, front, &mut pr, dens),
            Use::Towers => towers(sb, &mut site, &rect, b, &mut pr),
            Use::Courtyard => courtyard(sb, &mut site, &rect, b, &mut pr, dens, base),
            Use::Park => park(sb, &mut site, &rect, &mut pr, dens),
            Use::Parking => parking(sb, &mut site, &rect, &mut pr, dens),
            Use::Plaza => plaza(sb, &mut site, &rect, &mut pr, dens),
        }
    }
}

fn plan(b: &Block, r: &mut Rand) -> Vec<(Rect, Use)> {
    let i = b.interior;
    let long_x = i.w() >= i.d();
    let split = |t: f32| i.split(long_x, t);
    match b.kind {
        Kind::Perimeter => vec![(i, Use::Perimeter)],
        Kind::Houses => {
            let short = i.w().min(i.d());
            if short > 75.0 {
                // Two rows of houses facing the streets, something else in the middle.
                let da = r.f(26.0, 32.0) / short;
                let db = r.f(26.0, 32.0) / short;
                let (a, rest) = i.split(!long_x, da);
                let (mid, c) = rest.split(!long_x, 1.0 - db / (1.0 - da));
                let fronts = if long_x { ('n', 's') } else { ('w', 'e') };
                let middle =
                    [Use::Park, Use::Parking, Use::Courtyard, Use::Houses(None)][r.weighted(&[0.45, 0.2, 0.15, 0.2])];
                vec![(a, Use::Houses(Some(fronts.0))), (mid, middle), (c, Use::Houses(Some(fronts.1)))]
            } else {
                vec![(i, Use::Houses(None))]
            }
        }
        Kind::Park => vec![(i, Use::Park)],
        Kind::Plaza => {
            if i.area() > 3500.0 {
                let (a, c) = split(r.f(0.4, 0.6));
                let other = if b.urban > 0.6 { Use::Towers } else { Use::Courtyard };
                if r.chance(0.5) { vec![(a, Use::Plaza), (c, other)] } else { vec![(a, other), (c, Use::Plaza)] }
            } else {
                vec![(i, Use::Plaza)]
            }
        }
        Kind::Towers => {
            let (a, c) = split(r.f(0.55, 0.75));
            let other = if r.chance(0.6) { Use::Parking } else { Use::Plaza };
            if r.chance(0.5) { vec![(a, Use::Towers), (c, other)] } else { vec![(c, Use::Towers), (a, other)] }
        }
        Kind::Courtyard => {
            if i.w().max(i.d()) > 110.0 {
                let (a, c) = split(0.5);
                vec![(a, Use::Courtyard), (c, Use::Courtyard)]
            } else {
                vec![(i, Use::Courtyard)]
            }
        }
        Kind::Parking => {
            if i.area() > 4000.0 && r.chance(0.85) {
                let (a, c) = split(r.f(0.45, 0.65));
                vec![(a, Use::Parking), (c, if b.urban > 0.5 { Use::Perimeter } else { Use::Houses(None) })]
            } else {
                vec![(i, Use::Parking)]
            }
        }
        Kind::Mixed => {
            let other =
                [Use::Houses(None), Use::Perimeter, Use::Parking, Use::Courtyard][r.weighted(&[0.4, 0.3, 0.15, 0.15])];
            if r.chance(0.5) {
                let (a, c) = split(r.f(0.35, 0.6));
                if r.chance(0.5) { vec![(a, Use::Park), (c, other)] } else { vec![(a, other), (c, Use::Park)] }
            } else {
                // Buildings in one corner, an L-shaped park around it.
                let (fx, fz) = (r.f(0.4, 0.65), r.f(0.4, 0.65));
                let (west, north) = (r.chance(0.5), r.chance(0.5));
                let cx = if west { i.x0 + i.w() * fx } else { i.x1 - i.w() * fx };
                let cz = if north { i.z0 + i.d() * fz } else { i.z1 - i.d() * fz };
                let corner = Rect::new(if west { i.x0 } else { i.x1 }, if north { i.z0 } else { i.z1 }, cx, cz);
                let strip = if north { Rect { z0: cz, ..i } } else { Rect { z1: cz, ..i } };
                let band = Rect { z0: corner.z0, z1: corner.z1, ..i };
                let rest = if west { Rect { x0: cx, ..band } } else { Rect { x1: cx, ..band } };
                vec![(corner, other), (strip, Use::Park), (rest, Use::Park)]
            }
        }
    }
}

fn parcel_ground(sb: &mut SceneBuilder, l: &Layout, rect: &Rect, use_: Use, tseed: u32, r: &mut Rand) -> Mat {
    let grass = (Mat::Grass, rgb(r.f(0.85, 1.0), r.f(0.88, 1.0), r.f(0.75, 0.95)));
    let (mat, tint) = match use_ {
        Use::Houses(_) | Use::Park => grass,
        Use::Perimeter | Use::Courtyard => {
            if r.chance(0.55) {
                grass
            } else {
                (Mat::Cobble, rgb(1.0, 0.97, 0.92) * r.f(0.85, 1.0))
            }
        }
        Use::Towers => (Mat::Pavement, rgb(0.95, 0.93, 0.9) * r.f(0.9, 1.0)),
        Use::Parking => (Mat::Asphalt, Vec4::splat(r.f(0.85, 1.0))),
        Use::Plaza => {
            if r.chance(0.5) {
                (Mat::Cobble, rgb(1.0, 0.95, 0.88))
            } else {
                (Mat::Pavement, rgb(0.98, 0.95, 0.9))
            }
        }
    };
    let uvx = if mat == Mat::Pavement {
        UvXf::quarter(mat.tile_m(), r.index(2) as u32, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)))
    } else {
        UvXf::angle(mat.tile_m(), r.f(0.0, std::f32::consts::TAU), Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)))
    };
    surface(sb, l, tseed, Category::Ground, mat, &rect.poly(), KERB, &uvx, tint.with_w(1.0), false);
    mat
}

/// Overlay surface (paths, driveways) `lift` above the block ground.
fn overlay(sb: &mut SceneBuilder, l: &Layout, poly: &[Vec2], lift: f32, mat: Mat, uvx: &UvXf, tint: Vec4, tseed: u32) {
    for piece in pieces(l, poly, false) {
        flat(
            sb,
            Category::Ground,
            mat,
            &piece,
            KERB + lift,
            |p| uvx.apply(p),
            |p| (tint * ground_tint(tseed, p)).with_w(1.0),
        );
    }
}

fn new_building(r: &mut Rand, parts: Vec<Part>, office: bool, pitched: bool) -> Building {
    let (facade, wall_tint) = facade_style(r, office);
    let (roof_mat, roof_tint) = roof_style(r, pitched);
    Building {
        parts,
        base: KERB,
        facade,
        wall_tint,
        roof_mat,
        roof_tint,
        parapet: if r.chance(0.8) { r.f(0.4, 1.1) } else { 0.0 },
        equip: r.f(0.2, 0.8),
        solar: r.f(0.1, 0.55),
        seed: r.u64(),
    }
}

/// Lots of random length (`min..max`) covering `[a, b]`.
fn lots(r: &mut Rand, a: f32, b: f32, min: f32, max: f32) -> Vec<(f32, f32)> {
    let mut out = Vec::new();
    let mut s = a;
    while b - s > 0.0 {
        let mut len = r.f(min, max);
        if b - s - len < min * 0.6 {
            len = b - s;
        }
        out.push((s, s + len));
        s += len;
    }
    out
}

fn perimeter(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, b: &Block, r: &mut Rand, dens: Density, base: Mat) {
    let dp = r.f(10.0, 14.0);
    let floors0 = 3 + (b.urban * 3.5) as i64 + r.i(0, 2);
    let gable_share = r.f(0.2, 0.7);
    if p.w() < 2.0 * dp + 6.0 || p.d() < 2.0 * dp + 6.0 {
        // Too small for a courtyard: a row of buildings filling the parcel.
        let long_x = p.w() >= p.d();
        let (a, e) = if long_x { (p.x0, p.x1) } else { (p.z0, p.z1) };
        for (s0, s1) in lots(r, a, e, 10.0, 22.0) {
            let rect = if long_x { Rect::new(s0, p.z0, s1, p.z1) } else { Rect::new(p.x0, s0, p.x1, s1) };
            town_house(sb, site, rect, long_x, floors0, gable_share, r);
        }
        return;
    }
    let sides = [
        (Rect { z1: p.z0 + dp, ..*p }, true),
        (Rect { z0: p.z1 - dp, ..*p }, true),
        (Rect { x1: p.x0 + dp, z0: p.z0 + dp, z1: p.z1 - dp, ..*p }, false),
        (Rect { x0: p.x1 - dp, z0: p.z0 + dp, z1: p.z1 - dp, ..*p }, false),
    ];
    for (side, along_x) in sides {
        let (a, e) = if along_x { (side.x0, side.x1) } else { (side.z0, side.z1) };
        for (s0, s1) in lots(r, a, e, 9.0, 24.0) {
            if r.chance(0.07) {
                continue;
            }
            let rect = if along_x { Rect::new(s0, side.z0, s1, side.z1) } else { Rect::new(side.x0, s0, side.x1, s1) };
            town_house(sb, site, rect, along_x, floors0, gable_share, r);
        }
    }
    if let Some(inner) = p.inset(dp) {
        court_fill(sb, site, &inner, floors0, r, dens, base);
    }
}

/// Fills the courtyard inside a ring of buildings (`inner` is the ring's inner edge): rear
/// buildings, garages, lawns or paving, parked cars, trees, a play corner.
fn court_fill(
    sb: &mut SceneBuilder,
    site: &mut Site,
    inner: &Rect,
    floors: i64,
    r: &mut Rand,
    dens: Density,
    base: Mat,
) {
    let l = site.l;
    let Some(court) = inner.inset(2.0) else { return };
    if court.w() < 6.0 || court.d() < 6.0 {
        return;
    }
    let tseed = r.u64() as u32;
    // Lawns on paving, or paved paths across a lawn.
    if base == Mat::Grass {
        let uvx = UvXf::quarter(Mat::Pavement.tile_m(), 0, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
        let (cx, cz) = (r.f(court.x0 + 2.0, court.x1 - 2.0), r.f(court.z0 + 2.0, court.z1 - 2.0));
        overlay(
            sb,
            l,
            &Rect::new(inner.x0, cz - 1.2, inner.x1, cz + 1.2).poly(),
            0.03,
            Mat::Pavement,
            &uvx,
            rgb(0.95, 0.95, 0.95),
            tseed,
        );
        if r.chance(0.6) {
            overlay(
                sb,
                l,
                &Rect::new(cx - 1.2, inner.z0, cx + 1.2, inner.z1).poly(),
                0.05,
                Mat::Pavement,
                &uvx,
                rgb(0.95, 0.95, 0.95),
                tseed,
            );
        }
    } else {
        let uvx =
            UvXf::angle(Mat::Grass.tile_m(), r.f(0.0, std::f32::consts::TAU), Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
        for k in 0..r.i(1, 4) {
            let (w, d) = (r.f(0.25, 0.6) * court.w(), r.f(0.25, 0.6) * court.d());
            let x = r.f(court.x0, court.x1 - w);
            let z = r.f(court.z0, court.z1 - d);
            let lift = 0.03 + 0.02 * k as f32;
            overlay(sb, l, &Rect::new(x, z, x + w, z + d).poly(), lift, Mat::Grass, &uvx, rgb(0.9, 0.95, 0.85), tseed);
        }
    }
    // Rear buildings and garage rows against the ring.
    let against = |r: &mut Rand, w: f32, d: f32| -> Rect {
        match r.index(4) {
            0 => {
                let x = r.f(inner.x0, (inner.x1 - w).max(inner.x0));
                Rect::new(x, inner.z0, x + w, inner.z0 + d)
            }
            1 => {
                let x = r.f(inner.x0, (inner.x1 - w).max(inner.x0));
                Rect::new(x, inner.z1 - d, x + w, inner.z1)
            }
            2 => {
                let z = r.f(inner.z0, (inner.z1 - w).max(inner.z0));
                Rect::new(inner.x0, z, inner.x0 + d, z + w)
            }
            _ => {
                let z = r.f(inner.z0, (inner.z1 - w).max(inner.z0));
                Rect::new(inner.x1 - d, z, inner.x1, z + w)
            }
        }
    };
    let n_rear = ((court.area() / 700.0) as i64).min(3) + r.i(-1, 2);
    for _ in 0..n_rear.max(0) {
        let (w, d) = (r.f(6.0, 14.0), r.f(5.0, 9.0));
        let rect = against(r, w, d);
        if inner.contains(&rect) && site.free(&rect, -0.01) && rect.w() < inner.w() * 0.6 && rect.d() < inner.d() * 0.6
        {
            site.occ.push(rect);
            let h = r.i(1, floors.max(2)) as f32 * 3.0 + 0.4;
            let pitched = r.chance(0.4);
            let part = if pitched { Part::pitched(rect, h, Roof::Gable, r.f(0.5, 0.9)) } else { Part::flat(rect, h) };
            let bld = new_building(r, vec![part], false, pitched);
            buildings::emit(sb, &bld);
        }
    }
    if r.chance(0.35) {
        let count = r.i(2, 6);
        let rect = against(r, count as f32 * 3.1, 6.0);
        if inner.contains(&rect) && site.free(&rect, -0.01) {
            site.occ.push(rect);
            let along_x = rect.w() > rect.d();
            let (a0, len) = if along_x { (rect.x0, rect.w()) } else { (rect.z0, rect.d()) };
            let roof = roof_style(r, false);
            for k in 0..count {
                let s0 = a0 + len * k as f32 / count as f32;
                let s1 = a0 + len * (k + 1) as f32 / count as f32;
                let g = if along_x { Rect { x0: s0, x1: s1, ..rect } } else { Rect { z0: s0, z1: s1, ..rect } };
                let mut bld = new_building(r, vec![Part::flat(g, 2.6)], false, false);
                bld.parapet = 0.0;
                bld.equip = 0.0;
                bld.solar = 0.0;
                (bld.roof_mat, bld.roof_tint) = roof;
                buildings::emit(sb, &bld);
            }
        }
    }
    // Cars parked nose-in along one side.
    if r.chance(0.45 * dens.cars.min(1.5)) {
        let along_x = court.w() >= court.d();
        let row = if along_x {
            if r.chance(0.5) { Rect { z1: court.z0 + 5.2, ..court } } else { Rect { z0: court.z1 - 5.2, ..court } }
        } else if r.chance(0.5) {
            Rect { x1: court.x0 + 5.2, ..court }
        } else {
            Rect { x0: court.x1 - 5.2, ..court }
        };
        let (a0, a1) = if along_x { (row.x0, row.x1) } else { (row.z0, row.z1) };
        let mut a = a0 + 0.5;
        while a + 2.5 <= a1 {
            let bay = if along_x { Rect { x0: a, x1: a + 2.5, ..row } } else { Rect { z0: a, z1: a + 2.5, ..row } };
            if r.chance(0.75) && site.free(&bay, 0.1) {
                site.occ.push(bay);
                let dir = if along_x { Vec2::Y } else { Vec2::X } * if r.chance(0.5) { 1.0 } else { -1.0 };
                let c = bay.centre();
                let car = Car::random(r, c, KERB, dir);
                props::parked(sb, Some(car), c, KERB, dir, false);
            }
            a += 2.6;
        }
    }
    // Play corner with benches.
    if court.area() > 400.0 && r.chance(0.3) {
        let (w, d) = (r.f(4.0, 7.0), r.f(4.0, 7.0));
        let x = r.f(court.x0, court.x1 - w);
        let z = r.f(court.z0, court.z1 - d);
        let rect = Rect::new(x, z, x + w, z + d);
        if site.free(&rect, 0.5) {
            site.occ.push(rect);
            decal_cell(sb, l, &rect, KERB + 0.1, Cell::Sand);
            let s = r.f(0.8, 1.6);
            atlas_box(
                sb,
                Category::Furniture,
                &Rect::centred(rect.centre().x, rect.centre().y, s, s * 0.7),
                KERB,
                KERB + r.f(0.8, 2.0),
                Cell::SheetMetal,
                Cell::SheetMetal,
                rgb(0.8, 0.2, 0.1),
            );
            site.bench(sb, Vec2::new(rect.x0 - 0.8, rect.centre().y), false);
        }
    }
    let n = ((court.area() / 140.0) * dens.trees * r.f(0.4, 1.2)) as i64;
    for _ in 0..n {
        let pt = Vec2::new(r.f(court.x0, court.x1), r.f(court.z0, court.z1));
        let t = Tree::random(r, pt, KERB, 1.8, 4.0);
        if site.tree_ok(t.p, t.r, 0.8) {
            site.tree(sb, &t);
        }
    }
}

fn town_house(
    sb: &mut SceneBuilder,
    site: &mut Site,
    rect: Rect,
    along_x: bool,
    floors0: i64,
    gable_share: f32,
    r: &mut Rand,
) {
    if !site.free(&rect, -0.01) {
        return;
    }
    site.occ.push(rect);
    let floors = (floors0 + r.i(-1, 2)).max(2);
    let h = floors as f32 * 3.0 + r.f(0.2, 0.8);
    let pitched = r.chance(gable_share);
    let part = if pitched {
        Part {
            r: rect,
            h,
            roof: if r.chance(0.85) { Roof::Gable } else { Roof::Hip },
            ridge_x: along_x,
            pitch: r.f(0.55, 1.0),
        }
    } else {
        Part::flat(rect, h)
    };
    let mut bld = new_building(r, vec![part], false, pitched);
    bld.equip = r.f(0.2, 0.5);
    buildings::emit(sb, &bld);
}

/// Local frame of a lot: `s` along the street, `q` depth away from the street.
#[derive(Clone, Copy)]
struct Lot {
    r: Rect,
    front: char,
}

impl Lot {
    fn width(&self) -> f32 {
        if matches!(self.front, 'n' | 's') { self.r.w() } else { self.r.d() }
    }

    fn depth(&self) -> f32 {
        if matches!(self.front, 'n' | 's') { self.r.d() } else { self.r.w() }
    }

    fn pt(&self, s: f32, q: f32) -> Vec2 {
        let r = &self.r;
        match self.front {
            'n' => Vec2::new(r.x0 + s, r.z0 + q),
            's' => Vec2::new(r.x0 + s, r.z1 - q),
            'w' => Vec2::new(r.x0 + q, r.z0 + s),
            _ => Vec2::new(r.x1 - q, r.z0 + s),
        }
    }

    fn rect(&self, s0: f32, s1: f32, q0: f32, q1: f32) -> Rect {
        let a = self.pt(s0, q0);
        let b = self.pt(s1, q1);
        Rect::new(a.x, a.y, b.x, b.y)
    }

    /// Unit vector pointing away from the street.
    fn inward(&self) -> Vec2 {
        match self.front {
            'n' => Vec2::Y,
            's' => Vec2::NEG_Y,
            'w' => Vec2::X,
            _ => Vec2::NEG_X,
        }
    }
}

fn houses(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, front: Option<char>, r: &mut Rand, dens: Density) {
    let long_x = p.w() >= p.d();
    let short = if long_x { p.d() } else { p.w() };
    let rows: Vec<Lot> = if let Some(front) = front {
        vec![Lot { r: *p, front }]
    } else if short > 34.0 {
        let (a, c) = p.split(!long_x, 0.5);
        if long_x {
            vec![Lot { r: a, front: 'n' }, Lot { r: c, front: 's' }]
        } else {
            vec![Lot { r: a, front: 'w' }, Lot { r: c, front: 'e' }]
        }
    } else if long_x {
        vec![Lot { r: *p, front: if r.chance(0.5) { 'n' } else { 's' } }]
    } else {
        vec![Lot { r: *p, front: if r.chance(0.5) { 'w' } else { 'e' } }]
    };
    let tseed = r.u64() as u32;
    for row in rows {
        let along_x = matches!(row.front, 'n' | 's');
        let (a, e) = if along_x { (row.r.x0, row.r.x1) } else { (row.r.z0, row.r.z1) };
        for (s0, s1) in lots(r, a, e, 13.0, 22.0) {
            let rect =
                if along_x { Rect::new(s0, row.r.z0, s1, row.r.z1) } else { Rect::new(row.r.x0, s0, row.r.x1, s1) };
            house(sb, site, Lot { r: rect, front: row.front }, r, dens, tseed);
        }
    }
}

fn house(sb: &mut SceneBuilder, site: &mut Site, lot: Lot, r: &mut Rand, dens: Density, tseed: u32) {
    let (lw, ld) = (lot.width(), lot.depth());
    if lw < 9.0 || ld < 14.0 {
        return;
    }
    let hw = r.f(7.5, 12.5).min(lw - 4.6);
    let hd = r.f(8.0, 11.5).min(ld - 7.0);
    let setback = r.f(3.0, 6.0).min(ld - hd - 2.0).max(1.0);
    let slack = lw - hw;
    let drive_left = r.chance(0.5);
    let other = r.f(0.4, (slack - 3.8).max(0.4));
    let s0 = if drive_left { slack - other } else { other };
    let main = lot.rect(s0, s0 + hw, setback, setback + hd);
    if !site.free(&main, 0.5) {
        return;
    }
    let floors = r.weighted(&[0.45, 0.5, 0.05]) as f32 + 1.0;
    let eave = floors * 2.9 + 0.3;
    let roof = [Roof::Gable, Roof::Hip, Roof::Flat][r.weighted(&[0.5, 0.35, 0.15])];
    let pitch = r.f(0.6, 1.0);
    let mk =
        |rect: Rect, h: f32| if roof == Roof::Flat { Part::flat(rect, h) } else { Part::pitched(rect, h, roof, pitch) };
    let mut parts = vec![mk(main, eave)];
    if r.chance(0.4) && ld - setback - hd > 6.0 {
        // L shape: a wing at the back on one side.
        let ws = hw * r.f(0.4, 0.55);
        let wd = r.f(4.0, 6.5).min(ld - setback - hd - 2.0);
        let (a, b) = if r.chance(0.5) { (s0, s0 + ws) } else { (s0 + hw - ws, s0 + hw) };
        let wing = lot.rect(a, b, setback + hd, setback + hd + wd);
        if site.free(&wing, 0.5) {
            parts.push(mk(wing, (eave - r.f(0.3, 1.2)).max(2.6)));
        }
    }
    for part in &parts {
        site.occ.push(part.r);
    }
    let mut bld = new_building(r, parts, false, roof != Roof::Flat);
    bld.parapet = if roof == Roof::Flat { 0.3 } else { 0.0 };
    bld.equip = 0.05;
    buildings::emit(sb, &bld);

    // Driveway with a car.
    let (da, db) = if drive_left { (s0 - 3.4, s0 - 0.4) } else { (s0 + hw + 0.4, s0 + hw + 3.4) };
    if da > 0.1 && db < lw - 0.1 {
        let drive = lot.rect(da, db, 0.0, setback + hd * 0.7);
        let mat = if r.chance(0.5) { Mat::Cobble } else { Mat::Pavement };
        let uvx = UvXf::quarter(mat.tile_m(), r.index(2) as u32, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
        overlay(sb, site.l, &drive.poly(), 0.03, mat, &uvx, rgb(0.95, 0.93, 0.9), tseed);
        if r.chance((0.6 * dens.cars).min(1.0)) {
            let c = lot.pt((da + db) * 0.5, r.f(2.8, 3.4).min(setback + hd * 0.7 - 2.4).max(2.4));
            let dir = if r.chance(0.7) { -lot.inward() } else { lot.inward() };
            let car = Car::random(r, c, KERB + 0.03, dir);
            props::parked(sb, Some(car), c, KERB + 0.03, dir, false);
        }
        site.occ.push(drive);
    }
    // Front path, patio, hedges along the lot boundaries.
    let paving = if r.chance(0.5) { Mat::Cobble } else { Mat::Pavement };
    let puv = UvXf::quarter(paving.tile_m(), 0, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
    if r.chance(0.5) {
        let c = s0 + hw * r.f(0.3, 0.7);
        overlay(
            sb,
            site.l,
            &lot.rect(c - 0.6, c + 0.6, 0.0, setback).poly(),
            0.03,
            paving,
            &puv,
            rgb(0.9, 0.9, 0.9),
            tseed,
        );
    }
    if r.chance(0.5) && ld - setback - hd > 6.0 {
        let w = hw * r.f(0.5, 1.0);
        let a = if r.chance(0.5) { s0 } else { s0 + hw - w };
        let patio = lot.rect(a, a + w, setback + hd - 0.2, setback + hd + r.f(2.5, 4.0));
        if r.chance(0.4) {
            for piece in land_clip(site.l, &patio.poly(), false) {
                flat(
                    sb,
                    Category::Ground,
                    Mat::Props,
                    &piece,
                    KERB + 0.04,
                    |q| Cell::Wood.uv((q.x - patio.x0) / patio.w(), (q.y - patio.z0) / patio.d()),
                    |_| Vec4::ONE,
                );
            }
        } else {
            overlay(sb, site.l, &patio.poly(), 0.04, paving, &puv, rgb(0.92, 0.9, 0.88), tseed);
        }
        site.occ.push(patio);
    }
    let green = rgb(r.f(0.45, 0.65), r.f(0.65, 0.85), r.f(0.4, 0.55));
    for (on, rect) in [
        (r.chance(0.35), lot.rect(0.1, 0.75, 0.5, ld - 0.5)),
        (r.chance(0.4), lot.rect(0.3, lw - 0.3, ld - 0.8, ld - 0.1)),
    ] {
        if on && site.free(&rect, -0.01) {
            hedge(sb, &rect, KERB, r.f(0.9, 1.8), green);
        }
    }
    // Back garden: pool, shed, trees.
    let back0 = setback + hd + 1.5;
    if ld - back0 > 7.0 && r.chance(0.12) {
        let (pw, pd) = (r.f(3.0, 4.0), r.f(5.0, 8.0).min(ld - back0 - 2.0));
        let ps = r.f(1.0, (lw - pw - 1.0).max(1.0));
        let deck = lot.rect(ps - 0.8, ps + pw + 0.8, back0, back0 + pd + 1.6);
        let pool = lot.rect(ps, ps + pw, back0 + 0.8, back0 + 0.8 + pd);
        if site.free(&deck, 0.2) {
            for piece in land_clip(site.l, &deck.poly(), false) {
                flat(
                    sb,
                    Category::Ground,
                    Mat::Props,
                    &piece,
                    KERB + 0.06,
                    |q| Cell::Wood.uv((q.x - deck.x0) / deck.w(), (q.y - deck.z0) / deck.d()),
                    |_| Vec4::ONE,
                );
            }
            for piece in land_clip(site.l, &pool.poly(), false) {
                flat(
                    sb,
                    Category::Ground,
                    Mat::Props,
                    &piece,
                    KERB + 0.08,
                    |q| Cell::PoolTile.uv((q.x - pool.x0) / pool.w(), (q.y - pool.z0) / pool.d()),
                    |_| Vec4::ONE,
                );
            }
            site.occ.push(deck);
        }
    }
    if r.chance(0.2) && ld - back0 > 5.0 {
        let s = r.f(0.5, (lw - 3.5).max(0.5));
        let shed = lot.rect(s, s + 2.5, ld - 3.6, ld - 0.6);
        if site.free(&shed, 0.3) {
            site.occ.push(shed);
            let mut b = new_building(r, vec![Part::flat(shed, 2.3)], false, false);
            b.parapet = 0.0;
            b.roof_mat = Mat::Metal;
            b.equip = 0.0;
            b.solar = 0.0;
            buildings::emit(sb, &b);
        }
    }
    let n = (r.f(0.0, 4.5) * dens.trees) as i64;
    for _ in 0..n {
        let pt = lot.pt(r.f(1.5, lw - 1.5), r.f(back0, ld - 1.0));
        let t = Tree::random(r, pt, KERB, 1.8, 3.8);
        if site.tree_ok(t.p, t.r, 0.7) {
            site.tree(sb, &t);
        }
    }
    // Front garden bush or small tree.
    if r.chance(0.4 * dens.trees) {
        let pt = lot.pt(r.f(1.0, lw - 1.0), r.f(1.0, setback.max(1.2)));
        let t = Tree::random(r, pt, KERB, 1.2, 2.2);
        if site.tree_ok(t.p, t.r, 0.7) {
            site.tree(sb, &t);
        }
    }
}

fn towers(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, b: &Block, r: &mut Rand) {
    let Some(avail) = p.inset(3.0) else { return };
    let count = ((avail.area() / 1300.0) as i64).clamp(1, 4);
    let mut placed: Vec<Rect> = Vec::new();
    for _ in 0..count {
        for _ in 0..20 {
            let w = r.f(18.0, 36.0).min(avail.w());
            let d = r.f(18.0, 34.0).min(avail.d());
            let x = r.f(avail.x0, avail.x1 - w);
            let z = r.f(avail.z0, avail.z1 - d);
            let tower = Rect::new(x, z, x + w, z + d);
            let podium = tower.inset(-r.f(2.0, 7.0)).and_then(|q| q.intersect(p)).unwrap_or(tower);
            if placed.iter().any(|o| o.near(&podium, 8.0)) || !site.free(&podium, 1.0) {
                continue;
            }
            placed.push(podium);
            site.occ.push(podium);
            let h_pod = r.f(7.0, 12.0);
            let h_tow = (20.0 + b.urban * 30.0 + r.f(-6.0, 10.0)).clamp(18.0, 60.0);
            let mut parts = vec![Part::flat(podium, h_pod), Part::flat(tower, h_tow)];
            if r.chance(0.5) && tower.w() > 14.0 && tower.d() > 14.0 {
                let inset = r.f(3.0, 5.0);
                if let Some(crown) = tower.inset(inset) {
                    parts.push(Part::flat(crown, (h_tow + r.f(3.5, 7.0)).min(62.0)));
                }
            }
            let mut bld = new_building(r, parts, true, false);
            bld.equip = r.f(0.5, 1.0);
            bld.parapet = r.f(0.8, 1.4);
            buildings::emit(sb, &bld);
            break;
        }
    }
    // Planters with trees and benches on the forecourt.
    for _ in 0..r.i(2, 8) + (p.area() / 250.0) as i64 {
        let pt = Vec2::new(r.f(p.x0 + 2.0, p.x1 - 2.0), r.f(p.z0 + 2.0, p.z1 - 2.0));
        let t = Tree::random(r, pt, KERB, 2.0, 3.5);
        if site.tree_ok(t.p, t.r, 0.9) {
            let grate = Rect::centred(pt.x, pt.y, 0.8, 0.8);
            decal_cell(sb, site.l, &grate, KERB + 0.03, Cell::TreeGrate);
            site.tree(sb, &t);
            site.bench(sb, pt + Vec2::new(0.0, 1.6), true);
        }
    }
}

fn decal_cell(sb: &mut SceneBuilder, l: &Layout, rect: &Rect, y: f32, cell: Cell) {
    for piece in land_clip(l, &rect.poly(), false) {
        flat(
            sb,
            Category::Ground,
            Mat::Props,
            &piece,
            y,
            |q| cell.uv((q.x - rect.x0) / rect.w(), (q.y - rect.z0) / rect.d()),
            |_| Vec4::ONE,
        );
    }
}

fn courtyard(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, b: &Block, r: &mut Rand, dens: Density, base: Mat) {
    let Some(outer) = p.inset(r.f(1.5, 5.0)) else { return };
    let dp = r.f(11.0, 15.0);
    let floors = 4 + (b.urban * 4.0) as i64 + r.i(0, 2);
    let h = floors as f32 * 3.0 + 0.5;
    let office = r.chance(0.3);
    let parts = if outer.w() < 2.0 * dp + 8.0 || outer.d() < 2.0 * dp + 8.0 {
        vec![Part::flat(outer, h)]
    } else {
        let bump = |r: &mut Rand| if r.chance(0.3) { 3.0 } else { 0.0 };
        vec![
            Part::flat(Rect { z1: outer.z0 + dp, ..outer }, h + bump(r)),
            Part::flat(Rect { z0: outer.z1 - dp, ..outer }, h + bump(r)),
            Part::flat(Rect { x1: outer.x0 + dp, z0: outer.z0 + dp, z1: outer.z1 - dp, ..outer }, h),
            Part::flat(Rect { x0: outer.x1 - dp, z0: outer.z0 + dp, z1: outer.z1 - dp, ..outer }, h),
        ]
    };
    if !site.free(&outer, -0.01) {
        // Near the river: fall back to town houses where they fit.
        perimeter(sb, site, p, b, r, dens, base);
        return;
    }
    let ring = parts.len() == 4;
    for part in &parts {
        site.occ.push(part.r);
    }
    let bld = new_building(r, parts, office, false);
    buildings::emit(sb, &bld);
    if ring && let Some(inner) = outer.inset(dp) {
        court_fill(sb, site, &inner, floors / 2, r, dens, base);
    }
}

/// Star-shaped polygon (fan from its centre) around `c` with radii from `radius(k)`.
fn blob_poly(c: Vec2, n: usize, radius: impl Fn(usize) -> f32) -> Poly {
    let mut v = vec![c];
    for k in 0..=n {
        let a = (k % n) as f32 / n as f32 * std::f32::consts::TAU;
        v.push(c + Vec2::new(a.cos(), a.sin()) * radius(k % n));
    }
    v
}

fn seg_dist(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-6)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

fn park(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, r: &mut Rand, dens: Density) {
    let l = site.l;
    let tseed = r.u64() as u32;
    let size = p.w().min(p.d());
    let mut hub_r = if size > 40.0 { r.f(4.0, 7.0) } else { 0.0 };
    let mut hub = p.centre();
    let mut found = false;
    for _ in 0..12 {
        hub = p.centre() + Vec2::new(r.f(-0.3, 0.3) * p.w(), r.f(-0.3, 0.3) * p.d());
        if site.dry(hub, hub_r + 4.0) {
            found = true;
            break;
        }
    }
    if !found {
        hub_r = 0.0;
    }
    let mut paths: Vec<(Vec2, Vec2, f32)> = Vec::new();
    if size > 22.0 && found {
        let mut ends = vec![
            Vec2::new(p.x0 + r.f(0.3, 0.7) * p.w(), p.z0),
            Vec2::new(p.x0 + r.f(0.3, 0.7) * p.w(), p.z1),
            Vec2::new(p.x0, p.z0 + r.f(0.3, 0.7) * p.d()),
            Vec2::new(p.x1, p.z0 + r.f(0.3, 0.7) * p.d()),
            Vec2::new(p.x0, p.z0),
            Vec2::new(p.x1, p.z1),
        ];
        let keep = r.i(2, 6) as usize;
        while ends.len() > keep {
            let i = r.index(ends.len());
            ends.remove(i);
        }
        let (mat, tint) = match r.index(3) {
            0 => (Mat::Gravel, rgb(1.0, 0.88, 0.7)),
            1 => (Mat::Cobble, rgb(0.95, 0.92, 0.88)),
            _ => (Mat::Pavement, rgb(0.95, 0.95, 0.95)),
        };
        let uvx = UvXf::angle(mat.tile_m(), r.f(0.0, std::f32::consts::TAU), Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
        for (k, e) in ends.iter().enumerate() {
            let w = r.f(2.2, 4.0);
            let d = (*e - hub).normalize_or_zero();
            let len = e.distance(hub);
            if len < 3.0 {
                continue;
            }
            let mid = (*e + hub) * 0.5;
            let poly = oriented_rect(mid, d, len * 0.5, w * 0.5);
            overlay(sb, l, &poly, 0.03 + 0.02 * k as f32, mat, &uvx, tint, tseed);
            paths.push((hub, *e, w));
        }
        if hub_r > 0.0 {
            let poly = blob_poly(hub, 12, |_| hub_r);
            overlay(sb, l, &poly, 0.17, mat, &uvx, tint, tseed);
            if r.chance(0.5) {
                fountain(sb, hub, hub_r * 0.55);
            } else {
                let t = Tree::random(r, hub, KERB + 0.17, 3.5, 5.5);
                site.tree(sb, &t);
            }
        }
    }
    let near_path =
        |q: Vec2, m: f32, paths: &[(Vec2, Vec2, f32)]| paths.iter().any(|(a, b, w)| seg_dist(q, *a, *b) < w * 0.5 + m);
    // Pond.
    let mut pond: Option<(Vec2, f32)> = None;
    if p.area() > 2500.0 && r.chance(0.45) {
        for _ in 0..12 {
            let rad = r.f(7.0, 16.0).min(size * 0.3);
            let c = Vec2::new(r.f(p.x0 + rad + 3.0, p.x1 - rad - 3.0), r.f(p.z0 + rad + 3.0, p.z1 - rad - 3.0));
            let dry = l.river.as_ref().is_none_or(|rv| rv.clearance(c) > rad + 4.0);
            if dry && !near_path(c, rad + 2.0, &paths) && c.distance(hub) > rad + hub_r + 3.0 {
                let seed = r.u64() as u32;
                let radius = |k: usize| rad * (0.75 + 0.4 * crate::noise::hash01(k as i32, 0, seed));
                let rim = blob_poly(c, 14, |k| radius(k) + 0.8);
                let water = blob_poly(c, 14, radius);
                let stone = UvXf::angle(Mat::Cobble.tile_m(), 0.3, Vec2::ZERO);
                overlay(sb, l, &rim, 0.04, Mat::Cobble, &stone, rgb(0.9, 0.88, 0.85), tseed);
                let wuv = UvXf::angle(Mat::Water.tile_m() * 0.5, r.f(0.0, std::f32::consts::TAU), Vec2::ZERO);
                flat(sb, Category::Water, Mat::Water, &water, KERB + 0.06, |q| wuv.apply(q), |_| rgb(0.85, 1.0, 0.85));
                pond = Some((c, rad * 1.15 + 0.8));
                break;
            }
        }
    }
    // Playground.
    if p.area() > 1800.0 && r.chance(0.3) {
        for _ in 0..10 {
            let (w, d) = (r.f(7.0, 11.0), r.f(6.0, 9.0));
            let x = r.f(p.x0 + 2.0, p.x1 - w - 2.0);
            let z = r.f(p.z0 + 2.0, p.z1 - d - 2.0);
            let rect = Rect::new(x, z, x + w, z + d);
            let c = rect.centre();
            let clash = near_path(c, w.max(d) * 0.6, &paths)
                || pond.is_some_and(|(pc, pr)| pc.distance(c) < pr + w)
                || c.distance(hub) < hub_r + w;
            if clash || !site.free(&rect, 1.0) {
                continue;
            }
            site.occ.push(rect);
            decal_cell(sb, l, &rect, KERB + 0.04, Cell::Sand);
            let colours = [rgb(0.8, 0.1, 0.05), rgb(0.9, 0.7, 0.05), rgb(0.1, 0.3, 0.8), rgb(0.1, 0.6, 0.2)];
            for k in 0..r.i(3, 6) {
                let s = r.f(0.8, 2.0);
                let px = r.f(rect.x0 + 0.5, rect.x1 - s - 0.5);
                let pz = r.f(rect.z0 + 0.5, rect.z1 - s - 0.5);
                let col = colours[(k as usize) % colours.len()];
                atlas_box(
                    sb,
                    Category::Furniture,
                    &Rect::new(px, pz, px + s, pz + s * r.f(0.5, 1.5)),
                    KERB,
                    KERB + r.f(0.8, 2.5),
                    Cell::SheetMetal,
                    Cell::SheetMetal,
                    col,
                );
            }
            break;
        }
    }
    // Benches along the paths.
    for (a, b, w) in &paths {
        let d = (*b - *a).normalize_or_zero();
        let side = Vec2::new(-d.y, d.x);
        let len = a.distance(*b);
        let mut s = hub_r + 4.0;
        while s < len - 3.0 {
            if r.chance(0.5) {
                let q = *a + d * s + side * (w * 0.5 + 0.6) * if r.chance(0.5) { 1.0 } else { -1.0 };
                site.bench(sb, q, d.x.abs() > d.y.abs());
            }
            s += r.f(10.0, 20.0);
        }
    }
    // Trees: clumps scattered irregularly, avoiding paths and the pond.
    let target = (p.area() / 110.0 * dens.trees * r.f(0.6, 1.3)) as usize;
    let mut planted = 0;
    let mut tries = 0;
    while planted < target && tries < target * 6 + 10 {
        tries += 1;
        let seedp = Vec2::new(r.f(p.x0 + 1.0, p.x1 - 1.0), r.f(p.z0 + 1.0, p.z1 - 1.0));
        let clump = r.weighted(&[0.4, 0.3, 0.2, 0.1]) + 1;
        for k in 0..clump {
            let q = if k == 0 { seedp } else { seedp + Vec2::new(r.f(-6.0, 6.0), r.f(-6.0, 6.0)) };
            if !p.contains_pt(q) {
                continue;
            }
            let t = Tree::random(r, q, KERB, 2.2, 5.5);
            let clash = near_path(q, t.r * 0.5, &paths)
                || pond.is_some_and(|(c, pr)| c.distance(q) < pr + t.r * 0.6)
                || q.distance(hub) < hub_r + t.r;
            if !clash && site.tree_ok(q, t.r, 0.62) {
                site.tree(sb, &t);
                planted += 1;
            }
        }
    }
}

/// Octagonal fountain basin with a central column.
fn fountain(sb: &mut SceneBuilder, c: Vec2, rad: f32) {
    let y0 = KERB + 0.15;
    let (y_rim, y_water) = (y0 + 0.5, y0 + 0.32);
    let ring = |rr: f32| -> Vec<Vec2> {
        (0..8)
            .map(|k| {
                let a = (k as f32 + 0.5) * std::f32::consts::FRAC_PI_4;
                c + Vec2::new(a.cos(), a.sin()) * rr
            })
            .collect()
    };
    let outer = ring(rad);
    let inner = ring(rad - 0.45);
    let tile = Mat::Concrete.tile_m();
    let stone = rgb(0.9, 0.88, 0.84);
    for k in 0..8 {
        let (a, b) = (outer[k], outer[(k + 1) % 8]);
        let (ia, ib) = (inner[k], inner[(k + 1) % 8]);
        flat(sb, Category::Furniture, Mat::Concrete, &[a, b, ib, ia], y_rim, |p| p / tile, |_| stone);
        let mb = sb.mesh(Category::Furniture, Mat::Concrete, c);
        let out = ((a + b) * 0.5 - c).normalize_or_zero();
        wall(mb, a, b, y0 - 0.2, y_rim, out, tile, 0.0, 0.0, stone);
        wall(mb, ia, ib, y_water - 0.05, y_rim, -out, tile, 0.0, 0.0, stone);
    }
    let mut water = vec![c];
    water.extend(inner.iter().copied());
    water.push(inner[0]);
    flat(sb, Category::Water, Mat::Water, &water, y_water, |p| p / 6.0, |_| rgb(0.8, 1.0, 1.0));
    octa_prism(sb, Category::Furniture, c, y_water - 0.1, y_water + 1.4, 0.45, Cell::SheetMetal, rgb(0.85, 0.83, 0.8));
}

/// Car park: rows of 2.5 x 5 m bays along the long axis, 6.5 m aisles.
fn parking(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, r: &mut Rand, dens: Density) {
    let l = site.l;
    let long_x = p.w() >= p.d();
    // Frame: `a` along the rows, `t` across.
    let (a0, a1, t0, t1) = if long_x { (p.x0, p.x1, p.z0, p.z1) } else { (p.z0, p.z1, p.x0, p.x1) };
    let at = |a: f32, t: f32| if long_x { Vec2::new(a, t) } else { Vec2::new(t, a) };
    let rect = |a: f32, b: f32, s: f32, e: f32| {
        let (p, q) = (at(a, s), at(b, e));
        Rect::new(p.x, p.y, q.x, q.y)
    };
    let occupancy = (r.f(0.35, 0.9) * dens.cars).clamp(0.0, 0.98);
    let mut t = t0 + 1.0;
    let bay_w = 2.5;
    let (ba, bb) = (a0 + 1.5, a1 - 1.5);
    let nbays = ((bb - ba) / bay_w).floor() as i64;
    while t + 16.5 <= t1 - 1.0 && nbays > 0 {
        for (row_t, nose) in [(t, 1.0), (t + 11.5, -1.0)] {
            for k in 0..=nbays {
                let a = ba + k as f32 * bay_w;
                let line = rect(a - 0.06, a + 0.06, row_t, row_t + 5.0);
                for piece in land_clip(l, &line.poly(), false) {
                    flat(
                        sb,
                        Category::Marking,
                        Mat::Props,
                        &piece,
                        KERB + PAINT,
                        |q| Cell::Paint.uv(q.x.rem_euclid(1.0), q.y.rem_euclid(1.0)),
                        |_| Vec4::ONE,
                    );
                }
                if k < nbays && r.chance(occupancy) {
                    let c = at(a + bay_w * 0.5 + r.f(-0.15, 0.15), row_t + 2.5 + r.f(-0.2, 0.2));
                    let dry = l.river.as_ref().is_none_or(|rv| rv.clearance(c) > 3.0);
                    if dry && l.square.inset(3.0).is_some_and(|s| s.contains_pt(c)) {
                        let flip = if r.chance(0.2) { -1.0 } else { 1.0 };
                        let dir = at(0.0, nose * flip) + at(r.f(-0.04, 0.04), 0.0);
                        let car = Car::random(r, c, KERB, dir.normalize_or_zero());
                        props::parked(sb, Some(car), c, KERB, dir.normalize_or_zero(), true);
                    }
                } else if k < nbays {
                    // An empty bay: only the car changes may fill it.
                    let c = at(a + bay_w * 0.5, row_t + 2.5);
                    let dry = l.river.as_ref().is_none_or(|rv| rv.clearance(c) > 3.0);
                    if dry && l.square.inset(3.0).is_some_and(|s| s.contains_pt(c)) {
                        props::parked(sb, None, c, KERB, at(0.0, nose).normalize_or_zero(), true);
                    }
                }
            }
        }
        t += 16.5;
    }
    site.occ.push(*p);
    // Trees along the edge.
    if r.chance(0.6) {
        let mut a = a0 + 3.0;
        while a < a1 - 3.0 {
            let q = at(a, t1 - 0.5);
            let tr = Tree::random(r, q, KERB, 2.0, 3.2);
            if site.dry(q, tr.r * props::CROWN_REACH) {
                site.trees.push((q, tr.r));
                props::tree(sb, &tr);
            }
            a += r.f(7.0, 11.0);
        }
    }
}

fn plaza(sb: &mut SceneBuilder, site: &mut Site, p: &Rect, r: &mut Rand, dens: Density) {
    let l = site.l;
    let tseed = r.u64() as u32;
    let c = p.centre() + Vec2::new(r.f(-0.1, 0.1) * p.w(), r.f(-0.1, 0.1) * p.d());
    // Paving bands.
    let uvx = UvXf::quarter(Mat::Pavement.tile_m(), 0, Vec2::new(r.f(0.0, 1.0), r.f(0.0, 1.0)));
    let step = r.f(10.0, 16.0);
    let mut x = p.x0 + r.f(2.0, step);
    while x < p.x1 - 1.0 {
        overlay(
            sb,
            l,
            &Rect::new(x, p.z0, x + 1.2, p.z1).poly(),
            0.02,
            Mat::Pavement,
            &uvx,
            rgb(0.8, 0.78, 0.75),
            tseed,
        );
        x += step;
    }
    let fr = r.f(3.0, 6.0).min(p.w().min(p.d()) * 0.25);
    if fr > 1.5 && site.dry(c, fr + 3.0) {
        fountain(sb, c, fr);
        site.occ.push(Rect::centred(c.x, c.y, fr, fr));
    }
    // Tree grid with gaps.
    let sp = r.f(7.0, 10.0);
    let mut z = p.z0 + 4.0;
    while z < p.z1 - 3.0 {
        let mut x = p.x0 + 4.0;
        while x < p.x1 - 3.0 {
            let q = Vec2::new(x + r.f(-0.3, 0.3), z + r.f(-0.3, 0.3));
            if q.distance(c) > fr + 4.0 && r.chance(0.7 * dens.trees.min(1.3)) {
                let t = Tree::random(r, q, KERB, 2.0, 3.2);
                if site.tree_ok(q, t.r, 0.5) {
                    decal_cell(sb, l, &Rect::centred(q.x, q.y, 0.7, 0.7), KERB + 0.035, Cell::TreeGrate);
                    site.tree(sb, &t);
                    if r.chance(0.3) {
                        site.bench(sb, q + Vec2::new(1.5, 0.0), false);
                    }
                }
            }
            x += sp;
        }
        z += sp;
    }
    // A kiosk.
    if r.chance(0.5) {
        let (w, d) = (r.f(3.0, 5.0), r.f(2.5, 4.0));
        let x = r.f(p.x0 + 2.0, (p.x1 - w - 2.0).max(p.x0 + 2.0));
        let z = r.f(p.z0 + 2.0, (p.z1 - d - 2.0).max(p.z0 + 2.0));
        let k = Rect::new(x, z, x + w, z + d);
        if site.free(&k, 1.0) && site.trees.iter().all(|(q, tr)| k.dist(*q) > *tr) {
            site.occ.push(k);
            let mut b = new_building(r, vec![Part::flat(k, 3.0)], false, false);
            b.parapet = 0.0;
            b.roof_mat = Mat::Membrane;
            buildings::emit(sb, &b);
        }
    }
}
