//! Checkpoint readers: the pickle subset, legacy and zip `.pth`, safetensors and `.npy`, as
//! `ref_weights::load` tells them apart by content.
#![no_main]
#[path = "common.rs"]
mod common;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("ck.pt", data);
    let _ = ref_weights::load(&path);
});
