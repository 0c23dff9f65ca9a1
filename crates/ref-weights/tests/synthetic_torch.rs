//! Small hand-made torch checkpoints (pickle opcodes written one by one) for the cases the real
//! files do not cover: training-checkpoint junk beside the model, every storage type, strided and
//! shared views, untyped storages, legacy storage views.

mod common;

use common::{Pickle, f32_bytes, torch_legacy, torch_zip};
use ref_weights::{DType, Format, Value, load};

fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
    p
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
}

/// `{'model': OrderedDict(...), 'args': Namespace(lr=0.001), 'epoch_idx': 7,
///   'optimizer': {'state': {0: {'step': 3, 'exp_avg': <tensor>}}, 'param_groups': [{'lr': 0.001}]},
///   'train_loss_history': [0.5, 0.25]}`, like RoRD's `trainPT_ipr.py` saves.
fn rord_training_pickle() -> Vec<u8> {
    let mut p = Pickle::new();
    p.empty_dict().put(0).mark();
    p.str("model").ordered_dict().put(1).mark();
    // A transposed weight: storage 0 holds a 3x2 matrix, the tensor is its 2x3 transpose.
    p.str("conv.weight").tensor(("FloatStorage", "0", 6), 0, &[2, 3], &[1, 2]);
    // A bias wrapped as a Parameter, a view at offset 2 into storage 1.
    p.str("conv.bias").global("torch._utils", "_rebuild_parameter").mark();
    p.tensor(("FloatStorage", "1", 4), 2, &[2], &[1]).bool(true).ordered_dict().tuple().reduce();
    p.setitems();
    // OrderedDict's `_metadata` attribute, restored by BUILD.
    p.empty_dict().str("_metadata").ordered_dict().setitem().build();
    p.str("args").global("argparse", "Namespace").empty_tuple().raw(b"\x81");
    p.empty_dict().str("lr").float(0.001).setitem().build();
    p.str("epoch_idx").int(7);
    p.str("optimizer").empty_dict().mark();
    p.str("state").empty_dict().int(0).empty_dict().mark();
    p.str("step").int(3).str("exp_avg").tensor(("FloatStorage", "2", 2), 0, &[2], &[1]);
    p.setitems().setitem();
    p.str("param_groups").empty_list().empty_dict().str("lr").float(0.001).setitem().raw(b"a");
    p.setitems();
    p.str("train_loss_history").empty_list().mark().float(0.5).float(0.25).appends();
    p.setitems();
    p.stop()
}

#[test]
fn a_training_checkpoint_yields_its_model_tensors_and_plain_extras() -> Result<(), ref_weights::Error> {
    let dir = tmp();
    let storages = [
        ("0", f32_bytes(&[0., 1., 2., 3., 4., 5.])),
        ("1", f32_bytes(&[9., 9., 0.5, -0.5])),
        ("2", f32_bytes(&[7., 7.])),
    ];
    let path = write(&dir, "rord.pth", &torch_zip("checkpoint_epoch7", &rord_training_pickle(), &storages));
    let ck = load(&path)?;
    assert_eq!(ck.format, Format::TorchZip);
    assert_eq!(ck.names().collect::<Vec<_>>(), ["conv.weight", "conv.bias"]);
    // The transpose is copied out contiguously: [[0, 2, 4], [1, 3, 5]].
    let w = ck.require("conv.weight")?;
    assert_eq!((w.shape.clone(), w.to_f32()?), (vec![2, 3], vec![0., 2., 4., 1., 3., 5.]));
    assert_eq!(ck.require("conv.bias")?.to_f32()?, [0.5, -0.5]);
    assert_eq!(
        ck.extra.keys().map(String::as_str).collect::<Vec<_>>(),
        ["args", "epoch_idx", "optimizer", "train_loss_history"]
    );
    assert_eq!(ck.extra["args"], Value::Object { class: "argparse.Namespace".into() });
    assert_eq!(ck.extra["epoch_idx"], Value::Int(7));
    assert_eq!(ck.extra["train_loss_history"], Value::List(vec![Value::Float(0.5), Value::Float(0.25)]));
    // Optimizer state is plain data with its tensors opaque.
    let state = ck.extra["optimizer"].get("state");
    let Some(Value::Dict(per_param)) = state else { panic!("{state:?}") };
    assert_eq!(per_param[0].0, Value::Int(0));
    assert_eq!(per_param[0].1.get("exp_avg"), Some(&Value::Object { class: "torch.Tensor".into() }));
    assert_eq!(per_param[0].1.get("step"), Some(&Value::Int(3)));
    Ok(())
}

#[test]
fn every_storage_type_gives_its_dtype() -> Result<(), ref_weights::Error> {
    // (storage type, dtype, element bytes, expected values as f32)
    let cases: Vec<(&str, DType, Vec<u8>, Vec<f32>)> = vec![
        ("HalfStorage", DType::F16, vec![0x00, 0x3c, 0x00, 0xc0], vec![1.0, -2.0]),
        ("BFloat16Storage", DType::BF16, vec![0x80, 0x3f, 0x40, 0xc0], vec![1.0, -3.0]),
        ("DoubleStorage", DType::F64, [0.25f64, -4.0].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![0.25, -4.0]),
        ("LongStorage", DType::I64, [5i64, -6].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![5.0, -6.0]),
        ("IntStorage", DType::I32, [5i32, -6].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![5.0, -6.0]),
        ("ShortStorage", DType::I16, [5i16, -6].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![5.0, -6.0]),
        ("CharStorage", DType::I8, vec![5, 0xfa], vec![5.0, -6.0]),
        ("ByteStorage", DType::U8, vec![5, 250], vec![5.0, 250.0]),
        ("BoolStorage", DType::Bool, vec![1, 0], vec![1.0, 0.0]),
    ];
    let dir = tmp();
    let mut p = Pickle::new();
    p.empty_dict().mark();
    for (i, (ty, _, _, _)) in cases.iter().enumerate() {
        p.str(ty).tensor((ty, &i.to_string(), 2), 0, &[2], &[1]);
    }
    // torch >= 2 untyped storage: bytes, with the dtype given to _rebuild_tensor_v3.
    p.str("untyped").global("torch._utils", "_rebuild_tensor_v3").mark();
    p.storage("UntypedStorage", "u", "cpu", 12).int(1).ints(&[2]).ints(&[1]).bool(false).ordered_dict();
    p.global("torch", "float32").tuple().reduce();
    p.setitems();
    let mut storages: Vec<(String, Vec<u8>)> =
        cases.iter().enumerate().map(|(i, (_, _, bytes, _))| (i.to_string(), bytes.clone())).collect();
    storages.push(("u".into(), f32_bytes(&[1.0, 2.0, 3.0])));
    let storages: Vec<(&str, Vec<u8>)> = storages.iter().map(|(k, b)| (k.as_str(), b.clone())).collect();
    let path = write(&dir, "dtypes.pt", &torch_zip("any_name", &p.stop(), &storages));
    let ck = load(&path)?;
    for (ty, dtype, _, values) in &cases {
        let t = ck.require(ty)?;
        assert_eq!((t.dtype, t.to_f32()?), (*dtype, values.clone()), "{ty}");
    }
    let u = ck.require("untyped")?;
    assert_eq!((u.dtype, u.to_f32()?), (DType::F32, vec![2.0, 3.0]));
    Ok(())
}

#[test]
fn legacy_files_with_cuda_storages_shared_views_and_storage_views() -> Result<(), ref_weights::Error> {
    let mut p = Pickle::new();
    p.empty_dict().mark().str("state_dict").ordered_dict().mark();
    // Two views into one CUDA storage, at offsets 0 and 3.
    for (name, offset) in [("a", 0), ("b", 3)] {
        p.str(name).global("torch._utils", "_rebuild_tensor_v2").mark();
        p.storage("FloatStorage", "s0", "cuda:0", 6).int(offset).ints(&[3]).ints(&[1]).bool(false).ordered_dict();
        p.tuple().reduce();
    }
    // Old-style storage view ('storage', type, root, location, size, (view_key, offset, view_size)):
    // elements 2..4 of the root storage "s1".
    p.str("v").global("torch._utils", "_rebuild_tensor").mark();
    p.mark().str("storage").global("torch", "LongStorage").str("s1").str("cpu").int(5);
    p.mark().str("view").int(2).int(2).tuple().tuple().raw(b"Q");
    p.int(0).ints(&[2]).ints(&[1]).tuple().reduce();
    p.setitems().setitems();
    let main = p.stop();
    let longs: Vec<u8> = [10i64, 11, 12, 13, 14].iter().flat_map(|v| v.to_le_bytes()).collect();
    let file = torch_legacy(&main, &[("s0", 6, f32_bytes(&[0., 1., 2., 3., 4., 5.])), ("s1", 5, longs)]);
    let dir = tmp();
    let path = write(&dir, "legacy.pt", &file);
    let ck = load(&path)?;
    assert_eq!(ck.format, Format::TorchLegacy);
    assert_eq!(ck.require("a")?.to_f32()?, [0., 1., 2.]);
    assert_eq!(ck.require("b")?.to_f32()?, [3., 4., 5.]);
    assert_eq!(ck.require("v")?.to_i64()?, [12, 13]);
    Ok(())
}
