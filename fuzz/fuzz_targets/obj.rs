//! OBJ + MTL: the input is the OBJ text, a zero byte, then the MTL it names as `m.mtl`.
#![no_main]
#[path = "common.rs"]
mod common;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (obj, mtl) = common::split(data);
    common::file("m.mtl", mtl);
    let path = common::file("f.obj", obj);
    let _ = ref_import::load(&path, &ref_import::ImportOptions::default());
});
