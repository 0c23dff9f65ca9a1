//! Textures as the sampler sees them: sRGB8 mip chains built in linear space, and filtered
//! lookups (nearest, bilinear, trilinear, anisotropic) with the glTF wrap modes.
//!
//! Texels stay 8-bit sRGB in memory (4 bytes each, like an `SRGB8_ALPHA8` texture on a GPU) and
//! are decoded to linear before filtering, so filtering happens in linear light. Each mip level
//! is a box filter of the one above it, computed in linear light and rounded back to sRGB,
//! which is what `glGenerateMipmap` does for sRGB textures. Non-power-of-two sizes use a box
//! with fractional weights, so every source texel contributes exactly its area.

use glam::Vec2;
use rayon::prelude::*;
use ref_scene::{Filter, Image, MinFilter, PixelFormat, Sampler, Wrap};

use crate::color::{Encoder, decode_table};
use crate::config::FilterPolicy;

mod quad;
use quad::AxisWrap;

/// How mip levels are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum MipMode {
    /// Level 0 only.
    None,
    /// The nearest level.
    Nearest,
    /// Blend of the two nearest levels (trilinear with linear texel filtering).
    Linear,
}

/// One level of a mip chain while the chain is built: `width * height` RGBA texels, row-major,
/// sRGB colour and linear alpha.
#[derive(Clone, Debug)]
struct Plain {
    width: u32,
    height: u32,
    texels: Vec<[u8; 4]>,
}

/// One level of a built mip chain. Its texels lie in the texture's one texel buffer from
/// `offset` on, in 4x4 texel blocks (64 bytes, one cache line each, blocks row-major), so that
/// a bilinear footprint usually touches one cache line instead of two rows far apart.
#[derive(Clone, Copy, Debug)]
struct Level {
    width: u32,
    height: u32,
    /// Index of the level's first texel in [`MipTexture::texels`].
    offset: usize,
    /// Blocks per row of the blocked layout.
    blocks_x: usize,
}

impl Level {
    /// Texels the level takes in the blocked layout (padded to whole blocks).
    fn len(width: u32, height: u32) -> usize {
        (width as usize).div_ceil(4) * (height as usize).div_ceil(4) * 16
    }

    /// Index in the texture's texel buffer of texel `(x, y)`.
    #[inline]
    fn at(&self, x: usize, y: usize) -> usize {
        self.offset + ((((y >> 2) * self.blocks_x + (x >> 2)) << 4) | ((y & 3) << 2) | (x & 3))
    }
}

/// Writes `plain` into `out` (its level's part of the texel buffer) in the blocked layout.
fn write_blocked(plain: &Plain, out: &mut [[u8; 4]]) {
    let level =
        Level { width: plain.width, height: plain.height, offset: 0, blocks_x: (plain.width as usize).div_ceil(4) };
    let w = plain.width as usize;
    for (y, row) in plain.texels.chunks_exact(w).enumerate() {
        for (x, t) in row.iter().enumerate() {
            out[level.at(x, y)] = *t;
        }
    }
}

/// A texture ready for sampling.
#[derive(Clone, Debug)]
pub struct MipTexture {
    /// Every level's texels, level 0 first (see [`Level`]).
    texels: Vec<[u8; 4]>,
    levels: Vec<Level>,
    wrap_s: Wrap,
    wrap_t: Wrap,
    /// The asset sampler's filters: magnification linear, minification linear, mip mode.
    asset_filters: (bool, bool, MipMode),
    /// Whether any texel has alpha below 255.
    pub has_alpha: bool,
    /// sRGB byte to linear.
    decode: &'static [f32; 256],
    /// How the quad lookups of [`quad`] wrap s and t; `None` when they cannot index the
    /// texels (2^31 or more).
    quad_wrap: Option<[AxisWrap; 2]>,
}

/// Per-draw sampling parameters.
#[derive(Clone, Copy, Debug)]
pub struct SampleParams {
    /// Maximum anisotropy ratio (1 = isotropic trilinear).
    pub max_anisotropy: u32,
    /// Added to the level of detail (negative is sharper).
    pub lod_bias: f32,
    /// Use the mip chain (off: level 0 only, which aliases under minification).
    pub mipmaps: bool,
    /// Whose filters apply.
    pub policy: FilterPolicy,
}

/// Level of detail, anisotropic probes and filters of one pixel footprint.
#[derive(Clone, Copy, Debug)]
struct Footprint {
    f: Filters,
    /// NaN when the derivatives are not finite (then level 0 is sampled).
    lod: f32,
    probes: u32,
    /// Major axis of the footprint in UV units.
    axis: Vec2,
}

/// Filters resolved for one lookup.
#[derive(Clone, Copy, Debug)]
struct Filters {
    mag_linear: bool,
    min_linear: bool,
    mip: MipMode,
}

impl MipTexture {
    /// Builds the texture and its full mip chain from a decoded image.
    pub fn new(image: &Image, sampler: &Sampler) -> MipTexture {
        let texels: Vec<[u8; 4]> = match image.format {
            PixelFormat::Rgb8 => image.pixels.chunks_exact(3).map(|p| [p[0], p[1], p[2], 255]).collect(),
            PixelFormat::Rgba8 => image.pixels.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect(),
        };
        let has_alpha = texels.iter().any(|t| t[3] != 255);
        let (min_linear, mip) = match sampler.min_filter {
            MinFilter::Nearest => (false, MipMode::None),
            MinFilter::Linear => (true, MipMode::None),
            MinFilter::NearestMipmapNearest => (false, MipMode::Nearest),
            MinFilter::LinearMipmapNearest => (true, MipMode::Nearest),
            MinFilter::NearestMipmapLinear => (false, MipMode::Linear),
            MinFilter::LinearMipmapLinear => (true, MipMode::Linear),
        };
        let asset_filters = (sampler.mag_filter == Filter::Linear, min_linear, mip);
        let mut plain = vec![Plain { width: image.width.max(1), height: image.height.max(1), texels }];
        while let Some(last) = plain.last() {
            if last.width == 1 && last.height == 1 {
                break;
            }
            let next = downsample(last);
            plain.push(next);
        }
        let mut levels = Vec::with_capacity(plain.len());
        let mut offset = 0;
        for p in &plain {
            levels.push(Level { width: p.width, height: p.height, offset, blocks_x: (p.width as usize).div_ceil(4) });
            offset += Level::len(p.width, p.height);
        }
        let mut all = vec![[0u8; 4]; offset];
        let mut parts = Vec::with_capacity(plain.len());
        let mut rest = all.as_mut_slice();
        for p in &plain {
            let (part, tail) = rest.split_at_mut(Level::len(p.width, p.height));
            parts.push(part);
            rest = tail;
        }
        parts.into_par_iter().zip(plain.par_iter()).for_each(|(part, p)| write_blocked(p, part));
        drop(plain);
        let axis = |mode: Wrap, size: u32| match mode {
            Wrap::Repeat if size.is_power_of_two() => AxisWrap::Mask,
            Wrap::ClampToEdge => AxisWrap::Clamp,
            _ => AxisWrap::Inside,
        };
        let (w0, h0) = (levels[0].width, levels[0].height);
        let quad_wrap = (all.len() < i32::MAX as usize).then(|| [axis(sampler.wrap_s, w0), axis(sampler.wrap_t, h0)]);
        MipTexture {
            texels: all,
            levels,
            wrap_s: sampler.wrap_s,
            wrap_t: sampler.wrap_t,
            asset_filters,
            has_alpha,
            decode: decode_table(),
            quad_wrap,
        }
    }

    fn filters(&self, params: &SampleParams) -> Filters {
        let mut f = match params.policy {
            FilterPolicy::Quality => Filters { mag_linear: true, min_linear: true, mip: MipMode::Linear },
            FilterPolicy::Asset => {
                let (mag_linear, min_linear, mip) = self.asset_filters;
                Filters { mag_linear, min_linear, mip }
            }
        };
        if !params.mipmaps {
            f.mip = MipMode::None;
        }
        f
    }

    /// Number of mip levels.
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Size of level 0 in texels.
    pub fn size(&self) -> (u32, u32) {
        (self.levels[0].width, self.levels[0].height)
    }

    /// Texel of `level` at `(x, y)` as stored (sRGB colour, linear alpha); `None` outside.
    pub fn texel(&self, level: usize, x: u32, y: u32) -> Option<[u8; 4]> {
        let l = self.levels.get(level)?;
        if x >= l.width || y >= l.height {
            return None;
        }
        self.texels.get(l.at(x as usize, y as usize)).copied()
    }

    /// Bytes held by all levels (blocked layout, padded to whole 4x4 blocks).
    pub fn memory_bytes(&self) -> usize {
        self.texels.len() * 4
    }

    /// Filtered linear RGBA at `uv` (glTF convention: (0, 0) is the top-left of the image),
    /// given the screen-space derivatives of `uv` along x and y (per pixel).
    pub fn sample(&self, uv: Vec2, ddx: Vec2, ddy: Vec2, params: &SampleParams) -> [f32; 4] {
        let fp = self.footprint(ddx, ddy, params);
        self.sample_footprint(uv, &fp)
    }

    /// [`MipTexture::sample`] for the four pixels of a 2x2 quad, which share their UV
    /// derivatives and so their level of detail: computed once, the same result as four calls.
    pub fn sample_quad(&self, uvs: [Vec2; 4], ddx: Vec2, ddy: Vec2, params: &SampleParams) -> [[f32; 4]; 4] {
        let fp = self.footprint(ddx, ddy, params);
        if let Some(out) = self.quad_lookup(&uvs, &fp) {
            return out;
        }
        uvs.map(|uv| self.sample_footprint(uv, &fp))
    }

    /// [`MipTexture::sample_footprint`] of four points at once with [`quad::trilinear4`], when
    /// the footprint is one probe with linear texel filtering and every point is finite; `None`
    /// for the scalar path. The levels and blend weight are `sample_lod`'s ([`MipTexture::levels_at`]).
    #[inline]
    fn quad_lookup(&self, uvs: &[Vec2; 4], fp: &Footprint) -> Option<[[f32; 4]; 4]> {
        let wrap = self.quad_wrap?;
        if fp.probes != 1 || fp.lod.is_nan() || !uvs.iter().all(|uv| uv.is_finite()) {
            return None;
        }
        let (l0, l1, t, linear) = self.levels_at(fp.lod, fp.f);
        if !linear {
            return None;
        }
        let u = uvs.map(|uv| uv.x);
        let v = uvs.map(|uv| uv.y);
        quad::trilinear4(&self.texels, self.decode, [&self.levels[l0], &self.levels[l1]], wrap, t, u, v)
    }

    /// Level of detail and probes of a pixel footprint.
    fn footprint(&self, ddx: Vec2, ddy: Vec2, params: &SampleParams) -> Footprint {
        let f = self.filters(params);
        let base = &self.levels[0];
        let size = Vec2::new(base.width as f32, base.height as f32);
        let (dx, dy) = (ddx * size, ddy * size);
        let (lx2, ly2) = (dx.length_squared(), dy.length_squared());
        let (major2, minor2, axis) = if lx2 >= ly2 { (lx2, ly2, ddx) } else { (ly2, lx2, ddy) };
        if !major2.is_finite() {
            return Footprint { f, lod: f32::NAN, probes: 1, axis };
        }
        let mut probes = 1u32;
        let mut lod = if major2 > 0.0 { 0.5 * fast_log2(major2) } else { f32::NEG_INFINITY };
        if params.max_anisotropy > 1 && f.mip != MipMode::None && major2 > 0.0 {
            // Probes: the anisotropy ratio rounded to nearest, so that nearly isotropic
            // footprints take one probe; the level of detail is that of one probe's share.
            let ratio = if minor2 > 0.0 { (major2 / minor2).sqrt() } else { f32::INFINITY };
            probes = ((ratio.min(params.max_anisotropy as f32) + 0.5) as u32).clamp(1, params.max_anisotropy);
            lod -= fast_log2(probes as f32);
        }
        lod += params.lod_bias;
        Footprint { f, lod, probes, axis }
    }

    #[inline]
    fn sample_footprint(&self, uv: Vec2, fp: &Footprint) -> [f32; 4] {
        if fp.lod.is_nan() || !uv.is_finite() {
            return self.sample_level(0, uv, fp.f.mag_linear);
        }
        if fp.probes == 1 {
            return self.sample_lod(uv, fp.lod, fp.f);
        }
        let mut acc = [0.0f32; 4];
        for i in 0..fp.probes {
            let t = (i as f32 + 0.5) / fp.probes as f32 - 0.5;
            let s = self.sample_lod(uv + fp.axis * t, fp.lod, fp.f);
            for c in 0..4 {
                acc[c] += s[c];
            }
        }
        let inv = 1.0 / fp.probes as f32;
        acc.map(|v| v * inv)
    }

    fn sample_lod(&self, uv: Vec2, lod: f32, f: Filters) -> [f32; 4] {
        let (l0, l1, t, linear) = self.levels_at(lod, f);
        let a = self.sample_level(l0, uv, linear);
        if t == 0.0 {
            return a;
        }
        let b = self.sample_level(l1, uv, linear);
        [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t, a[3] + (b[3] - a[3]) * t]
    }

    /// The levels a lookup at level of detail `lod` (not NaN) reads, and how:
    /// `(first, second, t, linear)`. The result is `a + (b - a) * t` of the two levels' lookups,
    /// or the first alone when `t` is 0 (then `second == first`); `linear` says whether texels
    /// are filtered bilinearly. Levels are within the chain.
    fn levels_at(&self, lod: f32, f: Filters) -> (usize, usize, f32, bool) {
        if lod <= 0.0 || f.mip == MipMode::None {
            let linear = if lod <= 0.0 { f.mag_linear } else { f.min_linear };
            return (0, 0, 0.0, linear);
        }
        let last = self.levels.len() - 1;
        let lod = lod.min(last as f32);
        if f.mip == MipMode::Nearest {
            let l = ((lod + 0.5).floor() as usize).min(last);
            return (l, l, 0.0, f.min_linear);
        }
        let l0 = lod.floor();
        let t = lod - l0;
        let l0 = (l0 as usize).min(last);
        (l0, if t == 0.0 { l0 } else { (l0 + 1).min(last) }, t, f.min_linear)
    }

    fn sample_level(&self, level: usize, uv: Vec2, linear: bool) -> [f32; 4] {
        let l = &self.levels[level.min(self.levels.len() - 1)];
        let lut = self.decode;
        let decode = |t: [u8; 4]| -> [f32; 4] {
            [lut[t[0] as usize], lut[t[1] as usize], lut[t[2] as usize], f32::from(t[3]) * (1.0 / 255.0)]
        };
        let x = uv.x * l.width as f32;
        let y = uv.y * l.height as f32;
        if !linear {
            let xi = wrap(floor_i64(x), l.width, self.wrap_s);
            let yi = wrap(floor_i64(y), l.height, self.wrap_t);
            return decode(self.texels[l.at(xi, yi)]);
        }
        let (x, y) = (x - 0.5, y - 0.5);
        let (xf, yf) = (floor_i64(x), floor_i64(y));
        let (fx, fy) = (x - xf as f32, y - yf as f32);
        let (xa, xb) = wrap_pair(xf, l.width, self.wrap_s);
        let (ya, yb) = wrap_pair(yf, l.height, self.wrap_t);
        let a = decode(self.texels[l.at(xa, ya)]);
        let b = decode(self.texels[l.at(xb, ya)]);
        let c = decode(self.texels[l.at(xa, yb)]);
        let d = decode(self.texels[l.at(xb, yb)]);
        let mut out = [0.0f32; 4];
        for k in 0..4 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            out[k] = top + (bottom - top) * fy;
        }
        out
    }
}

/// log2 of a positive finite value to about 3e-5 (exponent plus a quintic in the mantissa,
/// exact at powers of two),
/// for levels of detail: much cheaper than `f32::log2` and just as deterministic.
#[inline]
fn fast_log2(v: f32) -> f32 {
    let bits = v.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let t = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000) - 1.0;
    let p = t * (1.441_825_8 + t * (-0.708_682_1 + t * (0.415_421_95 + t * (-0.194_422_67 + t * 0.045_885_527))));
    exponent as f32 + p
}

/// `floor` as an integer, saturating for huge or NaN values (which then wrap or clamp).
#[inline]
fn floor_i64(v: f32) -> i64 {
    let i = v as i64;
    if (i as f32) > v { i - 1 } else { i }
}

/// Wrapped indices of texel `i` and its right (or lower) neighbour.
#[inline]
fn wrap_pair(i: i64, n: u32, mode: Wrap) -> (usize, usize) {
    let n64 = i64::from(n);
    if i >= 0 && i + 1 < n64 {
        return (i as usize, i as usize + 1);
    }
    match mode {
        Wrap::Repeat => {
            let a = if n.is_power_of_two() { i & (n64 - 1) } else { i.rem_euclid(n64) };
            let b = if a + 1 == n64 { 0 } else { a + 1 };
            (a as usize, b as usize)
        }
        _ => (wrap(i, n, mode), wrap(i + 1, n, mode)),
    }
}

/// Maps a texel coordinate into `0..n` by a glTF wrap mode.
#[inline]
fn wrap(i: i64, n: u32, mode: Wrap) -> usize {
    let n = i64::from(n);
    let v = match mode {
        Wrap::Repeat if n & (n - 1) == 0 => i & (n - 1),
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let m = i.rem_euclid(2 * n);
            if m >= n { 2 * n - 1 - m } else { m }
        }
    };
    v as usize
}

/// Source texels and weights of each destination texel of a box filter from `src` to `dst`
/// texels (`dst <= src`): destination texel `i` covers `[i * src / dst, (i + 1) * src / dst)`.
fn box_weights(src: u32, dst: u32) -> Vec<Vec<(usize, f32)>> {
    let ratio = f64::from(src) / f64::from(dst);
    (0..dst)
        .map(|i| {
            let lo = f64::from(i) * ratio;
            let hi = f64::from(i + 1) * ratio;
            let mut taps = Vec::new();
            let mut j = lo.floor() as u32;
            while f64::from(j) < hi && j < src {
                let a = lo.max(f64::from(j));
                let b = hi.min(f64::from(j + 1));
                if b > a {
                    taps.push((j as usize, ((b - a) / ratio) as f32));
                }
                j += 1;
            }
            taps
        })
        .collect()
}

/// The next mip level: half size (rounded down, at least 1), box-filtered in linear light.
fn downsample(src: &Plain) -> Plain {
    let width = (src.width / 2).max(1);
    let height = (src.height / 2).max(1);
    let wx = box_weights(src.width, width);
    let wy = box_weights(src.height, height);
    let lut = decode_table();
    let enc = Encoder::default();
    let sw = src.width as usize;
    let mut texels = vec![[0u8; 4]; width as usize * height as usize];
    texels.par_chunks_mut(width as usize).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let mut acc = [0.0f32; 4];
            for &(sy, wyv) in &wy[y] {
                for &(sx, wxv) in &wx[x] {
                    let w = wxv * wyv;
                    let t = src.texels[sy * sw + sx];
                    acc[0] += lut[t[0] as usize] * w;
                    acc[1] += lut[t[1] as usize] * w;
                    acc[2] += lut[t[2] as usize] * w;
                    acc[3] += f32::from(t[3]) * w;
                }
            }
            *out = [enc.encode(acc[0]), enc.encode(acc[1]), enc.encode(acc[2]), (acc[3] + 0.5).clamp(0.0, 255.0) as u8];
        }
    });
    Plain { width, height, texels }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(width: u32, height: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> Image {
        let mut pixels = Vec::new();
        for y in 0..height {
            for x in 0..width {
                pixels.extend_from_slice(&f(x, y));
            }
        }
        Image { name: "test".into(), width, height, format: PixelFormat::Rgb8, pixels }
    }

    #[test]
    fn box_weights_sum_to_one_and_cover_the_source() {
        for (src, dst) in [(8, 4), (7, 3), (5, 2), (3, 1), (1, 1), (1023, 511)] {
            let w = box_weights(src, dst);
            let mut per_src = vec![0.0f64; src as usize];
            for taps in &w {
                let s: f32 = taps.iter().map(|t| t.1).sum();
                assert!((s - 1.0).abs() < 1e-5, "{src}->{dst}: {s}");
                for &(j, v) in taps {
                    per_src[j] += f64::from(v);
                }
            }
            let expected = f64::from(dst) / f64::from(src);
            for v in per_src {
                assert!((v - expected).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn mips_average_in_linear_light() {
        // Black/white checkerboard: the 1x1 level is linear grey 0.5, which is sRGB byte 188.
        let img = image(4, 4, |x, y| if (x + y) % 2 == 0 { [255; 3] } else { [0; 3] });
        let t = MipTexture::new(&img, &Sampler::default());
        assert_eq!(t.level_count(), 3);
        assert_eq!(t.texel(2, 0, 0), Some([188, 188, 188, 255]));
        assert_eq!(t.texel(1, 1, 1), Some([188, 188, 188, 255]));
    }

    #[test]
    fn fast_log2_is_close() {
        for i in 1..10_000 {
            let v = i as f32 * 0.37;
            assert!((fast_log2(v) - v.log2()).abs() < 5e-5, "{v}");
        }
        assert_eq!(fast_log2(1.0), 0.0);
        assert_eq!(fast_log2(1024.0), 10.0);
    }

    #[test]
    fn wrap_modes() {
        assert_eq!(wrap(-1, 4, Wrap::Repeat), 3);
        assert_eq!(wrap(-1, 3, Wrap::Repeat), 2);
        assert_eq!(wrap(-7, 3, Wrap::Repeat), 2);
        assert_eq!(wrap_pair(3, 4, Wrap::Repeat), (3, 0));
        assert_eq!(wrap_pair(-1, 4, Wrap::Repeat), (3, 0));
        assert_eq!(wrap_pair(-1, 5, Wrap::Repeat), (4, 0));
        assert_eq!(wrap_pair(9, 5, Wrap::Repeat), (4, 0));
        assert_eq!(wrap_pair(3, 4, Wrap::ClampToEdge), (3, 3));
        assert_eq!(wrap_pair(-1, 4, Wrap::MirroredRepeat), (0, 0));
        assert_eq!(wrap(4, 4, Wrap::Repeat), 0);
        assert_eq!(wrap(-1, 4, Wrap::ClampToEdge), 0);
        assert_eq!(wrap(9, 4, Wrap::ClampToEdge), 3);
        assert_eq!(wrap(4, 4, Wrap::MirroredRepeat), 3);
        assert_eq!(wrap(-1, 4, Wrap::MirroredRepeat), 0);
        assert_eq!(wrap(8, 4, Wrap::MirroredRepeat), 0);
    }

    #[test]
    fn bilinear_hits_texel_centres_exactly() {
        let img = image(4, 2, |x, y| [(x * 60) as u8, (y * 200) as u8, 7]);
        let t = MipTexture::new(&img, &Sampler::default());
        let lut = decode_table();
        let p = SampleParams { max_anisotropy: 1, lod_bias: 0.0, mipmaps: true, policy: FilterPolicy::Quality };
        let tiny = Vec2::splat(1e-4);
        let s = t.sample(Vec2::new(2.5 / 4.0, 1.5 / 2.0), tiny, tiny, &p);
        assert_eq!(s[0], lut[120]);
        assert_eq!(s[1], lut[200]);
        assert_eq!(s[3], 1.0);
    }

    #[test]
    fn minification_picks_coarser_levels() {
        // 2x2 block pattern: at a footprint of 4 texels the result is the chain's average.
        let img = image(16, 16, |x, _| if (x / 2) % 2 == 0 { [255; 3] } else { [0; 3] });
        let t = MipTexture::new(&img, &Sampler::default());
        let p = SampleParams { max_anisotropy: 1, lod_bias: 0.0, mipmaps: true, policy: FilterPolicy::Quality };
        let d = Vec2::new(4.0 / 16.0, 0.0);
        let s = t.sample(Vec2::new(0.3, 0.3), d, Vec2::new(0.0, 4.0 / 16.0), &p);
        assert!((s[0] - 0.5).abs() < 0.01, "{s:?}");
    }

    #[test]
    fn quad_lookups_equal_the_scalar_ones() {
        // A small LCG: the same points on every run.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let wraps = [Wrap::Repeat, Wrap::ClampToEdge, Wrap::MirroredRepeat];
        let mut vector = 0usize;
        let mut total = 0usize;
        for (w, h) in [(16, 16), (13, 7), (1, 1), (64, 32), (5, 64)] {
            let img = image(w, h, |x, y| [(x * 37 + y * 11) as u8, ((x * 5) ^ (y * 71)) as u8, (x * y) as u8]);
            for (ws, wt) in wraps.iter().flat_map(|&a| wraps.iter().map(move |&b| (a, b))) {
                for min_filter in [
                    MinFilter::LinearMipmapLinear,
                    MinFilter::LinearMipmapNearest,
                    MinFilter::Linear,
                    MinFilter::NearestMipmapLinear,
                ] {
                    let sampler = Sampler { wrap_s: ws, wrap_t: wt, min_filter, ..Sampler::default() };
                    let t = MipTexture::new(&img, &sampler);
                    for policy in [FilterPolicy::Quality, FilterPolicy::Asset] {
                        let p = SampleParams { max_anisotropy: 1, lod_bias: 0.0, mipmaps: true, policy };
                        for _ in 0..200 {
                            // Footprints from far below a texel to beyond the whole texture.
                            let scale = 10f32.powf(next() * 6.0 - 4.0) / w.max(h) as f32;
                            let ddx = Vec2::new(next() - 0.5, next() - 0.5) * scale;
                            let ddy = Vec2::new(next() - 0.5, next() - 0.5) * scale;
                            let centre = Vec2::new(next() * 4.0 - 1.5, next() * 4.0 - 1.5);
                            let uvs = [centre, centre + ddx, centre + ddy, centre + ddx + ddy];
                            let quad = t.sample_quad(uvs, ddx, ddy, &p);
                            let fp = t.footprint(ddx, ddy, &p);
                            vector += usize::from(t.quad_lookup(&uvs, &fp).is_some());
                            total += 1;
                            for k in 0..4 {
                                let one = t.sample(uvs[k], ddx, ddy, &p);
                                assert_eq!(
                                    quad[k].map(f32::to_bits),
                                    one.map(f32::to_bits),
                                    "{w}x{h} {ws:?}/{wt:?} {min_filter:?} {policy:?} {uvs:?} {ddx} {ddy}"
                                );
                            }
                        }
                    }
                }
            }
        }
        // The comparison must exercise the vector path, not only the scalar fallback.
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        assert!(vector * 3 > total, "vector path taken for {vector} of {total} quads");
        let _ = (vector, total);
    }
}
