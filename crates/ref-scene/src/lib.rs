//! The renderer-ready scene: what every importer produces and what the rasteriser consumes.
//!
//! A [`Scene`] is a flat list of [`Mesh`]es whose vertices are already in **world space**
//! (node hierarchies, skins and morph targets have been resolved by the importer), plus the
//! [`Material`]s, [`Texture`]s and decoded [`Image`]s they reference by index.
//!
//! # Conventions (the one place they are stated)
//! - World frame: the glTF frame. Right-handed, **+Y up**, units are **metres**. OBJ scenes
//!   are converted into it by the importer (`--up z` maps OBJ `(x, y, z)` to `(x, z, -y)`).
//! - Triangles are counter-clockwise when seen from their front side (glTF convention); an
//!   importer that meets a mirroring transform (negative determinant) flips the winding.
//! - Texture coordinates: glTF convention, `(0, 0)` is the top-left corner of the image, `u`
//!   grows right and `v` grows down. A material's `KHR_texture_transform` is already applied
//!   to [`Mesh::uvs`] (it is affine, so applying it per vertex is exact).
//! - Colours: [`Material::base_color_factor`] and [`Mesh::colors`] are **linear** RGBA;
//!   [`Image`] pixels are 8-bit **sRGB**-encoded colour with linear alpha.
//! - Pixel centres (for the renderer and feature code) are at integer + 0.5.

mod image;
mod material;
mod mesh;
pub mod summary;

pub use image::{Image, PixelFormat};
pub use material::{AlphaMode, Filter, Material, MinFilter, Sampler, Texture, TextureRef, TextureTransform, Wrap};
pub use mesh::{Bounds, Mesh, array_bytes};

use std::fmt;

/// Something an importer noticed and handled, to be shown to the user (and recorded in
/// manifests). Never silently dropped.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Warning {
    /// What kind of thing happened.
    pub kind: WarningKind,
    /// Human-readable description naming the element (mesh, primitive, file).
    pub message: String,
}

/// Categories of [`Warning`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningKind {
    /// A point or line primitive was skipped (the renderer draws triangles only).
    SkippedPrimitive,
    /// A skinned mesh was placed in its rest pose.
    SkinRestPose,
    /// A mesh with morph targets was placed with its default weights.
    MorphDefaultWeights,
    /// A feature of the file that does not affect the rendered geometry was ignored
    /// (animations, cameras, lights, unsupported optional extensions, ...).
    IgnoredFeature,
    /// Degenerate or otherwise unusable geometry was dropped (counts are in the message).
    DroppedGeometry,
    /// A material or texture could not be used as given and a fallback was taken.
    MaterialFallback,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// A complete scene ready for rendering.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Meshes in world space; `meshes[i].id == i`.
    pub meshes: Vec<Mesh>,
    /// Materials referenced by [`Mesh::material`].
    pub materials: Vec<Material>,
    /// Textures (image + sampler) referenced by [`TextureRef::texture`].
    pub textures: Vec<Texture>,
    /// Decoded images referenced by [`Texture::image`].
    pub images: Vec<Image>,
    /// What the importer noticed.
    pub warnings: Vec<Warning>,
}

/// A structural problem found by [`Scene::validate`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SceneError {
    /// The scene has nothing in it: no triangles, and no skipped points or lines either.
    #[error("scene is empty: it contains no triangle meshes")]
    Empty,
    /// A triangle refers past the mesh's vertex array.
    #[error("mesh {mesh} ('{name}'): triangle {triangle} uses vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        /// Mesh id.
        mesh: u32,
        /// Mesh name.
        name: String,
        /// Triangle number.
        triangle: usize,
        /// Offending index.
        index: u32,
        /// Vertex count.
        vertices: usize,
    },
    /// A per-vertex attribute array has the wrong length.
    #[error("mesh {mesh} ('{name}'): {attribute} has {len} entries for {vertices} vertices")]
    AttributeLength {
        /// Mesh id.
        mesh: u32,
        /// Mesh name.
        name: String,
        /// Attribute name.
        attribute: &'static str,
        /// Its length.
        len: usize,
        /// Vertex count.
        vertices: usize,
    },
    /// A vertex position is NaN or infinite.
    #[error("mesh {mesh} ('{name}'): vertex {vertex} has a non-finite position {value:?}")]
    NonFinite {
        /// Mesh id.
        mesh: u32,
        /// Mesh name.
        name: String,
        /// Vertex number.
        vertex: usize,
        /// The position.
        value: [f32; 3],
    },
    /// An index into materials, textures or images is out of range.
    #[error("{what} {index} is out of range ({len} defined)")]
    Reference {
        /// What kind of reference.
        what: &'static str,
        /// The index.
        index: u32,
        /// How many exist.
        len: usize,
    },
    /// An image's pixel buffer does not match its declared size.
    #[error("image {index} ('{name}'): {len} bytes of pixels for {width}x{height} {format:?}")]
    ImageSize {
        /// Image index.
        index: usize,
        /// Image name.
        name: String,
        /// Buffer length.
        len: usize,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Format.
        format: PixelFormat,
    },
    /// Mesh ids must equal their position in [`Scene::meshes`].
    #[error("mesh at position {position} has id {id}")]
    MeshId {
        /// Position in the list.
        position: usize,
        /// Its id.
        id: u32,
    },
}

impl Scene {
    /// Total triangle count.
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.triangles.len()).sum()
    }

    /// Total vertex count.
    pub fn vertex_count(&self) -> usize {
        self.meshes.iter().map(|m| m.positions.len()).sum()
    }

    /// Axis-aligned bounds of every vertex that a triangle uses, in metres; `None` when there
    /// are no triangles.
    pub fn bounds(&self) -> Option<Bounds> {
        self.meshes.iter().filter_map(Mesh::bounds).reduce(|a, b| a.union(&b))
    }

    /// Bytes held by geometry and decoded pixels (an estimate of resident memory; excludes
    /// allocator overhead and mipmaps, which the renderer adds: about 1/3 of each image).
    pub fn memory_bytes(&self) -> usize {
        let meshes: usize = self.meshes.iter().map(Mesh::memory_bytes).sum();
        let images: usize = self.images.iter().map(|i| i.pixels.len()).sum();
        meshes + images
    }

    /// Moves every mesh, material, texture, image and warning of `other` into this scene
    /// (indices renumbered, mesh ids reassigned): the union of two scenes in one frame, as a
    /// scene made of tiles is built.
    pub fn append(&mut self, other: Scene) {
        let (materials, textures, images) = (self.materials.len(), self.textures.len(), self.images.len());
        let offset = |base: usize, i: u32| u32::try_from(base).unwrap_or(u32::MAX).saturating_add(i);
        for mut m in other.materials {
            if let Some(t) = &mut m.base_color_texture {
                t.texture = offset(textures, t.texture);
            }
            self.materials.push(m);
        }
        for mut t in other.textures {
            t.image = offset(images, t.image);
            self.textures.push(t);
        }
        self.images.extend(other.images);
        for mut mesh in other.meshes {
            mesh.material = offset(materials, mesh.material);
            self.push_mesh(mesh);
        }
        self.warnings.extend(other.warnings);
    }

    /// Appends a mesh, assigning its id, and returns the id.
    pub fn push_mesh(&mut self, mut mesh: Mesh) -> u32 {
        let id = u32::try_from(self.meshes.len()).unwrap_or(u32::MAX);
        mesh.id = id;
        self.meshes.push(mesh);
        id
    }

    /// [`Scene::validate`], and refuses a scene with nothing in it. A scene whose only
    /// primitives were points or lines is not empty (it loads, with warnings, and has zero
    /// triangles); a file with no meshes at all is. The importers call this before returning.
    pub fn validate_import(&self) -> Result<(), SceneError> {
        self.validate()?;
        let skipped = self.warnings.iter().any(|w| w.kind == WarningKind::SkippedPrimitive);
        if self.triangle_count() == 0 && !skipped {
            return Err(SceneError::Empty);
        }
        Ok(())
    }

    /// Checks every cross-reference, attribute length and position, so a [`Scene`] that
    /// passes is always consistent.
    pub fn validate(&self) -> Result<(), SceneError> {
        for (index, image) in self.images.iter().enumerate() {
            let want = image.width as usize * image.height as usize * image.format.channels();
            if image.pixels.len() != want {
                return Err(SceneError::ImageSize {
                    index,
                    name: image.name.clone(),
                    len: image.pixels.len(),
                    width: image.width,
                    height: image.height,
                    format: image.format,
                });
            }
        }
        for texture in &self.textures {
            check_ref("image", texture.image, self.images.len())?;
        }
        for material in &self.materials {
            if let Some(t) = &material.base_color_texture {
                check_ref("texture", t.texture, self.textures.len())?;
            }
        }
        for (position, mesh) in self.meshes.iter().enumerate() {
            if mesh.id as usize != position {
                return Err(SceneError::MeshId { position, id: mesh.id });
            }
            check_ref("material", mesh.material, self.materials.len())?;
            mesh.validate()?;
        }
        Ok(())
    }
}

fn check_ref(what: &'static str, index: u32, len: usize) -> Result<(), SceneError> {
    if (index as usize) < len { Ok(()) } else { Err(SceneError::Reference { what, index, len }) }
}
