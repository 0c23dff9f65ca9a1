//! Inputs the `hloc` fuzz target found (fuzz/fuzz_targets/hloc.rs), kept as regression tests.

use std::path::Path;

/// Reads a file as both kinds of hloc file, as the fuzz target does; what each step gave.
fn read_all(path: &Path) -> Vec<String> {
    let mut what = Vec::new();
    match ref_hloc::FeaturesFile::open(path) {
        Err(e) => what.push(format!("features: {e}")),
        Ok(f) => match f.names() {
            Err(e) => what.push(format!("names: {e}")),
            Ok(names) => {
                for n in names.iter().take(8) {
                    what.push(match f.read(n) {
                        Ok(x) => format!("{n}: {} keypoints", x.len()),
                        Err(e) => format!("{n}: {e}"),
                    });
                }
            }
        },
    }
    match ref_hloc::MatchesFile::open(path) {
        Err(e) => what.push(format!("matches: {e}")),
        Ok(m) => what.push(format!("matches: a.png/b.png {}", m.read("a.png", "b.png", 4096, 4096).is_ok())),
    }
    what
}

#[test]
fn a_damaged_features_file_that_leaks_inside_libhdf5_is_refused_with_the_group_named() {
    // A features.h5 of three images with mutated bytes. libhdf5 1.10 (C) leaks 4.6 KB on its
    // error path for it (LeakSanitizer in the fuzz build); our side must refuse the damage with
    // an error naming the file, never panic.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz-hloc-1.h5");
    let what = read_all(&path);
    eprintln!("{what:?}");
    assert!(!what.is_empty());
    // Measured: the first image reads (6 keypoints); the second's descriptors hold a NaN; the
    // third's `scores` lies past the end of the file.
    assert!(what.iter().any(|w| w.contains("group `00001.png`") && w.contains("NaN")), "{what:?}");
    assert!(what.iter().any(|w| w.contains("group `00002.png`") && w.contains("scores")), "{what:?}");
    assert!(what.iter().filter(|w| w.contains("fuzz-hloc-1.h5")).count() >= 2, "{what:?}");
}

#[test]
fn a_features_file_whose_size_field_makes_libhdf5_ask_for_16_eib_is_refused() {
    // libhdf5 1.10 reallocs (size_t)-2096 bytes for a damaged heap of this file: under the
    // fuzzer's AddressSanitizer that aborts; in a normal build the allocation fails and libhdf5
    // reports an error, which we pass on naming the file.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz-hloc-2.h5");
    let what = read_all(&path);
    eprintln!("{what:?}");
    // Measured: "group `00001.png`: H5Literate(): link iteration failed: image null after
    // H5MM_realloc()".
    assert!(what.iter().any(|w| w.contains("fuzz-hloc-2.h5") && w.contains("group `00001.png`")), "{what:?}");
}

#[test]
fn a_compact_dataset_without_its_bytes_is_refused_before_libhdf5_reads_from_null() {
    // The first image's `keypoints` is a compact dataset whose header declares 16 x 2 floats
    // but holds no bytes: libhdf5 1.10's H5Dread copied from a null pointer (SIGSEGV, in the
    // normal build too). The storage is now checked before any read.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz-hloc-3.h5");
    let what = read_all(&path);
    eprintln!("{what:?}");
    assert!(
        what.iter().any(|w| w.contains("group `00000.png`")
            && w.contains("`keypoints` declares 32 values of 4 bytes but stores 0 bytes")),
        "{what:?}"
    );
}

#[test]
fn the_metadata_walk_reads_a_good_file_and_names_what_is_damaged() {
    // What `ref-dataset` runs in a child before opening an h5 file (the files libhdf5 crashes on
    // are tested through the binary, tests/hloc.rs: here they would take the test down).
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let seen = ref_hloc::walk(&data.join("fuzz-hloc-1.h5")).unwrap_or_else(|e| panic!("{e}"));
    assert!(seen >= 3 * 6, "three image groups and their datasets: {seen}");
    let e = ref_hloc::walk(&data.join("fuzz-hloc-3.h5")).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("`keypoints` declares 32 values"), "{e}");
}
