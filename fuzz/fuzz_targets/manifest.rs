//! A dataset's `manifest.json`, with its entry-containment checks.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(m) = ref_dataset_format::manifest::Manifest::parse(data, std::path::Path::new("manifest.json")) {
        assert!(m.unsafe_entry().is_none(), "parse returned a manifest with an entry outside the dataset");
    }
});
