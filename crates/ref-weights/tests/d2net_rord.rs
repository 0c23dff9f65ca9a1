//! The RoRD-format D2-Net checkpoint whose ten conv weights are views into ONE shared storage at
//! different storage offsets (`../shared/golden/d2net_rord/README.md`).

mod common;

use std::io::Read;

use ref_weights::{DType, Format, load};

/// `(model.N, [cout, cin], storage offset)` from the README.
const LAYERS: [(usize, [usize; 2], usize); 10] = [
    (0, [64, 3], 71372),
    (2, [64, 64], 63449),
    (5, [128, 64], 55512),
    (7, [128, 128], 47581),
    (10, [256, 128], 39648),
    (12, [256, 256], 31717),
    (14, [256, 256], 23786),
    (17, [512, 256], 15851),
    (19, [512, 512], 7919),
    (21, [512, 512], 0),
];

/// The raw shared storage, read straight from the archive member.
fn shared_storage(path: &std::path::Path) -> Vec<f32> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{e}"));
    let mut zip = zip::ZipArchive::new(file).unwrap_or_else(|e| panic!("{e}"));
    let mut member = zip.by_name("d2net_rord_random/data/0").unwrap_or_else(|e| panic!("{e}"));
    let mut bytes = Vec::new();
    member.read_to_end(&mut bytes).unwrap_or_else(|e| panic!("{e}"));
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

#[test]
fn shared_storage_offsets_are_honoured() -> Result<(), ref_weights::Error> {
    let Some(shared) = common::shared() else { return Ok(()) };
    let path = shared.join("golden/d2net_rord/d2net_rord_random.pth");
    let ck = load(&path)?;
    assert_eq!(ck.format, Format::TorchZip);
    assert_eq!(ck.len(), 20);
    assert!(ck.extra.is_empty(), "{:?}", ck.extra);
    let names: Vec<String> = LAYERS
        .iter()
        .flat_map(|(n, _, _)| ["weight", "bias"].map(|p| format!("dense_feature_extraction.model.{n}.{p}")))
        .collect();
    assert_eq!(ck.names().collect::<Vec<_>>(), names);

    let storage = shared_storage(&path);
    assert_eq!(storage.len(), 2_367_215);
    for (n, [cout, cin], offset) in LAYERS {
        let w = ck.require(&format!("dense_feature_extraction.model.{n}.weight"))?;
        assert_eq!((w.dtype, w.shape.clone()), (DType::F32, vec![cout, cin, 3, 3]), "model.{n}");
        let values = w.to_f32()?;
        assert_eq!(values[0], storage[offset], "model.{n}: first element");
        assert!(values == storage[offset..offset + values.len()], "model.{n}: the view at offset {offset}");
        if offset > 0 {
            // A reader that assumed offset 0 would read other values.
            assert!(values != storage[..values.len()], "model.{n}: offset not honoured");
        }
        let b = ck.require(&format!("dense_feature_extraction.model.{n}.bias"))?;
        assert_eq!(b.shape, [cout], "model.{n}.bias");
        assert!(b.to_f32()?.iter().all(|v| v.is_finite()));
    }
    Ok(())
}
