//! Weights with a NaN are refused at load, naming the file and the tensor (such a network
//! would detect nothing and silently score zero).

use ref_nets::{Method, NetConfig, NetExtractor};
use ref_weights::{DType, Tensor};

#[test]
fn a_nan_weight_is_refused_with_the_tensor_named() {
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights/ref.safetensors");
    let ck = ref_weights::load(&shipped).unwrap_or_else(|e| panic!("{e}"));
    assert!(NetExtractor::load(Method::Ref, &shipped, NetConfig::default()).is_ok(), "the shipped weights load");
    let mut entries = ck.entries().to_vec();
    let (name, t) = entries.iter_mut().find(|(_, t)| t.dtype == DType::F32).unwrap_or_else(|| panic!("no f32 tensor"));
    let mut bytes = t.data_bytes().to_vec();
    bytes[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
    *t = Tensor::new(DType::F32, t.shape.clone(), bytes).unwrap_or_else(|e| panic!("{e}"));
    let name = name.clone();
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let bad = dir.path().join("nan.safetensors");
    let metadata = ck.extra.iter().filter_map(|(k, v)| v.as_str().map(|s| (k.clone(), s.to_owned()))).collect();
    let file = ref_weights::encode_safetensors(&bad, &entries, Some(metadata)).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&bad, file).unwrap_or_else(|e| panic!("{e}"));
    let e =
        NetExtractor::load(Method::Ref, &bad, NetConfig::default()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("nan.safetensors") && e.contains(&name) && e.contains("not finite"), "{e}");
}
