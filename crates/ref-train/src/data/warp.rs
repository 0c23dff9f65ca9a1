//! Planar homographies in pixel-index coordinates, image warping and bilinear sampling.

use ref_features::RgbImage;
use serde::{Deserialize, Serialize};

/// A 3x3 homography, row-major, acting on pixel-index coordinates (the centre of the top-left
/// pixel is `(0, 0)`): `[x', y', w'] = H [x, y, 1]`, the point is `(x' / w', y' / w')`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Homography(pub [f64; 9]);

impl Homography {
    /// The identity.
    pub const IDENTITY: Homography = Homography([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);

    /// A translation by `(tx, ty)` pixels.
    pub fn translation(tx: f64, ty: f64) -> Homography {
        Homography([1.0, 0.0, tx, 0.0, 1.0, ty, 0.0, 0.0, 1.0])
    }

    /// A rotation by `deg` counter-clockwise as displayed (image y points down) about the
    /// origin: `x' = c x + s y`, `y' = -s x + c y`.
    pub fn rotation_ccw(deg: f64) -> Homography {
        let (s, c) = deg.to_radians().sin_cos();
        Homography([c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0])
    }

    /// A general linear part `[[a, b], [c, d]]`.
    pub fn linear(a: f64, b: f64, c: f64, d: f64) -> Homography {
        Homography([a, b, 0.0, c, d, 0.0, 0.0, 0.0, 1.0])
    }

    /// A pure perspective part: `w = 1 + px x + py y`.
    pub fn perspective(px: f64, py: f64) -> Homography {
        Homography([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, px, py, 1.0])
    }

    /// `self * other`: apply `other` first.
    pub fn then_after(&self, other: &Homography) -> Homography {
        let (a, b) = (&self.0, &other.0);
        let mut out = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                out[r * 3 + c] = (0..3).map(|k| a[r * 3 + k] * b[k * 3 + c]).sum();
            }
        }
        Homography(out)
    }

    /// The inverse, `None` when singular.
    pub fn inverse(&self) -> Option<Homography> {
        let m = &self.0;
        let cof = [
            m[4] * m[8] - m[5] * m[7],
            m[2] * m[7] - m[1] * m[8],
            m[1] * m[5] - m[2] * m[4],
            m[5] * m[6] - m[3] * m[8],
            m[0] * m[8] - m[2] * m[6],
            m[2] * m[3] - m[0] * m[5],
            m[3] * m[7] - m[4] * m[6],
            m[1] * m[6] - m[0] * m[7],
            m[0] * m[4] - m[1] * m[3],
        ];
        let det = m[0] * cof[0] + m[1] * cof[3] + m[2] * cof[6];
        if !det.is_finite() || det.abs() < 1e-12 {
            return None;
        }
        Some(Homography(cof.map(|v| v / det)))
    }

    /// The image of a point; `None` at or behind the line at infinity (`w <= 0`).
    pub fn apply(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let h = &self.0;
        let w = h[6] * p[0] + h[7] * p[1] + h[8];
        (w > 1e-9).then(|| [(h[0] * p[0] + h[1] * p[1] + h[2]) / w, (h[3] * p[0] + h[4] * p[1] + h[5]) / w])
    }
}

/// Whether a pixel-index position lies on an image of `width x height` pixels: inside the
/// area the pixels cover, `[-0.5, width - 0.5) x [-0.5, height - 0.5)`.
pub fn inside(p: [f64; 2], width: u32, height: u32) -> bool {
    p[0] >= -0.5 && p[1] >= -0.5 && p[0] < f64::from(width) - 0.5 && p[1] < f64::from(height) - 0.5
}

/// Bilinear sample of `img` at a pixel-index position (edges clamped), as floats in [0, 255].
pub fn sample_bilinear(img: &RgbImage, p: [f64; 2]) -> [f64; 3] {
    let (w, h) = (f64::from(img.width), f64::from(img.height));
    let x = p[0].clamp(0.0, w - 1.0);
    let y = p[1].clamp(0.0, h - 1.0);
    let (x0, y0) = (x.floor(), y.floor());
    let (x1, y1) = ((x0 + 1.0).min(w - 1.0), (y0 + 1.0).min(h - 1.0));
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0, x1, y1) = (x0 as u32, y0 as u32, x1 as u32, y1 as u32);
    let (p00, p10, p01, p11) = (img.pixel(x0, y0), img.pixel(x1, y0), img.pixel(x0, y1), img.pixel(x1, y1));
    let mut out = [0.0; 3];
    for c in 0..3 {
        let top = (1.0 - fx) * f64::from(p00[c]) + fx * f64::from(p10[c]);
        let bottom = (1.0 - fx) * f64::from(p01[c]) + fx * f64::from(p11[c]);
        out[c] = (1.0 - fy) * top + fy * bottom;
    }
    out
}

/// Warps `src` into a `width x height` image: output pixel `q` shows `src` at
/// `src_from_out(q)`, bilinear; black where that falls off `src` (see [`inside`]).
pub fn warp(src: &RgbImage, width: u32, height: u32, src_from_out: &Homography) -> RgbImage {
    let mut data = vec![0u8; width as usize * height as usize * 3];
    for (y, row) in data.chunks_exact_mut(width as usize * 3).enumerate() {
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let Some(s) = src_from_out.apply([x as f64, y as f64]) else { continue };
            if !inside(s, src.width, src.height) {
                continue;
            }
            let v = sample_bilinear(src, s);
            for c in 0..3 {
                px[c] = v[c].round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    RgbImage { width, height, data }
}

/// The `width x height` window of `img` whose top-left pixel is `(x0, y0)` (it must fit).
pub fn crop(img: &RgbImage, x0: u32, y0: u32, width: u32, height: u32) -> RgbImage {
    let mut data = Vec::with_capacity(width as usize * height as usize * 3);
    for y in y0..y0 + height {
        let start = (y as usize * img.width as usize + x0 as usize) * 3;
        data.extend_from_slice(&img.data[start..start + width as usize * 3]);
    }
    RgbImage { width, height, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_composition_round_trip() {
        let h = Homography::translation(3.0, -2.0)
            .then_after(&Homography::perspective(1e-3, -2e-3))
            .then_after(&Homography::rotation_ccw(33.0))
            .then_after(&Homography::linear(1.2, 0.1, 0.0, 0.9));
        let inv = h.inverse().unwrap_or_else(|| panic!("singular"));
        for p in [[0.0, 0.0], [10.0, 5.0], [-7.5, 100.0]] {
            let q = h.apply(p).unwrap_or_else(|| panic!("behind"));
            let back = inv.apply(q).unwrap_or_else(|| panic!("behind"));
            assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9, "{p:?} -> {back:?}");
        }
        assert!(Homography([0.0; 9]).inverse().is_none());
    }

    #[test]
    fn counter_clockwise_as_displayed() {
        // Image x right, y down: a point to the right of the origin goes up (negative y).
        let q = Homography::rotation_ccw(90.0).apply([1.0, 0.0]).unwrap_or([0.0, 0.0]);
        assert!((q[0]).abs() < 1e-12 && (q[1] + 1.0).abs() < 1e-12, "{q:?}");
    }

    #[test]
    fn warp_by_an_integer_shift_moves_pixels_exactly() {
        let data: Vec<u8> = (0..8 * 6 * 3).map(|i| (i * 7 % 251) as u8).collect();
        let img = RgbImage { width: 8, height: 6, data };
        let out = warp(&img, 8, 6, &Homography::translation(2.0, 1.0));
        assert_eq!(out.pixel(0, 0), img.pixel(2, 1));
        assert_eq!(out.pixel(5, 4), img.pixel(7, 5));
        assert_eq!(out.pixel(6, 0), [0, 0, 0], "off the source is black");
        assert_eq!(crop(&img, 2, 1, 3, 2).pixel(2, 1), img.pixel(4, 2));
    }
}
