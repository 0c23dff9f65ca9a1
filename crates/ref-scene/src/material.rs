//! Materials, textures and samplers (the subset of glTF's metallic-roughness model that a
//! photo-textured, unlit or Lambert-shaded renderer needs).

use glam::{Vec2, Vec4};

/// How alpha is interpreted (glTF `alphaMode`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum AlphaMode {
    /// Alpha ignored.
    Opaque,
    /// Fragments with alpha below `cutoff` are discarded.
    Mask {
        /// glTF `alphaCutoff` (default 0.5).
        cutoff: f32,
    },
    /// Alpha blending (the renderer may treat it as opaque or dithered; it says which).
    Blend,
}

/// Magnification filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Filter {
    /// Nearest texel.
    Nearest,
    /// Bilinear.
    Linear,
}

/// Minification filter (glTF / OpenGL names).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MinFilter {
    /// Nearest texel, no mipmaps.
    Nearest,
    /// Bilinear, no mipmaps.
    Linear,
    /// Nearest texel of the nearest mip level.
    NearestMipmapNearest,
    /// Bilinear within the nearest mip level.
    LinearMipmapNearest,
    /// Nearest texel, blended between two levels.
    NearestMipmapLinear,
    /// Trilinear.
    LinearMipmapLinear,
}

/// Texture coordinate wrapping.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Wrap {
    /// Tile.
    Repeat,
    /// Clamp to the edge texel.
    ClampToEdge,
    /// Tile with every other copy mirrored.
    MirroredRepeat,
}

/// Sampler state. The default is glTF's for an absent sampler: trilinear and repeat.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub struct Sampler {
    /// Magnification filter.
    pub mag_filter: Filter,
    /// Minification filter.
    pub min_filter: MinFilter,
    /// Wrap along u.
    pub wrap_s: Wrap,
    /// Wrap along v.
    pub wrap_t: Wrap,
}

impl Default for Sampler {
    fn default() -> Self {
        Self {
            mag_filter: Filter::Linear,
            min_filter: MinFilter::LinearMipmapLinear,
            wrap_s: Wrap::Repeat,
            wrap_t: Wrap::Repeat,
        }
    }
}

/// An image with a sampler.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Name, for messages.
    pub name: String,
    /// Index into [`crate::Scene::images`].
    pub image: u32,
    /// Sampling state.
    pub sampler: Sampler,
}

/// `KHR_texture_transform`: `uv' = T(offset) * R(rotation) * S(scale) * uv`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TextureTransform {
    /// Translation.
    pub offset: Vec2,
    /// Rotation in radians, counter-clockwise in UV space as the extension defines it.
    pub rotation_rad: f32,
    /// Scale.
    pub scale: Vec2,
}

impl Default for TextureTransform {
    fn default() -> Self {
        Self { offset: Vec2::ZERO, rotation_rad: 0.0, scale: Vec2::ONE }
    }
}

impl TextureTransform {
    /// Applies the transform to one coordinate (the matrix the extension specifies).
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        let (s, c) = self.rotation_rad.sin_cos();
        let scaled = uv * self.scale;
        Vec2::new(c * scaled.x + s * scaled.y, -s * scaled.x + c * scaled.y) + self.offset
    }
}

/// A material's reference to a texture.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureRef {
    /// Index into [`crate::Scene::textures`].
    pub texture: u32,
    /// Which `TEXCOORD_n` set of the source file fed [`crate::Mesh::uvs`] (informational).
    pub tex_coord: u32,
    /// The transform already applied to [`crate::Mesh::uvs`] (informational).
    pub transform: Option<TextureTransform>,
}

/// Surface description.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name, for messages.
    pub name: String,
    /// Linear RGBA multiplier of the base colour texture and vertex colours.
    pub base_color_factor: Vec4,
    /// Base colour (albedo) texture.
    pub base_color_texture: Option<TextureRef>,
    /// Alpha handling.
    pub alpha_mode: AlphaMode,
    /// Whether back faces should be drawn (the renderer may draw both sides regardless).
    pub double_sided: bool,
    /// `KHR_materials_unlit` (or a photogrammetry texture): colour is emitted as is, no
    /// shading.
    pub unlit: bool,
}

impl Default for Material {
    /// glTF's default material: white, opaque, single sided, lit.
    fn default() -> Self {
        Self {
            name: "default".to_owned(),
            base_color_factor: Vec4::ONE,
            base_color_texture: None,
            alpha_mode: AlphaMode::Opaque,
            double_sided: false,
            unlit: false,
        }
    }
}
