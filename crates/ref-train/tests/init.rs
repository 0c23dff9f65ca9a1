//! Fine-tuning's starting point (`ref-dataset train --init`): a checkpoint's architecture is
//! read from the file, and its parameters and BatchNorm statistics are read back into a fresh
//! training model exactly; the official R2D2 checkpoint becomes a RoRD-style model that computes
//! what the benchmark's R2D2 computes from the original file.

use std::path::Path;

use ref_features::RgbImage;
use ref_nets::detect::ConfidenceNet;
use ref_nets::r2d2::R2d2Net;
use ref_train::model::{Arch, Model};
use ref_train::train::InitFrom;

fn archs() -> [Arch; 4] {
    [
        Arch::Ref { fields: vec![2, 3, 4], dilations: vec![1, 2, 1], kernel: 3, group: 8, post_convs: 0 },
        Arch::Ref { fields: vec![2, 3], dilations: vec![1, 1], kernel: 3, group: 4, post_convs: 2 },
        Arch::RordStyle { mchan: 1, dim: 16 },
        Arch::RordStyle { mchan: 2, dim: 32 },
    ]
}

/// Running statistics that are not the fresh 0 and 1, so reading them back is visible.
fn perturbed(arch: Arch, seed: u64) -> Model {
    let mut m = Model::new(arch, seed).unwrap_or_else(|e| panic!("{e}"));
    for (i, r) in m.running.iter_mut().enumerate() {
        for (j, (mean, var)) in r.mean.iter_mut().zip(r.var.iter_mut()).enumerate() {
            *mean = 0.01 * (i * 31 + j) as f32 - 0.2;
            *var = 0.5 + 0.003 * (i * 17 + j) as f32;
        }
    }
    m
}

fn save(m: &Model, path: &Path) {
    let (tensors, meta) = m.export().unwrap_or_else(|e| panic!("{e}"));
    let bytes = ref_weights::encode_safetensors(path, &tensors, Some(meta)).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn an_exported_checkpoint_is_read_back_exactly_and_names_its_architecture() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    for (k, arch) in archs().into_iter().enumerate() {
        let source = perturbed(arch.clone(), 7);
        let path = dir.path().join(format!("a{k}.safetensors"));
        save(&source, &path);
        let (init, found) = InitFrom::read(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(found, arch, "the file's architecture");
        assert_eq!(init.sha256.len(), 64);
        let ck = ref_weights::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut fresh = Model::new(arch.clone(), 99).unwrap_or_else(|e| panic!("{e}"));
        // Negative control: another seed's weights and fresh statistics differ before loading.
        assert_ne!(fresh.params.values, source.params.values, "{arch:?}");
        assert_ne!(fresh.running, source.running, "{arch:?}");
        let n = fresh.load_weights(&ck).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(fresh.params.values, source.params.values, "{arch:?}: parameters");
        assert_eq!(fresh.running, source.running, "{arch:?}: BatchNorm statistics");
        let stats: usize = source.running.iter().map(|r| r.mean.len() * 2).sum();
        assert_eq!(n, source.params.count() + stats);
    }
    // Another architecture's file: one error naming the file and the tensor.
    let path = dir.path().join("a2.safetensors");
    let ck = ref_weights::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut other = Model::new(Arch::RordStyle { mchan: 2, dim: 16 }, 1).unwrap_or_else(|e| panic!("{e}"));
    let before = other.params.clone();
    let err = other.load_weights(&ck).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("a2.safetensors") && err.contains("ops.0.weight") && err.contains("shape"), "{err}");
    assert_eq!(other.params, before, "nothing is half-read");
    // A file without an architecture entry is refused, naming it.
    let (tensors, mut meta) = perturbed(archs()[2].clone(), 1).export().unwrap_or_else(|e| panic!("{e}"));
    meta.remove("net");
    let bare = dir.path().join("bare.safetensors");
    let bytes = ref_weights::encode_safetensors(&bare, &tensors, Some(meta)).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&bare, bytes).unwrap_or_else(|e| panic!("{e}"));
    let err = InitFrom::read(&bare).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("bare.safetensors") && err.contains("which network"), "{err}");
}

fn texture(w: u32, h: u32) -> RgbImage {
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3u32 {
                let v = 128.0
                    + 60.0 * ((0.23 * x as f32 + 0.11 * y as f32 + c as f32).sin())
                    + 40.0 * ((0.05 * x as f32 - 0.31 * y as f32).cos());
                data.push(v.round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    RgbImage { width: w, height: h, data }
}

#[test]
fn the_official_r2d2_checkpoint_starts_a_rord_style_run() {
    let Some(shared) = ref_testkit::shared() else { return };
    let official = shared.join("weights/r2d2/r2d2_WASF_N16.pt");
    let (_, arch) = InitFrom::read(&official).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(arch, Arch::RordStyle { mchan: 4, dim: 128 }, "R2D2's published network");
    let ck = ref_weights::load(&official).unwrap_or_else(|e| panic!("{e}"));
    let mut m = Model::new(arch, 1).unwrap_or_else(|e| panic!("{e}"));
    m.load_weights(&ck).unwrap_or_else(|e| panic!("{e}"));
    // Exported again, it computes what the original file computes, to the bit.
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = dir.path().join("r2d2-as-rord-style.safetensors");
    save(&m, &path);
    let ours = R2d2Net::from_checkpoint(&ref_weights::load(&path).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    let theirs = R2d2Net::from_checkpoint(&ck).unwrap_or_else(|e| panic!("{e}"));
    let img = texture(48, 40);
    let (a, b) = (
        ours.forward(&ours.preprocess(&img)).unwrap_or_else(|e| panic!("{e}")),
        theirs.forward(&theirs.preprocess(&img)).unwrap_or_else(|e| panic!("{e}")),
    );
    assert_eq!(a.descriptors.data, b.descriptors.data);
    assert_eq!(a.reliability.data, b.reliability.data);
    assert_eq!(a.repeatability.data, b.repeatability.data);
    // The fast variant is not a network training builds: refused, naming the file.
    let fast = shared.join("weights/r2d2/faster2d2_WASF_N16.pt");
    let err = InitFrom::read(&fast).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("faster2d2_WASF_N16.pt") && err.contains("Quad_L2Net_ConfCFS"), "{err}");
}
