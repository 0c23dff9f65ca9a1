//! The scene as the rasteriser holds it: meshes split into spatially compact chunks (for
//! frustum culling), materials reduced to what shading needs, and textures with mip chains.

use std::sync::Arc;

use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;
use ref_scene::{AlphaMode, Scene};

use crate::error::RasterError;
use crate::texture::MipTexture;

/// Target number of triangles per chunk: small enough that frustum culling is tight, large
/// enough that per-chunk work (bounds test, task spawn) stays negligible.
pub const CHUNK_TRIANGLES: usize = 4096;

/// A spatially compact piece of one mesh: the mesh's index and its geometry, shared between
/// the scenes [`RasterScene::compose`] builds from it.
#[derive(Clone, Debug)]
pub(crate) struct Chunk {
    /// Index of the mesh in the source scene.
    pub mesh: u32,
    geometry: Arc<ChunkGeometry>,
}

impl std::ops::Deref for Chunk {
    type Target = ChunkGeometry;
    fn deref(&self) -> &ChunkGeometry {
        &self.geometry
    }
}

/// A chunk's own vertex arrays and bounds.
#[derive(Debug)]
pub(crate) struct ChunkGeometry {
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

/// A prepared part of a larger scene, for [`RasterScene::compose`]: the part and where its
/// meshes and materials start in the whole scene's numbering.
#[derive(Clone, Copy, Debug)]
pub struct ComposePart<'a> {
    /// The part, prepared on its own.
    pub scene: &'a RasterScene,
    /// Index of its first mesh in the whole scene.
    pub mesh_base: u32,
    /// Index of its first material in the whole scene.
    pub material_base: u32,
}

/// A scene prepared for rendering. Build it once, render it from any number of cameras.
#[derive(Clone, Debug)]
pub struct RasterScene {
    pub(crate) chunks: Vec<Chunk>,
    pub(crate) draws: Vec<DrawInfo>,
    pub(crate) materials: Vec<ShadeMaterial>,
    pub(crate) textures: Vec<Arc<MipTexture>>,
    triangles: usize,
    /// Bounds reported by [`RasterScene::bounds`] when set (a composed part of a larger scene
    /// reports the whole scene's).
    bounds: Option<(Vec3, Vec3)>,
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
        let textures: Vec<Arc<MipTexture>> = scene
            .textures
            .par_iter()
            .map(|t| Arc::new(MipTexture::new(&scene.images[t.image as usize], &t.sampler)))
            .collect();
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
        Ok(RasterScene { chunks, draws, materials, textures, triangles, bounds: None, warnings })
    }

    /// One scene made of prepared parts of a larger scene, sharing their geometry and
    /// textures (nothing is copied but per-mesh and per-material records). Each part is placed
    /// at its `mesh_base` and `material_base` in the whole scene's numbering (the offsets
    /// [`ref_scene::Scene::append`] gives it), so the id buffers read as they would for the
    /// whole scene; `meshes` and `materials` are the whole scene's counts. [`Self::bounds`]
    /// reports `bounds` (the whole scene's, which a lit render fits its shadow camera to).
    /// Parts must come in the whole scene's order: then any view sees exactly what it sees of
    /// the whole scene when every part the view could see is given (see [`crate::may_see`]),
    /// frame for frame, bit for bit.
    pub fn compose(
        parts: &[ComposePart<'_>],
        meshes: usize,
        materials: usize,
        bounds: Option<(Vec3, Vec3)>,
    ) -> Result<RasterScene, RasterError> {
        let unused = ShadeMaterial {
            base: Vec4::ONE,
            texture: None,
            alpha_cutoff: None,
            double_sided: false,
            lit: false,
            unlit: true,
        };
        let mut out = RasterScene {
            chunks: Vec::with_capacity(parts.iter().map(|p| p.scene.chunks.len()).sum()),
            draws: vec![DrawInfo { material: 0, has_uvs: false }; meshes],
            materials: vec![unused; materials],
            textures: Vec::new(),
            triangles: 0,
            bounds,
            warnings: Vec::new(),
        };
        let mut last_mesh_end = 0usize;
        for (k, part) in parts.iter().enumerate() {
            let (mb, tb) = (part.mesh_base as usize, part.material_base as usize);
            let too_many = |what: &str, end: usize, total: usize| RasterError::Scene {
                element: format!("composed part {k}"),
                problem: format!("its {what} end at {end}, past the whole scene's {total}"),
            };
            let mesh_end = mb + part.scene.draws.len();
            if mesh_end > meshes {
                return Err(too_many("meshes", mesh_end, meshes));
            }
            if tb + part.scene.materials.len() > materials {
                return Err(too_many("materials", tb + part.scene.materials.len(), materials));
            }
            if mb < last_mesh_end {
                return Err(RasterError::Scene {
                    element: format!("composed part {k}"),
                    problem: format!("its meshes start at {mb}, before the previous part's end {last_mesh_end}"),
                });
            }
            last_mesh_end = mesh_end;
            let texture_base = out.textures.len() as u32;
            out.textures.extend(part.scene.textures.iter().cloned());
            for (i, m) in part.scene.materials.iter().enumerate() {
                let mut m = m.clone();
                m.texture = m.texture.map(|t| t + texture_base);
                out.materials[tb + i] = m;
            }
            for (i, d) in part.scene.draws.iter().enumerate() {
                out.draws[mb + i] = DrawInfo { material: d.material + part.material_base, has_uvs: d.has_uvs };
            }
            out.chunks.extend(
                part.scene.chunks.iter().map(|c| Chunk { mesh: c.mesh + part.mesh_base, geometry: c.geometry.clone() }),
            );
            out.triangles += part.scene.triangles;
            out.warnings.extend(part.scene.warnings.iter().cloned());
        }
        Ok(out)
    }

    /// Bytes held: vertex arrays, triangles and textures (all mip levels).
    pub fn memory_bytes(&self) -> usize {
        let geometry: usize = self
            .chunks
            .iter()
            .map(|c| {
                let present = [c.normals.is_some(), c.uvs.is_some(), c.colors.is_some()];
                ref_scene::array_bytes(c.positions.len(), present, c.triangles.len())
            })
            .sum();
        geometry + self.texture_bytes()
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
        self.textures.iter().map(|t| t.memory_bytes()).sum()
    }

    /// Bounding box `(min, max)` of every chunk in the world frame; `None` for an empty scene.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        if self.bounds.is_some() {
            return self.bounds;
        }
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
        geometry: Arc::new(ChunkGeometry {
            min,
            max,
            normals: gather(&mesh.normals, &source),
            uvs: gather(&mesh.uvs, &source),
            colors: gather(&mesh.colors, &source),
            positions,
            triangles,
        }),
    }
}

fn gather<T: Copy>(attr: &Option<Vec<T>>, source: &[usize]) -> Option<Vec<T>> {
    attr.as_ref().map(|a| source.iter().map(|&i| a[i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Camera, RasterConfig, may_see, render};
    use glam::DVec3;
    use ref_scene::{Image, Material, Mesh, PixelFormat, Sampler, Texture, TextureRef};

    /// A textured 20 m square at `x0` (ground at y = 0) with its own checker texture.
    fn square(x0: f32, seed: u8) -> Scene {
        let mut s = Scene::default();
        let px: Vec<u8> = (0..16 * 16).flat_map(|i| [(i as u8).wrapping_mul(seed), seed, 255 - i as u8]).collect();
        s.images.push(Image {
            name: format!("img{seed}"),
            width: 16,
            height: 16,
            format: PixelFormat::Rgb8,
            pixels: px,
        });
        s.textures.push(Texture { name: "t".into(), image: 0, sampler: Sampler::default() });
        s.materials.push(Material {
            base_color_texture: Some(TextureRef { texture: 0, tex_coord: 0, transform: None }),
            unlit: true,
            ..Material::default()
        });
        let p = |x: f32, z: f32| Vec3::new(x0 + x, 0.0, z);
        s.push_mesh(Mesh {
            positions: vec![p(0.0, 0.0), p(20.0, 0.0), p(20.0, 20.0), p(0.0, 20.0)],
            uvs: Some(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)]),
            triangles: vec![[0, 3, 2], [0, 2, 1]],
            ..Mesh::default()
        });
        s
    }

    #[test]
    fn a_composed_scene_of_the_parts_a_view_may_see_renders_the_whole_scenes_frame() {
        let parts: Vec<Scene> = (0..3).map(|k| square(k as f32 * 20.0, 40 + k as u8)).collect();
        let mut whole = Scene::default();
        for p in &parts {
            whole.append(p.clone());
        }
        let whole_r = RasterScene::new(&whole).unwrap_or_else(|e| panic!("{e}"));
        let prepared: Vec<RasterScene> =
            parts.iter().map(|p| RasterScene::new(p).unwrap_or_else(|e| panic!("{e}"))).collect();
        let at = |k: usize| ComposePart { scene: &prepared[k], mesh_base: k as u32, material_base: k as u32 };
        // 15 m up over the seam of parts 0 and 1: part 2 (x 40..60) is out of view.
        let camera = Camera::from_fov(64, 48, 60.0, Camera::nadir_pose(DVec3::new(20.0, 15.0, 10.0), 0.3));
        let seen: Vec<bool> = parts
            .iter()
            .map(|p| {
                let b = p.bounds().unwrap_or_else(|| panic!("bounds"));
                may_see(&camera, b.min, b.max)
            })
            .collect();
        assert_eq!(seen, [true, true, false]);
        let config = RasterConfig::default();
        let expected = render(&whole_r, &camera, &config).unwrap_or_else(|e| panic!("{e}"));
        let composed = RasterScene::compose(&[at(0), at(1)], 3, 3, whole_r.bounds()).unwrap_or_else(|e| panic!("{e}"));
        let got = render(&composed, &camera, &config).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((got.rgb.clone(), got.depth_m.clone()), (expected.rgb.clone(), expected.depth_m.clone()));
        assert_eq!((&got.mesh_id, &got.material_id), (&expected.mesh_id, &expected.material_id));
        assert!(expected.mesh_id.contains(&2), "part 1 (mesh id 2) is in the frame");
        assert_eq!(composed.bounds(), whole_r.bounds());
        // Negative control: leaving out a part the view sees changes the frame.
        let short = RasterScene::compose(&[at(0)], 3, 3, None).unwrap_or_else(|e| panic!("{e}"));
        assert_ne!(render(&short, &camera, &config).unwrap_or_else(|e| panic!("{e}")).rgb, expected.rgb);
        // Parts out of order or past the whole scene are refused.
        assert!(RasterScene::compose(&[at(1), at(0)], 3, 3, None).is_err());
        assert!(RasterScene::compose(&[at(2)], 2, 3, None).is_err());
        assert!(composed.memory_bytes() > composed.texture_bytes());
    }
}
