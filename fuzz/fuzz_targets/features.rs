//! Feature files (safetensors with our header, checksum and image hash).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = ref_features::file::from_bytes(std::path::Path::new("fuzz.safetensors"), data);
});
