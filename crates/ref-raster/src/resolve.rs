//! Shading and resolve of one tile: each pixel's visible triangles are shaded (once per
//! triangle with multisampling, at the pixel centre when the triangle covers it, else at its
//! first visible sample; once per sample with supersampling), the sample colours averaged in
//! linear light and encoded to 8-bit sRGB. Depth and ids come from one representative sample
//! (never averaged, so silhouettes do not produce depths of surfaces that do not exist).

use crate::color::Encoder;
use crate::config::AntiAliasing;
use crate::raster::{NO_TRI, RasterContext, TileBuffers};
use crate::setup::Tri;
use crate::shade::TriShader;

/// UV derivatives along screen x and y.
type Derivatives = (glam::Vec2, glam::Vec2);

/// Pixels of one tile.
#[derive(Debug)]
pub(crate) struct TilePixels {
    pub rgb: Vec<u8>,
    pub depth_m: Vec<f32>,
    pub mesh_id: Vec<u32>,
    pub material_id: Vec<u32>,
    /// Linear RGB, 3 floats per pixel, when the context keeps it (else empty).
    pub linear: Vec<f32>,
    pub shader_invocations: u64,
}

/// Where multisampling shades triangle `t` in pixel `(px, py)`: the pixel centre when `t`
/// covers it, else the triangle's first visible sample (at `offset` from the centre).
#[inline]
fn msaa_point(t: &Tri, px: i32, py: i32, offset: [f32; 2]) -> (f32, f32) {
    let (cx, cy) = (px as f32 + 0.5, py as f32 + 0.5);
    if t.covers_centre(px, py) { (cx, cy) } else { (cx + offset[0], cy + offset[1]) }
}

/// One shading of a quad: triangle `ti` at `point`.
#[derive(Clone, Copy, Debug)]
struct Request {
    ti: u32,
    point: (f32, f32),
}

/// What a pixel's colour is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Plan {
    /// Not planned: only the value the plan buffer is grown with (every pixel of the tile is
    /// planned before it is read).
    Unplanned,
    /// Sky in every sample.
    Sky,
    /// One triangle in every sample (multisampling): its one shading, as is.
    Direct,
    /// The weighted mean of `parts` (shadings or sky, each with its sample count).
    Mean,
}

/// A part of a [`Plan::Mean`] pixel: request `req` (or the sky when `None`) times `weight`.
#[derive(Clone, Copy, Debug)]
struct Part {
    req: Option<u32>,
    weight: f32,
}

/// Up to four requests of one triangle in one quad, shaded together.
#[derive(Clone, Copy, Debug)]
struct Batch {
    ti: u32,
    /// The quad's top-left pixel.
    quad: (i32, i32),
    requests: [u32; 4],
    len: u8,
}

/// A tile's plan, kept by each worker thread between tiles (only its allocations are reused).
#[derive(Debug, Default)]
struct Scratch {
    requests: Vec<Request>,
    parts: Vec<Part>,
    plans: Vec<(Plan, u32, u32)>,
    batches: Vec<Batch>,
    colours: Vec<[f32; 3]>,
}

pub(crate) fn shade_and_resolve(ctx: &RasterContext<'_>, tris: &[Tri], buf: &TileBuffers) -> TilePixels {
    thread_local! {
        static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
    }
    SCRATCH.with_borrow_mut(|scratch| shade_and_resolve_with(ctx, tris, buf, scratch))
}

fn shade_and_resolve_with(
    ctx: &RasterContext<'_>,
    tris: &[Tri],
    buf: &TileBuffers,
    scratch: &mut Scratch,
) -> TilePixels {
    let n = buf.width as usize * buf.height as usize;
    let ns = buf.samples;
    let enc = Encoder::default();
    let inv = 1.0 / ns as f32;
    let off = ctx.sample_offsets();
    let centre_in_hull = centre_in_hull(ctx.sample_pos);
    let params = ctx.shading_params();
    let ssaa = ctx.antialiasing == AntiAliasing::Ssaa;
    let mut out = TilePixels {
        rgb: vec![0; n * 3],
        depth_m: vec![0.0; n],
        mesh_id: vec![0; n],
        material_id: vec![0; n],
        linear: if ctx.keep_linear { vec![0.0; n * 3] } else { Vec::new() },
        shader_invocations: 0,
    };
    let mesh_of = |ti: u32| if ti == NO_TRI { 0 } else { tris[ti as usize].mesh + 1 };

    // 1. Plan: each pixel's shadings (requests) and how they combine; each quad's requests
    //    grouped by triangle into batches of up to four.
    let Scratch { requests, parts, plans, batches, colours } = scratch;
    requests.clear();
    parts.clear();
    batches.clear();
    // Every pixel inside the tile is planned below before it is read.
    plans.resize(n, (Plan::Unplanned, 0, 0));
    let quads_x = buf.stride / 2;
    let quads_y = (buf.height as usize).div_ceil(2);
    for quad in 0..quads_x * quads_y {
        let qx = ((quad % quads_x) * 2) as i32;
        let qy = ((quad / quads_x) * 2) as i32;
        let first_request = requests.len();
        // The common case first: one triangle in all the quad's samples (multisampling, the
        // centre covered): four direct shadings in one batch, the plan the per-pixel loop and
        // the grouping below would make, without them (measured: 2.5 % of a close-up frame).
        if !ssaa && centre_in_hull && qx + 1 < buf.width && qy + 1 < buf.height {
            let at0 = (qy as usize * buf.stride + qx as usize) * ns;
            let ti = buf.tri[at0];
            let row = buf.stride * ns;
            let same = |at: usize| buf.tri[at..at + 2 * ns].iter().all(|&t| t == ti);
            if ti != NO_TRI && same(at0) && same(at0 + row) {
                let mut batch = Batch { ti, quad: (buf.x0 + qx, buf.y0 + qy), requests: [0; 4], len: 4 };
                for k in 0..4 {
                    let (x, y) = (qx + (k & 1), qy + (k >> 1));
                    let pixel = y as usize * buf.width as usize + x as usize;
                    let (px, py) = (buf.x0 + x, buf.y0 + y);
                    debug_assert!(tris[ti as usize].covers_centre(px, py));
                    batch.requests[k as usize] = requests.len() as u32;
                    plans[pixel] = (Plan::Direct, requests.len() as u32, 0);
                    requests.push(Request { ti, point: (px as f32 + 0.5, py as f32 + 0.5) });
                }
                batches.push(batch);
                continue;
            }
        }
        // Plan each pixel (quad order: top-left, top-right, bottom-left, bottom-right).
        for k in 0..4 {
            let (x, y) = (qx + (k & 1), qy + (k >> 1));
            if x >= buf.width || y >= buf.height {
                continue;
            }
            let pixel = y as usize * buf.width as usize + x as usize;
            let at = (y as usize * buf.stride + x as usize) * ns;
            let ids = &buf.tri[at..at + ns];
            let uniform = ids.iter().all(|&i| i == ids[0]);
            if uniform && ids[0] == NO_TRI {
                plans[pixel] = (Plan::Sky, 0, 0);
                continue;
            }
            let (px, py) = (buf.x0 + x, buf.y0 + y);
            if uniform && !ssaa {
                let t = &tris[ids[0] as usize];
                // A triangle covering every sample covers their convex hull (edge functions are
                // affine), so the centre too when the hull holds it.
                let point = if centre_in_hull {
                    debug_assert!(t.covers_centre(px, py));
                    (px as f32 + 0.5, py as f32 + 0.5)
                } else {
                    msaa_point(t, px, py, off[0])
                };
                requests.push(Request { ti: ids[0], point });
                plans[pixel] = (Plan::Direct, (requests.len() - 1) as u32, 0);
                continue;
            }
            let (cx, cy) = (px as f32 + 0.5, py as f32 + 0.5);
            let first = parts.len();
            let mut done = 0u32;
            for s in 0..ns {
                if done & (1 << s) != 0 {
                    continue;
                }
                let ti = ids[s];
                if ssaa && ti != NO_TRI {
                    done |= 1 << s;
                    requests.push(Request { ti, point: (cx + off[s][0], cy + off[s][1]) });
                    parts.push(Part { req: Some((requests.len() - 1) as u32), weight: 1.0 });
                    continue;
                }
                // All samples showing the same triangle (or sky) take one colour.
                let mut count = 0;
                for k in s..ns {
                    if ids[k] == ti {
                        done |= 1 << k;
                        count += 1;
                    }
                }
                let req = (ti != NO_TRI).then(|| {
                    let t = &tris[ti as usize];
                    requests.push(Request { ti, point: msaa_point(t, px, py, off[s]) });
                    (requests.len() - 1) as u32
                });
                parts.push(Part { req, weight: count as f32 });
            }
            plans[pixel] = (Plan::Mean, first as u32, parts.len() as u32);
        }
        // Group the quad's requests by triangle (they share the quad's UV derivatives).
        let quad_requests = requests.len() - first_request;
        debug_assert!(quad_requests <= 64);
        let mut grouped = 0u64;
        for i in 0..quad_requests {
            if grouped & (1 << i) != 0 {
                continue;
            }
            let ti = requests[first_request + i].ti;
            let mut batch = Batch { ti, quad: (buf.x0 + qx, buf.y0 + qy), requests: [0; 4], len: 0 };
            for j in i..quad_requests {
                if grouped & (1 << j) != 0 || requests[first_request + j].ti != ti {
                    continue;
                }
                grouped |= 1 << j;
                batch.requests[batch.len as usize] = (first_request + j) as u32;
                batch.len += 1;
                if batch.len == 4 {
                    batches.push(batch);
                    batch.len = 0;
                }
            }
            if batch.len > 0 {
                batches.push(batch);
            }
        }
    }

    // 2. Shade every batch (independent of each other, so their lookups overlap).
    out.shader_invocations = requests.len() as u64;
    colours.clear();
    colours.resize(requests.len(), [0.0; 3]);
    let mut last_shader: Option<TriShader<'_>> = None;
    for b in batches.iter() {
        let t = &tris[b.ti as usize];
        // Shading state by mesh: consecutive batches mostly show the same mesh.
        let shader = match last_shader {
            Some(s) if s.mesh == t.mesh => s,
            _ => *last_shader.insert(TriShader::new(ctx.scene, t, &params, ctx.light)),
        };
        let derivs = if shader.textured() { shader.quad_derivatives(t, b.quad.0, b.quad.1) } else { None };
        shade_batch(&shader, t, derivs, requests, &b.requests[..b.len as usize], colours);
    }

    // 3. Resolve each pixel: its colour, and depth and ids from a representative sample.
    let sky_rgb = ctx.sky.map(|c| enc.encode(c));
    // The material id of the last mesh seen (neighbouring pixels mostly show one mesh).
    let mut material_of = (0u32, 0u32);
    for y in 0..buf.height as usize {
        for x in 0..buf.width as usize {
            let pixel = y * buf.width as usize + x;
            let (plan, a, b) = plans[pixel];
            let rgb = match plan {
                Plan::Unplanned => continue,
                Plan::Sky => {
                    out.rgb[pixel * 3..pixel * 3 + 3].copy_from_slice(&sky_rgb);
                    if ctx.keep_linear {
                        out.linear[pixel * 3..pixel * 3 + 3].copy_from_slice(&ctx.sky);
                    }
                    continue;
                }
                Plan::Direct => colours[a as usize],
                Plan::Mean => {
                    let mut sum = [0f32; 3];
                    for part in &parts[a as usize..b as usize] {
                        let c = part.req.map_or(ctx.sky, |r| colours[r as usize]);
                        sum[0] += c[0] * part.weight;
                        sum[1] += c[1] * part.weight;
                        sum[2] += c[2] * part.weight;
                    }
                    [sum[0] * inv, sum[1] * inv, sum[2] * inv]
                }
            };
            out.rgb[pixel * 3..pixel * 3 + 3].copy_from_slice(&[
                enc.encode(rgb[0]),
                enc.encode(rgb[1]),
                enc.encode(rgb[2]),
            ]);
            if ctx.keep_linear {
                out.linear[pixel * 3..pixel * 3 + 3].copy_from_slice(&rgb);
            }

            // Representative sample: the mesh covering most samples; ties to the nearer, then
            // the lower sample index.
            let at = (y * buf.stride + x) * ns;
            let ids = &buf.tri[at..at + ns];
            let depth = &buf.inv_depth[at..at + ns];
            let mut best = 0usize;
            if plan == Plan::Direct || ids.iter().all(|&i| i == ids[0]) {
                for s in 1..ns {
                    if depth[s] > depth[best] {
                        best = s;
                    }
                }
            } else {
                let mut best_count = 0usize;
                for s in 0..ns {
                    let m = mesh_of(ids[s]);
                    let count = ids.iter().filter(|&&i| mesh_of(i) == m).count();
                    if count > best_count || (count == best_count && depth[s] > depth[best]) {
                        best = s;
                        best_count = count;
                    }
                }
            }
            let mesh = mesh_of(ids[best]);
            out.mesh_id[pixel] = mesh;
            if mesh != 0 {
                out.depth_m[pixel] = 1.0 / depth[best];
                if mesh != material_of.0 {
                    material_of = (mesh, ctx.scene.mesh_material(mesh - 1).map_or(0, |m| m + 1));
                }
                out.material_id[pixel] = material_of.1;
            }
        }
    }
    out
}

/// Whether the pixel centre lies in the convex hull of the sample positions (fixed point, the
/// centre at `SUBPIXEL / 2`): in some triangle of three samples, or on a segment of two, or at
/// the one sample (Caratheodory). True for every pattern of [`crate::config`] (checked in the
/// tests); exact integer arithmetic.
fn centre_in_hull(samples: &[[i64; 2]]) -> bool {
    let c = crate::setup::SUBPIXEL / 2;
    let p: Vec<[i64; 2]> = samples.iter().map(|s| [s[0] - c, s[1] - c]).collect();
    let cross = |a: [i64; 2], b: [i64; 2]| a[0] * b[1] - a[1] * b[0];
    let on_segment = |a: [i64; 2], b: [i64; 2]| cross(a, b) == 0 && a[0] * b[0] + a[1] * b[1] <= 0;
    let n = p.len();
    if p.contains(&[0, 0]) {
        return true;
    }
    for i in 0..n {
        for j in i + 1..n {
            if on_segment(p[i], p[j]) {
                return true;
            }
            for k in j + 1..n {
                // The origin is in triangle (a, b, c) when the three cross products agree in sign.
                let area = cross([p[j][0] - p[i][0], p[j][1] - p[i][1]], [p[k][0] - p[i][0], p[k][1] - p[i][1]]);
                if area == 0 {
                    continue;
                }
                let (d1, d2, d3) = (cross(p[i], p[j]), cross(p[j], p[k]), cross(p[k], p[i]));
                let negative = d1 < 0 || d2 < 0 || d3 < 0;
                let positive = d1 > 0 || d2 > 0 || d3 > 0;
                if !(negative && positive) {
                    return true;
                }
            }
        }
    }
    false
}

/// Shades up to four requests of triangle `t`: together when the quad's UV derivatives exist
/// ([`TriShader::shade_quad`], padded with the last point), else one by one with the
/// derivatives at each point. Both give what [`TriShader::shade`] gives for each.
#[inline]
fn shade_batch(
    shader: &TriShader<'_>,
    t: &Tri,
    derivs: Option<Derivatives>,
    requests: &[Request],
    batch: &[u32],
    colours: &mut [[f32; 3]],
) {
    match derivs {
        Some(d) => {
            let p = |k: usize| requests[batch[k.min(batch.len() - 1)] as usize].point;
            let c = shader.shade_quad(t, [p(0), p(1), p(2), p(3)], d);
            for (k, &r) in batch.iter().enumerate() {
                colours[r as usize] = c[k];
            }
        }
        _ => {
            for &r in batch {
                let (x, y) = requests[r as usize].point;
                colours[r as usize] = shader.shade(t, x, y, derivs);
            }
        }
    }
}

/// Depth-only resolve of a one-sample tile (a shadow map): `1 / W` per pixel, row-major, 0
/// where nothing was drawn. No colour is shaded (alpha-tested coverage was already decided
/// in `raster`).
pub(crate) fn resolve_depth(buf: &TileBuffers) -> Vec<f32> {
    debug_assert_eq!(buf.samples, 1);
    let (w, h) = (buf.width as usize, buf.height as usize);
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        out.extend_from_slice(&buf.inv_depth[y * buf.stride..y * buf.stride + w]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::sample_positions;

    #[test]
    fn every_sample_pattern_holds_the_pixel_centre() {
        for n in [1, 2, 4, 8, 16] {
            assert!(centre_in_hull(sample_positions(n)), "{n} samples");
        }
        // Negative controls: all samples on one side of the centre; on a line through the centre
        // but not around it; one sample off the centre.
        let c = crate::setup::SUBPIXEL / 2;
        assert!(!centre_in_hull(&[[c + 10, c - 50], [c + 40, c + 60], [c + 90, c]]));
        assert!(!centre_in_hull(&[[c + 10, c + 10], [c + 30, c + 30], [c + 60, c + 60]]));
        assert!(!centre_in_hull(&[[c + 1, c]]));
        assert!(centre_in_hull(&[[c - 10, c - 10], [c + 30, c + 30]]));
    }
}
