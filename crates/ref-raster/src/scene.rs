//! The scene as the rasteriser holds it: meshes split into spatially compact chunks (for
//! frustum culling), materials reduced to what shading needs, and textures with mip chains.

use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;
use ref_scene::{AlphaMode, Scene};

use crate::error::RasterError;
use crate::texture::MipTexture;

/// Target number of triangles per chunk: small enough that frustum culling is tight, large
/// enough that per-chunk work (bounds test, task spawn) stays negligible.
pub const CHUNK_TRIANGLES: usize = 4096;

/// A spatially compact piece of one mesh, with its own vertex arrays.
#[derive(Clone, Debug)]
pub(crate) struct Chunk {
    /// Index of the mesh in the source scene.
    pub mesh: u32,
    pub min: Vec3,
    pub max: Vec3,
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    pub colors: Option<Vec<Vec4>>,
    pub triangles: Vec<[u32; 3]>,
}

/// What shading needs of a material.
#[derive(Clone, Debug)]
pub(crate) struct ShadeMaterial {
    /// Linear RGBA factor.
    pub base: Vec4,
    /// Texture index, when the material has one and the mesh has UVs.
    pub texture: Option<u32>,
    /// Alpha cutoff of a MASK material.
    pub alpha_cutoff: Option<f32>,
    pub double_sided: bool,
    /// Lambert-shaded by the legacy per-vertex term of [`crate::render`] (untextured and
    /// not unlit).
    pub lit: bool,
    /// The glTF `KHR_materials_unlit` flag: never lit, not even by [`crate::render_lit`].
    pub unlit: bool,
}

/// Per source mesh: its material and how its draws are identified in the id buffers.
#[derive(Clone, Debug)]
pub(crate) struct DrawInfo {
    pub material: u32,
    /// Whether the mesh has UVs (a textured material on a mesh without UVs draws untextured).
    pub has_uvs: bool,
}

/// A scene prepared for rendering. Build it once, render it from any number of cameras.
#[derive(Clone, Debug)]
pub struct RasterScene {
    pub(crate) chunks: Vec<Chunk>,
    pub(crate) draws: Vec<DrawInfo>,
    pub(crate) materials: Vec<ShadeMaterial>,
    pub(crate) textures: Vec<MipTexture>,
    triangles: usize,
    /// Things that were handled with a fallback (a textured material on a mesh without UVs,
    /// blended materials drawn opaque), each naming the mesh or material.
    pub warnings: Vec<String>,
}

impl RasterScene {
    /// Prepares `scene`: checks indices, splits meshes into chunks and builds mip chains.
    pub fn new(scene: &Scene) -> Result<RasterScene, RasterError> {
        let mut warnings = Vec::new();
        for (i, image) in scene.images.iter().enumerate() {
            let need = image.width as usize * image.height as usize * image.format.channels();
            if image.width == 0 || image.height == 0 || image.pixels.len() != need {
                return Err(RasterError::Scene {
                    element: format!("image {i} '{}'", image.name),
                    problem: format!(
                        "{}x{} {:?} needs {need} bytes, has {}",
                        image.width,
                        image.height,
                        image.format,
                        image.pixels.len()
                    ),
                });
            }
        }
        for (i, t) in scene.textures.iter().enumerate() {
            if t.image as usize >= scene.images.len() {
                return Err(RasterError::Scene {
                    element: format!("texture {i} '{}'", t.name),
                    problem: format!("image {} does not exist ({} images)", t.image, scene.images.len()),
                });
            }
        }
        let textures: Vec<MipTexture> =
            scene.textures.par_iter().map(|t| MipTexture::new(&scene.images[t.image as usize], &t.sampler)).collect();
        let mut materials = Vec::with_capacity(scene.materials.len());
        for (i, m) in scene.materials.iter().enumerate() {
            let texture = match &m.base_color_texture {
                Some(r) if r.texture as usize >= textures.len() => {
                    return Err(RasterError::Scene {
                        element: format!("material {i} '{}'", m.name),
                        problem: format!("texture {} does not exist ({} textures)", r.texture, textures.len()),
                    });
                }
                Some(r) => Some(r.texture),
                None => None,
            };
            let alpha_cutoff = match m.alpha_mode {
                AlphaMode::Opaque => None,
                AlphaMode::Mask { cutoff } => Some(cutoff),
                AlphaMode::Blend => {
                    warnings.push(format!("material {i} '{}': alpha BLEND is drawn opaque", m.name));
                    None
                }
            };
            materials.push(ShadeMaterial {
                base: m.base_color_factor,
                texture,
                alpha_cutoff,
                double_sided: m.double_sided,
                lit: texture.is_none() && !m.unlit,
                unlit: m.unlit,
            });
        }
        let mut draws = Vec::with_capacity(scene.meshes.len());
        for (i, mesh) in scene.meshes.iter().enumerate() {
            let element = || format!("mesh {i} '{}'", mesh.name);
            if mesh.material as usize >= materials.len() {
                return Err(RasterError::Scene {
                    element: element(),
                    problem: format!("material {} does not exist ({} materials)", mesh.material, materials.len()),
                });
            }
            let n = mesh.positions.len();
            let lengths = [
                ("normals", mesh.normals.as_ref().map(Vec::len)),
                ("uvs", mesh.uvs.as_ref().map(Vec::len)),
                ("colors", mesh.colors.as_ref().map(Vec::len)),
            ];
            for (what, len) in lengths {
                if let Some(len) = len.filter(|&len| len != n) {
                    return Err(RasterError::Scene {
                        element: element(),
                        problem: format!("{len} {what} for {n} positions"),
                    });
                }
            }
            if let Some(t) = mesh.triangles.iter().find(|t| t.iter().any(|&v| v as usize >= n)) {
                return Err(RasterError::Scene {
                    element: element(),
                    problem: format!("triangle {t:?} refers past the {n} vertices"),
                });
            }
            if mesh.positions.iter().any(|p| !p.is_finite()) {
                return Err(RasterError::Scene { element: element(), problem: "non-finite vertex position".into() });
            }
            let has_uvs = mesh.uvs.is_some();
            if !has_uvs && materials[mesh.material as usize].texture.is_some() {
                warnings.push(format!("{}: textured material but no UVs, drawn untextured", element()));
            }
            draws.push(DrawInfo { material: mesh.material, has_uvs });
        }
        let chunks: Vec<Chunk> = scene
            .meshes
            .par_iter()
            .enumerate()
            .map(|(i, mesh)| {
                let mut order: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
                let mut leaves = Vec::new();
                let centroids = centroids(mesh);
                split(&centroids, &mut order[..], &mut leaves);
                leaves.into_iter().map(|tris| make_chunk(i as u32, mesh, tris)).collect::<Vec<_>>()
            })
            .flatten()
            .collect();
        let triangles = chunks.iter().map(|c| c.triangles.len()).sum();
        Ok(RasterScene { chunks, draws, materials, textures, triangles, warnings })
    }

    /// Triangles in the scene.
    pub fn triangle_count(&self) -> usize {
        self.triangles
    }

    /// Chunks the meshes were split into.
    pub fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    /// Bytes held by textures (all mip levels).
    pub fn texture_bytes(&self) -> usize {
        self.textures.iter().map(MipTexture::memory_bytes).sum()
    }

    /// Bounding box `(min, max)` of every chunk in the world frame; `None` for an empty scene.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut chunks = self.chunks.iter().filter(|c| !c.positions.is_empty());
        let first = chunks.next()?;
        Some(chunks.fold((first.min, first.max), |(lo, hi), c| (lo.min(c.min), hi.max(c.max))))
    }

    /// Whether a mesh's material discards fragments by alpha (MASK).
    #[inline]
    pub(crate) fn alpha_tested(&self, mesh: u32) -> bool {
        self.materials[self.draws[mesh as usize].material as usize].alpha_cutoff.is_some()
    }

    /// Material index of a scene mesh (for decoding id buffers).
    pub fn mesh_material(&self, mesh: u32) -> Option<u32> {
        self.draws.get(mesh as usize).map(|d| d.material)
    }
}

/// Centroid of every triangle of a mesh, computed once for [`split`].
fn centroids(mesh: &ref_scene::Mesh) -> Vec<Vec3> {
    let p = &mesh.positions;
    mesh.triangles.iter().map(|&[a, b, c]| (p[a as usize] + p[b as usize] + p[c as usize]) / 3.0).collect()
}

/// Splits triangle indices at the median centroid along the longest axis of their centroid
/// bounds until each piece holds at most [`CHUNK_TRIANGLES`]; leaves keep source order.
fn split<'a>(centroids: &[Vec3], tris: &'a mut [u32], leaves: &mut Vec<&'a mut [u32]>) {
    if tris.len() <= CHUNK_TRIANGLES {
        tris.sort_unstable();
        leaves.push(tris);
        return;
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &t in tris.iter() {
        let c = centroids[t as usize];
        lo = lo.min(c);
        hi = hi.max(c);
    }
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = tris.len() / 2;
    tris.select_nth_unstable_by(mid, |&a, &b| {
        centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis]).then(a.cmp(&b))
    });
    let (left, right) = tris.split_at_mut(mid);
    split(centroids, left, leaves);
    split(centroids, right, leaves);
}

fn make_chunk(mesh_index: u32, mesh: &ref_scene::Mesh, tris: &mut [u32]) -> Chunk {
    let mut remap = std::collections::HashMap::with_capacity(tris.len() * 2);
    let mut source = Vec::with_capacity(tris.len());
    let triangles: Vec<[u32; 3]> = tris
        .iter()
        .map(|&t| {
            mesh.triangles[t as usize].map(|v| {
                *remap.entry(v).or_insert_with(|| {
                    source.push(v as usize);
                    (source.len() - 1) as u32
                })
            })
        })
        .collect();
    let positions: Vec<Vec3> = source.iter().map(|&i| mesh.positions[i]).collect();
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in &positions {
        min = min.min(*p);
        max = max.max(*p);
    }
    Chunk {
        mesh: mesh_index,
        min,
        max,
        normals: gather(&mesh.normals, &source),
        uvs: gather(&mesh.uvs, &source),
        colors: gather(&mesh.colors, &source),
        positions,
        triangles,
    }
}

fn gather<T: Copy>(attr: &Option<Vec<T>>, source: &[usize]) -> Option<Vec<T>> {
    attr.as_ref().map(|a| source.iter().map(|&i| a[i]).collect())
}
