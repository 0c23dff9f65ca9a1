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

pub(crate) fn shade_and_resolve(ctx: &RasterContext<'_>, tris: &[Tri], buf: &TileBuffers) -> TilePixels {
    let n = buf.width as usize * buf.height as usize;
    let ns = buf.samples;
    let enc = Encoder::default();
    let inv = 1.0 / ns as f32;
    let off = ctx.sample_offsets();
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
    // The quad derivatives of the last (triangle, quad) pair: the pixels of a quad are
    // visited one after the other and usually show the same triangle.
    let mut cached: Option<(u32, (i32, i32), Option<Derivatives>)> = None;
    // Shading state by mesh: consecutive pixels mostly show the same mesh.
    let mut last_shader: Option<TriShader<'_>> = None;
    let mut shader_for = |t: &Tri| -> TriShader<'_> {
        match last_shader {
            Some(s) if s.mesh == t.mesh => s,
            _ => {
                let s = TriShader::new(ctx.scene, t, &params, ctx.light);
                last_shader = Some(s);
                s
            }
        }
    };
    let mut derivatives = |shader: &TriShader<'_>, ti: u32, quad: (i32, i32)| {
        if !shader.textured() {
            return None;
        }
        match cached {
            Some((t, q, d)) if t == ti && q == quad => d,
            _ => {
                let d = shader.quad_derivatives(&tris[ti as usize], quad.0, quad.1);
                cached = Some((ti, quad, d));
                d
            }
        }
    };
    let sky_rgb = ctx.sky.map(|c| enc.encode(c));
    // Colours of a quad whose 4 x samples all show one textured triangle, shaded together.
    let mut quad_rgb: Option<[[f32; 3]; 4]> = None;
    for i in 0..buf.stride * ((buf.height as usize + 1) & !1) {
        // Quad order: pixels of one 2x2 quad one after the other.
        let (quad, q) = (i / 4, i % 4);
        let quads_x = buf.stride / 2;
        let x = ((quad % quads_x) * 2 + (q & 1)) as i32;
        let y = ((quad / quads_x) * 2 + (q >> 1)) as i32;
        if q == 0 {
            quad_rgb = None;
            let at0 = (y as usize * buf.stride + x as usize) * ns;
            let ti = buf.tri[at0];
            if !ssaa && ti != NO_TRI && x + 1 < buf.width && y + 1 < buf.height {
                let row = buf.stride * ns;
                let same = |at: usize| buf.tri[at..at + 2 * ns].iter().all(|&t| t == ti);
                if same(at0) && same(at0 + row) {
                    let t = &tris[ti as usize];
                    let shader = shader_for(t);
                    let (px, py) = (buf.x0 + x, buf.y0 + y);
                    if let Some(d) = derivatives(&shader, ti, (px, py)) {
                        let point = |k: i32| msaa_point(t, px + (k & 1), py + (k >> 1), off[0]);
                        quad_rgb = Some(shader.shade_quad(t, [point(0), point(1), point(2), point(3)], d));
                    }
                }
            }
        }
        if x >= buf.width || y >= buf.height {
            continue;
        }
        let pixel = y as usize * buf.width as usize + x as usize;
        let at = (y as usize * buf.stride + x as usize) * ns;
        let ids = &buf.tri[at..at + ns];
        if ids[0] == NO_TRI && ids.iter().all(|&i| i == NO_TRI) {
            out.rgb[pixel * 3..pixel * 3 + 3].copy_from_slice(&sky_rgb);
            if ctx.keep_linear {
                out.linear[pixel * 3..pixel * 3 + 3].copy_from_slice(&ctx.sky);
            }
            continue;
        }
        let depth = &buf.inv_depth[at..at + ns];
        let (px, py) = (buf.x0 + x, buf.y0 + y);
        let (cx, cy) = (px as f32 + 0.5, py as f32 + 0.5);
        let quad = (px & !1, py & !1);
        let uniform = ids.iter().all(|&i| i == ids[0]);

        // Colour.
        let rgb = if uniform && ids[0] == NO_TRI {
            ctx.sky
        } else if let Some(colours) = quad_rgb {
            out.shader_invocations += 1;
            colours[q]
        } else if uniform && !ssaa {
            let t = &tris[ids[0] as usize];
            let shader = shader_for(t);
            let derivs = derivatives(&shader, ids[0], quad);
            let (sx, sy) = msaa_point(t, px, py, off[0]);
            out.shader_invocations += 1;
            shader.shade(t, sx, sy, derivs)
        } else {
            let mut sum = [0f32; 3];
            let mut done = 0u32;
            for s in 0..ns {
                if done & (1 << s) != 0 {
                    continue;
                }
                let ti = ids[s];
                let (c, weight) = if ssaa && ti != NO_TRI {
                    let t = &tris[ti as usize];
                    let shader = shader_for(t);
                    let derivs = derivatives(&shader, ti, quad);
                    out.shader_invocations += 1;
                    done |= 1 << s;
                    (shader.shade(t, cx + off[s][0], cy + off[s][1], derivs), 1.0)
                } else {
                    // All samples showing the same triangle (or sky) take one colour.
                    let mut count = 0;
                    for k in s..ns {
                        if ids[k] == ti {
                            done |= 1 << k;
                            count += 1;
                        }
                    }
                    let c = if ti == NO_TRI {
                        ctx.sky
                    } else {
                        let t = &tris[ti as usize];
                        let shader = shader_for(t);
                        let derivs = derivatives(&shader, ti, quad);
                        out.shader_invocations += 1;
                        let (sx, sy) = msaa_point(t, px, py, off[s]);
                        shader.shade(t, sx, sy, derivs)
                    };
                    (c, count as f32)
                };
                sum[0] += c[0] * weight;
                sum[1] += c[1] * weight;
                sum[2] += c[2] * weight;
            }
            [sum[0] * inv, sum[1] * inv, sum[2] * inv]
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
        let mut best = 0usize;
        if uniform {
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
            out.material_id[pixel] = ctx.scene.mesh_material(mesh - 1).map_or(0, |m| m + 1);
        }
    }
    out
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
