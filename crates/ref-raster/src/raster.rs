//! Rasterisation of one screen tile into a visibility buffer: coverage from the fixed-point
//! edge functions and the depth test, per sample, recording which triangle is visible.
//! Shading happens afterwards, once per visible triangle and pixel (see `resolve`), so the
//! cost of shading does not grow with overdraw.
//!
//! A tile is processed by one thread, triangle by triangle in submission order, so the
//! result does not depend on how tiles are scheduled. The depth buffer holds `1 / W` per
//! sample (larger is nearer, 0 is "nothing yet"); a sample is replaced only by a strictly
//! nearer one, so of two coplanar triangles the first drawn wins. Alpha-tested (MASK)
//! triangles evaluate their alpha here, at the point and with the derivatives that shading
//! would use, and drop the pixels (or, supersampling, the samples) that fail.

use crate::config::AntiAliasing;
use crate::frame::FrameStats;
use crate::light::ViewLight;
use crate::scene::RasterScene;
use crate::setup::{SUBPIXEL, Tri};
use crate::shade::TriShader;
use crate::texture::SampleParams;

/// No triangle (sky).
pub(crate) const NO_TRI: u32 = u32::MAX;

/// Per-sample buffers of one tile. Rows and columns are padded to even counts so that 2x2
/// quads never leave the buffer; sample `s` of tile pixel `(x, y)` is at index
/// `(y * stride + x) * samples + s`.
#[derive(Debug)]
pub(crate) struct TileBuffers {
    pub x0: i32,
    pub y0: i32,
    pub width: i32,
    pub height: i32,
    /// Padded width in pixels.
    pub stride: usize,
    pub samples: usize,
    pub inv_depth: Vec<f32>,
    /// Index of the visible triangle, [`NO_TRI`] for sky.
    pub tri: Vec<u32>,
}

impl TileBuffers {
    pub fn new(x0: i32, y0: i32, width: i32, height: i32, samples: usize) -> TileBuffers {
        let mut b = TileBuffers {
            x0: 0,
            y0: 0,
            width: 0,
            height: 0,
            stride: 0,
            samples,
            inv_depth: Vec::new(),
            tri: Vec::new(),
        };
        b.reset(x0, y0, width, height, samples);
        b
    }

    /// Clears the buffers for another tile, reusing their allocations.
    pub fn reset(&mut self, x0: i32, y0: i32, width: i32, height: i32, samples: usize) {
        let stride = (width as usize + 1) & !1;
        let rows = (height as usize + 1) & !1;
        let n = stride * rows * samples;
        (self.x0, self.y0, self.width, self.height, self.stride, self.samples) =
            (x0, y0, width, height, stride, samples);
        self.inv_depth.clear();
        self.inv_depth.resize(n, 0.0);
        self.tri.clear();
        self.tri.resize(n, NO_TRI);
    }
}

/// Everything the tile stages read besides the triangles.
#[derive(Debug)]
pub(crate) struct RasterContext<'a> {
    pub scene: &'a RasterScene,
    pub params: SampleParams,
    pub antialiasing: AntiAliasing,
    /// Sample positions in 1/256 pixel from the pixel's top-left corner.
    pub sample_pos: &'a [[i64; 2]],
    /// Sky colour, linear.
    pub sky: [f32; 3],
    /// The sun of a lit render.
    pub light: Option<&'a ViewLight>,
    /// Also resolve linear RGB ([`crate::Frame::linear_rgb`]).
    pub keep_linear: bool,
}

impl RasterContext<'_> {
    /// Sampling parameters for the current anti-aliasing mode: supersampling shades each
    /// sample, whose footprint is 1/samples of the pixel's area.
    pub fn shading_params(&self) -> SampleParams {
        let mut p = self.params;
        if self.antialiasing == AntiAliasing::Ssaa {
            p.lod_bias -= 0.5 * (self.sample_pos.len() as f32).log2();
        }
        p
    }

    /// Sample offsets from the pixel centre, in pixels.
    pub fn sample_offsets(&self) -> [[f32; 2]; 16] {
        let mut off = [[0f32; 2]; 16];
        let half = SUBPIXEL / 2;
        for (s, p) in self.sample_pos.iter().enumerate() {
            off[s] = [(p[0] - half) as f32 / SUBPIXEL as f32, (p[1] - half) as f32 / SUBPIXEL as f32];
        }
        off
    }
}

/// Largest bounding-box side, in pixels, of a triangle rasterised with 32-bit edge values.
const SMALL_PX: i32 = 64;

/// Per-triangle constants of the coverage and depth loops. A 2x2 quad has `L = 4 * NS`
/// lanes, lane `q * NS + s` being sample `s` of quad pixel `q` (0 top-left, 1 top-right,
/// 2 bottom-left, 3 bottom-right); the loops over lanes have constant trip counts, so the
/// compiler unrolls and vectorises them.
struct TriRaster<const L: usize> {
    /// Pixel range (x0, y0 even) clipped to the tile.
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
    /// Edge function offset of each lane's sample from the quad's top-left corner.
    lane_edge: [[i64; L]; 3],
    /// The same in 32 bits, valid when `small`.
    lane_edge32: [[i32; L]; 3],
    /// Every edge spans at most [`SMALL_PX`] along x and y, so every edge value
    /// within a pixel of it fits in 32 bits and coverage runs on twice as many lanes per
    /// vector instruction.
    small: bool,
    /// 1/W offset of each lane's sample from the quad's top-left corner.
    lane_iw: [f32; L],
}

/// Sub-pixel offsets of every lane's sample from the quad's top-left corner.
struct LaneOffsets<const L: usize> {
    x: [i64; L],
    y: [i64; L],
    x_px: [f32; L],
    y_px: [f32; L],
}

impl<const L: usize> LaneOffsets<L> {
    fn new(sample_pos: &[[i64; 2]]) -> LaneOffsets<L> {
        let ns = L / 4;
        let mut o = LaneOffsets { x: [0; L], y: [0; L], x_px: [0.0; L], y_px: [0.0; L] };
        for l in 0..L {
            let (q, s) = (l / ns, l % ns);
            o.x[l] = (q & 1) as i64 * SUBPIXEL + sample_pos[s][0];
            o.y[l] = (q >> 1) as i64 * SUBPIXEL + sample_pos[s][1];
            o.x_px[l] = o.x[l] as f32 / SUBPIXEL as f32;
            o.y_px[l] = o.y[l] as f32 / SUBPIXEL as f32;
        }
        o
    }
}

impl<const L: usize> TriRaster<L> {
    fn empty() -> TriRaster<L> {
        TriRaster {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
            lane_edge: [[0; L]; 3],
            lane_edge32: [[0; L]; 3],
            small: false,
            lane_iw: [0.0; L],
        }
    }

    /// Sets up for triangle `t` in the tile; false when it has no pixel there.
    #[inline]
    fn set(&mut self, t: &Tri, buf: &TileBuffers, lanes: &LaneOffsets<L>) -> bool {
        self.x0 = t.bbox[0].max(buf.x0) & !1;
        self.y0 = t.bbox[1].max(buf.y0) & !1;
        self.x1 = t.bbox[2].min(buf.x0 + buf.width);
        self.y1 = t.bbox[3].min(buf.y0 + buf.height);
        if self.x0 >= self.x1 || self.y0 >= self.y1 {
            return false;
        }
        for e in 0..3 {
            let [a, b, _] = t.edges[e];
            for l in 0..L {
                self.lane_edge[e][l] = a * lanes.x[l] + b * lanes.y[l];
            }
        }
        // Edge deltas |a|, |b| <= SMALL_PX * 256 = 2^14 put all vertices within SMALL_PX of
        // each other, so every position visited (the bounding box, clamped to the image, plus
        // one pixel) is within SMALL_PX + 2 pixels of a vertex: |E| <= 2 * 2^14 * 2^14.1 < 2^30.
        let limit = i64::from(SMALL_PX) * SUBPIXEL;
        self.small = t.edges.iter().all(|&[a, b, _]| a.abs() <= limit && b.abs() <= limit);
        if self.small {
            for e in 0..3 {
                for l in 0..L {
                    self.lane_edge32[e][l] = self.lane_edge[e][l] as i32;
                }
            }
        }
        let [_, iw_dx, iw_dy] = t.planes[0];
        for l in 0..L {
            self.lane_iw[l] = iw_dx * lanes.x_px[l] + iw_dy * lanes.y_px[l];
        }
        true
    }

    /// Lanes of the quad at `(x, y)` inside the pixel range (the quad may stick out of it).
    #[inline]
    fn valid_lanes(&self, x: i32, y: i32) -> u64 {
        let ns = L / 4;
        let pixel = (1u64 << ns) - 1;
        let mut m = pixel;
        if x + 1 < self.x1 {
            m |= pixel << ns;
        }
        if y + 1 < self.y1 {
            m |= (m & ((1 << (2 * ns)) - 1)) << (2 * ns);
        }
        m
    }

    /// Coverage mask of the quad with edge values `base` at its top-left corner.
    #[inline(always)]
    fn coverage(&self, base: [i64; 3]) -> u64 {
        if self.small {
            let b32 = [base[0] as i32, base[1] as i32, base[2] as i32];
            let mut m = 0u64;
            for l in 0..L {
                let v = (b32[0] + self.lane_edge32[0][l])
                    | (b32[1] + self.lane_edge32[1][l])
                    | (b32[2] + self.lane_edge32[2][l]);
                m |= u64::from(v >= 0) << l;
            }
            return m;
        }
        let mut m = 0u64;
        for l in 0..L {
            let v =
                (base[0] + self.lane_edge[0][l]) | (base[1] + self.lane_edge[1][l]) | (base[2] + self.lane_edge[2][l]);
            m |= u64::from(v >= 0) << l;
        }
        m
    }

    /// 1/W of every lane, given 1/W at the quad's top-left corner.
    #[inline(always)]
    fn lane_depths(&self, iw_corner: f32) -> [f32; L] {
        let mut d = [0f32; L];
        for l in 0..L {
            d[l] = iw_corner + self.lane_iw[l];
        }
        d
    }
}

/// Draws the listed triangles into the tile's visibility buffer.
pub(crate) fn raster_tile(ctx: &RasterContext<'_>, tris: &[Tri], list: &[u32], buf: &mut TileBuffers) -> FrameStats {
    match ctx.sample_pos.len() {
        1 => raster_tile_n::<1, 4>(ctx, tris, list, buf),
        2 => raster_tile_n::<2, 8>(ctx, tris, list, buf),
        8 => raster_tile_n::<8, 32>(ctx, tris, list, buf),
        16 => raster_tile_n::<16, 64>(ctx, tris, list, buf),
        _ => raster_tile_n::<4, 16>(ctx, tris, list, buf),
    }
}

fn raster_tile_n<const NS: usize, const L: usize>(
    ctx: &RasterContext<'_>,
    tris: &[Tri],
    list: &[u32],
    buf: &mut TileBuffers,
) -> FrameStats {
    debug_assert_eq!(L, 4 * NS);
    debug_assert_eq!(ctx.sample_pos.len(), NS);
    let mut stats = FrameStats::default();
    let sub = SUBPIXEL;
    let off_px = ctx.sample_offsets();
    let ssaa = ctx.antialiasing == AntiAliasing::Ssaa;
    let params = ctx.shading_params();
    let row = buf.stride * NS;
    let lanes = LaneOffsets::<L>::new(ctx.sample_pos);
    let mut r = TriRaster::<L>::empty();

    for &ti in list {
        let t = &tris[ti as usize];
        if !r.set(t, buf, &lanes) {
            continue;
        }
        let alpha = ctx.scene.alpha_tested(t.mesh).then(|| TriShader::new(ctx.scene, t, &params, None));
        let [e0, e1, e2] = t.edges;
        let step = [e0[0] * 2 * sub, e1[0] * 2 * sub, e2[0] * 2 * sub];
        let mut y = r.y0;
        while y < r.y1 {
            let fy = i64::from(y) * sub;
            let fx0 = i64::from(r.x0) * sub;
            let mut base =
                [e0[0] * fx0 + e0[1] * fy + e0[2], e1[0] * fx0 + e1[1] * fy + e1[2], e2[0] * fx0 + e2[1] * fy + e2[2]];
            let mut x = r.x0;
            while x < r.x1 {
                let b = base;
                base = [base[0] + step[0], base[1] + step[1], base[2] + step[2]];
                let mut cov = r.coverage(b) & r.valid_lanes(x, y);
                if cov == 0 {
                    x += 2;
                    continue;
                }
                stats.samples_covered += u64::from(cov.count_ones());
                let depths = r.lane_depths(t.plane(0, x as f32, y as f32));
                let at = ((y - buf.y0) as usize * buf.stride + (x - buf.x0) as usize) * NS;
                if let Some(shader) = &alpha {
                    cov = alpha_test::<NS>(shader, t, cov, x, y, &off_px, ssaa);
                }
                for half in 0..2 {
                    let lanes = (cov >> (half * 2 * NS)) & ((1u64 << (2 * NS)) - 1);
                    if lanes == 0 {
                        continue;
                    }
                    let start = at + half * row;
                    let dst = &mut buf.inv_depth[start..start + 2 * NS];
                    let ids = &mut buf.tri[start..start + 2 * NS];
                    let src = &depths[half * 2 * NS..half * 2 * NS + 2 * NS];
                    for l in 0..2 * NS {
                        let pass = (lanes >> l) & 1 != 0 && src[l] > dst[l];
                        dst[l] = if pass { src[l] } else { dst[l] };
                        ids[l] = if pass { ti } else { ids[l] };
                    }
                }
                x += 2;
            }
            y += 2;
        }
    }
    stats
}

/// Drops the lanes of an alpha-tested triangle whose alpha fails the cutoff: per pixel
/// (multisampling, at the shading point) or per sample (supersampling).
fn alpha_test<const NS: usize>(
    shader: &TriShader<'_>,
    t: &Tri,
    cov: u64,
    x: i32,
    y: i32,
    off_px: &[[f32; 2]; 16],
    ssaa: bool,
) -> u64 {
    let derivs = if shader.textured() { shader.quad_derivatives(t, x, y) } else { None };
    let mut keep = cov;
    for q in 0..4 {
        let pixel_cov = (cov >> (q * NS)) & ((1u64 << NS) - 1);
        if pixel_cov == 0 {
            continue;
        }
        let (px, py) = ((x + (q as i32 & 1)) as f32 + 0.5, (y + (q as i32 >> 1)) as f32 + 0.5);
        if ssaa {
            for s in 0..NS {
                if pixel_cov & (1 << s) != 0 && shader.alpha(t, px + off_px[s][0], py + off_px[s][1], derivs).is_none()
                {
                    keep &= !(1u64 << (q * NS + s));
                }
            }
            continue;
        }
        let (sx, sy) = if t.covers_centre(x + (q as i32 & 1), y + (q as i32 >> 1)) {
            (px, py)
        } else {
            let s = pixel_cov.trailing_zeros() as usize;
            (px + off_px[s][0], py + off_px[s][1])
        };
        if shader.alpha(t, sx, sy, derivs).is_none() {
            keep &= !(((1u64 << NS) - 1) << (q * NS));
        }
    }
    keep
}
