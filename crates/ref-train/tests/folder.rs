//! Writing pairs to a folder: files, manifest, determinism across batch sizes and thread
//! counts, resuming, repairing and refusing a folder of another config.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{pair, small, source};
use ref_train::TrainError;
use ref_train::data::{MANIFEST, PairsManifest, WriteReport, decode_flow_npy, pair_file_names, write_pairs};

fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
}

/// Every file of a folder, by name.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{e}")) {
        let e = e.unwrap_or_else(|e| panic!("{e}"));
        let bytes = std::fs::read(e.path()).unwrap_or_else(|e| panic!("{e}"));
        out.insert(e.file_name().to_string_lossy().into_owned(), bytes);
    }
    out
}

#[test]
fn a_folder_holds_what_the_source_yields_and_resumes() {
    let src = source(small(), 21);
    let (one, two) = (tempdir(), tempdir());
    let report = write_pairs(&src, one.path(), 4, 1).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(report, WriteReport { written: 4, skipped: 0 });
    let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| write_pairs(&source(small(), 21), two.path(), 4, 0)).unwrap_or_else(|e| panic!("{e}"));
    let written = files(one.path());
    assert_eq!(written.len(), 4 * 4 + 1, "{:?}", written.keys().collect::<Vec<_>>());
    assert!(written == files(two.path()), "batch size or thread count changed the bytes");

    // The files are the pairs: PNGs decode to a and b, the npy to the flow.
    let manifest: PairsManifest = serde_json::from_slice(&written[MANIFEST]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((manifest.seed, manifest.pairs.len()), (21, 4));
    for i in 0..4u64 {
        let p = pair(&src, i);
        let [a, b, flow, info] = pair_file_names(i);
        let (w, h, rgb) = ref_dataset_format::image::decode_rgb8(&written[&a]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((w, h, rgb), (p.a.width, p.a.height, p.a.data.clone()));
        let (_, _, rgb) = ref_dataset_format::image::decode_rgb8(&written[&b]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rgb, p.b.data);
        let (w, h, f) = decode_flow_npy(&written[&flow]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((w, h), (96, 96));
        assert!(
            f.iter().zip(&p.flow).all(|(x, y)| x[0].to_bits() == y[0].to_bits() && x[1].to_bits() == y[1].to_bits())
        );
        let text = serde_json::to_string_pretty(&p.info).unwrap_or_else(|e| panic!("{e}")) + "\n";
        assert_eq!(written[&info], text.into_bytes());
        let record = &manifest.pairs[i as usize];
        assert_eq!((record.index, record.counts, record.rotated), (i, p.info.counts, false));
    }

    // A second run verifies and skips; a damaged file is redone; more pairs extend the folder.
    assert_eq!(write_pairs(&src, one.path(), 4, 0).ok(), Some(WriteReport { written: 0, skipped: 4 }));
    let victim = one.path().join(&pair_file_names(2)[1]);
    std::fs::write(&victim, b"damaged").unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_file(one.path().join(&pair_file_names(3)[2])).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(write_pairs(&src, one.path(), 5, 0).ok(), Some(WriteReport { written: 3, skipped: 2 }));
    let after = files(one.path());
    for (name, bytes) in &written {
        if name != MANIFEST {
            assert!(after.get(name) == Some(bytes), "{name} was not restored");
        }
    }
    // Resuming rewrote the manifest with the same bytes as a single run of 5 pairs.
    let three = tempdir();
    write_pairs(&src, three.path(), 5, 2).unwrap_or_else(|e| panic!("{e}"));
    assert!(files(three.path()) == after, "a resumed folder differs from one written in one go");
    assert!(after.contains_key(&pair_file_names(4)[0]));
    assert!(!after.keys().any(|k| k.ends_with(".tmp")), "temporary files left behind");
}

#[test]
fn a_folder_of_another_seed_or_config_is_refused() {
    let dir = tempdir();
    write_pairs(&source(small(), 1), dir.path(), 1, 0).unwrap_or_else(|e| panic!("{e}"));
    match write_pairs(&source(small(), 2), dir.path(), 1, 0) {
        Err(TrainError::Conflict { problem, .. }) => assert!(problem.contains("seed"), "{problem}"),
        other => panic!("expected a conflict, got {other:?}"),
    }
    let mut other = small();
    other.rendered.max_yaw_diff_deg = 5.0;
    match write_pairs(&source(other, 1), dir.path(), 1, 0) {
        Err(TrainError::Conflict { problem, .. }) => assert!(problem.contains("rendered"), "{problem}"),
        other => panic!("expected a conflict, got {other:?}"),
    }
}
