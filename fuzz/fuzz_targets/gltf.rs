//! GLB container and glTF JSON with its accessors, buffers and images (embedded or data: URIs).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = ref_import::import_gltf_bytes(std::path::Path::new("fuzz.glb"), data);
});
