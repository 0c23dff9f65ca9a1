//! City plan: the street grid (irregular spacing, mixed street profiles, merged super-blocks),
//! the river corridor with its bridges, and the blocks with their land use.
//!
//! Streets are axis-aligned. "x-streets" sit at a fixed x and run along z; "z-streets" sit at
//! a fixed z and run along x. The river is a meandering band `z = c(x) ± half * s(x)` where
//! `s = sqrt(1 + c'^2)` keeps its perpendicular width constant; `c` and `s` are sampled every
//! [`GRID`] metres and interpolated linearly, so the corridor edges are polylines with
//! vertices on the ground grid, and every clip against them is exact.

use crate::geom::{self, Poly, Rect};
use crate::noise::{Rand, stream};
use glam::Vec2;

/// Ground subdivision cell (metres); river samples and ground pieces share it.
pub(crate) const GRID: f32 = 4.0;
/// Height of pavements and block interiors above the carriageway (the kerb), metres.
pub(crate) const KERB: f32 = 0.15;
/// Water surface height, metres.
pub(crate) const WATER_Y: f32 = -2.0;
/// Height of the foot of the quay walls (top of the sloping banks), metres.
pub(crate) const QUAY_FOOT_Y: f32 = -0.8;
/// Width of one traffic lane, metres.
pub(crate) const LANE: f32 = 3.5;
/// Width of a parking lane, metres.
pub(crate) const PARKING: f32 = 2.5;
/// Buildings keep at least this far from the river corridor, metres.
pub(crate) const RIVER_BUFFER: f32 = 9.0;

/// One street of the grid.
#[derive(Clone, Debug)]
pub(crate) struct Street {
    /// Centre line coordinate (x for x-streets, z for z-streets).
    pub c: f32,
    /// Carriageway width, metres.
    pub w: f32,
    /// Traffic lanes (2 or 4).
    pub lanes: u32,
    /// Parking lane on the low-coordinate side.
    pub park_lo: bool,
    /// Parking lane on the high-coordinate side.
    pub park_hi: bool,
    /// Pavement width on both sides, metres.
    pub pave: f32,
    /// Yellow centre line instead of white.
    pub yellow: bool,
    /// Whether this street crosses the river on a bridge.
    pub bridge: bool,
}

impl Street {
    fn random(r: &mut Rand) -> Self {
        let kind = r.weighted(&[0.3, 0.25, 0.25, 0.2]);
        let (lanes, park_lo, park_hi) = match kind {
            0 => (2, false, false),
            1 => {
                let lo = r.chance(0.5);
                (2, lo, !lo)
            }
            2 => (2, true, true),
            _ => (4, false, false),
        };
        let w = lanes as f32 * LANE + (park_lo as u32 + park_hi as u32) as f32 * PARKING;
        let pave = (2.0 + r.f(0.0, 1.4) + (w - 7.0) * 0.12).min(4.2);
        Self { c: 0.0, w, lanes, park_lo, park_hi, pave, yellow: r.chance(0.25), bridge: false }
    }

    /// Low edge of the carriageway.
    pub(crate) fn lo(&self) -> f32 {
        self.c - self.w * 0.5
    }

    /// High edge of the carriageway.
    pub(crate) fn hi(&self) -> f32 {
        self.c + self.w * 0.5
    }
}

/// A straight piece of carriageway between two junctions.
#[derive(Clone, Debug)]
pub(crate) struct Segment {
    /// Sequential id (seeds its markings, manholes and parked cars).
    pub id: usize,
    /// Runs along z (an x-street) or along x.
    pub along_z: bool,
    /// The street's profile.
    pub street: Street,
    /// Range along the direction of travel.
    pub a0: f32,
    /// Range along the direction of travel.
    pub a1: f32,
}

impl Segment {
    /// World plan point of along-coordinate `a` and cross-coordinate `t`.
    pub(crate) fn at(&self, a: f32, t: f32) -> Vec2 {
        if self.along_z { Vec2::new(t, a) } else { Vec2::new(a, t) }
    }

    /// Plan rectangle of `[a0, a1] x [t0, t1]` in segment coordinates.
    pub(crate) fn rect(&self, a0: f32, a1: f32, t0: f32, t1: f32) -> Rect {
        let p = self.at(a0, t0);
        let q = self.at(a1, t1);
        Rect::new(p.x, p.y, q.x, q.y)
    }

    /// The whole carriageway.
    pub(crate) fn carriageway(&self) -> Rect {
        self.rect(self.a0, self.a1, self.street.lo(), self.street.hi())
    }

    /// Unit direction of travel.
    pub(crate) fn dir(&self) -> Vec2 {
        if self.along_z { Vec2::Y } else { Vec2::X }
    }
}

/// Land use of a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    /// Closed ring of town houses around a courtyard.
    Perimeter,
    /// Detached houses with gardens.
    Houses,
    /// Office towers on podiums, with a car park.
    Towers,
    /// One or two large courtyard buildings.
    Courtyard,
    /// Park with paths, trees, maybe a pond.
    Park,
    /// Surface car park.
    Parking,
    /// Paved square with fountain and trees.
    Plaza,
    /// Part park, part buildings.
    Mixed,
}

/// A city block: the area enclosed by streets, with pavements around it.
#[derive(Clone, Debug)]
pub(crate) struct Block {
    /// Sequential id (seeds its content).
    pub id: usize,
    /// Kerb line (outer edge of the pavements).
    pub outer: Rect,
    /// Pavement width on the low-x, high-x, low-z, high-z sides.
    pub pave: [f32; 4],
    /// Area inside the pavements, clipped to the city square.
    pub interior: Rect,
    /// Land use.
    pub kind: Kind,
    /// Whether the river corridor comes near.
    pub riverside: bool,
    /// 1 in the centre of downtown, 0 far out.
    pub urban: f32,
}

/// The river corridor (water, banks and quay walls).
#[derive(Clone, Debug)]
pub(crate) struct River {
    x0: f32,
    c: Vec<f32>,
    s: Vec<f32>,
    /// Half width of the water surface, metres (perpendicular).
    pub water_half: f32,
    /// Half width of the whole corridor up to the quay walls, metres (perpendicular).
    pub half: f32,
}

impl River {
    /// A river whose centre line is shifted by `shift` metres along z from its random course.
    fn generate(seed: u64, half_city: f32, shift: f32) -> Self {
        let mut r = Rand::new(seed, stream::RIVER, 0);
        let size = half_city * 2.0;
        let z0 = r.f(-0.18, 0.18) * size + shift;
        let slope = r.f(-0.22, 0.22);
        let a1 = r.f(0.03, 0.06) * size;
        let l1 = r.f(0.9, 1.4) * size;
        let p1 = r.f(0.0, std::f32::consts::TAU);
        let a2 = r.f(0.008, 0.018) * size;
        let l2 = r.f(0.35, 0.5) * size;
        let p2 = r.f(0.0, std::f32::consts::TAU);
        let x0 = ((-half_city - 40.0) / GRID).floor() * GRID;
        let n = ((2.0 * half_city + 80.0) / GRID).ceil() as usize + 2;
        let tau = std::f32::consts::TAU;
        let mut c = Vec::with_capacity(n);
        let mut s = Vec::with_capacity(n);
        for i in 0..n {
            let x = x0 + i as f32 * GRID;
            c.push(z0 + slope * x + a1 * (tau * x / l1 + p1).sin() + a2 * (tau * x / l2 + p2).sin());
            let d = slope + a1 * tau / l1 * (tau * x / l1 + p1).cos() + a2 * tau / l2 * (tau * x / l2 + p2).cos();
            s.push((1.0 + d * d).sqrt());
        }
        let water_half = r.f(11.0, 17.0);
        Self { x0, c, s, water_half, half: water_half + 4.5 }
    }

    /// Number of sample columns.
    pub(crate) fn columns(&self) -> usize {
        self.c.len().saturating_sub(1)
    }

    /// x of sample `i`.
    pub(crate) fn x(&self, i: usize) -> f32 {
        self.x0 + i as f32 * GRID
    }

    fn col(&self, x: f32) -> usize {
        let i = ((x - self.x0) / GRID).floor();
        (i.max(0.0) as usize).min(self.columns().saturating_sub(1))
    }

    fn lerp(&self, v: &[f32], x: f32) -> f32 {
        let i = self.col(x);
        let t = (x - self.x(i)) / GRID;
        let a = v.get(i).copied().unwrap_or(0.0);
        let b = v.get(i + 1).copied().unwrap_or(a);
        a + (b - a) * t
    }

    /// z of the line at perpendicular offset `d` on `side` (-1 low z, +1 high z) at sample `i`.
    pub(crate) fn edge_i(&self, i: usize, side: f32, d: f32) -> f32 {
        let c = self.c.get(i).copied().unwrap_or(0.0);
        let s = self.s.get(i).copied().unwrap_or(1.0);
        c + side * d * s
    }

    /// z of the line at perpendicular offset `d` on `side` at `x`.
    pub(crate) fn edge(&self, x: f32, side: f32, d: f32) -> f32 {
        self.lerp(&self.c, x) + side * d * self.lerp(&self.s, x)
    }

    /// Approximate perpendicular distance from `p` to the corridor (negative inside).
    pub(crate) fn clearance(&self, p: Vec2) -> f32 {
        (p.y - self.lerp(&self.c, p.x)).abs() / self.lerp(&self.s, p.x) - self.half
    }

    /// Smallest clearance over sample points.
    pub(crate) fn min_clearance(&self, pts: &[Vec2]) -> f32 {
        pts.iter().map(|p| self.clearance(*p)).fold(f32::MAX, f32::min)
    }

    /// Whether `p` lies on a corridor edge (a point made by clipping against it).
    pub(crate) fn on_edge(&self, p: Vec2) -> bool {
        (p.y - self.edge(p.x, -1.0, self.half)).abs() < 3e-3 || (p.y - self.edge(p.x, 1.0, self.half)).abs() < 3e-3
    }

    fn col_range(&self, b: &Rect) -> (usize, usize) {
        (self.col(b.x0), self.col(b.x1))
    }

    /// The parts of convex `poly` outside the corridor (land).
    pub(crate) fn split_land(&self, poly: &[Vec2]) -> Vec<Poly> {
        self.split(poly, false)
    }

    /// The parts of convex `poly` inside the corridor.
    pub(crate) fn split_inside(&self, poly: &[Vec2]) -> Vec<Poly> {
        self.split(poly, true)
    }

    fn split(&self, poly: &[Vec2], inside: bool) -> Vec<Poly> {
        if poly.len() < 3 {
            return Vec::new();
        }
        let b = geom::bounds(poly);
        let (i0, i1) = self.col_range(&b);
        let mut lo_min = f32::MAX;
        let mut hi_max = f32::MIN;
        for i in i0..=i1 + 1 {
            lo_min = lo_min.min(self.edge_i(i, -1.0, self.half));
            hi_max = hi_max.max(self.edge_i(i, 1.0, self.half));
        }
        if b.z1 <= lo_min || b.z0 >= hi_max || b.x1 <= self.x(0) || b.x0 >= self.x(self.columns()) {
            return if inside { Vec::new() } else { vec![poly.to_vec()] };
        }
        let mut out = Vec::new();
        for i in i0..=i1 {
            let xa = self.x(i);
            let xb = self.x(i + 1);
            let piece = if b.x0 >= xa && b.x1 <= xb {
                poly.to_vec()
            } else {
                let p = geom::clip(poly, Vec2::new(-1.0, 0.0), -xa);
                geom::clip(&p, Vec2::new(1.0, 0.0), xb)
            };
            if piece.len() < 3 {
                continue;
            }
            let (la, lb) = (self.edge_i(i, -1.0, self.half), self.edge_i(i + 1, -1.0, self.half));
            let (ua, ub) = (self.edge_i(i, 1.0, self.half), self.edge_i(i + 1, 1.0, self.half));
            let kl = (lb - la) / GRID;
            let ku = (ub - ua) / GRID;
            let below = Vec2::new(-kl, 1.0);
            let above = Vec2::new(ku, -1.0);
            let parts = if inside {
                let p = geom::clip(&piece, -below, -(la - kl * xa));
                vec![geom::clip(&p, -above, -(ku * xa - ua))]
            } else {
                vec![geom::clip(&piece, below, la - kl * xa), geom::clip(&piece, above, ku * xa - ua)]
            };
            out.extend(parts.into_iter().filter(|p| p.len() >= 3 && geom::area(p) > 1e-4));
        }
        out
    }
}

/// The complete plan.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    /// Half the side of the city square.
    pub half: f32,
    /// The city square.
    pub square: Rect,
    /// Streets at fixed x.
    pub xs: Vec<Street>,
    /// The river, if any.
    pub river: Option<River>,
    /// Blocks.
    pub blocks: Vec<Block>,
    /// Carriageway segments between junctions.
    pub segments: Vec<Segment>,
    /// Junction squares, with whether they lie on a bridge street.
    pub junctions: Vec<(Rect, bool)>,
}

fn street_lines(r: &mut Rand, half: f32) -> Vec<Street> {
    let mut out = Vec::new();
    let mut first = Street::random(r);
    first.c = -half - r.f(0.0, 25.0);
    let mut pos = first.c;
    let mut prev_w = first.w;
    out.push(first);
    while pos < half {
        let mut s = Street::random(r);
        pos += prev_w * 0.5 + r.f(48.0, 108.0) + s.w * 0.5;
        s.c = pos;
        prev_w = s.w;
        out.push(s);
    }
    out
}

impl Layout {
    /// Plans the city of side `2 * half` metres.
    pub(crate) fn generate(seed: u64, half: f32, with_river: bool) -> Self {
        let mut r = Rand::new(seed, stream::LAYOUT, 0);
        let square = Rect::new(-half, -half, half, half);
        let mut xs = street_lines(&mut r, half);
        let zs = street_lines(&mut r, half);
        let river = with_river.then(|| best_river(seed, half, &zs));
        if let Some(river) = &river {
            choose_bridges(&mut r, &mut xs, &zs, river, half);
        }
        let ncx = xs.len() - 1;
        let ncz = zs.len() - 1;

        // Merge cells into super-blocks (never across a bridge street).
        let mut group = vec![usize::MAX; ncx * ncz];
        let mut groups: Vec<(usize, usize, usize, usize)> = Vec::new();
        for b in 0..ncz {
            for a in 0..ncx {
                if group[b * ncx + a] != usize::MAX {
                    continue;
                }
                let free = |a: usize, b: usize, g: &[usize]| a < ncx && b < ncz && g[b * ncx + a] == usize::MAX;
                let can_x =
                    free(a + 1, b, &group) && !xs[a + 1].bridge && xs.get(a + 2).is_some_and(|x| x.c - xs[a].c < 230.0);
                let can_z = free(a, b + 1, &group) && zs.get(b + 2).is_some_and(|z| z.c - zs[b].c < 230.0);
                let roll = r.f(0.0, 1.0);
                let (a1, b1) = if roll < 0.05 && can_x && can_z && free(a + 1, b + 1, &group) {
                    (a + 1, b + 1)
                } else if roll < 0.16 && can_x {
                    (a + 1, b)
                } else if roll < 0.27 && can_z {
                    (a, b + 1)
                } else {
                    (a, b)
                };
                let id = groups.len();
                for bb in b..=b1 {
                    for aa in a..=a1 {
                        group[bb * ncx + aa] = id;
                    }
                }
                groups.push((a, b, a1, b1));
            }
        }

        let downtown = Vec2::new(r.f(-0.25, 0.25), r.f(-0.25, 0.25)) * half * 2.0;
        let mut blocks = Vec::new();
        for &(a0, b0, a1, b1) in &groups {
            let outer = Rect::new(xs[a0].hi(), zs[b0].hi(), xs[a1 + 1].lo(), zs[b1 + 1].lo());
            let pave = [xs[a0].pave, xs[a1 + 1].pave, zs[b0].pave, zs[b1 + 1].pave];
            let inner =
                Rect { x0: outer.x0 + pave[0], x1: outer.x1 - pave[1], z0: outer.z0 + pave[2], z1: outer.z1 - pave[3] };
            let Some(interior) = inner.intersect(&square.inset(1.0).unwrap_or(square)) else { continue };
            if interior.w() < 8.0 || interior.d() < 8.0 {
                continue;
            }
            let urban = (1.0 - (interior.centre() - downtown).length() / (1.6 * half)).clamp(0.0, 1.0);
            let id = blocks.len();
            blocks.push(Block { id, outer, pave, interior, kind: Kind::Park, riverside: false, urban });
        }
        assign_kinds(&mut r, &mut blocks, river.as_ref());

        // Carriageway segments and junctions.
        let seg_x = |i: usize, b: usize| -> bool {
            let left = (i > 0).then(|| group[b * ncx + i - 1]);
            let right = (i < ncx).then(|| group[b * ncx + i]);
            !matches!((left, right), (Some(l), Some(r)) if l == r)
        };
        let seg_z = |j: usize, a: usize| -> bool {
            let up = (j > 0).then(|| group[(j - 1) * ncx + a]);
            let down = (j < ncz).then(|| group[j * ncx + a]);
            !matches!((up, down), (Some(u), Some(d)) if u == d)
        };
        let mut segments = Vec::new();
        for (i, s) in xs.iter().enumerate() {
            for b in 0..ncz {
                if seg_x(i, b) {
                    let (a0, a1) = (zs[b].hi(), zs[b + 1].lo());
                    if a1 > -half && a0 < half && s.hi() > -half && s.lo() < half {
                        segments.push(Segment { id: segments.len(), along_z: true, street: s.clone(), a0, a1 });
                    }
                }
            }
        }
        for (j, s) in zs.iter().enumerate() {
            for a in 0..ncx {
                if seg_z(j, a) {
                    let (a0, a1) = (xs[a].hi(), xs[a + 1].lo());
                    if a1 > -half && a0 < half && s.hi() > -half && s.lo() < half {
                        segments.push(Segment { id: segments.len(), along_z: false, street: s.clone(), a0, a1 });
                    }
                }
            }
        }
        let mut junctions = Vec::new();
        for (i, sx) in xs.iter().enumerate() {
            for (j, sz) in zs.iter().enumerate() {
                let any = (j > 0 && seg_x(i, j - 1))
                    || (j < ncz && seg_x(i, j))
                    || (i > 0 && seg_z(j, i - 1))
                    || (i < ncx && seg_z(j, i));
                let rect = Rect::new(sx.lo(), sz.lo(), sx.hi(), sz.hi());
                if any && rect.intersect(&square).is_some() {
                    junctions.push((rect, sx.bridge));
                }
            }
        }
        Self { half, square, xs, river, blocks, segments, junctions }
    }
}

/// The river course (among shifted candidates) that runs least along the z-streets.
fn best_river(seed: u64, half: f32, zs: &[Street]) -> River {
    let mut best: Option<(f32, River)> = None;
    for k in 0..25 {
        let shift = (k as f32 - 12.0) * 4.0;
        let river = River::generate(seed, half, shift);
        let mut overlap = 0.0;
        for i in 0..river.columns() {
            let x = river.x(i);
            if x.abs() > half {
                continue;
            }
            let (lo, hi) = (river.edge_i(i, -1.0, river.half), river.edge_i(i, 1.0, river.half));
            for z in zs {
                overlap += ((z.hi() + z.pave).min(hi) - (z.lo() - z.pave).max(lo)).max(0.0);
            }
        }
        let score = overlap + shift.abs() * 2.0;
        if best.as_ref().is_none_or(|(b, _)| score < *b) {
            best = Some((score, river));
        }
    }
    match best {
        Some((_, r)) => r,
        None => River::generate(seed, half, 0.0),
    }
}

fn choose_bridges(r: &mut Rand, xs: &mut [Street], zs: &[Street], river: &River, half: f32) {
    let count = ((half * 2.0 / 300.0).round() as usize).clamp(1, 4);
    let min_gap = half * 2.0 / (count as f32 + 1.0) * 0.7;
    let mut cands: Vec<(f32, usize)> = Vec::new();
    for (i, s) in xs.iter().enumerate() {
        if i == 0 || i + 1 == xs.len() || s.c.abs() > half - 50.0 {
            continue;
        }
        let crossing = river.edge(s.c, 0.0, 0.0);
        if crossing.abs() > half - 40.0 {
            continue;
        }
        // Avoid crossings where a junction would sit over the water.
        let (x0, x1) = (s.lo() - s.pave, s.hi() + s.pave);
        let z0 = river.edge(x0, -1.0, river.half).min(river.edge(x1, -1.0, river.half)) - 3.0;
        let z1 = river.edge(x0, 1.0, river.half).max(river.edge(x1, 1.0, river.half)) + 3.0;
        let junction = zs.iter().any(|z| z.hi() + z.pave > z0 && z.lo() - z.pave < z1);
        let score = if s.lanes == 4 { 1.0 } else { 0.0 } + r.f(0.0, 0.8) - if junction { 3.0 } else { 0.0 };
        cands.push((score, i));
    }
    cands.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut chosen: Vec<f32> = Vec::new();
    for (_, i) in cands {
        if chosen.len() >= count {
            break;
        }
        if chosen.iter().all(|c| (c - xs[i].c).abs() >= min_gap) {
            chosen.push(xs[i].c);
            xs[i].bridge = true;
        }
    }
}

fn assign_kinds(r: &mut Rand, blocks: &mut [Block], river: Option<&River>) {
    use Kind::*;
    for b in blocks.iter_mut() {
        if let Some(river) = river {
            let pts = b.interior.samples(5.0);
            let close = pts.iter().filter(|p| river.clearance(**p) < RIVER_BUFFER).count();
            b.riverside = close > 0;
            if close as f32 > 0.45 * pts.len() as f32 {
                b.kind = Park;
                continue;
            }
        }
        let small = b.interior.w().min(b.interior.d()) < 26.0;
        let u = b.urban;
        let kinds = [Perimeter, Houses, Towers, Courtyard, Park, Parking, Plaza, Mixed];
        let w: [f32; 8] = if small {
            [0.3, 0.2, 0.0, 0.0, 0.25, 0.25, 0.0, 0.0]
        } else if u > 0.68 {
            [0.3, 0.0, 0.33, 0.15, 0.05, 0.07, 0.07, 0.03]
        } else if u > 0.4 {
            [0.33, 0.1, 0.06, 0.12, 0.1, 0.08, 0.04, 0.17]
        } else {
            [0.12, 0.5, 0.0, 0.04, 0.1, 0.06, 0.02, 0.16]
        };
        b.kind = kinds[r.weighted(&w)];
    }
    let want_parks = (blocks.len() / 14).max(2);
    let mut parks = blocks.iter().filter(|b| b.kind == Park).count();
    let mut guard = 0;
    while parks < want_parks && guard < 200 && !blocks.is_empty() {
        guard += 1;
        let i = r.index(blocks.len());
        if blocks[i].kind != Park && blocks[i].kind != Plaza && blocks[i].interior.area() > 1500.0 {
            blocks[i].kind = Park;
            parks += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_is_sane() {
        let l = Layout::generate(0, 300.0, true);
        assert!(l.xs.len() >= 4);
        assert!(l.blocks.len() >= 10, "{} blocks", l.blocks.len());
        assert!(l.xs.iter().any(|s| s.bridge));
        assert!(l.blocks.iter().any(|b| b.kind == Kind::Park));
        let river = l.river.as_ref().map(|r| r.half);
        assert!(river.is_some_and(|h| h > 10.0));
        for s in &l.segments {
            assert!(s.a1 > s.a0);
        }
    }

    #[test]
    fn river_split_partitions_area() {
        let l = Layout::generate(3, 300.0, true);
        let Some(river) = &l.river else { return };
        let poly = Rect::new(-37.0, -290.0, 41.0, 290.0).poly();
        let land: f32 = river.split_land(&poly).iter().map(|p| geom::area(p)).sum();
        let wet: f32 = river.split_inside(&poly).iter().map(|p| geom::area(p)).sum();
        assert!(wet > 100.0);
        assert!((land + wet - geom::area(&poly)).abs() < 0.5, "{land} + {wet}");
    }
}
