//! The four official R2D2 checkpoints (legacy torch format) from `../shared/weights/r2d2/`.

mod common;

use ref_weights::{DType, Format, Value, load};

/// Conv weights and biases only: everything but BatchNorm running stats and `num_batches_tracked`
/// (BatchNorm is affine=False in R2D2, so it has no learnable tensors).
fn learnable(name: &str) -> bool {
    !(name.ends_with("running_mean") || name.ends_with("running_var") || name.ends_with("num_batches_tracked"))
}

#[test]
fn official_r2d2_checkpoints_load_with_the_documented_counts() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    // (file, `net`, learnable parameters as ../shared/weights/README.md states, `module.` prefix)
    let cases = [
        ("r2d2_WASF_N16.pt", "Quad_L2Net_ConfCFS()", 484_387, true),
        ("r2d2_WAF_N16.pt", "Quad_L2Net_ConfCFS()", 484_387, true),
        ("r2d2_WASF_N8_big.pt", "Quad_L2Net_ConfCFS(mchan=6)", 1_038_899, true),
        ("faster2d2_WASF_N16.pt", "Fast_Quad_L2Net_ConfCFS()", 484_387, false),
    ];
    for (file, net, params, prefixed) in cases {
        let path = shared.join("weights/r2d2").join(file);
        let ck = load(&path)?;
        assert_eq!(ck.format, Format::TorchLegacy, "{file}");
        assert_eq!(ck.len(), 46, "{file}");
        assert_eq!(ck.extra.get("net"), Some(&Value::Str(net.into())), "{file}");
        assert_eq!(ck.names().all(|n| n.starts_with("module.")), prefixed, "{file}");
        let total: usize = ck.iter().filter(|(n, _)| learnable(n)).map(|(_, t)| t.numel()).sum();
        assert_eq!(total, params, "{file}");

        let ck = ck.strip_prefix("module.");
        let w = ck.require("ops.0.weight")?;
        assert_eq!((w.dtype, w.shape[1..].to_vec()), (DType::F32, vec![3, 3, 3]), "{file}");
        let values = w.to_f32()?;
        assert!(values.iter().all(|v| v.is_finite()) && values.iter().any(|&v| v != 0.0), "{file}");
        if file == "r2d2_WASF_N16.pt" {
            // Read independently with Python's `struct` from the storage the pickle names.
            let want = [-0.07452793419361115f64, -0.09201367944478989, -0.06478434056043625].map(|v| v as f32);
            assert_eq!(values[..3], want);
        }
        // BatchNorm running variances are positive; num_batches_tracked is a 0-d int64.
        assert!(ck.require("ops.1.running_var")?.to_f32()?.iter().all(|&v| v > 0.0), "{file}");
        let nbt = ck.require("ops.1.num_batches_tracked")?;
        assert_eq!((nbt.dtype, nbt.shape.len(), nbt.to_i64()?.len()), (DType::I64, 0, 1), "{file}");
        assert_eq!(ck.require("clf.weight")?.shape[..2], [2, 128], "{file}");
        assert_eq!(ck.require("sal.bias")?.shape, [1], "{file}");
    }
    Ok(())
}

#[test]
fn faster2d2_cuda_storages_and_training_extras() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    // Its storages were saved from `cuda:0`; the bytes are the same. Beside `net` and
    // `state_dict` it holds `training_losses` (a list of defaultdicts of float lists) and `git`.
    let ck = load(&shared.join("weights/r2d2/faster2d2_WASF_N16.pt"))?;
    assert_eq!(ck.extra.keys().map(String::as_str).collect::<Vec<_>>(), ["git", "net", "training_losses"]);
    let Some(Value::List(losses)) = ck.extra.get("training_losses") else { panic!("no training_losses") };
    let first = losses.first().and_then(|d| d.get("loss_reliability"));
    assert!(matches!(first, Some(Value::List(v)) if v.first().and_then(Value::as_float).is_some()));
    let Some(Value::List(git)) = ck.extra.get("git") else { panic!("no git") };
    assert!(git.first().and_then(Value::as_str).is_some_and(|s| s.starts_with("commit ")));
    // The fast network's 2x2 dilated convs.
    assert_eq!(ck.require("ops.19.weight")?.shape, [128, 128, 2, 2]);
    Ok(())
}
