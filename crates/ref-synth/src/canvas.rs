//! A square floating-point RGB canvas with wrap-around drawing, used to synthesise tileable
//! textures. Values are sRGB-encoded in `[0, 1]`; shapes that cross an edge continue on the
//! opposite edge so every texture tiles seamlessly.

use ref_scene::{Image, PixelFormat};

/// sRGB colour in `[0, 1]`.
pub(crate) type Rgb = [f32; 3];

/// Multiplies a colour by a scalar.
pub(crate) fn scale(c: Rgb, k: f32) -> Rgb {
    [c[0] * k, c[1] * k, c[2] * k]
}

/// Linear interpolation between colours.
pub(crate) fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

/// Hermite smoothstep of `x` between `e0` and `e1`.
pub(crate) fn smooth(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Square RGB canvas, rows top to bottom.
#[derive(Clone, Debug)]
pub(crate) struct Canvas {
    /// Side in pixels.
    pub n: usize,
    /// `n * n` pixels.
    pub px: Vec<Rgb>,
}

impl Canvas {
    /// A canvas filled with `c`.
    pub(crate) fn new(n: usize, c: Rgb) -> Self {
        Self { n, px: vec![c; n * n] }
    }

    /// Side as `f32`.
    pub(crate) fn nf(&self) -> f32 {
        self.n as f32
    }

    /// Mutable pixel with wrap-around coordinates.
    pub(crate) fn at(&mut self, x: i64, y: i64) -> &mut Rgb {
        let n = self.n as i64;
        let xi = x.rem_euclid(n) as usize;
        let yi = y.rem_euclid(n) as usize;
        &mut self.px[yi * self.n + xi]
    }

    /// Calls `f(x, y, &mut pixel)` with `x, y` the pixel centre in texture units `[0, 1)`.
    pub(crate) fn shade(&mut self, mut f: impl FnMut(f32, f32, &mut Rgb)) {
        let inv = 1.0 / self.n as f32;
        for y in 0..self.n {
            let v = (y as f32 + 0.5) * inv;
            for x in 0..self.n {
                let u = (x as f32 + 0.5) * inv;
                f(u, v, &mut self.px[y * self.n + x]);
            }
        }
    }

    /// Blends colour `c` with per-pixel coverage `cov(dx, dy)` in `[0, 1]` over the pixel box
    /// `[x0, x1) x [y0, y1)` (pixel units, may extend past the edges: it wraps). `dx, dy` are
    /// pixel-centre coordinates relative to `(ox, oy)`.
    pub(crate) fn paint(
        &mut self,
        x0: f32,
        y0: f32,
        x1: f32,
        y1: f32,
        ox: f32,
        oy: f32,
        mut cov: impl FnMut(f32, f32) -> (f32, Rgb),
    ) {
        let xa = x0.floor() as i64;
        let xb = x1.ceil() as i64;
        let ya = y0.floor() as i64;
        let yb = y1.ceil() as i64;
        if xb - xa > 4 * self.n as i64 || yb - ya > 4 * self.n as i64 {
            return;
        }
        for y in ya..yb {
            for x in xa..xb {
                let (a, c) = cov(x as f32 + 0.5 - ox, y as f32 + 0.5 - oy);
                if a <= 0.0 {
                    continue;
                }
                let a = a.min(1.0);
                let p = self.at(x, y);
                *p = mix(*p, c, a);
            }
        }
    }

    /// A soft-edged disc of radius `r` pixels centred at `(cx, cy)`.
    pub(crate) fn disc(&mut self, cx: f32, cy: f32, r: f32, c: Rgb, alpha: f32, soft: f32) {
        let s = soft.max(0.5);
        self.paint(cx - r - s, cy - r - s, cx + r + s, cy + r + s, cx, cy, |dx, dy| {
            let d = (dx * dx + dy * dy).sqrt();
            (alpha * (1.0 - smooth(r - s, r + s * 0.5, d)), c)
        });
    }

    /// A line segment of width `w` pixels with round caps.
    pub(crate) fn line(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, w: f32, c: Rgb, alpha: f32) {
        let h = w * 0.5 + 1.0;
        let (ex, ey) = (x1 - x0, y1 - y0);
        let len2 = (ex * ex + ey * ey).max(1e-6);
        self.paint(x0.min(x1) - h, y0.min(y1) - h, x0.max(x1) + h, y0.max(y1) + h, x0, y0, |dx, dy| {
            let t = ((dx * ex + dy * ey) / len2).clamp(0.0, 1.0);
            let (px, py) = (dx - ex * t, dy - ey * t);
            let d = (px * px + py * py).sqrt();
            (alpha * (1.0 - smooth(w * 0.5 - 0.5, w * 0.5 + 0.5, d)), c)
        });
    }

    /// An axis-aligned rectangle `[x0, x1) x [y0, y1)` in pixels with anti-aliased edges.
    pub(crate) fn rect(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, c: Rgb, alpha: f32) {
        self.paint(x0 - 1.0, y0 - 1.0, x1 + 1.0, y1 + 1.0, 0.0, 0.0, |px, py| {
            let cx = ((px + 0.5).min(x1) - (px - 0.5).max(x0)).clamp(0.0, 1.0);
            let cy = ((py + 0.5).min(y1) - (py - 0.5).max(y0)).clamp(0.0, 1.0);
            (alpha * cx * cy, c)
        });
    }

    /// Multiplies every pixel by `k(u, v)`.
    pub(crate) fn modulate(&mut self, mut k: impl FnMut(f32, f32) -> f32) {
        self.shade(|u, v, p| *p = scale(*p, k(u, v)));
    }

    /// Copies `src` into this canvas with its top-left corner at `(x, y)` (no wrapping).
    pub(crate) fn blit(&mut self, src: &Canvas, x: usize, y: usize) {
        for sy in 0..src.n {
            let ty = y + sy;
            if ty >= self.n {
                break;
            }
            for sx in 0..src.n {
                let tx = x + sx;
                if tx >= self.n {
                    break;
                }
                self.px[ty * self.n + tx] = src.px[sy * src.n + sx];
            }
        }
    }

    /// 8-bit sRGB image.
    pub(crate) fn to_image(&self, name: &str) -> Image {
        let mut pixels = Vec::with_capacity(self.n * self.n * 3);
        for p in &self.px {
            for c in p {
                pixels.push((c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
            }
        }
        let side = u32::try_from(self.n).unwrap_or(u32::MAX);
        Image { name: name.to_owned(), width: side, height: side, format: PixelFormat::Rgb8, pixels }
    }
}
