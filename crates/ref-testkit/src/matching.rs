//! Synthetic data for the matching and verification tests: homography scenes with known
//! inliers, two-view scenes, descriptors with planted matches, and the file format the
//! Python peer (`tests/helpers/opencv_match.py`) reads.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use ref_match::Correspondence;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Image size of the synthetic scenes, pixels.
pub const WIDTH: f64 = 640.0;
pub const HEIGHT: f64 = 480.0;

pub fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

/// A standard normal sample (Box-Muller).
pub fn normal(rng: &mut Pcg64) -> f64 {
    let u: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let v: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

pub fn apply(h: &[f64; 9], [x, y]: [f64; 2]) -> [f64; 2] {
    let w = h[6] * x + h[7] * y + h[8];
    [(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w]
}

/// A random homography of the kind a drone sees between two nadir views: rotation about the
/// image centre (any angle), scale 0.8-1.25, a shift of up to 40 px and mild perspective.
pub fn random_homography(rng: &mut Pcg64) -> [f64; 9] {
    let angle = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let scale = rng.random_range(0.8..1.25);
    let (c, s) = (scale * angle.cos(), scale * angle.sin());
    let (cx, cy) = (WIDTH / 2.0, HEIGHT / 2.0);
    let (tx, ty) = (rng.random_range(-40.0..40.0), rng.random_range(-40.0..40.0));
    // Similarity about the centre, then a perspective term that keeps w in [0.85, 1.15].
    let sim = [c, -s, cx - c * cx + s * cy + tx, s, c, cy - s * cx - c * cy + ty, 0.0, 0.0, 1.0];
    let (p, q) = (rng.random_range(-2e-4..2e-4), rng.random_range(-2e-4..2e-4));
    let persp = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, p, q, 1.0 - p * cx - q * cy];
    let h = mul(&persp, &sim);
    h.map(|v| v / h[8])
}

pub fn mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[r * 3 + c] = (0..3).map(|k| a[r * 3 + k] * b[k * 3 + c]).sum();
        }
    }
    out
}

/// Correspondences under a known model, with labels.
#[derive(Debug, Clone)]
pub struct Scene {
    pub correspondences: Vec<Correspondence>,
    pub inlier: Vec<bool>,
    pub model: [f64; 9],
}

/// `n` correspondences, a fraction `outliers` of them wrong: inliers are `H a` plus Gaussian
/// noise of `noise_px` per coordinate; outliers are uniform in the image but at least
/// `min_outlier_px` from `H a`, so that the labels are unambiguous.
pub fn homography_scene(seed: u64, n: usize, outliers: f64, noise_px: f64, min_outlier_px: f64) -> Scene {
    let mut rng = rng(seed);
    let h = random_homography(&mut rng);
    let n_out = (n as f64 * outliers).round() as usize;
    let mut correspondences = Vec::with_capacity(n);
    let mut inlier = Vec::with_capacity(n);
    for i in 0..n {
        let a = [rng.random_range(0.0..WIDTH), rng.random_range(0.0..HEIGHT)];
        let t = apply(&h, a);
        // Interleave outliers with inliers so that index order says nothing.
        let is_outlier = (i * n_out) / n != ((i + 1) * n_out) / n;
        let b = if is_outlier {
            loop {
                let b = [rng.random_range(0.0..WIDTH), rng.random_range(0.0..HEIGHT)];
                if (b[0] - t[0]).hypot(b[1] - t[1]) >= min_outlier_px {
                    break b;
                }
            }
        } else {
            [t[0] + noise_px * normal(&mut rng), t[1] + noise_px * normal(&mut rng)]
        };
        correspondences.push(Correspondence { a, b });
        inlier.push(!is_outlier);
    }
    Scene { correspondences, inlier, model: h }
}

/// `n` correspondences with both points uniform in the image, independently: a wrong
/// retrieval candidate, whose matches have (almost) no geometric consensus.
pub fn uncorrelated_correspondences(seed: u64, n: usize) -> Vec<Correspondence> {
    let mut rng = rng(seed);
    let mut point = || [rng.random_range(0.0..WIDTH), rng.random_range(0.0..HEIGHT)];
    (0..n).map(|_| Correspondence { a: point(), b: point() }).collect()
}

/// Recall and precision of an estimated inlier index set against the labels.
pub fn recall_precision(estimated: &[u32], truth: &[bool]) -> (f64, f64) {
    let hits = estimated.iter().filter(|&&i| truth[i as usize]).count() as f64;
    let positives = truth.iter().filter(|&&t| t).count() as f64;
    (hits / positives, if estimated.is_empty() { 0.0 } else { hits / estimated.len() as f64 })
}

/// Largest distance between where two homographies put the four image corners.
pub fn corner_error(h: &[f64; 9], g: &[f64; 9]) -> f64 {
    [[0.0, 0.0], [WIDTH - 1.0, 0.0], [WIDTH - 1.0, HEIGHT - 1.0], [0.0, HEIGHT - 1.0]]
        .iter()
        .map(|&p| {
            let (a, b) = (apply(h, p), apply(g, p));
            (a[0] - b[0]).hypot(a[1] - b[1])
        })
        .fold(0.0, f64::max)
}

/// `n x dim` random unit descriptors.
pub fn unit_descriptors(rng: &mut Pcg64, n: usize, dim: usize) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n * dim).map(|_| normal(rng) as f32).collect();
    for row in v.chunks_exact_mut(dim) {
        normalise(row);
    }
    v
}

pub fn normalise(row: &mut [f32]) {
    let norm = row.iter().map(|x| x * x).sum::<f32>().sqrt();
    row.iter_mut().for_each(|x| *x /= norm);
}

/// Descriptors of two images where reference `j < planted` is a noisy copy of query
/// `perm[j]` (noise `noise` per component before renormalising); the rest are random.
pub fn planted_descriptors(
    seed: u64,
    n: usize,
    m: usize,
    dim: usize,
    planted: usize,
    noise: f32,
) -> (Vec<f32>, Vec<f32>) {
    let mut rng = rng(seed);
    let a = unit_descriptors(&mut rng, n, dim);
    let mut b = unit_descriptors(&mut rng, m, dim);
    for j in 0..planted.min(n).min(m) {
        let i = (j * 7919) % n;
        let row = &mut b[j * dim..(j + 1) * dim];
        for (k, x) in row.iter_mut().enumerate() {
            *x = a[i * dim + k] + noise * normal(&mut rng) as f32;
        }
        normalise(row);
    }
    (a, b)
}

/// One array of the peer file.
pub enum Array<'a> {
    F64(&'a str, &'a [f64], [usize; 2]),
    F32(&'a str, &'a [f32], [usize; 2]),
}

/// Writes the peer file: one JSON header line (`params` plus the list of arrays with name,
/// dtype and shape), then each array's values as raw little-endian numbers, in order.
pub fn write_peer_file(path: &Path, params: serde_json::Value, arrays: &[Array<'_>]) {
    let list: Vec<serde_json::Value> = arrays
        .iter()
        .map(|a| match a {
            Array::F64(name, _, shape) => serde_json::json!({"name": name, "dtype": "<f8", "shape": shape}),
            Array::F32(name, _, shape) => serde_json::json!({"name": name, "dtype": "<f4", "shape": shape}),
        })
        .collect();
    let header = serde_json::json!({"params": params, "arrays": list});
    let mut bytes = serde_json::to_vec(&header).unwrap_or_else(|e| panic!("{e}"));
    bytes.push(b'\n');
    for a in arrays {
        match a {
            Array::F64(_, v, shape) => {
                assert_eq!(v.len(), shape[0] * shape[1]);
                v.iter().for_each(|x| bytes.extend_from_slice(&x.to_le_bytes()));
            }
            Array::F32(_, v, shape) => {
                assert_eq!(v.len(), shape[0] * shape[1]);
                v.iter().for_each(|x| bytes.extend_from_slice(&x.to_le_bytes()));
            }
        }
    }
    let mut f = std::fs::File::create(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    f.write_all(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// A Python that imports `modules` (comma-separated, e.g. `"numpy, cv2"`): `REF_PYTHON`, else
/// `python3`. `None` after saying the test is skipped, or a panic under `REF_REQUIRE_PEERS=1`.
pub fn peer_python(modules: &str) -> Option<PathBuf> {
    let python = std::env::var_os("REF_PYTHON").map(PathBuf::from).unwrap_or_else(|| "python3".into());
    let ok = std::process::Command::new(&python)
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    let msg = format!("skipped: no Python with {modules} (set REF_PYTHON; tried {})", python.display());
    if std::env::var("REF_REQUIRE_PEERS").is_ok_and(|v| v == "1") {
        panic!("{msg} (REF_REQUIRE_PEERS=1)");
    }
    eprintln!("{msg}");
    None
}

/// Writes correspondence sets as the peer file's arrays `src<k>` and `dst<k>` (n x 2, f64:
/// the query and reference points of set `k`), after `params`.
pub fn write_point_sets(path: &Path, params: serde_json::Value, sets: &[&[Correspondence]]) {
    let flat: Vec<(Vec<f64>, Vec<f64>)> =
        sets.iter().map(|c| (c.iter().flat_map(|c| c.a).collect(), c.iter().flat_map(|c| c.b).collect())).collect();
    let names: Vec<(String, String)> = (0..sets.len()).map(|k| (format!("src{k}"), format!("dst{k}"))).collect();
    let mut arrays = Vec::new();
    for ((src, dst), (ns, nd)) in flat.iter().zip(&names) {
        arrays.push(Array::F64(ns, src, [src.len() / 2, 2]));
        arrays.push(Array::F64(nd, dst, [dst.len() / 2, 2]));
    }
    write_peer_file(path, params, &arrays);
}
