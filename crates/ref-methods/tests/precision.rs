//! `precision = bf16` on the shipped networks: features close to fp32's (most keypoints at the
//! same position, descriptors within a cosine of 1e-3), the same on any thread count, cached
//! apart from fp32's (another fingerprint, while fp32's settings serialise as before), and
//! refused for SIFT.

use ref_features::{FeatureExtractor, Features, RgbImage};
use ref_methods::{ExtractorConfig, Kind, Precision, Scales};

/// A deterministic texture with structure at several scales.
fn texture(w: u32, h: u32) -> RgbImage {
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for y in 0..h {
        for x in 0..w {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let (xf, yf) = (f64::from(x), f64::from(y));
            for c in 0..3 {
                let v = 120.0
                    + 60.0 * (xf * 0.21 + yf * 0.05 + f64::from(c)).sin()
                    + 45.0 * (yf * 0.17 - xf * 0.09 * f64::from(c + 1)).cos()
                    + if (x / 9 + y / 6) % 3 == 0 { 30.0 } else { -12.0 }
                    + (state >> 59) as f64;
                data.push(v.clamp(0.0, 255.0) as u8);
            }
        }
    }
    RgbImage::new(w, h, data).unwrap_or_else(|| panic!("size"))
}

fn extractor(kind: Kind, precision: Precision) -> Box<dyn FeatureExtractor> {
    let config = ExtractorConfig { scales: Scales::Single, top_k: Some(500), precision, ..ExtractorConfig::of(kind) };
    config.build().unwrap_or_else(|e| panic!("{kind:?} {precision:?}: {e}"))
}

/// Same-position keypoints of `b` in `a` and the mean descriptor cosine over them.
fn agreement(a: &Features, b: &Features) -> (usize, f64) {
    let (mut same, mut cos) = (0, 0.0);
    for (j, k) in b.keypoints.iter().enumerate() {
        if let Some(i) = a.keypoints.iter().position(|o| (o.x - k.x).abs() < 1e-3 && (o.y - k.y).abs() < 1e-3) {
            same += 1;
            let (x, y) = (&a.descriptors[i * a.dim..][..a.dim], &b.descriptors[j * b.dim..][..b.dim]);
            cos += x.iter().zip(y).map(|(p, q)| f64::from(*p) * f64::from(*q)).sum::<f64>();
        }
    }
    (same, cos / same.max(1) as f64)
}

#[test]
fn bf16_features_stay_close_to_fp32_and_are_cached_apart() {
    if Precision::Bf16.check().is_err() {
        println!("skipped: this CPU has no AVX-512 BF16");
        return;
    }
    let json = serde_json::to_string(&ref_nets::NetConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(!json.contains("precision"), "fp32 settings (and so fp32 fingerprints) are unchanged: {json}");
    let img = texture(192, 144);
    for kind in [Kind::Ref, Kind::Rord] {
        let (fp32, bf16) = (extractor(kind, Precision::Fp32), extractor(kind, Precision::Bf16));
        assert_ne!(fp32.fingerprint(), bf16.fingerprint(), "{kind:?}: bf16 features need their own cache entries");
        let (a, b) = (
            fp32.extract(&img).unwrap_or_else(|e| panic!("{e}")),
            bf16.extract(&img).unwrap_or_else(|e| panic!("{e}")),
        );
        assert!(a.len() > 100, "{kind:?}: {} keypoints", a.len());
        let (same, cos) = agreement(&a, &b);
        println!("{kind:?}: {} of {} bf16 keypoints at fp32's positions, mean cosine {cos:.6}", same, b.len());
        assert!(same * 10 >= b.len() * 9, "{kind:?}: only {same} of {} keypoints kept their position", b.len());
        assert!(cos > 0.999, "{kind:?}: mean cosine {cos}");
        assert!(a.descriptors != b.descriptors, "{kind:?}: the bf16 path did not run");
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap_or_else(|e| panic!("{e}"));
        let c = one.install(|| bf16.extract(&img).unwrap_or_else(|e| panic!("{e}")));
        assert_eq!((c.keypoints.len(), &c.descriptors, &c.scores), (b.keypoints.len(), &b.descriptors, &b.scores));
    }
    let sift = ExtractorConfig { precision: Precision::Bf16, ..ExtractorConfig::of(Kind::Sift) };
    let e = sift.build().err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("precision"), "{e}");
}
