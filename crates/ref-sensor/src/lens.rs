//! Lens distortion: OpenCV's radial-tangential ("plumb bob") model, its inverse, and the warp
//! of a pinhole rendering into the distorted image.
//!
//! For normalised pinhole coordinates `(x, y)` (`x = X / Z`, `y = Y / Z`) and `r^2 = x^2 +
//! y^2`, the distorted coordinates are (OpenCV's `projectPoints`, coefficients in OpenCV's
//! order `k1, k2, p1, p2, k3`):
//!
//! ```text
//! x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
//! y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
//! ```
//!
//! and pixel `u = fx x_d + cx`, `v = fy y_d + cy`. [`RadTan::undistort`] inverts it by Newton
//! iterations (to 1e-12 in normalised units; OpenCV's `undistortPoints` uses fixed-point
//! iterations). A distorted image is made by rendering a pinhole image of the same focal
//! length on a canvas large enough to hold every ray the distorted image sees
//! ([`pinhole_canvas`]), then sampling it at each distorted pixel's undistorted position
//! ([`WarpMap`]): colour bilinearly, depth from the nearest pixel (depth is never blended across
//! edges). Depth stays the camera-frame z of the surface the pixel shows.

use serde::{Deserialize, Serialize};

use crate::{Pinhole, SensorError};

/// OpenCV radial-tangential distortion coefficients.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadTan {
    /// Radial, r^2.
    pub k1: f64,
    /// Radial, r^4.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial, r^6.
    #[serde(default)]
    pub k3: f64,
}

impl RadTan {
    /// OpenCV's `distCoeffs` order: `[k1, k2, p1, p2, k3]`.
    pub fn opencv(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Checks the coefficients: finite, |k| <= 2, |p| <= 0.1.
    pub fn validate(&self, prefix: &str) -> Result<(), SensorError> {
        for (name, v, lim) in [
            ("k1", self.k1, 2.0),
            ("k2", self.k2, 2.0),
            ("k3", self.k3, 2.0),
            ("p1", self.p1, 0.1),
            ("p2", self.p2, 0.1),
        ] {
            if !(v.is_finite() && v.abs() <= lim) {
                return Err(SensorError::Setting {
                    field: format!("{prefix}.{name}"),
                    problem: format!("{v} is outside -{lim} to {lim}"),
                });
            }
        }
        Ok(())
    }

    /// Distorts normalised coordinates.
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Undistorts normalised coordinates: the `(x, y)` with `distort(x, y) = (xd, yd)`
    /// (Newton's method from `(xd, yd)`; `None` when it does not converge, outside the
    /// model's monotonic range).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-13 && ey.abs() < 1e-13 {
                return Some((x, y));
            }
            // Jacobian of distort at (x, y).
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dradial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3); // d radial / d r2
            let j11 = radial + 2.0 * x * x * dradial + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
            let j12 = 2.0 * x * y * dradial + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let j21 = 2.0 * x * y * dradial + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let j22 = radial + 2.0 * y * y * dradial + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
            let det = j11 * j22 - j12 * j21;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        let (fx, fy) = self.distort(x, y);
        ((fx - xd).abs() < 1e-9 && (fy - yd).abs() < 1e-9).then_some((x, y))
    }
}

/// The pinhole canvas that holds every ray of a `width x height` distorted image with
/// intrinsics `pin`: the same focal lengths, the principal point moved by the margins.
/// Returns `(canvas width, canvas height, canvas pinhole)`.
pub fn pinhole_canvas(
    pin: &Pinhole,
    width: u32,
    height: u32,
    lens: &RadTan,
) -> Result<(u32, u32, Pinhole), SensorError> {
    let (mut x0, mut y0, mut x1, mut y1) = (0.0f64, 0.0f64, f64::from(width), f64::from(height));
    let (w, h) = (f64::from(width), f64::from(height));
    let steps = 64;
    for k in 0..=steps {
        let t = f64::from(k) / f64::from(steps);
        for (u, v) in [(t * w, 0.0), (t * w, h), (0.0, t * h), (w, t * h)] {
            let (x, y) = lens.undistort((u - pin.cx_px) / pin.fx_px, (v - pin.cy_px) / pin.fy_px).ok_or_else(|| {
                SensorError::Setting {
                    field: "camera.distortion".into(),
                    problem: format!("cannot be inverted at pixel ({u:.0}, {v:.0}) of the image"),
                }
            })?;
            let (pu, pv) = (pin.fx_px * x + pin.cx_px, pin.fy_px * y + pin.cy_px);
            x0 = x0.min(pu);
            y0 = y0.min(pv);
            x1 = x1.max(pu);
            y1 = y1.max(pv);
        }
    }
    // Two pixels of margin for bilinear sampling.
    let (left, top) = ((-x0).max(0.0).ceil() + 2.0, (-y0).max(0.0).ceil() + 2.0);
    let (right, bottom) = ((x1 - w).max(0.0).ceil() + 2.0, (y1 - h).max(0.0).ceil() + 2.0);
    let cw = (w + left + right) as u32;
    let ch = (h + top + bottom) as u32;
    if cw > 4 * width.max(1) || ch > 4 * height.max(1) {
        return Err(SensorError::Setting {
            field: "camera.distortion".into(),
            problem: format!("needs a pinhole image of {cw}x{ch} for {width}x{height}: too strong"),
        });
    }
    Ok((cw, ch, Pinhole { cx_px: pin.cx_px + left, cy_px: pin.cy_px + top, ..*pin }))
}

/// Where each pixel of a distorted image samples its pinhole canvas: computed once per
/// camera model (every view of a rig shares it), since undistortion is iterative.
#[derive(Clone, Debug, PartialEq)]
pub struct WarpMap {
    /// Distorted image width, pixels.
    pub width: u32,
    /// Distorted image height, pixels.
    pub height: u32,
    /// The distorted image's intrinsics.
    pub pinhole: Pinhole,
    /// Canvas width and height, pixels.
    pub canvas: (u32, u32),
    /// The canvas's intrinsics (same focal lengths, shifted principal point).
    pub canvas_pinhole: Pinhole,
    /// Per distorted pixel, the canvas position (pixel centres at integer + 0.5) it samples;
    /// NaN where the model cannot be inverted.
    src: Vec<[f32; 2]>,
}

impl WarpMap {
    /// The map of a `width x height` image with intrinsics `pin` through `lens`, with its
    /// canvas ([`pinhole_canvas`]).
    pub fn new(pin: &Pinhole, width: u32, height: u32, lens: &RadTan) -> Result<WarpMap, SensorError> {
        use rayon::prelude::*;
        let (cw, ch, cpin) = pinhole_canvas(pin, width, height, lens)?;
        let w = width as usize;
        let src = (0..w * height as usize)
            .into_par_iter()
            .map(|i| {
                let (u, v) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                match lens.undistort((u - pin.cx_px) / pin.fx_px, (v - pin.cy_px) / pin.fy_px) {
                    Some((nx, ny)) => [(cpin.fx_px * nx + cpin.cx_px) as f32, (cpin.fy_px * ny + cpin.cy_px) as f32],
                    None => [f32::NAN; 2],
                }
            })
            .collect();
        Ok(WarpMap { width, height, pinhole: *pin, canvas: (cw, ch), canvas_pinhole: cpin, src })
    }

    /// Warps a canvas (`canvas_rgb`: 3 floats per pixel; `canvas_depth`) into the distorted
    /// image. Returns colour and depth.
    pub fn warp(&self, canvas_rgb: &[f32], canvas_depth: &[f32]) -> (Vec<f32>, Vec<f32>) {
        use rayon::prelude::*;
        let (cw, ch) = (self.canvas.0 as usize, self.canvas.1 as usize);
        let w = self.width as usize;
        let n = w * self.height as usize;
        let mut rgb = vec![0f32; n * 3];
        let mut depth = vec![0f32; n];
        rgb.par_chunks_mut(w * 3).zip(depth.par_chunks_mut(w)).enumerate().for_each(|(y, (row, drow))| {
            for x in 0..w {
                let [su, sv] = self.src[y * w + x];
                // Canvas position in pixel-index units.
                let (cu, cv) = (su - 0.5, sv - 0.5);
                if !(cu >= 0.0 && cv >= 0.0) {
                    continue;
                }
                let (ix, iy) = (cu as usize, cv as usize);
                if ix + 1 >= cw || iy + 1 >= ch {
                    continue;
                }
                let (ax, ay) = (cu - ix as f32, cv - iy as f32);
                for c in 0..3 {
                    let p = |xx: usize, yy: usize| canvas_rgb[(yy * cw + xx) * 3 + c];
                    let top = p(ix, iy) * (1.0 - ax) + p(ix + 1, iy) * ax;
                    let bottom = p(ix, iy + 1) * (1.0 - ax) + p(ix + 1, iy + 1) * ax;
                    row[x * 3 + c] = top * (1.0 - ay) + bottom * ay;
                }
                let (nx, ny) = ((su as usize).min(cw - 1), (sv as usize).min(ch - 1));
                drow[x] = canvas_depth[ny * cw + nx];
            }
        });
        (rgb, depth)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const LENS: RadTan = RadTan { k1: -0.12, k2: 0.03, p1: 0.001, p2: -0.0015, k3: 0.0 };

    #[test]
    fn undistort_inverts_distort() {
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.6, 0.45), (0.8, 0.6)] {
            let (xd, yd) = LENS.distort(x, y);
            let (ux, uy) = LENS.undistort(xd, yd).unwrap();
            assert!((ux - x).abs() < 1e-10 && (uy - y).abs() < 1e-10, "({x}, {y}) -> ({ux}, {uy})");
        }
    }

    #[test]
    fn canvas_holds_every_ray_and_warp_maps_points() {
        let pin = Pinhole { fx_px: 200.0, fy_px: 200.0, cx_px: 160.0, cy_px: 120.0 };
        let map = WarpMap::new(&pin, 320, 240, &LENS).unwrap();
        let ((cw, ch), cpin) = (map.canvas, map.canvas_pinhole);
        assert!(cw > 320 && ch > 240, "barrel distortion sees more than the pinhole: {cw}x{ch}");
        // A canvas whose colour encodes its own x coordinate: the warped image at distorted
        // pixel (u, v) must hold the canvas x of the undistorted ray.
        let canvas: Vec<f32> = (0..(cw * ch) as usize).flat_map(|i| [(i % cw as usize) as f32, 0.0, 0.0]).collect();
        let depth = vec![5.0f32; (cw * ch) as usize];
        let (rgb, d) = map.warp(&canvas, &depth);
        assert!(d.iter().all(|&z| z == 5.0), "every distorted pixel has a source");
        for &(x, y) in &[(0usize, 0usize), (319, 0), (100, 200), (160, 120)] {
            let (nx, _) = LENS.undistort((x as f64 + 0.5 - 160.0) / 200.0, (y as f64 + 0.5 - 120.0) / 200.0).unwrap();
            let want = cpin.fx_px * nx + cpin.cx_px - 0.5;
            assert!((f64::from(rgb[(y * 320 + x) * 3]) - want).abs() < 1e-3, "({x}, {y})");
        }
    }

    #[test]
    fn bad_coefficients_are_named() {
        let e = RadTan { k1: f64::NAN, ..LENS }.validate("query.camera.distortion").unwrap_err();
        assert!(e.to_string().starts_with("query.camera.distortion.k1"), "{e}");
        assert!(RadTan { p2: 0.5, ..LENS }.validate("d").is_err());
    }
}
