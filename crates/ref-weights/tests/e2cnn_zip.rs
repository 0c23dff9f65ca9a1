//! The e2cnn C8 state dict (torch zip format) against its flat `.npy` dump, bit for bit.

mod common;

use std::path::Path;

use ref_weights::{DType, Format, load, read_npy};

/// `(file, key, dtype, shape)` rows of `index.tsv`.
fn index(dir: &Path) -> Vec<(String, String, String, String)> {
    let text = std::fs::read_to_string(dir.join("index.tsv")).unwrap_or_else(|e| panic!("{e}"));
    text.lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            (c[0].to_string(), c[1].to_string(), c[2].to_string(), c[3].to_string())
        })
        .collect()
}

#[test]
fn e2cnn_state_dict_matches_the_flat_dump_bitwise() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    let golden = shared.join("golden/ref_c8");
    let ck = load(&golden.join("e2cnn_state_dict.pth"))?;
    assert_eq!(ck.format, Format::TorchZip);
    assert_eq!(ck.len(), 56);
    assert!(ck.extra.is_empty(), "{:?}", ck.extra);
    let flat = golden.join("e2cnn_state_dict_flat");
    let rows = index(&flat);
    assert_eq!(rows.len(), 56);
    // Insertion order is the index order.
    assert_eq!(ck.names().collect::<Vec<_>>(), rows.iter().map(|r| r.1.as_str()).collect::<Vec<_>>());
    let mut int64 = 0;
    for (file, key, dtype, shape) in &rows {
        let t = ck.require(key)?;
        let want = read_npy(&flat.join(file))?;
        assert_eq!(t.dtype.name(), dtype, "{key}");
        assert_eq!(format!("{:?}", t.shape), *shape, "{key}");
        assert_eq!((t.dtype, &t.shape), (want.dtype, &want.shape), "{key}");
        assert!(t.data_bytes() == want.data_bytes(), "{key}: bytes differ");
        int64 += usize::from(t.dtype == DType::I64);
    }
    // body.*.indices_8 (5), body.*.num_batches_tracked (5), pool.{in,out}_indices_8 (2).
    assert_eq!(int64, 12);
    let nbt = ck.require("body.1.batch_norm_[8].num_batches_tracked")?;
    assert_eq!((nbt.shape.len(), nbt.to_i64()?), (0, vec![1000]));
    assert_eq!(
        ck.require("body.0._basisexpansion.block_expansion_('irrep_0', 'regular').sampled_basis")?.shape,
        [6, 8, 1, 9]
    );
    Ok(())
}

#[test]
fn the_flat_directory_loads_with_the_exact_keys_of_its_index() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    let golden = shared.join("golden/ref_c8");
    let dir = load(&golden.join("e2cnn_state_dict_flat"))?;
    assert_eq!(dir.format, Format::NpyDir);
    let pth = load(&golden.join("e2cnn_state_dict.pth"))?;
    assert_eq!(dir.entries(), pth.entries());
    Ok(())
}
