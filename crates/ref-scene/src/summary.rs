//! What a scene holds, for reports (`ref-dataset scene info`): counts, bounds, materials,
//! textures with their samplers, a memory estimate and the import warnings.

use crate::{Bounds, Scene, Warning};

/// One material.
#[derive(Debug, serde::Serialize)]
pub struct MaterialInfo<'a> {
    pub name: &'a str,
    pub base_color_factor: [f32; 4],
    pub texture: Option<u32>,
    pub tex_coord: Option<u32>,
    pub alpha_mode: crate::AlphaMode,
    pub double_sided: bool,
    pub unlit: bool,
}

/// One texture with its image.
#[derive(Debug, serde::Serialize)]
pub struct TextureInfo<'a> {
    pub name: &'a str,
    pub image: &'a str,
    pub width: u32,
    pub height: u32,
    pub format: crate::PixelFormat,
    pub sampler: crate::Sampler,
}

/// Resident memory of the loaded scene.
#[derive(Debug, serde::Serialize)]
pub struct Memory {
    pub geometry_bytes: usize,
    pub texture_bytes: usize,
    /// Textures plus their mip chains (4/3), as the renderer holds them.
    pub texture_with_mips_bytes: usize,
    pub total_bytes: usize,
}

/// Axis-aligned bounds, metres.
#[derive(Debug, serde::Serialize)]
pub struct BoundsInfo {
    pub min_m: [f32; 3],
    pub max_m: [f32; 3],
    pub size_m: [f32; 3],
}

/// The summary.
#[derive(Debug, serde::Serialize)]
pub struct SceneSummary<'a> {
    pub meshes: usize,
    pub triangles: usize,
    pub vertices: usize,
    pub bounds: Option<BoundsInfo>,
    pub materials: Vec<MaterialInfo<'a>>,
    pub textures: Vec<TextureInfo<'a>>,
    pub memory: Memory,
    pub warnings: &'a [Warning],
}

impl<'a> SceneSummary<'a> {
    /// Counts, bounds, materials, textures, memory and warnings of `scene`.
    pub fn of(scene: &'a Scene) -> SceneSummary<'a> {
        let texture_bytes: usize = scene.images.iter().map(|i| i.pixels.len()).sum();
        let geometry_bytes = scene.memory_bytes() - texture_bytes;
        SceneSummary {
            meshes: scene.meshes.len(),
            triangles: scene.triangle_count(),
            vertices: scene.vertex_count(),
            bounds: scene.bounds().map(|b: Bounds| BoundsInfo {
                min_m: b.min.to_array(),
                max_m: b.max.to_array(),
                size_m: b.size().to_array(),
            }),
            materials: scene
                .materials
                .iter()
                .map(|m| MaterialInfo {
                    name: &m.name,
                    base_color_factor: m.base_color_factor.to_array(),
                    texture: m.base_color_texture.as_ref().map(|t| t.texture),
                    tex_coord: m.base_color_texture.as_ref().map(|t| t.tex_coord),
                    alpha_mode: m.alpha_mode,
                    double_sided: m.double_sided,
                    unlit: m.unlit,
                })
                .collect(),
            textures: scene
                .textures
                .iter()
                .filter_map(|t| {
                    let img = scene.images.get(t.image as usize)?;
                    Some(TextureInfo {
                        name: &t.name,
                        image: &img.name,
                        width: img.width,
                        height: img.height,
                        format: img.format,
                        sampler: t.sampler,
                    })
                })
                .collect(),
            memory: Memory {
                geometry_bytes,
                texture_bytes,
                texture_with_mips_bytes: texture_bytes / 3 * 4,
                total_bytes: geometry_bytes + texture_bytes / 3 * 4,
            },
            warnings: &scene.warnings,
        }
    }
}
