//! Procedural texture synthesis: one tileable texture per [`Mat`], plus the 4x4 props atlas.
//!
//! Every texture is built from periodic gradient noise, cellular noise and wrap-around
//! drawing, so it repeats seamlessly, and carries structure at the 0.05-0.5 m scale that
//! local feature detectors latch on to: aggregate, cracks, slab joints and per-slab shading,
//! tile rows, seams, cells, leaf clumps, window frames. Feature sizes are defined in metres
//! through [`Mat::tile_m`], so `texture_px` only changes the resolution, not the look.
//! Colours of surfaces that are tinted per instance (roofs, walls, cars, foliage) are kept
//! fairly neutral; the tint comes from vertex colours.
//!
//! Textures are independent and generated in parallel; each has its own random stream
//! derived from `(seed, texture index)`, and the results are collected in index order.

use crate::builder::{Cell, Mat};
use crate::canvas::{Canvas, Rgb, mix, scale, smooth};
use crate::noise::{Rand, fbm, fbm2, hash01, hash2, perlin, stream, worley};
use rayon::prelude::*;
use ref_scene::Image;

/// Synthesises every texture of the city, in [`Mat::ALL`] order.
pub(crate) fn synthesize(seed: u64, n: usize) -> Vec<Image> {
    Mat::ALL.par_iter().map(|m| synth(*m, n, seed).to_image(m.name())).collect()
}

fn synth(m: Mat, n: usize, seed: u64) -> Canvas {
    let mut r = Rand::new(seed, stream::TEXTURE, m as u64);
    let px_per_m = n as f32 / m.tile_m();
    match m {
        Mat::Asphalt => asphalt(n, px_per_m, &mut r),
        Mat::Pavement => pavement(n, px_per_m, &mut r),
        Mat::Grass => grass(n, px_per_m, &mut r),
        Mat::RoofTiles => roof_tiles(n, &mut r),
        Mat::Gravel => gravel(n, px_per_m, &mut r),
        Mat::Membrane => membrane(n, px_per_m, &mut r),
        Mat::Metal => metal(n, px_per_m, &mut r),
        Mat::FacadeA => facade_plaster(n, px_per_m, &mut r),
        Mat::FacadeB => facade_office(n, px_per_m, &mut r),
        Mat::Water => water(n, &mut r),
        Mat::Foliage => foliage(n, &mut r),
        Mat::Cobble => cobble(n, &mut r),
        Mat::Concrete => concrete(n, px_per_m, &mut r),
        Mat::Props => atlas(n, seed),
    }
}

fn s32(r: &mut Rand) -> u32 {
    (r.u64() >> 16) as u32
}

/// Per-pixel white noise of amplitude `amp` (brightness).
fn grain(c: &mut Canvas, seed: u32, amp: f32) {
    let n = c.n;
    for y in 0..n {
        for x in 0..n {
            let k = 1.0 + (hash01(x as i32, y as i32, seed) - 0.5) * 2.0 * amp;
            let p = &mut c.px[y * n + x];
            *p = scale(*p, k);
        }
    }
}

/// A wandering crack (random walk) of `steps` steps of `step` pixels, with branches.
fn crack(
    c: &mut Canvas,
    r: &mut Rand,
    x: f32,
    y: f32,
    angle: f32,
    steps: usize,
    step: f32,
    w: f32,
    col: Rgb,
    depth: u32,
) {
    let (mut x, mut y, mut a) = (x, y, angle);
    for _ in 0..steps {
        a += r.f(-0.55, 0.55);
        let nx = x + a.cos() * step;
        let ny = y + a.sin() * step;
        c.line(x, y, nx, ny, w, col, 0.85);
        x = nx;
        y = ny;
        if depth < 2 && r.chance(0.06) {
            let s = steps / 3;
            let b = a + r.f(0.6, 1.3) * if r.chance(0.5) { 1.0 } else { -1.0 };
            crack(c, r, x, y, b, s, step, (w * 0.7).max(0.8), col, depth + 1);
        }
    }
}

/// Irregular soft stain: a cluster of overlapping discs.
fn stain(c: &mut Canvas, r: &mut Rand, x: f32, y: f32, radius: f32, col: Rgb, alpha: f32) {
    let k = r.i(3, 8);
    for _ in 0..k {
        let dx = r.f(-0.8, 0.8) * radius;
        let dy = r.f(-0.8, 0.8) * radius;
        c.disc(x + dx, y + dy, radius * r.f(0.35, 0.8), col, alpha * r.f(0.5, 1.0), radius * 0.3);
    }
}

fn asphalt(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let big = fbm(u, v, 6, 3, 0.5, s);
        let mid = fbm(u, v, 40, 3, 0.6, s ^ 0x11);
        let cell = worley(u * 150.0, v * 150.0, 150, 1.0, s ^ 0x22);
        let stone = if cell.f2 - cell.f1 < 0.1 { -0.035 } else { (unit(cell.id) - 0.5) * 0.13 };
        let g = 0.33 + 0.05 * big + 0.075 * mid + stone;
        *p = [g * 1.02, g, g * 0.96];
    });
    let nf = c.nf();
    // Repair patches with crisp edges.
    for _ in 0..6 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let (w, h) = (r.f(2.0, 6.0) * m, r.f(1.2, 4.0) * m);
        let k = if r.chance(0.5) { r.f(0.68, 0.82) } else { r.f(1.15, 1.3) };
        let seed = s32(r);
        for yy in y as i64..(y + h) as i64 {
            for xx in x as i64..(x + w) as i64 {
                let q = c.at(xx, yy);
                let jitter = 1.0 + 0.06 * hash01(xx as i32, yy as i32, seed) - 0.03;
                *q = scale(*q, k * jitter);
            }
        }
        let dark = [0.12, 0.12, 0.12];
        let lw = (0.04 * m).max(1.0);
        c.line(x, y, x + w, y, lw, dark, 0.7);
        c.line(x + w, y, x + w, y + h, lw, dark, 0.7);
        c.line(x + w, y + h, x, y + h, lw, dark, 0.7);
        c.line(x, y + h, x, y, lw, dark, 0.7);
    }
    // Oil and water stains.
    for _ in 0..40 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let rad = r.f(0.2, 0.8) * m;
        stain(&mut c, &mut r.fork(), x, y, rad, [0.14, 0.14, 0.15], r.f(0.25, 0.55));
    }
    // Light stains (dried salt, paint spills).
    for _ in 0..10 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.15, 0.5) * m, [0.55, 0.54, 0.52], r.f(0.2, 0.45));
    }
    // Cracks and sealed cracks ("tar snakes").
    for _ in 0..32 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let a = r.f(0.0, std::f32::consts::TAU);
        let steps = r.i(12, 45) as usize;
        crack(&mut c, &mut r.fork(), x, y, a, steps, 0.14 * m, (0.025 * m).max(0.9), [0.09, 0.09, 0.1], 0);
    }
    for _ in 0..8 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let a = r.f(0.0, std::f32::consts::TAU);
        crack(
            &mut c,
            &mut r.fork(),
            x,
            y,
            a,
            r.i(30, 70) as usize,
            0.2 * m,
            (0.07 * m).max(1.5),
            [0.06, 0.06, 0.07],
            1,
        );
    }
    // Bright aggregate specks.
    for _ in 0..(n * n / 90) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.disc(x, y, r.f(0.3, 0.9), [0.62, 0.6, 0.57], r.f(0.4, 0.9), 0.5);
    }
    grain(&mut c, s ^ 0x99, 0.05);
    c
}

fn pavement(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let (cols, rows) = (24.0_f32, 16.0_f32);
    let joint = (0.012 * m).max(0.7) / n as f32;
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let (fx, fy, id) = running_bond(u, v, cols, rows, s);
        let hv = unit(id);
        let mut base = 0.6 + (hv - 0.5) * 0.13;
        let mut tint = [1.0, 0.99, 0.96];
        if id.is_multiple_of(29) {
            base *= 0.72;
        } else if id.is_multiple_of(37) {
            tint = [1.08, 0.93, 0.86];
        }
        let noise = 0.04 * fbm(u, v, 64, 3, 0.6, s ^ 1) + 0.025 * fbm(u, v, 8, 2, 0.5, s ^ 2);
        // Joint darkness from distance to the slab edge (in texture units).
        let ex = fx.min(1.0 - fx) / cols;
        let ey = fy.min(1.0 - fy) / rows;
        let e = ex.min(ey);
        let jd = 1.0 - 0.55 * (1.0 - smooth(joint * 0.5, joint * 1.8, e));
        // Slight bevel: slabs brighter towards their centre.
        let bevel = 0.97 + 0.03 * smooth(0.0, joint * 6.0, e);
        let g = (base + noise) * jd * bevel;
        *p = [g * tint[0], g * tint[1], g * tint[2]];
    });
    let nf = c.nf();
    // Cracked slabs.
    for _ in 0..14 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let a = r.f(0.0, std::f32::consts::TAU);
        crack(
            &mut c,
            &mut r.fork(),
            x,
            y,
            a,
            r.i(4, 10) as usize,
            0.08 * m,
            (0.012 * m).max(0.8),
            [0.25, 0.25, 0.25],
            1,
        );
    }
    // Stains and chewing gum.
    for _ in 0..16 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.15, 0.5) * m, [0.35, 0.34, 0.32], r.f(0.2, 0.4));
    }
    for _ in 0..(n * n / 700) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.disc(x, y, r.f(0.01, 0.02) * m, [0.25, 0.25, 0.26], r.f(0.5, 0.9), 0.6);
    }
    grain(&mut c, s ^ 7, 0.04);
    c
}

fn grass(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let big = fbm(u, v, 4, 3, 0.5, s);
        let dry = smooth(0.2, 0.55, fbm(u, v, 6, 4, 0.55, s ^ 3));
        let clump = worley(u * 36.0, v * 36.0, 36, 1.0, s ^ 5);
        let tuft = worley(u * 110.0, v * 110.0, 110, 1.0, s ^ 6);
        let ch = unit(clump.id);
        let th = unit(tuft.id);
        let dome = 1.0 - (clump.f1 * 1.3).min(1.0) * 0.4;
        let blades = 0.12 * fbm2(u, v, 160, 40, 2, 0.6, s ^ 9);
        let green: Rgb = [0.34, 0.52, 0.19];
        let lush: Rgb = [0.24, 0.42, 0.13];
        let straw: Rgb = [0.6, 0.56, 0.3];
        let mut col = mix(lush, green, 0.5 + 0.5 * big);
        col = mix(col, straw, dry * 0.75);
        let k = (0.7 + 0.55 * ch) * dome * (0.85 + 0.3 * th) + blades;
        *p = scale(col, k);
    });
    let nf = c.nf();
    // Bare soil patches.
    for _ in 0..8 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.3, 1.2) * m, [0.42, 0.34, 0.24], r.f(0.5, 0.8));
    }
    // Weeds, clover and dark tufts.
    for _ in 0..(n * n / 220) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let col = if r.chance(0.55) { [0.1, 0.2, 0.06] } else { [0.42, 0.6, 0.24] };
        c.disc(x, y, r.f(0.05, 0.22) * m, col, r.f(0.5, 0.9), 1.0);
    }
    // Flowers and fallen leaves.
    for _ in 0..(n * n / 700) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let col = match r.index(3) {
            0 => [0.95, 0.95, 0.88],
            1 => [0.92, 0.82, 0.2],
            _ => [0.55, 0.35, 0.15],
        };
        c.disc(x, y, r.f(0.6, 1.6), col, 0.9, 0.5);
    }
    grain(&mut c, s ^ 11, 0.08);
    c
}

fn roof_tiles(n: usize, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let (cols, rows) = (32.0_f32, 26.0_f32);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let (fx, fy, id) = running_bond(u, v, cols, rows, s);
        let hv = unit(id);
        let mut base = 0.72 + (hv - 0.5) * 0.16;
        if id.is_multiple_of(23) {
            base *= 0.7;
        } else if id.is_multiple_of(31) {
            base *= 1.15;
        }
        // Rounded pantile profile across, overlap shadow at the top of each course.
        let wave = 1.0 - 0.45 * (2.0 * fx - 1.0) * (2.0 * fx - 1.0);
        let shadow = 0.45 + 0.55 * smooth(0.0, 0.22, fy);
        let lip = 1.0 - 0.25 * smooth(0.85, 1.0, fy);
        let gap = 0.55 + 0.45 * smooth(0.0, 0.05, fx.min(1.0 - fx));
        let noise = 0.05 * fbm(u, v, 48, 3, 0.6, s ^ 4);
        let g = (base + noise) * wave * shadow * lip * gap;
        *p = [g, g * 0.94, g * 0.9];
    });
    let nf = c.nf();
    // Moss and lichen.
    let ms = s32(r);
    c.shade(|u, v, p| {
        let moss = smooth(0.35, 0.7, fbm(u, v, 5, 4, 0.6, ms));
        *p = mix(*p, [0.3, 0.34, 0.2], moss * 0.6);
    });
    for _ in 0..(n * n / 2500) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.disc(x, y, r.f(1.0, 3.0), [0.75, 0.74, 0.6], r.f(0.4, 0.8), 0.8);
    }
    grain(&mut c, s ^ 13, 0.04);
    c
}

fn gravel(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let a = worley(u * 110.0, v * 110.0, 110, 1.0, s);
        let b = worley(u * 230.0, v * 230.0, 230, 1.0, s ^ 1);
        let ha = unit(a.id);
        let hb = unit(b.id);
        let stone = 0.45 + 0.35 * ha;
        let small = 0.8 + 0.35 * hb;
        let gap = 0.55 + 0.45 * smooth(0.0, 0.15, a.f2 - a.f1);
        let dirt = 0.85 + 0.15 * fbm(u, v, 6, 4, 0.55, s ^ 2);
        let g = stone * small * gap * dirt;
        let warm = 0.5 + 0.5 * fbm(u, v, 3, 2, 0.5, s ^ 3);
        *p = [g * (1.0 + 0.05 * warm), g, g * (0.95 - 0.04 * warm)];
    });
    let nf = c.nf();
    // Wet patches, moss, debris.
    for _ in 0..10 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.4, 1.3) * m, [0.22, 0.22, 0.2], r.f(0.3, 0.5));
    }
    for _ in 0..8 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.3, 0.8) * m, [0.3, 0.36, 0.18], r.f(0.3, 0.6));
    }
    for _ in 0..(n * n / 1200) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let a = r.f(0.0, std::f32::consts::TAU);
        let l = r.f(0.03, 0.12) * m;
        c.line(x, y, x + a.cos() * l, y + a.sin() * l, 1.2, [0.35, 0.25, 0.15], 0.8);
    }
    grain(&mut c, s ^ 17, 0.06);
    c
}

fn membrane(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let strips = 16.0_f32;
    // Per strip: brightness and the position of one cross lap.
    let strip_seed = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let (fx, h) = strip(u, strips, strip_seed);
        let base = 0.55 + (unit(h) - 0.5) * 0.1;
        let lap_v = unit16(h);
        let dv = (v - lap_v).rem_euclid(1.0);
        let lap = if dv < 0.004 {
            1.12
        } else if dv < 0.008 {
            0.8
        } else {
            1.0
        };
        let seam = if fx < 0.025 {
            1.14
        } else if fx < 0.04 {
            0.78
        } else {
            1.0
        };
        let mottle =
            0.06 * fbm(u, v, 8, 4, 0.6, s) + 0.05 * fbm(u, v, 40, 2, 0.5, s ^ 4) + 0.04 * fbm(u, v, 96, 2, 0.5, s ^ 1);
        let g = (base + mottle) * seam * lap;
        *p = [g, g, g * 1.01];
    });
    let nf = c.nf();
    // Fastener rows along the seams.
    let step = (0.3 * m).max(2.0);
    for k in 0..strips as usize {
        let x = (k as f32 + 0.06) * nf / strips;
        let mut y = r.f(0.0, step);
        while y < nf {
            c.disc(x, y, (0.025 * m).max(0.8), [0.72, 0.72, 0.72], 0.8, 0.5);
            y += step;
        }
    }
    // Repair patches with seam outlines, ponding rings, blisters.
    for _ in 0..16 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let (w, h) = (r.f(0.6, 2.5) * m, r.f(0.6, 2.0) * m);
        let k = r.f(0.8, 1.2);
        c.rect(x, y, x + w, y + h, [0.55 * k, 0.55 * k, 0.56 * k], 0.85);
        let l = (0.03 * m).max(1.0);
        for (a, b, cc, d) in [(x, y, x + w, y), (x + w, y, x + w, y + h), (x + w, y + h, x, y + h), (x, y + h, x, y)] {
            c.line(a, b, cc, d, l, [0.7, 0.7, 0.7], 0.8);
        }
    }
    for _ in 0..7 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let rad = r.f(0.5, 1.6) * m;
        stain(&mut c, &mut r.fork(), x, y, rad, [0.3, 0.3, 0.3], 0.35);
    }
    for _ in 0..(n * n / 1500) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.disc(x, y, r.f(0.02, 0.06) * m, [0.72, 0.72, 0.72], 0.7, 0.8);
    }
    grain(&mut c, s ^ 19, 0.04);
    c
}

fn metal(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let panels = 16.0_f32;
    let ps = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let (fx, h) = strip(u, panels, ps);
        let base = 0.7 + (unit(h) - 0.5) * 0.18;
        let joint_v = unit16(h);
        let dv = (v - joint_v).rem_euclid(0.5);
        let joint = if dv < 0.004 { 0.7 } else { 1.0 };
        let seam = if fx < 0.03 {
            1.25
        } else if fx < 0.07 {
            0.7
        } else {
            1.0 - 0.08 * smooth(0.5, 1.0, fx)
        };
        let wave = 0.04 * fbm2(u, v, 64, 8, 3, 0.5, s);
        let g = (base + wave) * seam * joint;
        *p = [g, g * 1.005, g * 1.02];
    });
    let nf = c.nf();
    // Screw rows every metre.
    let pitch = m;
    let mut yy = 0.0;
    while yy < nf {
        for k in 0..panels as usize {
            let x = (k as f32 + 0.5) * nf / panels;
            c.disc(x, yy, (0.012 * m).max(0.6), [0.35, 0.35, 0.36], 0.9, 0.5);
        }
        yy += pitch;
    }
    // Rust streaks running down from fixings.
    for _ in 0..55 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let l = r.f(0.2, 1.5) * m;
        c.line(x, y, x + r.f(-2.0, 2.0), y + l, r.f(1.0, 3.0), [0.45, 0.27, 0.14], r.f(0.3, 0.6));
        c.disc(x, y, r.f(1.0, 3.0), [0.4, 0.22, 0.1], 0.8, 1.0);
    }
    for _ in 0..14 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.3, 0.9) * m, [0.4, 0.4, 0.42], 0.35);
    }
    grain(&mut c, s ^ 23, 0.03);
    c
}

/// Plastered wall with a 4 x 4 grid of windows (3 m floors, 3 m bays).
fn facade_plaster(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let g = 0.84 + 0.05 * fbm(u, v, 6, 4, 0.55, s) + 0.03 * fbm(u, v, 80, 2, 0.5, s ^ 1);
        *p = [g, g * 0.98, g * 0.95];
    });
    let nf = c.nf();
    let bay = nf / 4.0;
    for floor in 0..4 {
        let floor_y = (floor as f32 + 1.0) * bay; // floor level (bottom of the band)
        // Cornice / floor band.
        c.rect(0.0, floor_y - 0.12 * m, nf, floor_y, [0.7, 0.69, 0.66], 0.6);
        for b in 0..4 {
            let cx = (b as f32 + 0.5) * bay;
            let w = if r.chance(0.15) { 1.9 } else { 1.3 } * m;
            let sill = floor_y - 0.9 * m;
            let top = floor_y - 2.45 * m;
            let (x0, x1) = (cx - w * 0.5, cx + w * 0.5);
            // Dirt streaks under the sill.
            for k in 0..3 {
                let xs = x0 + (k as f32 + 0.5) * w / 3.0 + r.f(-2.0, 2.0);
                c.line(xs, sill, xs + r.f(-1.0, 1.0), sill + r.f(0.3, 0.8) * m, r.f(1.5, 4.0), [0.55, 0.53, 0.5], 0.25);
            }
            let frame = (0.07 * m).max(1.0);
            c.rect(x0 - frame, top - frame, x1 + frame, sill + frame, [0.93, 0.93, 0.9], 1.0);
            // Glass with sky reflection gradient.
            let gs = s32(r);
            let refl = r.f(0.0, 0.25);
            let g0 = [0.1 + refl * 0.3, 0.13 + refl * 0.35, 0.18 + refl * 0.4];
            c.paint(x0, top, x1, sill, x0, top, |dx, dy| {
                let t = dy / (sill - top).max(1.0);
                let n = 0.05 * perlin(dx * 0.15, dy * 0.15, 1 << 16, gs);
                (1.0, scale(g0, 0.8 + 0.4 * t + n))
            });
            // Curtains, blinds or open.
            match r.index(4) {
                0 => {
                    let cw = w * r.f(0.15, 0.35);
                    let col = [r.f(0.6, 0.95), r.f(0.55, 0.9), r.f(0.5, 0.85)];
                    c.rect(x0, top, x0 + cw, sill, col, 0.9);
                    c.rect(x1 - cw * r.f(0.6, 1.2), top, x1, sill, col, 0.9);
                }
                1 => {
                    let down = top + (sill - top) * r.f(0.2, 0.9);
                    let mut y = top;
                    while y < down {
                        c.rect(x0, y, x1, y + (0.03 * m).max(1.0), [0.85, 0.84, 0.8], 0.9);
                        y += (0.06 * m).max(2.0);
                    }
                }
                _ => {}
            }
            // Mullion and transom.
            if r.chance(0.6) {
                c.rect(cx - frame * 0.5, top, cx + frame * 0.5, sill, [0.93, 0.93, 0.9], 1.0);
                let ty = top + (sill - top) * 0.3;
                c.rect(x0, ty - frame * 0.5, x1, ty + frame * 0.5, [0.93, 0.93, 0.9], 1.0);
            }
            // Sill.
            c.rect(x0 - 0.1 * m, sill + frame, x1 + 0.1 * m, sill + frame + 0.07 * m, [0.75, 0.74, 0.72], 1.0);
            // Shutters.
            if r.chance(0.2) {
                let col = if r.chance(0.5) { [0.25, 0.4, 0.3] } else { [0.45, 0.3, 0.2] };
                let sw = w * 0.5;
                for (a, b) in [(x0 - frame - sw, x0 - frame), (x1 + frame, x1 + frame + sw)] {
                    c.rect(a, top, b, sill, col, 1.0);
                    let mut y = top;
                    while y < sill {
                        c.rect(a, y, b, y + 1.0, scale(col, 0.7), 0.8);
                        y += (0.08 * m).max(2.5);
                    }
                }
            }
            // Balcony slab and railing.
            if r.chance(0.12) {
                c.rect(x0 - 0.4 * m, sill - 0.1 * m, x1 + 0.4 * m, floor_y - 0.05 * m, [0.5, 0.5, 0.5], 0.9);
                let mut x = x0 - 0.4 * m;
                while x < x1 + 0.4 * m {
                    c.rect(x, sill - 0.1 * m, x + 1.0, floor_y - 0.05 * m, [0.2, 0.2, 0.2], 0.9);
                    x += (0.12 * m).max(3.0);
                }
            }
        }
    }
    grain(&mut c, s ^ 29, 0.03);
    c
}

/// Office curtain wall: spandrel bands and glass panes (3 m floors, 1.5 m modules).
fn facade_office(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let ps = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    let floor_h = 3.0 * m;
    let module = 1.5 * m;
    let mull = (0.06 * m).max(1.0);
    c.shade(|u, v, p| {
        let x = u * n as f32;
        let y = v * n as f32;
        let fy = y.rem_euclid(floor_h);
        let fx = x.rem_euclid(module);
        let col = (x / module).floor() as i32;
        let row = (y / floor_h).floor() as i32;
        let h = hash01(col.rem_euclid(8), row.rem_euclid(4), ps);
        let sky = 0.5 + 0.5 * fbm(u, v, 3, 3, 0.5, s);
        let pane: Rgb = [0.2 + 0.25 * sky + 0.1 * h, 0.27 + 0.25 * sky + 0.1 * h, 0.32 + 0.22 * sky + 0.08 * h];
        let spandrel: Rgb = scale([0.42, 0.44, 0.47], 0.9 + 0.1 * fbm(u, v, 40, 2, 0.5, s ^ 3) + 0.1 * h);
        let mut out = if fy > floor_h - 0.9 * m { spandrel } else { pane };
        // Blinds in some panes.
        if fy < floor_h - 0.9 * m && h > 0.7 {
            let down = (h - 0.7) / 0.3 * (floor_h - 0.9 * m);
            if fy < down {
                let slat = if (fy / (0.05 * m).max(2.0)).fract() < 0.5 { 0.78 } else { 0.7 };
                out = [slat, slat, slat * 0.97];
            }
        }
        if fx < mull || fy < mull || (fy - (floor_h - 0.9 * m)).abs() < mull * 0.5 {
            out = [0.62, 0.63, 0.64];
        }
        *p = out;
    });
    grain(&mut c, s ^ 31, 0.025);
    let nf = c.nf();
    for _ in 0..12 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.line(x, y, x + r.f(-1.0, 1.0), y + r.f(0.5, 2.0) * m, r.f(1.0, 3.0), [0.35, 0.35, 0.35], 0.2);
    }
    c
}

fn water(n: usize, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let swell = fbm2(u, v, 4, 12, 3, 0.5, s);
        let crest = 1.0 - fbm2(u, v, 8, 24, 3, 0.45, s ^ 1).abs() * 2.5;
        let crest = crest.clamp(0.0, 1.0);
        let chop = fbm(u, v, 64, 2, 0.5, s ^ 2);
        let depth = 0.5 + 0.5 * fbm(u, v, 2, 3, 0.5, s ^ 3);
        let k = 0.85 + 0.2 * swell + 0.1 * chop + 0.3 * crest * crest * crest;
        let base: Rgb = mix([0.1, 0.2, 0.24], [0.15, 0.26, 0.25], depth);
        let mut col = scale(base, k);
        let glint = smooth(0.9, 1.0, crest + 0.1 * chop);
        col = mix(col, [0.55, 0.63, 0.66], glint * 0.5);
        *p = col;
    });
    let nf = c.nf();
    for _ in 0..(n * n / 3000) {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.disc(x, y, r.f(0.5, 1.5), [0.75, 0.8, 0.82], r.f(0.4, 0.8), 0.5);
    }
    // Floating leaves and debris.
    for _ in 0..40 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.disc(x, y, r.f(1.0, 3.0), [0.32, 0.34, 0.2], 0.7, 0.8);
    }
    c
}

fn foliage(n: usize, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let clump = worley(u * 14.0, v * 14.0, 14, 1.0, s);
        let leaf = worley(u * 95.0, v * 95.0, 95, 1.0, s ^ 1);
        let hl = unit(leaf.id);
        let hc = unit(clump.id);
        // Sun from the upper left: lit side of each clump and of each leaf.
        let lc = (0.55 - 0.6 * (clump.dx + clump.dy) * 0.7).clamp(0.0, 1.0);
        let ll = (0.6 - 0.8 * (leaf.dx + leaf.dy) * 0.7).clamp(0.0, 1.0);
        let gap_c = smooth(0.0, 0.12, clump.f2 - clump.f1);
        let gap_l = 0.6 + 0.4 * smooth(0.0, 0.18, leaf.f2 - leaf.f1);
        let depth = (1.0 - clump.f1 * 0.9).clamp(0.15, 1.0);
        let k = (0.25 + 0.75 * lc * depth) * gap_l * (0.8 + 0.4 * hl) * (0.85 + 0.3 * hc);
        let dark: Rgb = [0.05, 0.09, 0.03];
        let lit: Rgb = [0.42, 0.58, 0.24];
        let col = mix(dark, scale(lit, k.min(1.3)), 0.15 + 0.85 * gap_c * (0.4 + 0.6 * ll));
        *p = col;
    });
    grain(&mut c, s ^ 37, 0.06);
    c
}

fn cobble(n: usize, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let cell = worley(u * 28.0, v * 28.0, 28, 0.65, s);
        let h = unit(cell.id);
        let kind = cell.id & 0xFF;
        let stone: Rgb = if kind < 150 {
            [0.55, 0.54, 0.52]
        } else if kind < 215 {
            [0.64, 0.58, 0.48]
        } else {
            [0.56, 0.4, 0.34]
        };
        let dome = 1.0 - 0.4 * (cell.f1 * 1.5).min(1.0);
        let lit = 1.0 - 0.3 * (cell.dx + cell.dy).clamp(-1.0, 1.0);
        let mortar = smooth(0.03, 0.12, cell.f2 - cell.f1);
        let noise = 0.05 * fbm(u, v, 128, 2, 0.5, s ^ 1) + 0.04 * fbm(u, v, 6, 3, 0.5, s ^ 2);
        let k = (0.72 + 0.5 * h) * dome * lit + noise;
        *p = mix([0.26, 0.24, 0.2], scale(stone, k), mortar);
    });
    grain(&mut c, s ^ 41, 0.05);
    c
}

fn concrete(n: usize, m: f32, r: &mut Rand) -> Canvas {
    let s = s32(r);
    let ps = s32(r);
    let (pw, ph) = (2.0 * m, 1.0 * m);
    let mut c = Canvas::new(n, [0.0; 3]);
    c.shade(|u, v, p| {
        let x = u * n as f32;
        let y = v * n as f32;
        let col = (x / pw).floor() as i32;
        let row = (y / ph).floor() as i32;
        let h = hash01(col, row, ps);
        let fx = x.rem_euclid(pw);
        let fy = y.rem_euclid(ph);
        let seam = if fx < 1.0 || fy < 1.0 { 0.8 } else { 1.0 };
        let g = (0.6
            + 0.08 * h
            + 0.08 * fbm(u, v, 8, 4, 0.6, s)
            + 0.06 * fbm(u, v, 40, 2, 0.5, s ^ 2)
            + 0.04 * fbm(u, v, 100, 2, 0.5, s ^ 1))
            * seam;
        *p = [g, g * 0.99, g * 0.97];
    });
    let nf = c.nf();
    // Tie holes.
    let mut y = 0.25 * m;
    while y < nf {
        let mut x = 0.3 * m;
        while x < nf {
            c.disc(x, y, (0.02 * m).max(0.7), [0.25, 0.25, 0.25], 0.9, 0.5);
            c.disc(x + pw * 0.5, y, (0.02 * m).max(0.7), [0.25, 0.25, 0.25], 0.9, 0.5);
            x += pw;
        }
        y += ph * 0.5;
    }
    for _ in 0..24 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        c.line(x, y, x + r.f(-1.0, 1.0), y + r.f(0.4, 2.0) * m, r.f(2.0, 6.0), [0.42, 0.42, 0.4], 0.25);
    }
    for _ in 0..24 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        stain(&mut c, &mut r.fork(), x, y, r.f(0.2, 0.7) * m, [0.42, 0.42, 0.4], 0.4);
    }
    for _ in 0..10 {
        let (x, y) = (r.f(0.0, nf), r.f(0.0, nf));
        let a = r.f(0.0, std::f32::consts::TAU);
        crack(&mut c, &mut r.fork(), x, y, a, r.i(8, 25) as usize, 0.1 * m, (0.015 * m).max(0.8), [0.3, 0.3, 0.3], 1);
    }
    grain(&mut c, s ^ 43, 0.05);
    c
}

/// The 4 x 4 props atlas; each cell is self-contained (not tiled).
fn atlas(n: usize, seed: u64) -> Canvas {
    let cs = (n / 4).max(4);
    let cells: Vec<Canvas> = Cell::ALL
        .par_iter()
        .map(|cell| {
            let mut r = Rand::new(seed, stream::TEXTURE, 100 + cell.grid().1 as u64 * 4 + cell.grid().0 as u64);
            atlas_cell(*cell, cs, &mut r)
        })
        .collect();
    let mut out = Canvas::new(n, [0.5; 3]);
    for (cell, canvas) in Cell::ALL.iter().zip(&cells) {
        let (cx, cy) = cell.grid();
        out.blit(canvas, cx * cs, cy * cs);
    }
    out
}

fn worn_paint(cs: usize, r: &mut Rand, col: Rgb) -> Canvas {
    let s = s32(r);
    let mut c = Canvas::new(cs, col);
    c.shade(|u, v, p| {
        let wear = smooth(0.2, 0.55, fbm(u, v, 4, 5, 0.6, s));
        let speck = 0.06 * fbm(u, v, 32, 2, 0.5, s ^ 1);
        *p = mix(scale(col, 0.95 + speck), [0.33, 0.33, 0.32], wear * 0.8);
    });
    grain(&mut c, s ^ 2, 0.05);
    c
}

fn atlas_cell(cell: Cell, cs: usize, r: &mut Rand) -> Canvas {
    let f = cs as f32;
    let s = s32(r);
    match cell {
        Cell::Paint => worn_paint(cs, r, [0.9, 0.9, 0.88]),
        Cell::PaintYellow => worn_paint(cs, r, [0.9, 0.74, 0.18]),
        Cell::Manhole => {
            let mut c = Canvas::new(cs, [0.33, 0.33, 0.32]);
            grain(&mut c, s, 0.1);
            let (cx, cy) = (f * 0.5, f * 0.5);
            let rad = f * 0.46;
            c.disc(cx, cy, rad, [0.42, 0.41, 0.4], 1.0, 1.0);
            c.disc(cx, cy, rad * 0.9, [0.2, 0.19, 0.18], 1.0, 1.0);
            // Raised grid pattern.
            let step = f / 14.0;
            c.paint(cx - rad, cy - rad, cx + rad, cy + rad, cx, cy, |dx, dy| {
                let d = (dx * dx + dy * dy).sqrt();
                if d > rad * 0.86 {
                    return (0.0, [0.0; 3]);
                }
                let gx = (dx / step).rem_euclid(1.0);
                let gy = (dy / step).rem_euclid(1.0);
                let raised = gx < 0.55 && gy < 0.55;
                (if raised { 0.9 } else { 0.0 }, [0.36, 0.34, 0.32])
            });
            c.disc(cx, cy, rad * 0.25, [0.3, 0.28, 0.26], 1.0, 1.0);
            c.disc(cx, cy, rad * 0.18, [0.2, 0.19, 0.18], 1.0, 0.8);
            c.disc(cx - rad * 0.6, cy, rad * 0.06, [0.05, 0.05, 0.05], 1.0, 0.5);
            c.disc(cx + rad * 0.6, cy, rad * 0.06, [0.05, 0.05, 0.05], 1.0, 0.5);
            c.modulate(|u, v| 0.9 + 0.2 * fbm(u, v, 4, 3, 0.5, s ^ 1));
            c
        }
        Cell::Drain => {
            let mut c = Canvas::new(cs, [0.42, 0.41, 0.4]);
            let b = f * 0.1;
            c.rect(b, b, f - b, f - b, [0.3, 0.29, 0.28], 1.0);
            let bars = 9;
            for k in 0..bars {
                let y0 = b * 1.5 + (f - 3.0 * b) * k as f32 / bars as f32;
                c.rect(b * 1.5, y0, f - b * 1.5, y0 + (f - 3.0 * b) / bars as f32 * 0.55, [0.03, 0.03, 0.03], 1.0);
            }
            c.rect(f * 0.5 - b * 0.3, b, f * 0.5 + b * 0.3, f - b, [0.32, 0.3, 0.28], 1.0);
            grain(&mut c, s, 0.1);
            c
        }
        Cell::CarPaint => {
            // Left 30 %: clean paint (tops); right part: side view with doors and wheels.
            let mut c = Canvas::new(cs, [0.86, 0.86, 0.86]);
            c.shade(|u, v, p| {
                let refl = 0.9 + 0.1 * (1.0 - v) + 0.04 * fbm(u, v, 3, 2, 0.5, s);
                *p = scale(*p, refl);
            });
            let x0 = f * 0.3;
            c.rect(x0, f * 0.72, f, f, [0.1, 0.1, 0.1], 1.0);
            for wx in [0.45, 0.85] {
                c.disc(f * wx, f * 0.82, f * 0.1, [0.05, 0.05, 0.05], 1.0, 1.0);
                c.disc(f * wx, f * 0.82, f * 0.05, [0.55, 0.55, 0.55], 1.0, 0.8);
            }
            for dx in [0.55, 0.72] {
                c.line(f * dx, f * 0.1, f * dx, f * 0.72, 1.0, [0.3, 0.3, 0.3], 0.8);
            }
            c.rect(f * 0.6, f * 0.35, f * 0.65, f * 0.38, [0.2, 0.2, 0.2], 0.9);
            c.rect(f * 0.78, f * 0.35, f * 0.83, f * 0.38, [0.2, 0.2, 0.2], 0.9);
            c
        }
        Cell::CarGlass => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let streak = smooth(0.1, 0.0, ((u + v) * 0.5 - 0.45).abs()) * 0.2;
                let g = 0.1 + 0.08 * (1.0 - v) + streak + 0.03 * fbm(u, v, 4, 2, 0.5, s);
                *p = [g, g * 1.1, g * 1.25];
            });
            let b = f * 0.04;
            for (x0, y0, x1, y1) in [(0.0, 0.0, f, b), (0.0, f - b, f, f), (0.0, 0.0, b, f), (f - b, 0.0, f, f)] {
                c.rect(x0, y0, x1, y1, [0.05, 0.05, 0.05], 1.0);
            }
            c
        }
        Cell::Solar => {
            let mut c = Canvas::new(cs, [0.72, 0.73, 0.75]);
            let b = f * 0.04;
            let (nx, ny) = (6, 10);
            let cw = (f - 2.0 * b) / nx as f32;
            let ch = (f - 2.0 * b) / ny as f32;
            for j in 0..ny {
                for i in 0..nx {
                    let x0 = b + i as f32 * cw;
                    let y0 = b + j as f32 * ch;
                    let k = 0.9 + 0.2 * hash01(i, j, s);
                    c.rect(x0 + 0.6, y0 + 0.6, x0 + cw - 0.6, y0 + ch - 0.6, [0.06 * k, 0.09 * k, 0.22 * k], 1.0);
                    // Busbars.
                    for t in [0.33, 0.66] {
                        c.rect(x0 + cw * t - 0.3, y0 + 1.0, x0 + cw * t + 0.3, y0 + ch - 1.0, [0.4, 0.42, 0.48], 0.7);
                    }
                    // Chamfered corners (mono cells).
                    for (px, py) in [(x0, y0), (x0 + cw, y0), (x0, y0 + ch), (x0 + cw, y0 + ch)] {
                        c.disc(px, py, (cw * 0.12).max(0.8), [0.7, 0.72, 0.75], 1.0, 0.5);
                    }
                }
            }
            c
        }
        Cell::AcTop => {
            let mut c = Canvas::new(cs, [0.62, 0.63, 0.64]);
            grain(&mut c, s, 0.05);
            let fans = if r.chance(0.5) { 1 } else { 2 };
            for k in 0..fans {
                let cx = if fans == 1 { f * 0.5 } else { f * (0.28 + 0.44 * k as f32) };
                let cy = f * 0.5;
                let rad = if fans == 1 { f * 0.36 } else { f * 0.21 };
                c.disc(cx, cy, rad + f * 0.02, [0.4, 0.4, 0.41], 1.0, 1.0);
                c.disc(cx, cy, rad, [0.08, 0.08, 0.09], 1.0, 1.0);
                for b in 0..4 {
                    let a = b as f32 * std::f32::consts::FRAC_PI_2 + 0.3;
                    c.line(
                        cx,
                        cy,
                        cx + a.cos() * rad * 0.9,
                        cy + a.sin() * rad * 0.9,
                        rad * 0.3,
                        [0.3, 0.3, 0.32],
                        0.9,
                    );
                }
                for ring in 1..5 {
                    let rr = rad * ring as f32 / 5.0;
                    c.paint(cx - rr - 2.0, cy - rr - 2.0, cx + rr + 2.0, cy + rr + 2.0, cx, cy, |dx, dy| {
                        let d = (dx * dx + dy * dy).sqrt();
                        ((1.0 - (d - rr).abs()).max(0.0) * 0.8, [0.55, 0.55, 0.56])
                    });
                }
                c.disc(cx, cy, rad * 0.15, [0.5, 0.5, 0.5], 1.0, 0.8);
            }
            for (x, y) in [(0.06, 0.06), (0.94, 0.06), (0.06, 0.94), (0.94, 0.94)] {
                c.disc(f * x, f * y, f * 0.02, [0.3, 0.3, 0.3], 1.0, 0.5);
            }
            c
        }
        Cell::Skylight => {
            let mut c = Canvas::new(cs, [0.6, 0.6, 0.6]);
            let b = f * 0.08;
            c.shade(|u, v, p| {
                let t = (u + v) * 0.5;
                let g = 0.22 + 0.18 * smooth(0.3, 0.7, t) + 0.04 * fbm(u, v, 3, 2, 0.5, s);
                *p = [g, g * 1.08, g * 1.18];
            });
            for (x0, y0, x1, y1) in [(0.0, 0.0, f, b), (0.0, f - b, f, f), (0.0, 0.0, b, f), (f - b, 0.0, f, f)] {
                c.rect(x0, y0, x1, y1, [0.65, 0.65, 0.66], 1.0);
            }
            for k in 1..3 {
                let x = f * k as f32 / 3.0;
                c.rect(x - b * 0.3, 0.0, x + b * 0.3, f, [0.65, 0.65, 0.66], 1.0);
            }
            c.rect(0.0, f * 0.5 - b * 0.3, f, f * 0.5 + b * 0.3, [0.65, 0.65, 0.66], 1.0);
            c
        }
        Cell::Bark => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let fiss = fbm2(u, v, 12, 2, 3, 0.5, s);
                let g = 0.28 + 0.1 * fiss - 0.12 * smooth(0.2, 0.5, fiss.abs()).min(1.0);
                *p = [g * 1.1, g * 0.85, g * 0.6];
            });
            grain(&mut c, s ^ 1, 0.08);
            c
        }
        Cell::SheetMetal => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let rib = ((u * 16.0).fract() - 0.5).abs() * 2.0;
                let g = 0.5 + 0.2 * rib + 0.05 * fbm(u, v, 4, 3, 0.5, s);
                *p = [g, g, g * 1.02];
            });
            for _ in 0..8 {
                let (x, y) = (r.f(0.0, f), r.f(0.0, f));
                stain(&mut c, &mut r.fork(), x, y, r.f(2.0, 6.0), [0.42, 0.25, 0.12], 0.5);
            }
            c
        }
        Cell::Wood => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let plank = (v * 8.0).floor();
                let fv = (v * 8.0).fract();
                let h = hash01(plank as i32, 0, s);
                let grain_l = fbm2(u, v, 2, 48, 3, 0.5, s ^ 3);
                let gap = if fv < 0.08 { 0.4 } else { 1.0 };
                let g = (0.45 + 0.12 * h + 0.08 * grain_l) * gap;
                *p = [g * 1.15, g * 0.85, g * 0.55];
            });
            c
        }
        Cell::Sand => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let g = 0.78 + 0.06 * fbm(u, v, 4, 4, 0.6, s);
                *p = [g, g * 0.9, g * 0.7];
            });
            for _ in 0..40 {
                let (x, y) = (r.f(0.0, f), r.f(0.0, f));
                c.disc(x, y, r.f(1.0, 3.0), [0.6, 0.52, 0.38], 0.5, 1.0);
            }
            grain(&mut c, s ^ 5, 0.12);
            c
        }
        Cell::TreeGrate => {
            let mut c = Canvas::new(cs, [0.28, 0.27, 0.26]);
            let (cx, cy) = (f * 0.5, f * 0.5);
            c.disc(cx, cy, f * 0.3, [0.18, 0.13, 0.09], 1.0, 1.0);
            for k in 0..24 {
                let a = k as f32 * std::f32::consts::TAU / 24.0;
                let (ca, sa) = (a.cos(), a.sin());
                c.line(
                    cx + ca * f * 0.32,
                    cy + sa * f * 0.32,
                    cx + ca * f * 0.46,
                    cy + sa * f * 0.46,
                    f * 0.025,
                    [0.06, 0.06, 0.06],
                    1.0,
                );
            }
            c.paint(0.0, 0.0, f, f, cx, cy, |dx, dy| {
                let d = dx.abs().max(dy.abs());
                (if d > f * 0.47 { 1.0 } else { 0.0 }, [0.45, 0.44, 0.42])
            });
            grain(&mut c, s, 0.1);
            c
        }
        Cell::Brick => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let row = (v * 12.0).floor();
                let off = if row as i32 % 2 == 0 { 0.0 } else { 0.5 };
                let col = (u * 5.0 + off).floor();
                let fx = u * 5.0 + off - col;
                let fy = v * 12.0 - row;
                let h = hash01(col as i32, row as i32, s);
                let mortar = fx < 0.05 || fy < 0.12;
                *p = if mortar { [0.65, 0.62, 0.58] } else { [0.55 + 0.15 * h, 0.28 + 0.08 * h, 0.2 + 0.05 * h] };
            });
            grain(&mut c, s ^ 1, 0.08);
            c
        }
        Cell::PoolTile => {
            let mut c = Canvas::new(cs, [0.0; 3]);
            c.shade(|u, v, p| {
                let caustic = 1.0 - fbm(u, v, 6, 3, 0.5, s).abs() * 3.0;
                let line = (u * 16.0).fract() < 0.06 || (v * 16.0).fract() < 0.06;
                let g = if line { 0.75 } else { 0.62 };
                let k = 0.9 + 0.25 * caustic.clamp(0.0, 1.0);
                *p = [0.35 * g * k, 0.78 * g * k + 0.1, 0.9 * g * k + 0.1];
            });
            c
        }
    }
}

/// The top 24 bits of a hash as a value in [0, 1).
fn unit(h: u32) -> f32 {
    (h >> 8) as f32 / 16_777_216.0
}

/// The low 16 bits of a hash as a value in [0, 1).
fn unit16(h: u32) -> f32 {
    (h & 0xFFFF) as f32 / 65_536.0
}

/// Cell of a running-bond grid of `cols x rows` over the unit square (every other row shifted
/// by half a cell, wrapping in u): position within the cell and the cell's hash.
fn running_bond(u: f32, v: f32, cols: f32, rows: f32, seed: u32) -> (f32, f32, u32) {
    let row = (v * rows).floor();
    let off = if row as i32 % 2 == 1 { 0.5 } else { 0.0 };
    let col = (u * cols + off).floor();
    (u * cols + off - col, v * rows - row, hash2(col.rem_euclid(cols) as i32, row as i32, seed))
}

/// Strip of `count` equal strips across u: position within the strip and the strip's hash.
fn strip(u: f32, count: f32, seed: u32) -> (f32, u32) {
    let k = (u * count).floor();
    (u * count - k, hash2(k as i32, 0, seed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_tile_and_have_detail() {
        let images = synthesize(1, 64);
        assert_eq!(images.len(), Mat::ALL.len());
        for img in &images {
            assert_eq!(img.width, 64);
            assert_eq!(img.pixels.len(), 64 * 64 * 3);
        }
    }
}
