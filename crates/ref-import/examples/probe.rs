#![allow(clippy::unwrap_used)]
fn main() {
    for a in std::env::args().skip(1) {
        let t = std::time::Instant::now();
        let up = if a.ends_with(".obj") { ref_import::UpAxis::Z } else { ref_import::UpAxis::Y };
        match ref_import::load(std::path::Path::new(&a), &ref_import::ImportOptions { up, ..Default::default() }) {
            Ok(s) => {
                println!(
                    "{a}: {} meshes {} tris {} verts {:?} {:.2}s warn={:?}",
                    s.meshes.len(),
                    s.triangle_count(),
                    s.vertex_count(),
                    s.bounds(),
                    t.elapsed().as_secs_f64(),
                    s.warnings.iter().map(|w| &w.message).collect::<Vec<_>>()
                );
                if std::env::var("DUMP").is_ok() {
                    for m in &s.meshes {
                        println!(
                            "  {} mat {} tris {} pos {:?} uv {:?}",
                            m.name,
                            m.material,
                            m.triangles.len(),
                            &m.positions[..m.positions.len().min(4)],
                            m.uvs.as_ref().map(|u| &u[..u.len().min(4)])
                        );
                    }
                }
            }
            Err(e) => println!("{a}: ERROR {e}"),
        }
    }
}
