//! The trained networks as the benchmark loads them: a checkpoint exported by `ref-train`
//! loads in `ref-nets` (ReF with its architecture from the metadata, the RoRD-style network
//! as an R2D2 network named `rord-style`) and computes what the training graph computes in
//! evaluation mode (BatchNorm on running statistics), to 1e-4; ReF's filters stay in the C8
//! steerable subspace, so 90-degree equivariance holds to float rounding, for fresh weights
//! and for the shipped trained ones (`weights/ref.safetensors`).

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Tensor, TensorData};
use ref_features::{FeatureExtractor, RgbImage};
use ref_nets::detect::ConfidenceNet;
use ref_nets::r2d2::R2d2Net;
use ref_nets::refnet::{RefArch, RefNet};
use ref_nets::{Method, NetConfig, NetExtractor};
use ref_train::equivariance::measure;
use ref_train::model::{Arch, Model, normalise_into, tensor_values};

/// A textured test image (sums of oriented sinusoids and a hashed speckle).
fn texture(w: u32, h: u32) -> RgbImage {
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (f64::from(x), f64::from(y));
            let hash = ((x.wrapping_mul(73_856_093) ^ y.wrapping_mul(19_349_663)) % 97) as f64 / 97.0;
            for c in 0..3 {
                let cf = f64::from(c);
                let v = 0.5
                    + 0.2 * (0.21 * xf + 0.13 * yf + cf).sin()
                    + 0.15 * (0.07 * xf - 0.29 * yf + 2.0 * cf).cos()
                    + 0.1 * ((xf - 90.0).hypot(yf - 70.0) * 0.3).sin()
                    + 0.05 * (hash - 0.5);
                data.push((v * 255.0).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    RgbImage { width: w, height: h, data }
}

/// ReF with 3x3 and with 5x5 filters (the `--kernel` option), on C4 and C16 (`--group`), with
/// three standard convolutions after pooling (`--post-convs`), and RoRD-style.
fn small_archs() -> [Arch; 6] {
    [
        Arch::Ref { fields: vec![2, 3, 4], dilations: vec![1, 2, 1], kernel: 3, group: 8, post_convs: 0 },
        Arch::Ref { fields: vec![2, 3], dilations: vec![1, 2], kernel: 5, group: 8, post_convs: 0 },
        Arch::Ref { fields: vec![2, 3], dilations: vec![1, 1], kernel: 3, group: 4, post_convs: 0 },
        Arch::Ref { fields: vec![1, 2], dilations: vec![1, 2], kernel: 3, group: 16, post_convs: 0 },
        Arch::Ref { fields: vec![2, 3], dilations: vec![1, 1], kernel: 3, group: 8, post_convs: 3 },
        Arch::RordStyle { mchan: 1, dim: 16 },
    ]
}

/// A model whose running statistics are those of a few training-mode passes.
fn warmed(arch: Arch, img: &RgbImage) -> Model {
    let mut m = Model::new(arch, 7).unwrap_or_else(|e| panic!("{e}"));
    let device = Device::flex().autodiff();
    let (w, h) = (img.width as usize, img.height as usize);
    for _ in 0..3 {
        let mut input = Vec::new();
        normalise_into(&img.data, &mut input, w * h);
        let x = Tensor::<4>::from_data(TensorData::new(input, [1, 3, h, w]), &device);
        let (_, stats) = m.forward(&m.leaves(&device), x, true);
        m.update_running(&stats).unwrap_or_else(|e| panic!("{e}"));
    }
    m
}

fn save(m: &Model, path: &Path) {
    let (tensors, meta) = m.export().unwrap_or_else(|e| panic!("{e}"));
    write_safetensors(path, &tensors, meta);
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn exported_checkpoints_compute_what_the_training_graph_computes() {
    let img = texture(40, 36);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    for arch in small_archs() {
        let m = warmed(arch.clone(), &img);
        let tag = match &arch {
            Arch::Ref { kernel, group, post_convs, .. } => format!("ref-k{kernel}-c{group}-p{post_convs}"),
            Arch::RordStyle { .. } => arch.name().to_string(),
        };
        let path = dir.path().join(format!("{tag}.safetensors"));
        save(&m, &path);
        let ck = ref_weights::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let net: Box<dyn ConfidenceNet> = match &arch {
            Arch::Ref { .. } => Box::new(
                RefNet::from_checkpoint(&ck, arch.ref_arch().unwrap_or_else(|| panic!("ReF")))
                    .unwrap_or_else(|e| panic!("{e}")),
            ),
            Arch::RordStyle { .. } => Box::new(R2d2Net::from_checkpoint(&ck).unwrap_or_else(|e| panic!("{e}"))),
        };
        let out = net.forward(&net.preprocess(&img)).unwrap_or_else(|e| panic!("{e}"));
        let device = Device::flex().autodiff();
        let (w, h) = (img.width as usize, img.height as usize);
        let mut input = Vec::new();
        normalise_into(&img.data, &mut input, w * h);
        let x = Tensor::<4>::from_data(TensorData::new(input, [1, 3, h, w]), &device);
        let (train, _) = m.forward(&m.leaves(&device), x, false);
        let flat = |t: Tensor<4>| tensor_values(&t.reshape([-1])).unwrap_or_else(|e| panic!("{e}"));
        for (name, ours, theirs) in [
            ("descriptors", flat(train.descriptors), &out.descriptors.data),
            ("reliability", flat(train.reliability), &out.reliability.data),
            ("repeatability", flat(train.repeatability), &out.repeatability.data),
        ] {
            let d = max_diff(&ours, theirs);
            eprintln!("{tag}: {name} max abs diff {d:.2e}");
            assert!(d <= 1e-4, "{tag}: {name} differs by {d} between training and inference");
        }
        // Through the benchmark's loader: the architecture comes from the file.
        let method = if matches!(arch, Arch::Ref { .. }) { Method::Ref } else { Method::Rord };
        let e = NetExtractor::load(method, &path, NetConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let want = if method == Method::Ref { "ref" } else { "rord-style" };
        assert_eq!(e.method(), want);
        assert_eq!(e.descriptor_dim(), m.dim());
        // The checkpoint's detection thresholds (0: by score rank) fill unset settings only.
        let thr = |c: &NetConfig| (c.pyramid.reliability_thr, c.pyramid.repeatability_thr);
        assert_eq!(thr(e.config()), (Some(0.0), Some(0.0)));
        let mut explicit = NetConfig::default();
        explicit.pyramid.reliability_thr = Some(0.7);
        let e2 = NetExtractor::load(method, &path, explicit).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(thr(e2.config()), (Some(0.7), Some(0.0)), "explicit settings win");
        assert_ne!(e2.fingerprint(), e.fingerprint(), "the resolved thresholds are in the fingerprint");
        // Without recorded thresholds: R2D2's; with a malformed one: an error naming the file.
        let (tensors, mut meta) = m.export().unwrap_or_else(|e| panic!("{e}"));
        meta.remove("reliability_thr");
        meta.remove("repeatability_thr");
        let bare = dir.path().join(format!("{tag}-bare.safetensors"));
        write_safetensors(&bare, &tensors, meta.clone());
        let e3 = NetExtractor::load(method, &bare, NetConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(thr(e3.config()), (Some(0.7), Some(0.7)));
        meta.insert("reliability_thr".into(), "high".into());
        let bad = dir.path().join(format!("{tag}-bad.safetensors"));
        write_safetensors(&bad, &tensors, meta);
        let err = match NetExtractor::load(method, &bad, NetConfig::default()) {
            Ok(_) => panic!("a malformed threshold loaded"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains("bad.safetensors") && err.contains("reliability_thr"), "{err}");
    }
}

fn ref_net_of(path: &Path) -> RefNet {
    let e = NetExtractor::load(Method::Ref, path, NetConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(e.method(), "ref");
    let ck = ref_weights::load(path).unwrap_or_else(|e| panic!("{e}"));
    let arch: RefArch = match ck.extra.get("ref_arch") {
        Some(ref_weights::Value::Str(s)) => serde_json::from_str(s).unwrap_or_else(|e| panic!("{e}")),
        _ => panic!("{}: no ref_arch metadata", path.display()),
    };
    RefNet::from_checkpoint(&ck, arch).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn ref_stays_exactly_equivariant_to_90_degrees() {
    let img = texture(150, 150);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let fresh = dir.path().join("ref.safetensors");
    save(&warmed(Arch::named("ref").unwrap_or_else(|| panic!("arch")), &img), &fresh);
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights/ref.safetensors");
    let mut nets = vec![("fresh weights", fresh)];
    // Every group whose elements include the quarter turn (`--group 4`, `16`): exact too.
    for group in [4, 16] {
        let path = dir.path().join(format!("ref-c{group}.safetensors"));
        save(
            &warmed(
                Arch::Ref { fields: vec![2, 2, 4], dilations: vec![1, 2, 1], kernel: 3, group, post_convs: 0 },
                &img,
            ),
            &path,
        );
        nets.push((if group == 4 { "fresh C4 weights" } else { "fresh C16 weights" }, path));
    }
    if shipped.is_file() {
        nets.push(("shipped weights", shipped));
    }
    // The ablation: standard convolutions after group pooling are not equivariant, and the
    // measurement shows it (the 90-degree error is far above rounding).
    let post = dir.path().join("ref-post3.safetensors");
    let post_arch = Arch::Ref { fields: vec![2, 2, 4], dilations: vec![1, 1, 1], kernel: 3, group: 8, post_convs: 3 };
    save(&warmed(post_arch, &img), &post);
    let e = measure(&ref_net_of(&post), &img, 96, 30.0).unwrap_or_else(|e| panic!("{e}"));
    eprintln!("fresh weights, 3 standard convolutions after pooling: {e:?}");
    assert!(e.rot90_max_abs > 1e-2, "standard convolutions after pooling stayed equivariant: {e:?}");
    // Its unpooled map is not its descriptor: refused, naming the file.
    let unpooled = NetConfig { ref_descriptors: ref_nets::refnet::RefDescriptors::Unpooled, ..NetConfig::default() };
    let err = NetExtractor::load(Method::Ref, &post, unpooled).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("ref-post3.safetensors") && err.contains("after group pooling"), "{err}");
    for (what, path) in nets {
        let net = ref_net_of(&path);
        let e = measure(&net, &img, 96, 30.0).unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{what}: {e:?}");
        assert!(e.rot90_max_abs <= 1e-5, "{what}: 90-degree error {}", e.rot90_max_abs);
        // 45 degrees is approximate; the test only checks the measurement is meaningful.
        assert!(e.rot45_centred_rel_mse.is_finite() && e.shift1_centred_rel_mse > 0.0, "{what}: {e:?}");
    }
}

use ref_testkit as shared;

/// The 45-degree figures next to e2cnn's random-init network (`../shared/golden/ref_c8`), all
/// on the same protocol: R2D2's test image (256x192), 128-pixel crops about its centre, a disc
/// of radius 40. Printed for docs/training.md; asserted: 90 degrees exact for all three, 45
/// degrees within a stated margin of e2cnn's network, and our measurement of e2cnn's network
/// equal to e2cnn's recorded one.
#[test]
fn equivariance_against_the_e2cnn_reference() {
    let Some(s) = shared::shared() else { return };
    let bytes = std::fs::read(s.join("golden/r2d2/input.png")).unwrap_or_else(|e| panic!("{e}"));
    let (w, h, data) = ref_dataset_format::image::decode_rgb8(&bytes).unwrap_or_else(|e| panic!("{e}"));
    let img = RgbImage::new(w, h, data).unwrap_or_else(|| panic!("bad image"));
    let ck = ref_weights::load(&s.join("golden/ref_c8/e2cnn_state_dict.pth")).unwrap_or_else(|e| panic!("{e}"));
    let golden = RefNet::from_checkpoint(&ck, RefArch::default()).unwrap_or_else(|e| panic!("{e}"));
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let fresh = dir.path().join("ref.safetensors");
    save(&warmed(Arch::named("ref").unwrap_or_else(|| panic!("arch")), &img), &fresh);
    // The recipe's network with every layer undilated (`--dilations 1,1,1,1,1`).
    let fresh_undilated = dir.path().join("ref-undilated.safetensors");
    let undilated =
        Arch::Ref { fields: vec![4, 4, 8, 8, 32], dilations: vec![1; 5], kernel: 3, group: 8, post_convs: 0 };
    save(&warmed(undilated, &img), &fresh_undilated);
    let mut nets: Vec<(&str, RefNet)> = vec![
        ("e2cnn random init (golden)", golden),
        ("ours, fresh init", ref_net_of(&fresh)),
        ("ours, fresh init, undilated", ref_net_of(&fresh_undilated)),
    ];
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights");
    for (what, file) in [
        ("ours, trained (weights/ref.safetensors)", "ref.safetensors"),
        ("ours, trained undilated (weights/ref-undilated.safetensors)", "ref-undilated.safetensors"),
        ("ours, C4 trained undilated (weights/ref-c4-undilated.safetensors)", "ref-c4-undilated.safetensors"),
        ("ours, C16 trained undilated (weights/ref-c16-undilated.safetensors)", "ref-c16-undilated.safetensors"),
    ] {
        if weights.join(file).is_file() {
            nets.push((what, ref_net_of(&weights.join(file))));
        }
    }
    // The C8 undilated network's other training seeds (issue 21: statistics over seeds), each
    // trained as `ref-undilated.safetensors` but for `--seed`.
    let seeds = weights.join("seeds");
    let mut seed_files: Vec<(String, PathBuf)> = std::fs::read_dir(&seeds)
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
                .map(|p| {
                    (
                        format!(
                            "ours, trained undilated, another seed (weights/seeds/{})",
                            p.file_name().unwrap_or_default().to_string_lossy()
                        ),
                        p,
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    seed_files.sort();
    let seed_labels: Vec<String> = seed_files.iter().map(|(w, _)| w.clone()).collect();
    for (what, path) in &seed_files {
        nets.push((what.as_str(), ref_net_of(path)));
    }
    // More trained networks to measure (docs/training.md's table), comma-separated.
    let extra = std::env::var("REF_EQUIVARIANCE_WEIGHTS").unwrap_or_default();
    let extra: Vec<String> = extra.split(',').filter(|p| !p.is_empty()).map(str::to_owned).collect();
    for path in &extra {
        nets.push((path.as_str(), ref_net_of(Path::new(path))));
    }
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(s.join("golden/ref_c8/equivariance_results.json")).unwrap_or_else(|e| panic!("{e}")),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let r = &json["rot"]["ReF_raw_theta45.0_r40"];
    let g = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k}"));
    let mut measured = std::collections::BTreeMap::new();
    for (what, net) in &nets {
        let e = measure(net, &img, 128, 40.0).unwrap_or_else(|e| panic!("{e}"));
        eprintln!(
            "| {what} | {:.1e} | {:.3} / {:.3} | {:.2} | {:.2} |",
            e.rot90_max_abs, e.rot45_cos_mean, e.rot45_cos_p05, e.rot45_centred_rel_mse, e.shift1_centred_rel_mse
        );
        assert!(e.rot90_max_abs <= 1e-5, "{what}: 90-degree error {}", e.rot90_max_abs);
        // 45 degrees is approximate for every C8 network on a pixel grid; ours (fewer fields,
        // the same dilations) is bounded by e2cnn's own random network on this protocol: a
        // centred relative error at most 1.6 times e2cnn's (0.94 there; ours 1.41 fresh, 1.14
        // trained when measured), and for the fresh init, whose weights are as random as
        // e2cnn's, a mean cosine within 0.03 of e2cnn's (0.924; ours 0.911).
        let bound = 1.6 * g("desc_centred_rel_mse");
        assert!(
            e.rot45_centred_rel_mse <= bound,
            "{what}: 45-degree centred relative error {:.3} above 1.6 x e2cnn's ({bound:.3})",
            e.rot45_centred_rel_mse
        );
        if what.starts_with("ours, fresh") {
            assert!(
                e.rot45_cos_mean >= g("desc_cos_mean") - 0.03,
                "{what}: 45-degree cosine mean {:.3} more than 0.03 below e2cnn's {:.3}",
                e.rot45_cos_mean,
                g("desc_cos_mean")
            );
        }
        if what.starts_with("e2cnn") {
            // Our measurement reproduces e2cnn's own figures for its network (their test used
            // the same 128-pixel window of the same imagery): cosines to 0.01 and 0.015,
            // errors to 0.05.
            for (name, ours, theirs, tol) in [
                ("cos mean", e.rot45_cos_mean, g("desc_cos_mean"), 0.01),
                ("cos p05", e.rot45_cos_p05, g("desc_cos_p05"), 0.015),
                ("centred rel. MSE", e.rot45_centred_rel_mse, g("desc_centred_rel_mse"), 0.05),
                ("1-px shift", e.shift1_centred_rel_mse, g("calib_centred_rel_mse_1px_shift"), 0.05),
            ] {
                assert!((ours - theirs).abs() <= tol, "e2cnn 45 degrees {name}: ours {ours:.3}, e2cnn's {theirs:.3}");
            }
        }
        measured.insert(*what, e);
    }
    // Undilated C8 layers make the trained network nearly equivariant at 45 degrees, whatever
    // the seed: a 45-degree turn moves its descriptors less than a 1-pixel shift does (seed 1:
    // 0.12 against 0.60; the dilated network: 1.14 against 0.31, which fails this).
    let undilated_c8 = std::iter::once("ours, trained undilated (weights/ref-undilated.safetensors)".to_owned())
        .chain(seed_labels.iter().cloned());
    for what in undilated_c8 {
        let Some(e) = measured.get(what.as_str()) else { continue };
        let (r, t) = (e.rot45_centred_rel_mse, e.shift1_centred_rel_mse);
        assert!(r < t, "{what}: 45-degree error {r:.3} not below its 1-pixel-shift error {t:.3}");
    }
    // The group-order ablation: C4 has no 45-degree element, so its trained network is far
    // from equivariant there, while C8's and C16's undilated networks (both containing the
    // eighth turn) are near it (measured 0.87 against 0.12 and 0.12): at least 3 times theirs.
    let of = |file: &str| {
        measured.iter().find(|(k, _)| k.ends_with(&format!("(weights/{file})"))).map(|(_, e)| e.rot45_centred_rel_mse)
    };
    if let Some(c4) = of("ref-c4-undilated.safetensors") {
        for other in ["ref-undilated.safetensors", "ref-c16-undilated.safetensors"] {
            let e = of(other).unwrap_or_else(|| panic!("{other} is shipped with the C4 network"));
            assert!(c4 >= 3.0 * e, "C4's 45-degree error {c4:.3} not at least 3 x {other}'s {e:.3}");
        }
    }
    // The post-pooling ablation: three standard convolutions after group pooling (`--post-convs
    // 3`, trained as the undilated C8 network is) lose the equivariance, at 90 degrees too.
    // Measured: 1.43 and 0.73 against C8's 0.12 (12 and 6 times); required: 3 times.
    const POST_BOUND: f64 = 3.0;
    let post = weights.join("ref-post3-undilated.safetensors");
    if post.is_file() {
        let e = measure(&ref_net_of(&post), &img, 128, 40.0).unwrap_or_else(|e| panic!("{e}"));
        eprintln!(
            "| ours, C8 trained undilated + 3 convolutions after pooling (weights/ref-post3-undilated.safetensors) \
             | {:.1e}; cosine {:.3}, centred rel. error {:.2} | {:.3} / {:.3} | {:.2} | {:.2} |",
            e.rot90_max_abs,
            e.rot90_cos_mean,
            e.rot90_centred_rel_mse,
            e.rot45_cos_mean,
            e.rot45_cos_p05,
            e.rot45_centred_rel_mse,
            e.shift1_centred_rel_mse
        );
        let c8 = of("ref-undilated.safetensors").unwrap_or_else(|| panic!("ref-undilated.safetensors is shipped"));
        assert!(e.rot90_max_abs > 1e-2, "convolutions after pooling stayed exact at 90 degrees: {e:?}");
        assert!(
            e.rot90_centred_rel_mse >= POST_BOUND * c8 && e.rot45_centred_rel_mse >= POST_BOUND * c8,
            "post-pooling errors {:.3} (90 degrees) and {:.3} (45) not both at least {POST_BOUND} x C8's 45-degree {c8:.3}",
            e.rot90_centred_rel_mse,
            e.rot45_centred_rel_mse
        );
    }
}

/// Writes a safetensors file.
fn write_safetensors(
    path: &std::path::Path,
    tensors: &[(String, ref_weights::Tensor)],
    meta: std::collections::BTreeMap<String, String>,
) {
    let bytes = ref_weights::encode_safetensors(path, tensors, Some(meta)).unwrap_or_else(|e| panic!("{e}"));
    ref_dataset_format::write_atomic(path, &bytes).unwrap_or_else(|e| panic!("{e}"));
}
