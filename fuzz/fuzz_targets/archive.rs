//! The `.tar.zst` verifier.
#![no_main]
#[path = "common.rs"]
mod common;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("a.tar.zst", data);
    let _ = ref_publish::archive::verify_archive(&path);
});
