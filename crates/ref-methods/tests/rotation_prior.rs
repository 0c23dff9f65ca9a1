//! The rotation prior's direction, on the shipped ReF: a reference camera yawed by 90 degrees
//! sees the query's content turned clockwise by 90 (docs/conventions.md), and ReF is exactly
//! equivariant to 90-degree turns, so the query's unpooled descriptors shifted as the method
//! shifts them for a 90-degree reference must equal the reference's at the same ground point.
//! The negative control: the opposite shift (and none) does not.

use std::path::Path;

use ref_eval::RotationPrior;
use ref_features::{Features, RgbImage};
use ref_nets::detect::ConfidenceNet;
use ref_nets::refnet::{RefArch, RefNet};

/// A deterministic texture with structure at several scales and no symmetry.
fn texture(w: u32, h: u32) -> RgbImage {
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for y in 0..h {
        for x in 0..w {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let noise = (state >> 58) as f64;
            let (xf, yf) = (x as f64, y as f64);
            for c in 0..3 {
                let v = 128.0
                    + 60.0 * ((xf * 0.31 + yf * 0.07 + c as f64).sin())
                    + 40.0 * ((yf * 0.23 - xf * 0.11 * (c + 1) as f64).cos())
                    + if (x / 7 + y / 5) % 3 == 0 { 25.0 } else { -10.0 }
                    + noise;
                data.push(v.clamp(0.0, 255.0) as u8);
            }
        }
    }
    RgbImage::new(w, h, data).unwrap_or_else(|| panic!("size"))
}

fn rot90_cw(img: &RgbImage) -> RgbImage {
    img.rot90_ccw().rot90_ccw().rot90_ccw()
}

/// Every pixel's descriptor of a `C x H x W` map as a feature set.
fn pixels(d: &ref_nets::dense::Dense) -> Features {
    let mut f = Features::empty([d.w as u32, d.h as u32], d.c);
    for i in 0..d.h * d.w {
        f.descriptors.extend((0..d.c).map(|c| d.data[c * d.h * d.w + i]));
    }
    f
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn the_shift_for_a_90_degree_reference_makes_query_and_reference_descriptors_equal() {
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights/ref.safetensors");
    let ck = ref_weights::load(&weights).unwrap_or_else(|e| panic!("{e}"));
    let arch: RefArch = match ck.extra.get("ref_arch") {
        Some(ref_weights::Value::Str(s)) => serde_json::from_str(s).unwrap_or_else(|e| panic!("{e}")),
        _ => panic!("the shipped ReF records its architecture"),
    };
    let group = arch.group;
    let net = RefNet::from_checkpoint(&ck, arch).unwrap_or_else(|e| panic!("{e}"));
    let query = texture(48, 40);
    let reference = rot90_cw(&query);
    let unpooled = |img: &RgbImage| net.unpooled(&net.preprocess(img)).unwrap_or_else(|e| panic!("{e}"));
    // The query's map turned as the reference's content is, so pixel i is one ground point.
    let q = pixels(&unpooled(&query).rot90_ccw().rot90_ccw().rot90_ccw());
    let r = pixels(&unpooled(&reference));
    let prior = RotationPrior { group };
    let scale = r.descriptors.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let err = |shift: usize| {
        max_diff(&prior.shifted(&q, shift).unwrap_or_else(|e| panic!("{e}")).descriptors, &r.descriptors)
    };
    let (right, opposite, none) = (err(prior.shift_for(90.0)), err(prior.shift_for(-90.0)), err(0));
    eprintln!(
        "max |diff| with the method's shift {right:.2e}, opposite {opposite:.2e}, none {none:.2e} (values up to {scale:.2e})"
    );
    assert!(scale > 0.1, "the map is not empty ({scale})");
    assert!(right <= 1e-4 * scale.max(1.0), "the method's shift does not align the channels: {right}");
    assert!(opposite > 0.05 * scale && none > 0.05 * scale, "the test cannot fail: {opposite}, {none}");
}
