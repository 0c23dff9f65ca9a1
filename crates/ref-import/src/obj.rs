//! Wavefront OBJ + MTL import through `tobj`: polygons triangulated, one vertex per distinct
//! (position, uv, normal) triple, `map_Kd` textures decoded in parallel, the up axis converted.
//!
//! OBJ texture coordinates have `v` up (origin bottom-left); glTF's, and so the scene's, have
//! `v` down, so `v' = 1 - v`. Vertex colours (`v x y z r g b`) are display (sRGB) values and
//! are converted to linear.

use crate::{ImportError, ImportOptions, UpAxis, decode::decode_image};
use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;
use ref_scene::{Image, Material, Mesh, Sampler, Scene, Texture, TextureRef, Warning, WarningKind};
use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// How OBJ materials are shaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjMaterialMode {
    /// Textured materials are unlit (photogrammetry textures already contain the lighting);
    /// untextured ones are lit with their `Kd` colour.
    #[default]
    Auto,
    /// Every material is lit.
    Lit,
    /// Every material is unlit.
    Unlit,
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

fn convert(up: UpAxis, x: f32, y: f32, z: f32) -> Vec3 {
    match up {
        UpAxis::Y => Vec3::new(x, y, z),
        UpAxis::Z => Vec3::new(x, z, -y),
    }
}

/// Where a `map_Kd` file is: next to the MTL that names it, else next to the OBJ. `map_Kd`
/// may carry options before the file name (`-s 1 1 1 file.jpg`); the name is the last token.
fn texture_path(mtl_dirs: &[PathBuf], obj_dir: &Path, map_kd: &str) -> PathBuf {
    let file = map_kd.split_whitespace().last().unwrap_or(map_kd);
    let candidates: Vec<PathBuf> =
        mtl_dirs.iter().map(|d| d.join(file)).chain(std::iter::once(obj_dir.join(file))).collect();
    candidates.iter().find(|p| p.exists()).cloned().unwrap_or_else(|| candidates[0].clone())
}

fn read_texture(obj_path: &Path, file: &Path) -> Result<Image, ImportError> {
    let label = file.display().to_string();
    let bytes =
        ref_files::read_regular(file, ref_files::MAX_TEXTURE_FILE_BYTES).map_err(|source| ImportError::Image {
            path: obj_path.to_owned(),
            image: label.clone(),
            problem: format!("cannot read texture file: {source}"),
        })?;
    decode_image(&label, &bytes).map_err(|problem| ImportError::Image {
        path: obj_path.to_owned(),
        image: label,
        problem,
    })
}

/// Adds to `out` the `map_Kd` files of the MTL `name` (relative to `dir`), best effort: an MTL
/// that is not a readable regular file adds nothing (the main path reports it).
fn mtllib_textures(dir: &Path, name: &str, out: &mut Vec<PathBuf>) {
    let mtl = dir.join(name.trim());
    if ref_files::regular_file(&mtl, ref_files::MAX_SCENE_FILE_BYTES).is_err() {
        return;
    }
    let Ok((materials, _)) = tobj::load_mtl(&mtl) else { return };
    let mtl_dir = [mtl.parent().unwrap_or(dir).to_owned()];
    for m in materials {
        if let Some(map_kd) = &m.diffuse_texture {
            let f = texture_path(&mtl_dir, dir, map_kd);
            if !out.contains(&f) {
                out.push(f);
            }
        }
    }
}

/// Decodes the textures of the `mtllib`s named in the first 64 KiB of the OBJ (where exporters
/// put them), so that decoding overlaps with parsing. Best effort: anything it misses or fails
/// on is read again, and reported, by the main path.
fn prefetch_textures(obj_path: &Path, dir: &Path) -> BTreeMap<PathBuf, Image> {
    use std::io::Read as _;
    let mut head = Vec::new();
    let Ok(file) = ref_files::open_regular(obj_path, u64::MAX) else { return BTreeMap::new() };
    if file.take(64 * 1024).read_to_end(&mut head).is_err() {
        return BTreeMap::new();
    }
    let text = String::from_utf8_lossy(&head);
    let mut files = Vec::new();
    for line in text.lines() {
        let Some(name) = line.trim_start().strip_prefix("mtllib ") else { continue };
        mtllib_textures(dir, name, &mut files);
    }
    files.into_par_iter().filter_map(|f| read_texture(obj_path, &f).ok().map(|img| (f, img))).collect()
}

/// What sets an OBJ tile's ground metres per texel, read without decoding anything: the area
/// of its horizontal extent (from its `v` lines, `up` the vertical axis), m^2, and the pixel
/// count of the `map_Kd` textures its `mtllib`s name (from the image headers). `None` when it
/// has no vertices or no readable texture.
pub(crate) fn texel_area_and_pixels(path: &Path, up: crate::UpAxis) -> Option<(f64, f64)> {
    use std::io::BufRead as _;
    let dir = path.parent().unwrap_or(Path::new("."));
    ref_files::regular_file(path, ref_files::MAX_SCENE_FILE_BYTES).ok()?;
    let file = std::fs::File::open(path).ok()?;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut textures = Vec::new();
    for line in std::io::BufReader::new(file).lines() {
        let line = line.ok()?;
        let line = line.trim_start();
        if let Some(v) = line.strip_prefix("v ") {
            let c: Vec<f64> = v.split_whitespace().take(3).filter_map(|t| t.parse().ok()).collect();
            if let [x, y, z] = c[..] {
                let h = match up {
                    crate::UpAxis::Y => [x, z],
                    crate::UpAxis::Z => [x, y],
                };
                for k in 0..2 {
                    lo[k] = lo[k].min(h[k]);
                    hi[k] = hi[k].max(h[k]);
                }
            }
        } else if let Some(name) = line.strip_prefix("mtllib ") {
            mtllib_textures(dir, name, &mut textures);
        }
    }
    let pixels: f64 = textures
        .iter()
        .filter_map(|f| image::ImageReader::open(f).ok()?.with_guessed_format().ok()?.into_dimensions().ok())
        .map(|(w, h)| f64::from(w) * f64::from(h))
        .sum();
    let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
    (pixels > 0.0 && area.is_finite() && area > 0.0).then_some((area, pixels))
}

pub fn import(path: &Path, options: &ImportOptions) -> Result<Scene, ImportError> {
    ref_files::regular_file(path, ref_files::MAX_SCENE_FILE_BYTES).map_err(|e| ImportError::io(path, e))?;
    let file = std::fs::File::open(path).map_err(|e| ImportError::io(path, e))?;
    let mut reader = BufReader::with_capacity(1 << 20, file);
    let dir = path.parent().unwrap_or_else(|| Path::new(".")).to_owned();
    // tobj's material callback cannot return our error, so failures are recorded here.
    let mtl_error: Mutex<Option<ImportError>> = Mutex::new(None);
    let mtl_dirs: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    let load_options =
        tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    // The textures (often one large JPEG atlas) are decoded while the OBJ text is parsed.
    let (prefetched, loaded) = rayon::join(
        || prefetch_textures(path, &dir),
        || {
            tobj::load_obj_buf(&mut reader, &load_options, |mtl: &Path| {
                let full = dir.join(mtl);
                let result = ref_files::regular_file(&full, ref_files::MAX_SCENE_FILE_BYTES)
                    .and_then(|_| std::fs::File::open(&full))
                    .map_err(|source| ImportError::Reference {
                        path: path.to_owned(),
                        element: format!("mtllib {}", mtl.display()),
                        file: full.clone(),
                        source,
                    })
                    .and_then(|f| {
                        tobj::load_mtl_buf(&mut BufReader::new(f)).map_err(|e| ImportError::Malformed {
                            path: full.clone(),
                            problem: format!("MTL parse error (library of {}): {e}", path.display()),
                        })
                    });
                match result {
                    Ok(m) => {
                        if let Ok(mut dirs) = mtl_dirs.lock() {
                            dirs.push(full.parent().unwrap_or(&dir).to_owned());
                        }
                        Ok(m)
                    }
                    Err(e) => {
                        if let Ok(mut slot) = mtl_error.lock() {
                            slot.get_or_insert(e);
                        }
                        Err(tobj::LoadError::OpenFileFailed)
                    }
                }
            })
        },
    );
    if let Some(e) = mtl_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let (models, materials) = loaded
        .map_err(|e| ImportError::Malformed { path: path.to_owned(), problem: format!("OBJ parse error: {e}") })?;
    let obj_materials =
        materials.map_err(|e| ImportError::Malformed { path: path.to_owned(), problem: format!("MTL error: {e}") })?;
    let mtl_dirs = mtl_dirs.into_inner().unwrap_or_default();

    // Materials and their textures (deduplicated by resolved path, in first-use order).
    let mut texture_of: BTreeMap<PathBuf, u32> = BTreeMap::new();
    let mut texture_files: Vec<PathBuf> = Vec::new();
    let mut scene = Scene::default();
    let mut warnings = Vec::new();
    for m in &obj_materials {
        let texture = match &m.diffuse_texture {
            Some(name) => {
                let resolved = texture_path(&mtl_dirs, &dir, name);
                let next = texture_files.len() as u32;
                let t = *texture_of.entry(resolved.clone()).or_insert_with(|| {
                    texture_files.push(resolved);
                    next
                });
                Some(TextureRef { texture: t, tex_coord: 0, transform: None })
            }
            None => None,
        };
        let unlit = match options.obj_materials {
            ObjMaterialMode::Auto => texture.is_some(),
            ObjMaterialMode::Lit => false,
            ObjMaterialMode::Unlit => true,
        };
        // With a photo texture the texture is shown as is; `Kd` then usually holds an
        // exporter default (0.8 grey) that would only darken it.
        let kd = match (&texture, m.diffuse) {
            (None, Some(kd)) => Vec3::from_array(kd).map(srgb_to_linear),
            _ => Vec3::ONE,
        };
        let alpha = m.dissolve.unwrap_or(1.0);
        scene.materials.push(Material {
            name: m.name.clone(),
            base_color_factor: kd.extend(alpha),
            base_color_texture: texture,
            double_sided: true,
            unlit,
            ..Material::default()
        });
    }
    let default_material = scene.materials.len() as u32;
    scene.materials.push(Material { double_sided: true, ..Material::default() });

    let prefetched = Mutex::new(prefetched);
    scene.images = texture_files
        .par_iter()
        .map(|file| match prefetched.lock().ok().and_then(|mut p| p.remove(file)) {
            Some(image) => Ok(image),
            None => read_texture(path, file),
        })
        .collect::<Result<Vec<_>, _>>()?;
    scene.textures = texture_files
        .iter()
        .enumerate()
        .map(|(i, f)| Texture {
            name: f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            image: i as u32,
            sampler: Sampler::default(),
        })
        .collect();

    let up = options.up;
    let mut dropped = 0usize;
    for model in models {
        let m = model.mesh;
        let material = match m.material_id {
            Some(id) if id < obj_materials.len() => id as u32,
            _ => default_material,
        };
        let positions: Vec<Vec3> = m.positions.chunks_exact(3).map(|p| convert(up, p[0], p[1], p[2])).collect();
        let n = positions.len();
        let textured = scene.materials[material as usize].base_color_texture.is_some();
        let uvs = (textured && m.texcoords.len() == 2 * n)
            .then(|| m.texcoords.chunks_exact(2).map(|t| Vec2::new(t[0], 1.0 - t[1])).collect());
        if textured && uvs.is_none() {
            warnings.push(Warning {
                kind: WarningKind::MaterialFallback,
                message: format!("object '{}' uses a textured material but has no texture coordinates", model.name),
            });
        }
        let normals = (m.normals.len() == 3 * n)
            .then(|| m.normals.chunks_exact(3).map(|v| convert(up, v[0], v[1], v[2]).normalize_or_zero()).collect());
        let colors = (m.vertex_color.len() == 3 * n).then(|| {
            m.vertex_color
                .chunks_exact(3)
                .map(|c| Vec4::new(srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2]), 1.0))
                .collect()
        });
        let mut triangles = Vec::with_capacity(m.indices.len() / 3);
        for (t, c) in m.indices.chunks_exact(3).enumerate() {
            if let Some(&bad) = c.iter().find(|&&i| i as usize >= n) {
                return Err(ImportError::invalid(
                    path,
                    format!("object '{}' face {t}", model.name),
                    format!("vertex {bad} out of range"),
                ));
            }
            if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] {
                dropped += 1;
                continue;
            }
            triangles.push([c[0], c[1], c[2]]);
        }
        if triangles.is_empty() {
            continue; // e.g. an `o`/`g` group that only held points or lines
        }
        scene.push_mesh(Mesh { id: 0, name: model.name, material, positions, normals, uvs, colors, triangles });
    }
    if dropped > 0 {
        warnings.push(Warning {
            kind: WarningKind::DroppedGeometry,
            message: format!("dropped {dropped} index-degenerate triangle(s)"),
        });
    }
    scene.warnings = warnings;
    scene.validate_import().map_err(|source| ImportError::Scene { path: path.to_owned(), source })?;
    Ok(scene)
}
