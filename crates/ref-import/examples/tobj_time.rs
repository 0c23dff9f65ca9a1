#![allow(clippy::unwrap_used)]
fn main() {
    let p = std::env::args().nth(1).unwrap();
    let t = std::time::Instant::now();
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    let (m, _) = tobj::load_obj(&p, &opts).unwrap();
    println!("tobj {} models {} idx in {:.2}s", m.len(), m[0].mesh.indices.len(), t.elapsed().as_secs_f64());
}
