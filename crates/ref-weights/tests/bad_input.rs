//! Bad input gives an error that names the file, and nothing in a pickle ever runs.

mod common;

use std::path::{Path, PathBuf};

use common::{Pickle, f32_bytes, torch_legacy, torch_zip};
use ref_weights::{Error, load};

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
}

fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
    p
}

/// Loads `path`, expects an error whose message starts with the path, and returns it.
fn fails(path: &Path) -> Error {
    match load(path) {
        Ok(ck) => panic!("{} loaded ({} tensors)", path.display(), ck.len()),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with(&path.display().to_string()), "error does not name the file: {msg}");
            e
        }
    }
}

/// `{'state_dict': os.system('touch <marker>')}`: a REDUCE of a forbidden global.
fn os_system_pickle(marker: &Path) -> Vec<u8> {
    let mut p = Pickle::new();
    p.empty_dict().str("state_dict").global("os", "system");
    p.str(&format!("touch {}", marker.display())).raw(b"\x85").reduce().setitem();
    p.stop()
}

#[test]
fn forbidden_globals_are_refused_and_nothing_runs() {
    let dir = tmp();
    let marker = dir.path().join("pwned");
    let pkl = os_system_pickle(&marker);
    let zip = write(&dir, "evil.pth", &torch_zip("evil", &pkl, &[]));
    match fails(&zip) {
        Error::UnsupportedPickle { what, stream, offset, .. } => {
            assert!(what.contains("os.system"), "{what}");
            assert_eq!(stream, "evil/data.pkl");
            assert_eq!(offset, 18, "PROTO (2 bytes), EMPTY_DICT (1), BINUNICODE 'state_dict' (15), then GLOBAL");
        }
        other => panic!("{other}"),
    }
    let legacy = write(&dir, "evil.pt", &torch_legacy(&pkl, &[]));
    assert!(matches!(fails(&legacy), Error::UnsupportedPickle { what, .. } if what.contains("os.system")));
    // Protocol 4 spelling: STACK_GLOBAL of builtins.exec.
    let exec = b"\x80\x04\x8c\x08builtins\x8c\x04exec\x93\x8c\x12import os; os.abort()\x85R.";
    let path = write(&dir, "exec.pth", &torch_zip("x", exec, &[]));
    assert!(matches!(fails(&path), Error::UnsupportedPickle { what, .. } if what.contains("builtins.exec")));
    assert!(!marker.exists(), "the payload ran");
}

#[test]
fn truncated_checkpoints_are_errors() -> Result<(), Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    let dir = tmp();
    let legacy = std::fs::read(shared.join("weights/r2d2/r2d2_WASF_N16.pt")).unwrap_or_else(|e| panic!("{e}"));
    // Inside the main pickle, inside the storage key list, inside the last storage.
    for cut in [3000, 6500, legacy.len() - 100] {
        let path = write(&dir, &format!("r2d2_cut{cut}.pt"), &legacy[..cut]);
        let e = fails(&path);
        assert!(matches!(e, Error::Format { ref reason, .. } if reason.contains("truncated")), "cut at {cut}: {e}");
    }
    let zip = std::fs::read(shared.join("golden/ref_c8/e2cnn_state_dict.pth")).unwrap_or_else(|e| panic!("{e}"));
    let path = write(&dir, "e2cnn_half.pth", &zip[..zip.len() / 2]);
    assert!(matches!(fails(&path), Error::Format { .. }));
    Ok(())
}

#[test]
fn random_empty_and_missing_files_are_errors() {
    let dir = tmp();
    // Deterministic pseudo-random bytes (a 64-bit LCG).
    let mut x = 0x2545_f491_4f6c_dd1d_u64;
    let noise: Vec<u8> = (0..4096)
        .map(|_| {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (x >> 56) as u8
        })
        .collect();
    let random = write(&dir, "random.pth", &noise);
    assert!(matches!(fails(&random), Error::Format { reason, .. } if reason.contains("not a checkpoint")));
    let empty = write(&dir, "empty.safetensors", b"");
    assert!(matches!(fails(&empty), Error::Format { .. }));
    let missing = dir.path().join("missing.pth");
    assert!(matches!(fails(&missing), Error::Io { .. }));
    // A plain pickle (no torch magic number) and an empty directory.
    let plain = write(&dir, "plain.pkl", b"\x80\x02}q\x00.");
    assert!(matches!(fails(&plain), Error::Format { reason, .. } if reason.contains("magic")));
    let empty_dir = dir.path().join("empty_dir");
    std::fs::create_dir(&empty_dir).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(fails(&empty_dir), Error::Format { .. }));
}

#[test]
fn inconsistent_torch_files_are_errors() {
    let dir = tmp();
    let one_tensor = |numel: usize, size: usize| {
        let mut p = Pickle::new();
        p.empty_dict().str("w").tensor(("FloatStorage", "0", numel), 0, &[size], &[1]).setitem();
        p.stop()
    };
    // The zip lacks the storage member.
    let path = write(&dir, "no_storage.pth", &torch_zip("a", &one_tensor(4, 4), &[]));
    assert!(matches!(fails(&path), Error::Format { reason, .. } if reason.contains("a/data/0")));
    // The view reaches past the storage.
    let path = write(&dir, "short.pth", &torch_zip("a", &one_tensor(4, 8), &[("0", f32_bytes(&[0.0; 4]))]));
    assert!(matches!(fails(&path), Error::Shape { name, .. } if name == "w"));
    // The legacy storage's element count disagrees with its persistent id.
    let path = write(&dir, "count.pt", &torch_legacy(&one_tensor(4, 4), &[("0", 3, f32_bytes(&[0.0; 3]))]));
    assert!(matches!(fails(&path), Error::Format { reason, .. } if reason.contains("elements")));
    // A whole pickled model (an instance at the top) is not a state dict.
    let mut p = Pickle::new();
    p.global("models.r2d2", "Quad_L2Net").empty_tuple().raw(b"\x81").empty_dict().build();
    let path = write(&dir, "model.pth", &torch_zip("m", &p.stop(), &[]));
    assert!(matches!(fails(&path), Error::Format { reason, .. } if reason.contains("models.r2d2.Quad_L2Net")));
    // An unknown opcode names its offset.
    let path = write(&dir, "opcode.pth", &torch_zip("m", b"\x80\x02}\xff.", &[]));
    assert!(matches!(fails(&path), Error::UnsupportedPickle { offset: 3, .. }));
}
