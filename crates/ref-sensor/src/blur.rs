//! Motion blur from the camera's translation during the exposure.
//!
//! A surface point at `p` (camera frame, from the pixel's depth) is seen at `p - s d` while
//! the camera moves by `s d`, `s` from -1/2 to 1/2 (the pose is the middle of the exposure).
//! The blurred pixel is the mean of the sharp image over the projections of that path, at
//! least two samples per pixel of path length (bilinear, clamped at the borders). This is a
//! gather from the pixel's own depth: exact for a static scene of smooth depth, approximate
//! at occlusion edges (where a moving camera would see the background come and go).

use rayon::prelude::*;

use crate::Pinhole;

/// Most samples per pixel (a path of 128 pixels or more).
const MAX_SAMPLES: usize = 257;

#[inline]
fn bilinear(img: &[f32], w: usize, h: usize, u: f64, v: f64, out: &mut [f32; 3]) {
    // Pixel centres at integer + 0.5.
    let x = (u - 0.5).clamp(0.0, (w - 1) as f64);
    let y = (v - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    for c in 0..3 {
        let p = |xx: usize, yy: usize| img[(yy * w + xx) * 3 + c];
        let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
        let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
        out[c] += top * (1.0 - fy) + bottom * fy;
    }
}

/// Path length in pixels of the surface point seen at pixel centre `(u, v)` at depth
/// `depth_m`, for a camera translation `d_m` (camera frame) over the exposure.
pub fn path_px(pin: &Pinhole, u: f64, v: f64, depth_m: f64, d_m: [f64; 3]) -> f64 {
    let (a, b) = endpoints(pin, u, v, depth_m, d_m);
    ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt()
}

fn endpoints(pin: &Pinhole, u: f64, v: f64, z: f64, d: [f64; 3]) -> ((f64, f64), (f64, f64)) {
    let r = pin.ray(u, v);
    let p = [r[0] * z, r[1] * z, z];
    let at = |s: f64| {
        let q = [p[0] - s * d[0], p[1] - s * d[1], (p[2] - s * d[2]).max(1e-6)];
        (pin.fx_px * q[0] / q[2] + pin.cx_px, pin.fy_px * q[1] / q[2] + pin.cy_px)
    };
    (at(-0.5), at(0.5))
}

/// The blurred image (linear RGB, 3 floats per pixel).
pub fn motion_blur(img: &[f32], depth_m: &[f32], w: usize, h: usize, pin: &Pinhole, d_m: [f64; 3]) -> Vec<f32> {
    let mut out = vec![0f32; img.len()];
    out.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            let z = f64::from(depth_m[y * w + x]);
            let px = &mut row[x * 3..x * 3 + 3];
            if z <= 0.0 {
                px.copy_from_slice(&img[(y * w + x) * 3..(y * w + x) * 3 + 3]);
                continue;
            }
            let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
            let (a, b) = endpoints(pin, u, v, z, d_m);
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            let n = ((2.0 * len).ceil() as usize + 1).clamp(1, MAX_SAMPLES);
            let mut sum = [0f32; 3];
            if n == 1 {
                bilinear(img, w, h, u, v, &mut sum);
            } else {
                for k in 0..n {
                    // Sample midpoints of n equal parts of the path.
                    let s = (k as f64 + 0.5) / n as f64;
                    bilinear(img, w, h, a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1), &mut sum);
                }
            }
            let inv = 1.0 / n as f32;
            px.copy_from_slice(&[sum[0] * inv, sum[1] * inv, sum[2] * inv]);
        }
    });
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_thin_line_spreads_over_speed_times_exposure() {
        // A plane 50 m away, f = 500 px: 1 m of camera motion is 10 px on the image.
        let (w, h) = (200usize, 8usize);
        let pin = Pinhole { fx_px: 500.0, fy_px: 500.0, cx_px: 100.0, cy_px: 4.0 };
        let mut img = vec![0f32; w * h * 3];
        for y in 0..h {
            for c in 0..3 {
                img[(y * w + 100) * 3 + c] = 1.0;
            }
        }
        let depth = vec![50.0f32; w * h];
        // 12 m/s for 1/20 s = 0.6 m: a path of 6 px.
        let d = [12.0 * 0.05, 0.0, 0.0];
        assert!((path_px(&pin, 100.5, 4.5, 50.0, d) - 6.0).abs() < 1e-9);
        let out = motion_blur(&img, &depth, w, h, &pin, d);
        let row: Vec<f32> = (0..w).map(|x| out[(4 * w + x) * 3]).collect();
        let energy: f32 = row.iter().sum();
        assert!((energy - 1.0).abs() < 0.02, "the line's energy is kept: {energy}");
        let lit: Vec<usize> = (0..w).filter(|&x| row[x] > 1e-3).collect();
        let width = lit.len();
        // A 6 px box convolved with the line's bilinear footprint covers 6-7 pixels.
        assert!((6..=7).contains(&width), "spread over {width} px: {lit:?}");
        // Each covered pixel holds about 1/6 of the energy.
        let peak = row.iter().cloned().fold(0.0, f32::max);
        assert!((peak - 1.0 / 6.0).abs() < 0.03, "peak {peak}");
        // Negative control: twice the exposure spreads twice as far.
        let out2 = motion_blur(&img, &depth, w, h, &pin, [1.2, 0.0, 0.0]);
        let width2 = (0..w).filter(|&x| out2[(4 * w + x) * 3] > 1e-3).count();
        assert!((12..=13).contains(&width2), "{width2}");
    }

    #[test]
    fn sky_and_still_cameras_do_not_blur() {
        let (w, h) = (16usize, 16usize);
        let img: Vec<f32> = (0..w * h * 3).map(|i| (i % 13) as f32 / 13.0).collect();
        let pin = Pinhole { fx_px: 20.0, fy_px: 20.0, cx_px: 8.0, cy_px: 8.0 };
        let still = motion_blur(&img, &vec![30.0; w * h], w, h, &pin, [0.0; 3]);
        assert_eq!(still, img);
        let sky = motion_blur(&img, &vec![0.0; w * h], w, h, &pin, [5.0, 0.0, 0.0]);
        assert_eq!(sky, img);
    }
}
