//! OBJ + MTL export of a scene (positions, UVs, normals; one `usemtl` group per mesh; base
//! colour textures written beside it as PNG or JPEG). Used to hand scenes to tools that only
//! read OBJ, and to make large photogrammetry-like test scenes.

use crate::UpAxis;
use ref_scene::{PixelFormat, Scene};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why an OBJ could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ObjExportError {
    /// Writing a file failed.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A texture could not be encoded.
    #[error("{path}: cannot encode texture: {problem}")]
    Image {
        /// The texture file.
        path: PathBuf,
        /// What went wrong.
        problem: String,
    },
}

/// OBJ export settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjExportOptions {
    /// The up axis of the written file (`Z` inverts the importer's `(x, y, z) -> (x, z, -y)`).
    pub up: UpAxis,
    /// JPEG quality for textures; `None` writes PNG.
    pub jpeg_quality: Option<u8>,
}

impl Default for ObjExportOptions {
    fn default() -> Self {
        Self { up: UpAxis::Y, jpeg_quality: Some(90) }
    }
}

/// Writes `path` (`.obj`), its `.mtl` and one image per texture next to it.
pub fn write_obj(scene: &Scene, path: &Path, options: &ObjExportOptions) -> Result<(), ObjExportError> {
    let io = |p: &Path| {
        let p = p.to_owned();
        move |source| ObjExportError::Io { path: p, source }
    };
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".to_owned());
    let ext = if options.jpeg_quality.is_some() { "jpg" } else { "png" };

    // Textures.
    let mut texture_files = Vec::new();
    for (i, t) in scene.textures.iter().enumerate() {
        let file = format!("{stem}_{i}.{ext}");
        let target = dir.join(&file);
        let Some(img) = scene.images.get(t.image as usize) else { continue };
        let color = match img.format {
            PixelFormat::Rgb8 => image::ExtendedColorType::Rgb8,
            PixelFormat::Rgba8 => image::ExtendedColorType::Rgba8,
        };
        let out = std::fs::File::create(&target).map_err(io(&target))?;
        let mut w = BufWriter::new(out);
        let encoded = match options.jpeg_quality {
            Some(q) => {
                use image::ImageEncoder as _;
                let rgb: Vec<u8>;
                let (pixels, color) = if img.format == PixelFormat::Rgba8 {
                    rgb = img.pixels.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
                    (&rgb[..], image::ExtendedColorType::Rgb8)
                } else {
                    (&img.pixels[..], color)
                };
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut w, q)
                    .write_image(pixels, img.width, img.height, color)
            }
            None => {
                use image::ImageEncoder as _;
                image::codecs::png::PngEncoder::new(&mut w).write_image(&img.pixels, img.width, img.height, color)
            }
        };
        encoded.map_err(|e| ObjExportError::Image { path: target.clone(), problem: e.to_string() })?;
        w.flush().map_err(io(&target))?;
        texture_files.push(file);
    }

    // Materials.
    let mtl_path = dir.join(format!("{stem}.mtl"));
    let mut mtl = BufWriter::new(std::fs::File::create(&mtl_path).map_err(io(&mtl_path))?);
    let lin_to_srgb = |c: f32| if c <= 0.003_130_8 { c * 12.92 } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    for (i, m) in scene.materials.iter().enumerate() {
        let f = m.base_color_factor;
        writeln!(mtl, "newmtl m{i}").map_err(io(&mtl_path))?;
        writeln!(mtl, "Kd {} {} {}", lin_to_srgb(f.x), lin_to_srgb(f.y), lin_to_srgb(f.z)).map_err(io(&mtl_path))?;
        writeln!(mtl, "d {}", f.w).map_err(io(&mtl_path))?;
        if let Some(file) = m.base_color_texture.as_ref().and_then(|t| texture_files.get(t.texture as usize)) {
            writeln!(mtl, "map_Kd {file}").map_err(io(&mtl_path))?;
        }
    }
    mtl.flush().map_err(io(&mtl_path))?;

    // Geometry. OBJ indices are global and 1-based.
    let mut obj = BufWriter::with_capacity(1 << 20, std::fs::File::create(path).map_err(io(path))?);
    let up = |v: glam::Vec3| match options.up {
        UpAxis::Y => v,
        UpAxis::Z => glam::Vec3::new(v.x, -v.z, v.y),
    };
    writeln!(obj, "# written by ref-dataset\nmtllib {stem}.mtl").map_err(io(path))?;
    let (mut base_v, mut base_t, mut base_n) = (1usize, 1usize, 1usize);
    for m in &scene.meshes {
        writeln!(obj, "o {}\nusemtl m{}", m.name.replace(char::is_whitespace, "_"), m.material).map_err(io(path))?;
        for p in &m.positions {
            let p = up(*p);
            writeln!(obj, "v {} {} {}", p.x, p.y, p.z).map_err(io(path))?;
        }
        if let Some(uvs) = &m.uvs {
            for t in uvs {
                writeln!(obj, "vt {} {}", t.x, 1.0 - t.y).map_err(io(path))?;
            }
        }
        if let Some(normals) = &m.normals {
            for n in normals {
                let n = up(*n);
                writeln!(obj, "vn {} {} {}", n.x, n.y, n.z).map_err(io(path))?;
            }
        }
        let (has_t, has_n) = (m.uvs.is_some(), m.normals.is_some());
        for t in &m.triangles {
            obj.write_all(b"f").map_err(io(path))?;
            for &i in t {
                let i = i as usize;
                match (has_t, has_n) {
                    (false, false) => write!(obj, " {}", base_v + i),
                    (true, false) => write!(obj, " {}/{}", base_v + i, base_t + i),
                    (false, true) => write!(obj, " {}//{}", base_v + i, base_n + i),
                    (true, true) => write!(obj, " {}/{}/{}", base_v + i, base_t + i, base_n + i),
                }
                .map_err(io(path))?;
            }
            obj.write_all(b"\n").map_err(io(path))?;
        }
        base_v += m.positions.len();
        base_t += m.uvs.as_ref().map_or(0, Vec::len);
        base_n += m.normals.as_ref().map_or(0, Vec::len);
    }
    obj.flush().map_err(io(path))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ImportOptions, load};
    use glam::{Vec2, Vec3, Vec4};
    use ref_scene::{Image, Material, Mesh, Texture, TextureRef};

    fn quad() -> Scene {
        let mut s = Scene::default();
        s.images.push(Image { name: "t".into(), width: 2, height: 2, format: PixelFormat::Rgb8, pixels: vec![10; 12] });
        s.textures.push(Texture { name: "t".into(), image: 0, sampler: Default::default() });
        s.materials.push(Material {
            base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
            base_color_factor: Vec4::ONE,
            ..Material::default()
        });
        s.push_mesh(Mesh {
            positions: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, -1.0),
                Vec3::new(0.0, 0.0, -1.0),
            ],
            uvs: Some(vec![Vec2::new(0.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0), Vec2::new(0.0, 0.0)]),
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Mesh::default()
        });
        s
    }

    #[test]
    fn obj_round_trip_in_both_up_axes() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let scene = quad();
        for up in [UpAxis::Y, UpAxis::Z] {
            let path = dir.path().join(format!("q{up:?}.obj"));
            write_obj(&scene, &path, &ObjExportOptions { up, jpeg_quality: None }).unwrap_or_else(|e| panic!("{e}"));
            let back = load(&path, &ImportOptions { up, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(back.triangle_count(), 2);
            let m = &back.meshes[0];
            for (a, b) in m.positions.iter().zip(&scene.meshes[0].positions) {
                assert!(a.distance(*b) < 1e-6, "{up:?}: {a} vs {b}");
            }
            assert_eq!(m.uvs, scene.meshes[0].uvs);
            assert_eq!(back.images[0].pixels, scene.images[0].pixels);
            assert!(back.materials[m.material as usize].unlit, "textured OBJ materials import unlit");
        }
    }
}
