//! hloc's exchange files: the input as an HDF5 file, read as `features.h5` (every image group
//! found, its shape checked and its arrays read) and as `matches.h5` (the pairs of those
//! names looked up both ways, checked and read). libhdf5 itself is C and not instrumented: the
//! fuzzer steers by the coverage of our reader and hdf5-metno, and catches what crashes.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("fuzz.h5", data);
    let mut names = Vec::new();
    if let Ok(f) = ref_hloc::FeaturesFile::open(&path) {
        names = f.names().unwrap_or_default();
        names.truncate(8);
        for n in &names {
            if f.shape(n).is_ok() {
                let _ = f.read(n);
            }
        }
    }
    // hloc's test names (and the fuzzer's own, if it made groups of them).
    names.extend(["a.png".to_string(), "b.png".to_string()]);
    if let Ok(m) = ref_hloc::MatchesFile::open(&path) {
        for a in &names {
            for b in &names {
                if m.check(a, b, 4096, 4096).is_ok() {
                    let _ = m.read(a, b, 4096, 4096);
                }
            }
        }
    }
});
