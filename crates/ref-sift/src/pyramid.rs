//! The Gaussian and difference-of-Gaussian pyramids (OpenCV's `createInitialImage`,
//! `buildGaussianPyramid` and `buildDoGPyramid`).

use crate::blur::{self, Plane};
use crate::gray::GrayImage;
use crate::math::cv_round_f64;

/// Blur assumed already present in the input image (OpenCV's `SIFT_INIT_SIGMA`).
const INIT_SIGMA: f32 = 0.5;

/// The Gaussian pyramid of one image: octave `o` holds `layers + 3` images, each octave half
/// the size of the one before. The difference-of-Gaussian pyramid (OpenCV's `buildDoGPyramid`:
/// `layers + 2` images per octave, DoG layer `i` = Gaussian `i + 1` - Gaussian `i`) is not
/// stored: [`Pyramid::dog_at`] and [`Pyramid::dog_row`] compute the same single subtraction on
/// demand, which gives the same values and saves writing and re-reading 25 MB for a 640x480
/// image.
#[derive(Debug)]
pub(crate) struct Pyramid {
    pub octaves: usize,
    /// OpenCV's `nOctaveLayers`.
    pub layers: usize,
    gauss: Vec<Plane>,
}

impl Pyramid {
    pub fn gauss(&self, octave: usize, layer: usize) -> &Plane {
        &self.gauss[octave * (self.layers + 3) + layer]
    }

    /// Width and height of an octave.
    pub fn size(&self, octave: usize) -> (usize, usize) {
        let g = self.gauss(octave, 0);
        (g.width, g.height)
    }

    /// DoG layer `layer` (0..layers + 2) of `octave` at row `r`, column `c`.
    #[inline]
    pub fn dog_at(&self, octave: usize, layer: usize, r: usize, c: usize) -> f32 {
        self.gauss(octave, layer + 1).at(r, c) - self.gauss(octave, layer).at(r, c)
    }

    /// Row `r` of DoG layer `layer` of `octave` into `out` (the octave's width).
    pub fn dog_row(&self, octave: usize, layer: usize, r: usize, out: &mut [f32]) {
        let (a, b) = (self.gauss(octave, layer).row(r), self.gauss(octave, layer + 1).row(r));
        for ((o, &x), &y) in out.iter_mut().zip(b).zip(a) {
            *o = x - y;
        }
    }
}

/// The base image: the gray image as float, upsampled 2x (linear) when `upsample`, and blurred
/// from the assumed `INIT_SIGMA` (doubled by the upsampling) to `sigma`. The sigma difference
/// is computed in single precision, as OpenCV does.
pub(crate) fn initial_image(gray: &GrayImage, upsample: bool, sigma: f32) -> Plane {
    let (w, h) = (gray.width as usize, gray.height as usize);
    if upsample {
        let sig_diff = (sigma * sigma - INIT_SIGMA * INIT_SIGMA * 4.0).max(0.01).sqrt();
        blur::gaussian_blur(&blur::upsample2x_linear(&gray.data, w, h), sig_diff as f64)
    } else {
        let sig_diff = (sigma * sigma - INIT_SIGMA * INIT_SIGMA).max(0.01).sqrt();
        blur::gaussian_blur(&blur::to_float(&gray.data, w, h), sig_diff as f64)
    }
}

/// OpenCV's octave count: `cvRound(log2(min(cols, rows)) - 2) - firstOctave` for the base image
/// (0 when the image is too small for any).
pub(crate) fn octave_count(base: &Plane, first_octave: i32) -> usize {
    let m = base.width.min(base.height);
    if m == 0 {
        return 0;
    }
    let n = cv_round_f64((m as f64).ln() / 2f64.ln() - 2.0) - first_octave as i64;
    n.max(0) as usize
}

/// OpenCV's per-layer blur increments: `sig[0] = sigma`, and layer `i` adds
/// `sqrt(s_i^2 - s_(i-1)^2)` with `s_i = sigma k^i`, `k = 2^(1 / layers)` (double precision).
pub(crate) fn layer_sigmas(layers: usize, sigma: f64) -> Vec<f64> {
    let k = 2f64.powf(1.0 / layers as f64);
    let mut sig = vec![sigma];
    for i in 1..layers + 3 {
        let prev = k.powf((i - 1) as f64) * sigma;
        let total = prev * k;
        sig.push((total * total - prev * prev).sqrt());
    }
    sig
}

/// Builds the Gaussian pyramid. Each octave starts from layer `layers` of the previous one (twice the
/// base blur) halved by nearest-neighbour sampling; the others blur the layer below.
pub(crate) fn build(base: Plane, octaves: usize, layers: usize, sigma: f64) -> Pyramid {
    let sig = layer_sigmas(layers, sigma);
    let per = layers + 3;
    let mut gauss: Vec<Plane> = Vec::with_capacity(octaves * per);
    for o in 0..octaves {
        for (i, &s) in sig.iter().enumerate() {
            let next = if o == 0 && i == 0 {
                base.clone()
            } else if i == 0 {
                blur::downsample2x_nearest(&gauss[(o - 1) * per + layers])
            } else {
                blur::gaussian_blur(&gauss[o * per + i - 1], s)
            };
            gauss.push(next);
        }
    }
    Pyramid { octaves, layers, gauss }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octave_count_follows_opencv() {
        let p = |w, h| Plane { width: w, height: h, data: vec![0.0; w * h] };
        // 640x480 upsampled: log2(960) - 2 = 7.9 -> 8, plus the upsampled octave.
        assert_eq!(octave_count(&p(1280, 960), -1), 9);
        assert_eq!(octave_count(&p(512, 384), -1), 8);
        assert_eq!(octave_count(&p(256, 192), 0), 6);
        assert_eq!(octave_count(&p(2, 2), -1), 0);
        assert_eq!(octave_count(&p(0, 5), 0), 0);
    }

    #[test]
    fn layer_sigmas_compose_to_a_doubling_per_octave() {
        let sig = layer_sigmas(3, 1.6);
        assert_eq!(sig.len(), 6);
        // Composing the increments of layers 1..=3 from 1.6 gives 3.2.
        let total: f64 = sig[..4].iter().map(|s| s * s).sum::<f64>().sqrt();
        assert!((total - 3.2).abs() < 1e-12, "{total}");
    }

    #[test]
    fn pyramid_shapes() {
        let gray = GrayImage::new(40, 30, (0..1200).map(|i| (i * 37 % 251) as u8).collect());
        let gray = gray.unwrap_or_else(|| unreachable!());
        let base = initial_image(&gray, true, 1.6);
        assert_eq!((base.width, base.height), (80, 60));
        let n = octave_count(&base, -1);
        assert_eq!(n, 5);
        let pyr = build(base, n, 3, 1.6);
        assert_eq!((pyr.gauss(1, 0).width, pyr.gauss(1, 0).height), (40, 30));
        assert_eq!(pyr.size(4), (5, 3));
        let (a, b) = (pyr.gauss(2, 1), pyr.gauss(2, 2));
        assert_eq!(pyr.dog_at(2, 1, 3, 4), b.at(3, 4) - a.at(3, 4));
        let mut row = vec![0.0; 20];
        pyr.dog_row(2, 1, 3, &mut row);
        assert_eq!(row[4], pyr.dog_at(2, 1, 3, 4));
    }
}
