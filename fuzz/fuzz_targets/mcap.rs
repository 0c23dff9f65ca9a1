//! The MCAP verifier.
#![no_main]
#[path = "common.rs"]
mod common;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("m.mcap", data);
    let _ = ref_publish::mcap::verify_mcap(&path);
});
