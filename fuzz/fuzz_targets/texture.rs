//! Texture decoding (PNG, JPEG) with our size and memory limits.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = ref_import::decode_image("fuzz", data);
});
