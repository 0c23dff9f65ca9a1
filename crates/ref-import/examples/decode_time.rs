#![allow(clippy::unwrap_used)]
fn main() {
    let p = std::env::args().nth(1).unwrap();
    let b = std::fs::read(&p).unwrap();
    let t = std::time::Instant::now();
    let img = ref_import::decode_image("x", &b).unwrap();
    println!("decode {}x{} in {:.2}s", img.width, img.height, t.elapsed().as_secs_f64());
}
