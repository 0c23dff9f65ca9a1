//! Golden parity with the original implementations (`../shared/golden/*/README.md` describe the
//! files, the preprocessing and the tolerances observed between the references themselves).
//!
//! Tolerances and why:
//! - R2D2 maps and descriptors 1e-5 abs: float32 vs float64 runs of the reference differ by up
//!   to 1.5e-6, and our convolutions sum in another order. Keypoints are compared as sets
//!   (the reference's own order is a numpy quicksort of scores).
//! - ReF descriptors 1e-5, reliability / repeatability 2e-5: e2cnn vs its plain export differ by
//!   up to 1.6e-6; our filter expansion sums in another order (about 5e-8 on the filters).
//! - D2-Net dense 1e-4 abs (values up to about 24, float32 vs float64 of the reference 1e-5),
//!   keypoints 1e-3 px, scores 1e-4, descriptors 1e-5; detections and order exact (the margins
//!   in the golden set are at least 1.7e-3 channel-wise and 2.1e-4 spatially).

use std::path::{Path, PathBuf};

use ref_features::{Features, RgbImage};
use ref_nets::d2net::{D2Net, D2NetConfig, caffe_input, hard_detections, refinement};
use ref_nets::dense::Dense;
use ref_nets::detect::{ConfidenceNet, PyramidConfig, extract_multiscale};
use ref_nets::r2d2::R2d2Net;
use ref_nets::refnet::{RefArch, RefNet};

use ref_testkit as common;

fn shared() -> Option<PathBuf> {
    common::shared()
}

fn image(path: &Path) -> RgbImage {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (w, h, data) = ref_dataset_format::image::decode_rgb8(&bytes).unwrap_or_else(|e| panic!("{e}"));
    RgbImage::new(w, h, data).unwrap_or_else(|| panic!("bad image"))
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let t = ref_weights::read_npy(path).unwrap_or_else(|e| panic!("{e}"));
    (t.shape.clone(), t.to_f32().unwrap_or_else(|e| panic!("{e}")))
}

fn npy_i64(path: &Path) -> (Vec<usize>, Vec<i64>) {
    let t = ref_weights::read_npy(path).unwrap_or_else(|e| panic!("{e}"));
    (t.shape.clone(), t.to_i64().unwrap_or_else(|e| panic!("{e}")))
}

/// A golden `1 x C x H x W` map as [`Dense`].
fn golden_map(path: &Path) -> Dense {
    let (s, data) = npy(path);
    assert_eq!(s.len(), 4, "{}", path.display());
    Dense { c: s[1], h: s[2], w: s[3], data }
}

fn assert_close(name: &str, ours: &Dense, golden: &Dense, tol: f32) {
    let d = ours.max_abs_diff(golden).unwrap_or_else(|| panic!("{name}: shape {ours:?} vs golden {golden:?}"));
    eprintln!("{name}: max abs diff {d:.3e} (tolerance {tol:.0e})");
    assert!(d <= tol, "{name}: max abs diff {d} > {tol}");
}

fn load(path: &Path) -> ref_weights::Checkpoint {
    ref_weights::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// Compares keypoints as sets keyed by (x, y, scale); returns the number matched.
fn assert_same_keypoints(name: &str, ours: &Features, dir: &Path, prefix: &str) {
    let (ks, kp) = npy(&dir.join(format!("{prefix}_keypoints.npy")));
    let (_, sc) = npy(&dir.join(format!("{prefix}_scores.npy")));
    let (ds, de) = npy(&dir.join(format!("{prefix}_descriptors.npy")));
    let (n, dim) = (ks[0], ds[1]);
    assert_eq!(ours.len(), n, "{name}: {} keypoints, golden {n}", ours.len());
    assert_eq!(ours.dim, dim);
    let (mut worst_score, mut worst_desc) = (0f32, 0f32);
    for g in 0..n {
        let (x, y, s) = (kp[3 * g], kp[3 * g + 1], kp[3 * g + 2]);
        let i = ours
            .keypoints
            .iter()
            .position(|k| (k.x - x).abs() < 1e-3 && (k.y - y).abs() < 1e-3 && (k.scale - s).abs() < 1e-3)
            .unwrap_or_else(|| panic!("{name}: golden keypoint ({x}, {y}, {s}) not found"));
        worst_score = worst_score.max((ours.scores[i] - sc[g]).abs());
        for (a, b) in ours.descriptor(i).iter().zip(&de[g * dim..(g + 1) * dim]) {
            worst_desc = worst_desc.max((a - b).abs());
        }
    }
    eprintln!("{name}: {n} keypoints equal as a set; scores {worst_score:.2e}, descriptors {worst_desc:.2e}");
    assert!(worst_score <= 1e-5 && worst_desc <= 1e-5, "{name}: scores {worst_score}, descriptors {worst_desc}");
}

#[test]
fn r2d2_wasf_dense_maps_and_keypoints_match_naver_code() {
    let Some(s) = shared() else { return };
    let net =
        R2d2Net::from_checkpoint(&load(&s.join("weights/r2d2/r2d2_WASF_N16.pt"))).unwrap_or_else(|e| panic!("{e}"));
    let g = s.join("golden/r2d2/r2d2_WASF_N16");
    let img = image(&s.join("golden/r2d2/input.png"));
    let out = net.forward(&net.preprocess(&img)).unwrap_or_else(|e| panic!("{e}"));
    assert_close("r2d2 reliability", &out.reliability, &golden_map(&g.join("raw_input_reliability.npy")), 1e-5);
    assert_close("r2d2 repeatability", &out.repeatability, &golden_map(&g.join("raw_input_repeatability.npy")), 1e-5);
    assert_close(
        "r2d2 descriptors grid8",
        &out.descriptors.subsample(8),
        &golden_map(&g.join("raw_input_descriptors_grid8.npy")),
        1e-5,
    );
    let cfg = PyramidConfig { top_k: Some(500), ..PyramidConfig::default() };
    let f = extract_multiscale(&net, &img, &cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_same_keypoints("r2d2 keypoints", &f, &g, "extract_default_top500");
}

#[test]
fn faster_r2d2_matches_naver_code() {
    let Some(s) = shared() else { return };
    let net = R2d2Net::from_checkpoint(&load(&s.join("weights/r2d2/faster2d2_WASF_N16.pt")))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(net.arch.fast);
    let g = s.join("golden/r2d2/faster2d2_WASF_N16");
    let img = image(&s.join("golden/r2d2/input.png"));
    let out = net.forward(&net.preprocess(&img)).unwrap_or_else(|e| panic!("{e}"));
    assert_close("faster2d2 reliability", &out.reliability, &golden_map(&g.join("raw_input_reliability.npy")), 1e-5);
    assert_close(
        "faster2d2 repeatability",
        &out.repeatability,
        &golden_map(&g.join("raw_input_repeatability.npy")),
        1e-5,
    );
    let cfg = PyramidConfig { top_k: Some(500), ..PyramidConfig::default() };
    let f = extract_multiscale(&net, &img, &cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_same_keypoints("faster2d2 keypoints", &f, &g, "extract_default_top500");
}

#[test]
fn r2d2_multiscale_pyramid_matches_the_reference_counts() {
    // The golden README records the reference's genuinely multi-scale run (ms03 settings):
    // 1205 detections over 7 levels, and the kept counts per scale in the top 500.
    let Some(s) = shared() else { return };
    let net =
        R2d2Net::from_checkpoint(&load(&s.join("weights/r2d2/r2d2_WASF_N16.pt"))).unwrap_or_else(|e| panic!("{e}"));
    let img = image(&s.join("golden/r2d2/input.png"));
    let ms = PyramidConfig { min_size: 0.0, max_size: 9999.0, min_scale: 0.3, top_k: None, ..PyramidConfig::default() };
    let all = extract_multiscale(&net, &img, &ms).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(all.len(), 1205);
    let top =
        extract_multiscale(&net, &img, &PyramidConfig { top_k: Some(500), ..ms }).unwrap_or_else(|e| panic!("{e}"));
    let expected = [(32.0, 150), (38.05, 109), (45.25, 78), (53.82, 62), (64.0, 51), (76.11, 31), (90.51, 19)];
    for (scale, count) in expected {
        let n = top.keypoints.iter().filter(|k| (k.scale - scale).abs() < 0.01).count();
        assert_eq!(n, count, "scale {scale}");
    }
}

fn ref_net(s: &Path) -> RefNet {
    RefNet::from_checkpoint(&load(&s.join("golden/ref_c8/e2cnn_state_dict.pth")), RefArch::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn ref_matches_e2cnn_on_an_image_and_its_rotation() {
    let Some(s) = shared() else { return };
    let g = s.join("golden/ref_c8/outputs");
    let exported = RefNet::from_checkpoint(&load(&s.join("golden/ref_c8/exported")), RefArch::default())
        .unwrap_or_else(|e| panic!("{e}"));
    for (net, form) in [(ref_net(&s), "e2cnn train form"), (exported, "exported filters")] {
        for name in ["input", "input_rot90"] {
            let img = image(&s.join(format!("golden/r2d2/{name}.png")));
            let out = net.forward(&net.preprocess(&img)).unwrap_or_else(|e| panic!("{e}"));
            assert_close(
                &format!("ref {form} {name} reliability"),
                &out.reliability,
                &golden_map(&g.join(format!("{name}_reliability.npy"))),
                2e-5,
            );
            assert_close(
                &format!("ref {form} {name} repeatability"),
                &out.repeatability,
                &golden_map(&g.join(format!("{name}_repeatability.npy"))),
                2e-5,
            );
            assert_close(
                &format!("ref {form} {name} descriptors grid8"),
                &out.descriptors.subsample(8),
                &golden_map(&g.join(format!("{name}_descriptors_grid8.npy"))),
                1e-5,
            );
        }
    }
}

#[test]
fn ref_is_equivariant_to_90_degree_rotations() {
    let Some(s) = shared() else { return };
    let net = ref_net(&s);
    let img = image(&s.join("golden/r2d2/input.png"));
    let rot = img.rot90_ccw();
    let (a, b) = (net.preprocess(&img), net.preprocess(&rot));
    // Pooled maps rotate with the image; each pooled descriptor is unchanged.
    let pa = net.pooled(&a).unwrap_or_else(|e| panic!("{e}"));
    let pb = net.pooled(&b).unwrap_or_else(|e| panic!("{e}"));
    assert_close("pooled map, rotated input vs rotated output", &pb, &pa.rot90_ccw(), 5e-5);
    let da = net.forward(&a).unwrap_or_else(|e| panic!("{e}")).descriptors;
    let db = net.forward(&b).unwrap_or_else(|e| panic!("{e}")).descriptors;
    assert_close("pooled descriptors", &db, &da.rot90_ccw(), 1e-5);
    // Unpooled: each field's 8 orientation channels shift cyclically by 2 (90 degrees = 2 x 45).
    let ua = net.unpooled(&a).unwrap_or_else(|e| panic!("{e}")).rot90_ccw();
    let ub = net.unpooled(&b).unwrap_or_else(|e| panic!("{e}"));
    let shifted = |shift: usize| {
        let mut d = ua.clone();
        let hw = ua.h * ua.w;
        for c in 0..ua.c {
            let (f, r) = (c / 8, c % 8);
            let src = 8 * f + (r + 8 - shift) % 8;
            d.data[c * hw..(c + 1) * hw].copy_from_slice(ua.channel(src));
        }
        d
    };
    let max = ua.data.iter().fold(0f32, |m, v| m.max(*v));
    let err2 = ub.max_abs_diff(&shifted(2)).unwrap_or(f32::MAX);
    let err0 = ub.max_abs_diff(&shifted(0)).unwrap_or(f32::MAX);
    eprintln!("unpooled: shift by 2 max abs diff {err2:.2e}, no shift {err0:.2e} (values up to {max})");
    assert!(err2 <= 5e-5, "unpooled channels are not shifted by 2: {err2}");
    assert!(err0 > 1e-2, "the shift test cannot fail: unshifted channels agree too ({err0})");
}

fn d2net(s: &Path) -> D2Net {
    D2Net::from_checkpoint(&load(&s.join("golden/d2net_rord/d2net_rord_random.pth"))).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn d2net_matches_rord_code() {
    let Some(s) = shared() else { return };
    let g = s.join("golden/d2net_rord");
    let net = d2net(&s);
    let img = image(&s.join("golden/r2d2/input.png"));
    let dense = net.dense(&caffe_input(&img)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((dense.c, dense.h, dense.w), (512, 47, 63));
    assert_close("d2net dense grid4", &dense.subsample(4), &golden_map(&g.join("dense_features_grid4.npy")), 1e-4);
    let ch64 =
        Dense { c: 8, h: dense.h, w: dense.w, data: (0..8).flat_map(|k| dense.channel(64 * k).to_vec()).collect() };
    assert_close("d2net dense ch64", &ch64, &golden_map(&g.join("dense_features_ch64.npy")), 1e-4);

    let det = hard_detections(&dense, 5.0, None);
    let (_, cij) = npy_i64(&g.join("hard_detections_cij.npy"));
    let ours: Vec<i64> = det.iter().flat_map(|d| [d.c as i64, d.i as i64, d.j as i64]).collect();
    assert_eq!(ours, cij, "hard detections differ");
    let (_, disp) = npy(&g.join("hard_detections_displacements_ij.npy"));
    let worst = det.iter().enumerate().map(|(k, d)| {
        let (si, sj) = refinement(&dense, *d);
        (si - disp[2 * k]).abs().max((sj - disp[2 * k + 1]).abs())
    });
    let worst = worst.fold(0f32, f32::max);
    eprintln!("d2net displacements: max abs diff {worst:.2e}");
    assert!(worst <= 1e-4);

    let f = net.extract(&img, &D2NetConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let (ks, kp) = npy(&g.join("keypoints.npy"));
    let (_, sc) = npy(&g.join("scores.npy"));
    let (_, de) = npy(&g.join("descriptors.npy"));
    assert_eq!(f.len(), ks[0]);
    let (mut wk, mut ws, mut wd) = (0f32, 0f32, 0f32);
    for (i, k) in f.keypoints.iter().enumerate() {
        wk = wk.max((k.x - kp[3 * i]).abs()).max((k.y - kp[3 * i + 1]).abs()).max((k.scale - kp[3 * i + 2]).abs());
        ws = ws.max((f.scores[i] - sc[i]).abs());
        for (a, b) in f.descriptor(i).iter().zip(&de[i * 512..(i + 1) * 512]) {
            wd = wd.max((a - b).abs());
        }
    }
    eprintln!("d2net keypoints {wk:.2e} px, scores {ws:.2e}, descriptors {wd:.2e}, order exact");
    assert!(wk <= 1e-3 && ws <= 1e-4 && wd <= 1e-5);
}

#[test]
fn wrong_checkpoints_are_refused_with_the_file_named() {
    let Some(s) = shared() else { return };
    let r2d2 = load(&s.join("weights/r2d2/r2d2_WASF_N16.pt"));
    let rord = load(&s.join("golden/d2net_rord/d2net_rord_random.pth"));
    let e = D2Net::from_checkpoint(&r2d2).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("r2d2_WASF_N16.pt") && e.contains("not a rord checkpoint"), "{e}");
    let e = R2d2Net::from_checkpoint(&rord).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("d2net_rord_random.pth") && e.contains("not a r2d2 checkpoint"), "{e}");
    let e = RefNet::from_checkpoint(&r2d2, RefArch::default()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("not a ref checkpoint"), "{e}");
    // Wrong architecture settings for the weights: a shape error naming the tensor.
    let arch = RefArch { fields: vec![4, 8, 16, 32, 32], ..RefArch::default() };
    let e = RefNet::from_checkpoint(&load(&s.join("golden/ref_c8/e2cnn_state_dict.pth")), arch)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("body.12"), "{e}");
}
