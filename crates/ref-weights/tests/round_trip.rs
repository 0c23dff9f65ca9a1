//! Writing and reading back: npy for every dtype it has, safetensors with metadata, and
//! byte-identical re-saves.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{save_safetensors, write_npy};
use proptest::prelude::*;
use ref_weights::{DType, Format, Tensor, Value, load, read_npy};

const NPY_DTYPES: [DType; 9] =
    [DType::F16, DType::F32, DType::F64, DType::I64, DType::I32, DType::I16, DType::I8, DType::U8, DType::Bool];

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
}

fn arb_tensor() -> impl Strategy<Value = Tensor> {
    (0..NPY_DTYPES.len(), prop::collection::vec(0usize..4, 0..4)).prop_flat_map(|(d, shape)| {
        let dtype = NPY_DTYPES[d];
        let n = shape.iter().product::<usize>() * dtype.size_bytes();
        prop::collection::vec(any::<u8>(), n).prop_map(move |mut bytes| {
            if dtype == DType::Bool {
                bytes.iter_mut().for_each(|b| *b &= 1);
            }
            Tensor::new(dtype, shape.clone(), bytes).unwrap_or_else(|e| panic!("{e}"))
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn npy_round_trips_every_dtype(t in arb_tensor()) {
        let dir = tmp();
        let path = dir.path().join("t.npy");
        write_npy(&path, &t).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let back = read_npy(&path).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(&back, &t);
        // And through `load`, as a one-tensor checkpoint named by the file stem.
        let ck = load(&path).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(ck.format, Format::Npy);
        prop_assert_eq!(ck.get("t"), Some(&t));
    }
}

#[test]
fn golden_npy_files_are_rewritten_byte_for_byte() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    let dir = tmp();
    let mut n = 0;
    for sub in ["golden/ref_c8/e2cnn_state_dict_flat", "golden/ref_c8/exported", "golden/d2net_rord", "golden/r2d2"] {
        let folder = shared.join(sub);
        let mut files: Vec<_> = std::fs::read_dir(&folder)
            .unwrap_or_else(|e| panic!("{}: {e}", folder.display()))
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "npy"))
            .collect();
        files.sort();
        for file in files {
            let t = read_npy(&file)?;
            let out = dir.path().join("copy.npy");
            write_npy(&out, &t)?;
            let (a, b) = (std::fs::read(&file), std::fs::read(&out));
            assert!(a.ok() == b.ok(), "{} is not rewritten identically", file.display());
            n += 1;
        }
    }
    assert!(n > 80, "only {n} golden npy files");
    Ok(())
}

fn sample() -> Result<Vec<(String, Tensor)>, ref_weights::Error> {
    Ok(vec![
        ("w".into(), Tensor::from_f32(vec![2, 2], &[1.0, -2.0, 3.5, 0.0])?),
        ("n".into(), Tensor::from_i64(vec![], &[1000])?),
        ("h".into(), Tensor::new(DType::BF16, vec![2], vec![0x80, 0x3f, 0x40, 0xc0])?),
        ("m".into(), Tensor::new(DType::Bool, vec![3], vec![1, 0, 1])?),
    ])
}

fn metadata() -> BTreeMap<String, String> {
    ["net", "format", "source", "a", "z"].iter().map(|k| (k.to_string(), format!("value of {k}"))).collect()
}

#[test]
fn safetensors_round_trip_and_deterministic_bytes() -> Result<(), ref_weights::Error> {
    let dir = tmp();
    let entries = sample()?;
    let (a, b) = (dir.path().join("a.safetensors"), dir.path().join("b.safetensors"));
    save_safetensors(&a, &entries, Some(metadata()))?;
    // Same tensors in another order, same metadata: the same bytes (several metadata keys, which
    // the safetensors crate would write in HashMap order).
    let mut shuffled = entries.clone();
    shuffled.reverse();
    save_safetensors(&b, &shuffled, Some(metadata()))?;
    assert!(std::fs::read(&a).ok() == std::fs::read(&b).ok(), "two saves differ");

    let ck = load(&a)?;
    assert_eq!(ck.format, Format::Safetensors);
    assert_eq!(ck.len(), entries.len());
    for (name, t) in &entries {
        assert_eq!(ck.get(name), Some(t), "{name}");
    }
    assert_eq!(ck.extra.len(), 5);
    assert_eq!(ck.extra.get("net"), Some(&Value::Str("value of net".into())));
    // A re-save of what was loaded is byte-identical too, and no temporary file is left behind.
    let c = dir.path().join("c.safetensors");
    save_safetensors(&c, ck.entries(), Some(metadata()))?;
    assert!(std::fs::read(&a).ok() == std::fs::read(&c).ok(), "re-save differs");
    let leftovers = std::fs::read_dir(dir.path()).map(|d| d.count()).unwrap_or(0);
    assert_eq!(leftovers, 3);
    Ok(())
}

#[test]
fn real_checkpoints_survive_safetensors_conversion() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    let dir = tmp();
    for src in ["golden/ref_c8/e2cnn_state_dict.pth", "weights/r2d2/r2d2_WASF_N16.pt"] {
        let ck = load(&shared.join(src))?;
        let meta: Option<BTreeMap<String, String>> =
            ck.extra.get("net").and_then(Value::as_str).map(|n| BTreeMap::from([("net".to_string(), n.to_string())]));
        let out = dir.path().join("converted.safetensors");
        save_safetensors(&out, ck.entries(), meta.clone())?;
        let back = load(&out)?;
        assert_eq!(back.len(), ck.len(), "{src}");
        for (name, t) in ck.iter() {
            assert_eq!(back.get(name), Some(t), "{src}: {name}");
        }
        assert_eq!(back.extra.get("net"), ck.extra.get("net"), "{src}");
        let again = dir.path().join("again.safetensors");
        save_safetensors(&again, back.entries(), meta)?;
        assert!(std::fs::read(&out).ok() == std::fs::read(&again).ok(), "{src}: re-save differs");
    }
    Ok(())
}

#[test]
fn bfloat16_cannot_be_written_as_npy() -> Result<(), ref_weights::Error> {
    let t = Tensor::new(DType::BF16, vec![1], vec![0x80, 0x3f])?;
    let dir = tmp();
    let path = dir.path().join("bf16.npy");
    let err = write_npy(&path, &t);
    assert!(matches!(err, Err(ref_weights::Error::DType { .. })), "{err:?}");
    assert!(!Path::new(&path).exists());
    Ok(())
}

#[test]
fn a_safetensors_header_length_starting_with_0x80_is_not_taken_for_a_pickle() -> Result<(), ref_weights::Error> {
    let dir = tmp();
    let path = dir.path().join("h.safetensors");
    let entries = sample()?;
    for pad in 0..256 {
        let meta = BTreeMap::from([("pad".to_string(), "x".repeat(pad))]);
        save_safetensors(&path, &entries, Some(meta))?;
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
        if bytes[0] == 0x80 {
            assert_eq!(load(&path)?.format, Format::Safetensors);
            return Ok(());
        }
    }
    panic!("no padding gave a header length with low byte 0x80");
}
