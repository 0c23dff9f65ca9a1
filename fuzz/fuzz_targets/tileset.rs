//! 3D Tiles: the input is a `tileset.json`, a zero byte, then the content `c.b3dm` (b3dm, i3dm,
//! cmpt or glb, told apart by magic) it may name.
#![no_main]
#[path = "common.rs"]
mod common;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (json, content) = common::split(data);
    common::file("c.b3dm", content);
    let path = common::file("tileset.json", json);
    let _ = ref_tiles::load_tileset(&path, &ref_tiles::TilesOptions::default());
});
