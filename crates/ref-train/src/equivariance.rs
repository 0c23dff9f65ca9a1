//! How rotation-equivariant a ReF network is, measured as `../shared/golden/ref_c8/README.md`
//! measures e2cnn's: on a square crop of an image and on the same crop rotated about its
//! centre (bilinear from the full image, so the rotated crop has real content everywhere),
//! the output at every pixel of a central disc is compared with the rotated output sampled
//! back at the corresponding point.
//!
//! - **90 degrees** is a symmetry of the pixel grid and an element of C8: the descriptors must
//!   agree to float rounding ([`Equivariance::rot90_max_abs`]). For a network that is not
//!   equivariant (standard convolutions after pooling, `--post-convs`) the same comparison is
//!   also reported as the 45-degree one is (cosine mean, centred relative MSE).
//! - **45 degrees** is an element of C8 but not a grid symmetry: only approximate. Reported as
//!   the mean and 5th percentile of the descriptor cosine and the centred relative MSE
//!   `mean |A - B|^2 / mean |A - mean(A)|^2` (0 perfect, about 2 unrelated), next to the same
//!   error for a 1-pixel shift without rotation (the calibration of the e2cnn README).

use ref_features::RgbImage;
use ref_nets::dense::Dense;
use ref_nets::detect::ConfidenceNet;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::warp::{Homography, warp};

/// The measurements (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Equivariance {
    /// Crop side and disc radius, pixels.
    pub crop: u32,
    pub radius: f64,
    /// Largest descriptor difference after a 90-degree rotation (descriptors are unit vectors).
    pub rot90_max_abs: f32,
    /// The 90-degree comparison on the disc as the 45-degree one (1 and 0 when exact).
    pub rot90_cos_mean: f64,
    pub rot90_centred_rel_mse: f64,
    pub rot45_cos_mean: f64,
    pub rot45_cos_p05: f64,
    pub rot45_centred_rel_mse: f64,
    /// The calibration: a 1-pixel shift, no rotation.
    pub shift1_centred_rel_mse: f64,
}

/// Descriptor map of `image` (unit vectors, `C x H x W`).
fn descriptors(net: &dyn ConfidenceNet, image: &RgbImage) -> Result<Dense, TrainError> {
    net.forward(&net.preprocess(image)).map(|o| o.descriptors).map_err(|e| TrainError::Model(e.to_string()))
}

fn sample(d: &Dense, p: [f64; 2], out: &mut [f64]) -> bool {
    let (x, y) = (p[0], p[1]);
    if x < 0.0 || y < 0.0 || x > (d.w - 1) as f64 || y > (d.h - 1) as f64 {
        return false;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(d.w - 1), (y0 + 1).min(d.h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    for (c, o) in out.iter_mut().enumerate() {
        let at = |yy: usize, xx: usize| f64::from(d.at(c, yy, xx));
        *o =
            (1.0 - fy) * ((1.0 - fx) * at(y0, x0) + fx * at(y0, x1)) + fy * ((1.0 - fx) * at(y1, x0) + fx * at(y1, x1));
    }
    true
}

/// Compares `a`'s descriptors on the disc with `b`'s at `b_from_a(q)`: (cosines, centred rel. MSE).
fn compare(a: &Dense, b: &Dense, b_from_a: &Homography, radius: f64) -> (Vec<f64>, f64) {
    let c = a.c;
    let centre = [(a.w - 1) as f64 / 2.0, (a.h - 1) as f64 / 2.0];
    let (mut va, mut vb) = (Vec::new(), Vec::new());
    let mut bv = vec![0.0; c];
    for y in 0..a.h {
        for x in 0..a.w {
            let (dx, dy) = (x as f64 - centre[0], y as f64 - centre[1]);
            if dx * dx + dy * dy > radius * radius {
                continue;
            }
            let Some(p) = b_from_a.apply([x as f64, y as f64]) else { continue };
            if !sample(b, p, &mut bv) {
                continue;
            }
            va.push((0..c).map(|k| f64::from(a.at(k, y, x))).collect::<Vec<_>>());
            vb.push(bv.clone());
        }
    }
    let cos: Vec<f64> = va
        .iter()
        .zip(&vb)
        .map(|(p, q)| {
            let dot: f64 = p.iter().zip(q).map(|(u, v)| u * v).sum();
            let n = p.iter().map(|u| u * u).sum::<f64>().sqrt() * q.iter().map(|v| v * v).sum::<f64>().sqrt();
            dot / n.max(1e-30)
        })
        .collect();
    let n = va.len().max(1) as f64;
    let mean: Vec<f64> = (0..c).map(|k| va.iter().map(|p| p[k]).sum::<f64>() / n).collect();
    let err: f64 =
        va.iter().zip(&vb).map(|(p, q)| p.iter().zip(q).map(|(u, v)| (u - v).powi(2)).sum::<f64>()).sum::<f64>() / n;
    let spread: f64 =
        va.iter().map(|p| p.iter().zip(&mean).map(|(u, m)| (u - m).powi(2)).sum::<f64>()).sum::<f64>() / n;
    (cos, err / spread.max(1e-30))
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Measures `net` on `crop x crop` windows about the centre of `image`, comparing inside a
/// disc of `radius` pixels. The rotated window must fit: `crop / sqrt(2)` at most half the
/// image's shorter side.
pub fn measure(net: &dyn ConfidenceNet, image: &RgbImage, crop: u32, radius: f64) -> Result<Equivariance, TrainError> {
    let half = f64::from(crop - 1) / 2.0;
    let reach = f64::from(crop) / std::f64::consts::SQRT_2;
    if 2.0 * reach > f64::from(image.width.min(image.height)) || radius > half {
        return Err(TrainError::Model(format!(
            "a {crop}-pixel crop rotated by 45 degrees does not fit a {}x{} image (or radius {radius} > {half})",
            image.width, image.height
        )));
    }
    let centre = [f64::from(image.width - 1) / 2.0, f64::from(image.height - 1) / 2.0];
    // Source point of crop pixel q: centre + R (q - crop centre).
    let window = |deg: f64, shift: f64| {
        Homography::translation(centre[0] + shift, centre[1])
            .then_after(&Homography::rotation_ccw(deg))
            .then_after(&Homography::translation(-half, -half))
    };
    let (wa, w45, w1) = (window(0.0, 0.0), window(45.0, 0.0), window(0.0, 1.0));
    let a_img = warp(image, crop, crop, &wa);
    let a = descriptors(net, &a_img)?;
    // 90 degrees: the crop itself rotated, exactly.
    let b90 = descriptors(net, &a_img.rot90_ccw())?;
    let a90 = a.rot90_ccw();
    let rot90_max_abs = b90.max_abs_diff(&a90).unwrap_or(f32::INFINITY);
    let (cos90, rel90) = compare(&a90, &b90, &Homography::IDENTITY, radius);
    let inv = |h: &Homography| h.inverse().ok_or_else(|| TrainError::Model("singular window".into()));
    let b45 = descriptors(net, &warp(image, crop, crop, &w45))?;
    let (cos, rel) = compare(&a, &b45, &inv(&w45)?.then_after(&wa), radius);
    let b1 = descriptors(net, &warp(image, crop, crop, &w1))?;
    // The calibration: descriptors one pixel apart, compared as if they corresponded.
    let (_, shift) = compare(&a, &b1, &Homography::IDENTITY, radius);
    let mut sorted = cos.clone();
    sorted.sort_by(f64::total_cmp);
    let p05 = sorted.get(sorted.len() / 20).copied().unwrap_or(f64::NAN);
    Ok(Equivariance {
        crop,
        radius,
        rot90_max_abs,
        rot90_cos_mean: mean(&cos90),
        rot90_centred_rel_mse: rel90,
        rot45_cos_mean: mean(&cos),
        rot45_cos_p05: p05,
        rot45_centred_rel_mse: rel,
        shift1_centred_rel_mse: shift,
    })
}
