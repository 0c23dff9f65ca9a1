//! GLB (binary glTF 2.0) export of a renderer-ready [`Scene`].
//!
//! The output is meant to be loaded by any glTF viewer and to pass the Khronos
//! glTF-Validator with no errors and no warnings (`tools/gltf-validate/`):
//!
//! - one node per mesh with an identity transform (the vertices are already in world space),
//!   all in one default scene; meshes without triangles are left out (a scene with no
//!   triangles at all, e.g. one whose points and lines the importer skipped, gives a valid GLB
//!   with its materials and images but no nodes and no scene);
//! - one glTF mesh per [`Mesh`], with one triangle-list primitive: `POSITION` (with the
//!   `min`/`max` the specification requires), `NORMAL`, `TEXCOORD_0` and `COLOR_0` (float
//!   `VEC4`) when the mesh has them, and `u16` indices when the mesh has at most 65 535 vertices
//!   (65 535 itself is the primitive-restart value, which glTF forbids), `u32` otherwise;
//! - materials keep their index (`materials[i]` is [`Scene::materials`]`[i]`), as do
//!   textures and images; samplers are deduplicated. A material is written as
//!   `pbrMetallicRoughness` with `metallicFactor` 0 and `roughnessFactor` 1, plus
//!   `KHR_materials_unlit` when [`Material::unlit`]. No `KHR_texture_transform` is written:
//!   [`Mesh::uvs`] already have the transform applied, so the material's texture is sampled
//!   with `TEXCOORD_0` as is;
//! - images are encoded into the binary chunk as PNG (lossless, the default) or JPEG.
//!
//! What the exporter repairs rather than rejects, because glTF forbids it and the repair
//! does not change what a renderer of this scene draws:
//! - normals that are not unit length are renormalised; zero or non-finite normals are
//!   replaced by the area-weighted normal of the triangles using the vertex (or +Y);
//! - vertex colours and `baseColorFactor` are clamped to `[0, 1]`, `alphaCutoff` to `>= 0`;
//! - a textured material used by a mesh without texture coordinates (glTF requires
//!   `TEXCOORD_0` then) is replaced, for that mesh, by an untextured copy appended after the
//!   scene's materials;
//! - with [`ImageEncoding::Jpeg`], an RGBA image whose alpha is not all 255 is written as
//!   PNG instead (JPEG has no alpha channel); an RGBA image that is fully opaque is written as
//!   RGB JPEG.
//!
//! The output is deterministic: the same scene and options give byte-identical files.

use glam::{Vec3, Vec4};
use gltf::json;
use json::validation::{Checked, USize64};
use ref_scene::{AlphaMode, Filter, Image, Material, Mesh, MinFilter, PixelFormat, Sampler, Scene, SceneError, Wrap};
use std::collections::BTreeMap;

// The JSON is built with the typed `gltf::json` (gltf-json) structures rather than with raw
// `serde_json::Value`s: the field names, enum encodings and skipped defaults then come from
// the same crate the importer parses with, and every struct serialises its fields in
// declaration order with `BTreeMap`s inside, so the output is deterministic. Only the
// accessor `min`/`max` arrays are raw `serde_json::Value`s, as gltf-json types them.

/// How images are stored in the GLB.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ImageEncoding {
    /// PNG, lossless (`image/png`).
    #[default]
    Png,
    /// JPEG at the given quality, 1 (worst) to 100 (best) (`image/jpeg`). Images with
    /// non-opaque alpha are still written as PNG.
    Jpeg {
        /// Encoder quality, 1..=100.
        quality: u8,
    },
}

/// Options for [`write_glb`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExportOptions {
    /// How images are encoded.
    pub image_encoding: ImageEncoding,
    /// Written to `asset.generator`, e.g. `"ref-dataset 0.1.0"`.
    pub generator: String,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self { image_encoding: ImageEncoding::Png, generator: format!("ref-dataset {}", env!("CARGO_PKG_VERSION")) }
    }
}

/// Why [`write_glb`] failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The scene failed [`Scene::validate`] (bad references, attribute lengths, positions, ...).
    #[error("cannot export an inconsistent scene: {source}")]
    InvalidScene {
        /// What the validation found.
        #[from]
        source: SceneError,
    },
    /// A texture coordinate, vertex colour or material factor is NaN or infinite.
    #[error("{what} is not finite ({value:?})")]
    NonFinite {
        /// Which value, e.g. `mesh 3 ('roof'): TEXCOORD_0 of vertex 17`.
        what: String,
        /// The offending value.
        value: Vec<f32>,
    },
    /// A mesh has more vertices than 32-bit indices can address.
    #[error("mesh {mesh} ('{name}') has {vertices} vertices, more than 32-bit indices can address")]
    TooManyVertices {
        /// Mesh id.
        mesh: u32,
        /// Mesh name.
        name: String,
        /// Its vertex count.
        vertices: usize,
    },
    /// The JPEG quality is outside 1..=100.
    #[error("JPEG quality {quality} is outside 1..=100")]
    JpegQuality {
        /// The quality asked for.
        quality: u8,
    },
    /// The `image` crate could not encode an image.
    #[error("image {index} ('{name}'): {mime_type} encoding failed: {source}")]
    ImageEncode {
        /// Image index.
        index: usize,
        /// Image name.
        name: String,
        /// The format being written.
        mime_type: &'static str,
        /// The encoder's error.
        source: image::ImageError,
    },
    /// The GLB would exceed the 4 GiB the format's 32-bit lengths allow.
    #[error("the GLB would be {bytes} bytes, more than the format's 32-bit lengths allow")]
    TooLarge {
        /// The size it would have.
        bytes: u64,
    },
    /// Serialising the JSON chunk failed.
    #[error("serialising the glTF JSON failed: {source}")]
    Json {
        /// The serde_json error.
        source: serde_json::Error,
    },
}

const GLB_MAGIC: &[u8; 4] = b"glTF";
const GLB_VERSION: u32 = 2;
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"
const MIME_PNG: &str = "image/png";
const MIME_JPEG: &str = "image/jpeg";
const UNLIT: &str = "KHR_materials_unlit";
/// Largest vertex count written with `u16` indices: index 65 535 is primitive restart.
const MAX_U16_VERTICES: usize = u16::MAX as usize;

/// Writes `scene` as a GLB (binary glTF 2.0) file and returns its bytes.
///
/// The scene is checked with [`Scene::validate`] first. See the [module documentation](self)
/// for what is written and what is repaired on the way.
pub fn write_glb(scene: &Scene, options: &ExportOptions) -> Result<Vec<u8>, ExportError> {
    scene.validate()?;
    if let ImageEncoding::Jpeg { quality } = options.image_encoding
        && !(1..=100).contains(&quality)
    {
        return Err(ExportError::JpegQuality { quality });
    }

    let mut root = json::Root {
        asset: json::Asset {
            copyright: None,
            extensions: None,
            extras: Default::default(),
            generator: Some(options.generator.clone()),
            min_version: None,
            version: "2.0".to_owned(),
        },
        ..Default::default()
    };
    let mut bin = BinWriter::default();

    // Materials, textures and images keep the scene's indices.
    for (index, material) in scene.materials.iter().enumerate() {
        let written = material_json(index, material, true)?;
        root.materials.push(written);
    }
    let mut samplers: Vec<Sampler> = Vec::new();
    for texture in &scene.textures {
        let sampler = match samplers.iter().position(|s| *s == texture.sampler) {
            Some(i) => i,
            None => {
                samplers.push(texture.sampler);
                root.samplers.push(sampler_json(&texture.sampler));
                samplers.len() - 1
            }
        };
        root.textures.push(json::Texture {
            name: non_empty(&texture.name),
            sampler: Some(json::Index::new(index_u32(sampler))),
            source: json::Index::new(texture.image),
            extensions: None,
            extras: Default::default(),
        });
    }

    // Geometry. `untextured[m]` is the copy of textured material `m` for meshes without UVs.
    let mut untextured: BTreeMap<u32, u32> = BTreeMap::new();
    let mut scene_nodes = Vec::new();
    for mesh in scene.meshes.iter().filter(|m| !m.triangles.is_empty()) {
        let material = mesh_material(scene, mesh, &mut root, &mut untextured)?;
        let primitive = primitive_json(mesh, material, &mut root, &mut bin)?;
        let mesh_index = json::Index::new(index_u32(root.meshes.len()));
        root.meshes.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: non_empty(&mesh.name),
            primitives: vec![primitive],
            weights: None,
        });
        scene_nodes.push(json::Index::new(index_u32(root.nodes.len())));
        root.nodes.push(json::Node { mesh: Some(mesh_index), name: non_empty(&mesh.name), ..Default::default() });
    }

    for (index, image) in scene.images.iter().enumerate() {
        let (bytes, mime_type) = encode_image(index, image, options.image_encoding)?;
        let view = bin.push_view(&bytes, None);
        root.images.push(json::Image {
            buffer_view: Some(view),
            mime_type: Some(json::image::MimeType(mime_type.to_owned())),
            name: non_empty(&image.name),
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
    }

    // Without nodes no scene is written: `"scenes":[{}]` is valid glTF, but the gltf crate
    // (our importer) refuses a scene without its `nodes` array, and an empty array is invalid.
    if !scene_nodes.is_empty() {
        root.scenes.push(json::Scene { extensions: None, extras: Default::default(), name: None, nodes: scene_nodes });
        root.scene = Some(json::Index::new(0));
    }
    if root.materials.iter().any(|m| m.extensions.as_ref().is_some_and(|e| e.unlit.is_some())) {
        root.extensions_used.push(UNLIT.to_owned());
    }

    let bin = bin.finish(&mut root);
    let json = json::serialize::to_vec(&root).map_err(|source| ExportError::Json { source })?;
    assemble_glb(json, bin)
}

/// The glTF material index a mesh's primitive uses.
fn mesh_material(
    scene: &Scene,
    mesh: &Mesh,
    root: &mut json::Root,
    untextured: &mut BTreeMap<u32, u32>,
) -> Result<u32, ExportError> {
    let material = &scene.materials[mesh.material as usize];
    if mesh.uvs.is_some() || material.base_color_texture.is_none() {
        return Ok(mesh.material);
    }
    if let Some(&copy) = untextured.get(&mesh.material) {
        return Ok(copy);
    }
    let copy = index_u32(root.materials.len());
    let mut written = material_json(mesh.material as usize, material, false)?;
    written.name = Some(format!("{} (no texture coordinates)", material.name));
    root.materials.push(written);
    untextured.insert(mesh.material, copy);
    Ok(copy)
}

fn material_json(index: usize, material: &Material, with_texture: bool) -> Result<json::Material, ExportError> {
    let factor = material.base_color_factor;
    if !factor.is_finite() {
        return Err(ExportError::NonFinite {
            what: format!("material {index} ('{}'): baseColorFactor", material.name),
            value: factor.to_array().to_vec(),
        });
    }
    let factor = factor.clamp(Vec4::ZERO, Vec4::ONE);
    let (alpha_mode, alpha_cutoff) = match material.alpha_mode {
        AlphaMode::Opaque => (json::material::AlphaMode::Opaque, None),
        AlphaMode::Blend => (json::material::AlphaMode::Blend, None),
        AlphaMode::Mask { cutoff } => {
            if !cutoff.is_finite() {
                return Err(ExportError::NonFinite {
                    what: format!("material {index} ('{}'): alphaCutoff", material.name),
                    value: vec![cutoff],
                });
            }
            (json::material::AlphaMode::Mask, Some(json::material::AlphaCutoff(cutoff.max(0.0))))
        }
    };
    let base_color_texture = match &material.base_color_texture {
        Some(t) if with_texture => Some(json::texture::Info {
            index: json::Index::new(t.texture),
            // Mesh::uvs are always written as TEXCOORD_0, whichever set they came from.
            tex_coord: 0,
            extensions: None,
            extras: Default::default(),
        }),
        _ => None,
    };
    let extensions = material.unlit.then(|| json::extensions::material::Material {
        unlit: Some(json::extensions::material::Unlit {}),
        ..Default::default()
    });
    Ok(json::Material {
        alpha_cutoff,
        alpha_mode: Checked::Valid(alpha_mode),
        double_sided: material.double_sided,
        name: non_empty(&material.name),
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor(factor.to_array()),
            base_color_texture,
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(1.0),
            metallic_roughness_texture: None,
            extensions: None,
            extras: Default::default(),
        },
        extensions,
        ..Default::default()
    })
}

fn sampler_json(sampler: &Sampler) -> json::texture::Sampler {
    use json::texture::{MagFilter as GlMag, MinFilter as GlMin, WrappingMode};
    let mag = match sampler.mag_filter {
        Filter::Nearest => GlMag::Nearest,
        Filter::Linear => GlMag::Linear,
    };
    let min = match sampler.min_filter {
        MinFilter::Nearest => GlMin::Nearest,
        MinFilter::Linear => GlMin::Linear,
        MinFilter::NearestMipmapNearest => GlMin::NearestMipmapNearest,
        MinFilter::LinearMipmapNearest => GlMin::LinearMipmapNearest,
        MinFilter::NearestMipmapLinear => GlMin::NearestMipmapLinear,
        MinFilter::LinearMipmapLinear => GlMin::LinearMipmapLinear,
    };
    let wrap = |w: Wrap| match w {
        Wrap::Repeat => WrappingMode::Repeat,
        Wrap::ClampToEdge => WrappingMode::ClampToEdge,
        Wrap::MirroredRepeat => WrappingMode::MirroredRepeat,
    };
    json::texture::Sampler {
        mag_filter: Some(Checked::Valid(mag)),
        min_filter: Some(Checked::Valid(min)),
        name: None,
        wrap_s: Checked::Valid(wrap(sampler.wrap_s)),
        wrap_t: Checked::Valid(wrap(sampler.wrap_t)),
        extensions: None,
        extras: Default::default(),
    }
}

fn primitive_json(
    mesh: &Mesh,
    material: u32,
    root: &mut json::Root,
    bin: &mut BinWriter,
) -> Result<json::mesh::Primitive, ExportError> {
    use json::accessor::{ComponentType, Type};
    use json::mesh::Semantic;

    let vertices = mesh.positions.len();
    if vertices > u32::MAX as usize {
        return Err(ExportError::TooManyVertices { mesh: mesh.id, name: mesh.name.clone(), vertices });
    }
    let what =
        |attribute: &str, vertex: usize| format!("mesh {} ('{}'): {attribute} of vertex {vertex}", mesh.id, mesh.name);

    // Indices first, then the attributes, each in its own tightly packed buffer view.
    let (index_bytes, index_type) = if vertices <= MAX_U16_VERTICES {
        // Every index is below `vertices` (checked by Scene::validate), so it fits.
        let bytes = mesh.triangles.iter().flatten().flat_map(|&i| (i as u16).to_le_bytes()).collect::<Vec<u8>>();
        (bytes, ComponentType::U16)
    } else {
        (mesh.triangles.iter().flatten().flat_map(|&i| i.to_le_bytes()).collect::<Vec<u8>>(), ComponentType::U32)
    };
    let view = bin.push_view(&index_bytes, Some(json::buffer::Target::ElementArrayBuffer));
    let indices = push_accessor(root, view, mesh.triangles.len() * 3, index_type, Type::Scalar, None);

    let mut attributes = BTreeMap::new();

    let (min, max) =
        mesh.positions.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let bounds = Some((min.to_array().to_vec(), max.to_array().to_vec()));
    let view = bin.push_floats(mesh.positions.iter().flat_map(|p| p.to_array()));
    let accessor = push_accessor(root, view, vertices, ComponentType::F32, Type::Vec3, bounds);
    attributes.insert(Checked::Valid(Semantic::Positions), accessor);

    if let Some(normals) = &mesh.normals {
        let normals = unit_normals(mesh, normals);
        let view = bin.push_floats(normals.iter().flat_map(|n| n.to_array()));
        let accessor = push_accessor(root, view, vertices, ComponentType::F32, Type::Vec3, None);
        attributes.insert(Checked::Valid(Semantic::Normals), accessor);
    }

    if let Some(uvs) = &mesh.uvs {
        if let Some((vertex, uv)) = uvs.iter().enumerate().find(|(_, uv)| !uv.is_finite()) {
            return Err(ExportError::NonFinite { what: what("TEXCOORD_0", vertex), value: uv.to_array().to_vec() });
        }
        let view = bin.push_floats(uvs.iter().flat_map(|uv| uv.to_array()));
        let accessor = push_accessor(root, view, vertices, ComponentType::F32, Type::Vec2, None);
        attributes.insert(Checked::Valid(Semantic::TexCoords(0)), accessor);
    }

    if let Some(colors) = &mesh.colors {
        if let Some((vertex, c)) = colors.iter().enumerate().find(|(_, c)| !c.is_finite()) {
            return Err(ExportError::NonFinite { what: what("COLOR_0", vertex), value: c.to_array().to_vec() });
        }
        let view = bin.push_floats(colors.iter().flat_map(|c| c.clamp(Vec4::ZERO, Vec4::ONE).to_array()));
        let accessor = push_accessor(root, view, vertices, ComponentType::F32, Type::Vec4, None);
        attributes.insert(Checked::Valid(Semantic::Colors(0)), accessor);
    }

    Ok(json::mesh::Primitive {
        attributes,
        extensions: None,
        extras: Default::default(),
        indices: Some(indices),
        material: Some(json::Index::new(material)),
        mode: Checked::Valid(json::mesh::Mode::Triangles),
        targets: None,
    })
}

/// The mesh's normals made unit length (see the module documentation).
fn unit_normals(mesh: &Mesh, normals: &[Vec3]) -> Vec<Vec3> {
    // Leave normals that are unit length to f32 precision bit-for-bit alone.
    const TOLERANCE: f32 = 1e-5;
    let mut out = normals.to_vec();
    let mut degenerate = false;
    for n in &mut out {
        let len = n.length();
        if !len.is_finite() || len < 1e-12 {
            *n = Vec3::ZERO;
            degenerate = true;
        } else if (len - 1.0).abs() > TOLERANCE {
            *n /= len;
        }
    }
    if degenerate {
        // Area-weighted face normals of the triangles around each degenerate vertex.
        let mut sums = vec![Vec3::ZERO; out.len()];
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| i as usize);
            if out[a] == Vec3::ZERO || out[b] == Vec3::ZERO || out[c] == Vec3::ZERO {
                let face = (mesh.positions[b] - mesh.positions[a]).cross(mesh.positions[c] - mesh.positions[a]);
                for i in [a, b, c] {
                    sums[i] += face;
                }
            }
        }
        for (n, sum) in out.iter_mut().zip(sums) {
            if *n == Vec3::ZERO {
                *n = sum.try_normalize().unwrap_or(Vec3::Y);
            }
        }
    }
    out
}

fn push_accessor(
    root: &mut json::Root,
    view: json::Index<json::buffer::View>,
    count: usize,
    component: json::accessor::ComponentType,
    type_: json::accessor::Type,
    bounds: Option<(Vec<f32>, Vec<f32>)>,
) -> json::Index<json::Accessor> {
    // f32 -> f64 is exact and serde_json prints the shortest text that reads back as that f64,
    // so the validator (which compares in f64) sees exactly the stored f32 values.
    let to_value = |v: Vec<f32>| json::Value::Array(v.into_iter().map(|x| json::Value::from(f64::from(x))).collect());
    let (min, max) = match bounds {
        Some((min, max)) => (Some(to_value(min)), Some(to_value(max))),
        None => (None, None),
    };
    let index = json::Index::new(index_u32(root.accessors.len()));
    root.accessors.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(count),
        component_type: Checked::Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Checked::Valid(type_),
        min,
        max,
        name: None,
        normalized: false,
        sparse: None,
    });
    index
}

/// Encodes one image; returns the bytes and their MIME type.
fn encode_image(index: usize, image: &Image, encoding: ImageEncoding) -> Result<(Vec<u8>, &'static str), ExportError> {
    use image::ImageEncoder;
    use image::codecs::{jpeg::JpegEncoder, png::PngEncoder};

    let error = |mime_type: &'static str| {
        move |source| ExportError::ImageEncode { index, name: image.name.clone(), mime_type, source }
    };
    let mut out = Vec::new();
    if let ImageEncoding::Jpeg { quality } = encoding {
        let rgb: Option<std::borrow::Cow<'_, [u8]>> = match image.format {
            PixelFormat::Rgb8 => Some(image.pixels.as_slice().into()),
            PixelFormat::Rgba8 if image.pixels.chunks_exact(4).all(|p| p[3] == 255) => {
                Some(image.pixels.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect::<Vec<u8>>().into())
            }
            PixelFormat::Rgba8 => None, // real alpha: fall through to PNG
        };
        if let Some(rgb) = rgb {
            JpegEncoder::new_with_quality(&mut out, quality)
                .write_image(&rgb, image.width, image.height, image::ExtendedColorType::Rgb8)
                .map_err(error(MIME_JPEG))?;
            return Ok((out, MIME_JPEG));
        }
    }
    let color = match image.format {
        PixelFormat::Rgb8 => image::ExtendedColorType::Rgb8,
        PixelFormat::Rgba8 => image::ExtendedColorType::Rgba8,
    };
    PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Default,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(&image.pixels, image.width, image.height, color)
    .map_err(error(MIME_PNG))?;
    Ok((out, MIME_PNG))
}

/// The binary chunk under construction: buffer views, each starting 4-byte aligned.
#[derive(Debug, Default)]
struct BinWriter {
    data: Vec<u8>,
    views: Vec<json::buffer::View>,
}

impl BinWriter {
    fn push_view(&mut self, bytes: &[u8], target: Option<json::buffer::Target>) -> json::Index<json::buffer::View> {
        self.pad();
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        let index = json::Index::new(index_u32(self.views.len()));
        self.views.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Checked::Valid),
            extensions: None,
            extras: Default::default(),
        });
        index
    }

    /// A vertex-attribute view of little-endian `f32`s.
    fn push_floats(&mut self, values: impl Iterator<Item = f32>) -> json::Index<json::buffer::View> {
        let bytes: Vec<u8> = values.flat_map(f32::to_le_bytes).collect();
        self.push_view(&bytes, Some(json::buffer::Target::ArrayBuffer))
    }

    fn pad(&mut self) {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
    }

    /// Moves the views and the (padded) buffer into `root`; returns the BIN chunk data.
    fn finish(mut self, root: &mut json::Root) -> Vec<u8> {
        self.pad();
        if self.data.is_empty() {
            return self.data; // a zero-length buffer is invalid glTF; there are no views then
        }
        root.buffers.push(json::Buffer {
            byte_length: USize64::from(self.data.len()),
            name: None,
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        root.buffer_views = self.views;
        self.data
    }
}

/// The GLB container: 12-byte header, JSON chunk padded with spaces, BIN chunk padded with
/// zeros.
fn assemble_glb(mut json: Vec<u8>, mut bin: Vec<u8>) -> Result<Vec<u8>, ExportError> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() as u64 + if bin.is_empty() { 0 } else { 8 + bin.len() as u64 };
    let Ok(total32) = u32::try_from(total) else {
        return Err(ExportError::TooLarge { bytes: total });
    };
    let mut out = Vec::with_capacity(total32 as usize);
    out.extend_from_slice(GLB_MAGIC);
    out.extend_from_slice(&GLB_VERSION.to_le_bytes());
    out.extend_from_slice(&total32.to_le_bytes());
    // Both lengths are below `total32`, so the casts cannot truncate.
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
        out.extend_from_slice(&bin);
    }
    Ok(out)
}

fn non_empty(name: &str) -> Option<String> {
    (!name.is_empty()).then(|| name.to_owned())
}

/// Index into a glTF array. The arrays are bounded by the scene's own `u32`-indexed arrays
/// (or a small multiple of them), so saturating is never reached in practice.
fn index_u32(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;
    use gltf::mesh::Semantic;
    use ref_scene::{Texture, TextureRef, TextureTransform};

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    /// A unit quad in the XZ plane (facing +Y) at height `y`, with UVs covering the image.
    fn quad(name: &str, material: u32, y: f32) -> Mesh {
        Mesh {
            id: 0,
            name: name.to_owned(),
            material,
            positions: vec![
                Vec3::new(-1.0, y, -2.0),
                Vec3::new(3.0, y, -2.0),
                Vec3::new(3.0, y, 0.5),
                Vec3::new(-1.0, y, 0.5),
            ],
            normals: Some(vec![Vec3::Y; 4]),
            uvs: Some(vec![Vec2::new(0.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0), Vec2::new(0.0, 0.0)]),
            colors: None,
            // CCW seen from +Y.
            triangles: vec![[0, 2, 1], [0, 3, 2]],
        }
    }

    fn gradient(name: &str, width: u32, height: u32, format: PixelFormat) -> Image {
        let mut pixels = Vec::new();
        for y in 0..height {
            for x in 0..width {
                pixels.extend_from_slice(&[(x * 255 / width.max(1)) as u8, (y * 255 / height.max(1)) as u8, 77]);
                if format == PixelFormat::Rgba8 {
                    pixels.push(if (x + y) % 2 == 0 { 255 } else { 10 });
                }
            }
        }
        Image { name: name.to_owned(), width, height, format, pixels }
    }

    fn textured_material(name: &str, texture: u32) -> Material {
        Material {
            name: name.to_owned(),
            base_color_texture: Some(TextureRef {
                texture,
                tex_coord: 1,
                transform: Some(TextureTransform { offset: Vec2::new(0.5, 0.0), rotation_rad: 0.3, scale: Vec2::ONE }),
            }),
            ..Material::default()
        }
    }

    /// A textured quad with an RGB8 image.
    fn textured_quad_scene() -> Scene {
        let mut scene = Scene::default();
        scene.images.push(gradient("facade.jpg", 8, 4, PixelFormat::Rgb8));
        scene.textures.push(Texture {
            name: "facade".to_owned(),
            image: 0,
            sampler: Sampler {
                mag_filter: Filter::Nearest,
                min_filter: MinFilter::LinearMipmapNearest,
                wrap_s: Wrap::ClampToEdge,
                wrap_t: Wrap::MirroredRepeat,
            },
        });
        scene.materials.push(textured_material("facade", 0));
        scene.push_mesh(quad("node 'Facade' / mesh 'facade' / primitive 0", 0, 2.0));
        scene
    }

    /// The parsed GLB (gltf's validation on) after checking the container layout by hand.
    fn parse(bytes: &[u8]) -> Result<gltf::Gltf, Box<dyn std::error::Error>> {
        let u32_at = |at: usize| -> Result<u32, Box<dyn std::error::Error>> {
            let b: [u8; 4] = bytes.get(at..at + 4).ok_or("truncated")?.try_into()?;
            Ok(u32::from_le_bytes(b))
        };
        assert_eq!(&bytes[0..4], b"glTF");
        assert_eq!(u32_at(4)?, 2);
        assert_eq!(u32_at(8)? as usize, bytes.len(), "header length");
        let json_len = u32_at(12)? as usize;
        assert_eq!(u32_at(16)?, CHUNK_JSON);
        assert_eq!(json_len % 4, 0, "JSON chunk padded");
        let text = json_chunk(bytes)?;
        assert!(text.trim_end_matches(' ').ends_with('}'), "JSON padded with spaces only");
        assert!(!text.contains("KHR_texture_transform"));
        let bin_at = 20 + json_len;
        let gltf = gltf::Gltf::from_slice(bytes)?;
        let buffers: Vec<_> = gltf.document.buffers().collect();
        let bin_len = if bin_at == bytes.len() {
            assert!(buffers.is_empty(), "no BIN chunk, no buffer");
            assert!(gltf.blob.is_none());
            0
        } else {
            let bin_len = u32_at(bin_at)? as usize;
            assert_eq!(u32_at(bin_at + 4)?, CHUNK_BIN);
            assert_eq!(bin_len % 4, 0, "BIN chunk padded");
            assert_eq!(bin_at + 8 + bin_len, bytes.len(), "nothing after the BIN chunk");
            assert_eq!(buffers.len(), 1);
            assert_eq!(buffers[0].length(), bin_len);
            assert!(matches!(buffers[0].source(), gltf::buffer::Source::Bin));
            assert_eq!(gltf.blob.as_ref().map(Vec::len), Some(bin_len));
            bin_len
        };
        for view in gltf.document.views() {
            assert_eq!(view.offset() % 4, 0, "buffer view {} aligned", view.index());
            assert!(view.offset() + view.length() <= bin_len);
            assert_eq!(view.stride(), None);
        }
        for node in gltf.document.nodes() {
            assert_eq!(node.transform().matrix(), glam::Mat4::IDENTITY.to_cols_array_2d());
        }
        let nodes = gltf.document.nodes().count();
        assert_eq!(gltf.document.default_scene().map(|s| s.nodes().count()), (nodes > 0).then_some(nodes));
        Ok(gltf)
    }

    fn json_chunk(bytes: &[u8]) -> Result<&str, Box<dyn std::error::Error>> {
        let len = u32::from_le_bytes(bytes.get(12..16).ok_or("truncated")?.try_into()?) as usize;
        Ok(std::str::from_utf8(bytes.get(20..20 + len).ok_or("truncated")?)?)
    }

    fn image_bytes(gltf: &gltf::Gltf, index: usize) -> Result<(&[u8], &str), Box<dyn std::error::Error>> {
        let image = gltf.document.images().nth(index).ok_or("no such image")?;
        let gltf::image::Source::View { view, mime_type } = image.source() else {
            return Err("image is not in a buffer view".into());
        };
        let blob = gltf.blob.as_deref().ok_or("no BIN chunk")?;
        Ok((&blob[view.offset()..view.offset() + view.length()], mime_type))
    }

    fn f64s(value: Option<json::Value>) -> Option<Vec<f64>> {
        value?.as_array()?.iter().map(json::Value::as_f64).collect()
    }

    #[test]
    fn textured_quad_rgb8() -> TestResult {
        let scene = textured_quad_scene();
        let bytes = write_glb(&scene, &ExportOptions::default())?;
        let gltf = parse(&bytes)?;
        let doc = &gltf.document;
        assert_eq!(doc.nodes().count(), 1);
        assert_eq!(doc.meshes().count(), 1);
        assert_eq!(doc.materials().count(), 1);
        assert_eq!(doc.textures().count(), 1);
        assert_eq!(doc.samplers().count(), 1);
        assert_eq!(doc.images().count(), 1);
        assert_eq!(doc.extensions_used().count(), 0);
        assert_eq!(doc.extensions_required().count(), 0);
        assert_eq!(
            serde_json::to_value(&gltf.document.clone().into_json().asset.generator)?,
            serde_json::json!(format!("ref-dataset {}", env!("CARGO_PKG_VERSION")))
        );

        let node = doc.nodes().next().ok_or("node")?;
        assert_eq!(node.name(), Some("node 'Facade' / mesh 'facade' / primitive 0"));
        let mesh = node.mesh().ok_or("node mesh")?;
        assert_eq!(mesh.name(), node.name());
        let primitives: Vec<_> = mesh.primitives().collect();
        assert_eq!(primitives.len(), 1);
        let primitive = &primitives[0];
        assert_eq!(primitive.mode(), gltf::mesh::Mode::Triangles);
        assert_eq!(primitive.material().index(), Some(0));
        let semantics: Vec<_> = primitive.attributes().map(|(s, _)| s).collect();
        assert_eq!(semantics, vec![Semantic::Positions, Semantic::Normals, Semantic::TexCoords(0)]);

        let positions = primitive.get(&Semantic::Positions).ok_or("POSITION")?;
        assert_eq!(positions.count(), 4);
        assert_eq!(positions.data_type(), gltf::accessor::DataType::F32);
        assert_eq!(positions.dimensions(), gltf::accessor::Dimensions::Vec3);
        assert_eq!(f64s(positions.min()), Some(vec![-1.0, 2.0, -2.0]));
        assert_eq!(f64s(positions.max()), Some(vec![3.0, 2.0, 0.5]));
        let indices = primitive.indices().ok_or("indices")?;
        assert_eq!(indices.data_type(), gltf::accessor::DataType::U16);
        assert_eq!(indices.count(), 6);

        let reader = primitive.reader(|_| gltf.blob.as_deref());
        let read: Vec<[u32; 3]> = {
            let flat: Vec<u32> = reader.read_indices().ok_or("read indices")?.into_u32().collect();
            flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
        };
        assert_eq!(read, scene.meshes[0].triangles);
        let uvs: Vec<Vec2> = reader.read_tex_coords(0).ok_or("read uvs")?.into_f32().map(Vec2::from).collect();
        assert_eq!(Some(uvs), scene.meshes[0].uvs, "UVs written as given (no transform applied again)");
        let positions: Vec<Vec3> = reader.read_positions().ok_or("read positions")?.map(Vec3::from).collect();
        assert_eq!(positions, scene.meshes[0].positions);

        let material = doc.materials().next().ok_or("material")?;
        assert_eq!(material.name(), Some("facade"));
        assert_eq!(material.alpha_mode(), gltf::material::AlphaMode::Opaque);
        assert_eq!(material.alpha_cutoff(), None);
        assert!(!material.double_sided());
        assert!(!material.unlit());
        let pbr = material.pbr_metallic_roughness();
        assert_eq!(pbr.base_color_factor(), [1.0; 4]);
        assert_eq!(pbr.metallic_factor(), 0.0);
        assert_eq!(pbr.roughness_factor(), 1.0);
        let info = pbr.base_color_texture().ok_or("base colour texture")?;
        assert_eq!(info.tex_coord(), 0);
        assert!(info.texture_transform().is_none());
        let sampler = info.texture().sampler();
        assert_eq!(sampler.mag_filter(), Some(gltf::texture::MagFilter::Nearest));
        assert_eq!(sampler.min_filter(), Some(gltf::texture::MinFilter::LinearMipmapNearest));
        assert_eq!(sampler.wrap_s(), gltf::texture::WrappingMode::ClampToEdge);
        assert_eq!(sampler.wrap_t(), gltf::texture::WrappingMode::MirroredRepeat);
        assert_eq!(info.texture().source().name(), Some("facade.jpg"));

        let (png, mime_type) = image_bytes(&gltf, 0)?;
        assert_eq!(mime_type, "image/png");
        let decoded = image::load_from_memory_with_format(png, image::ImageFormat::Png)?;
        assert_eq!(decoded.color(), image::ColorType::Rgb8);
        assert_eq!(decoded.as_bytes(), scene.images[0].pixels.as_slice(), "PNG is lossless");
        Ok(())
    }

    #[test]
    fn rgba8_mask_and_jpeg_fallbacks() -> TestResult {
        let mut scene = Scene::default();
        scene.images.push(gradient("leaves.png", 5, 3, PixelFormat::Rgba8)); // real alpha
        let mut opaque = gradient("opaque-rgba", 4, 4, PixelFormat::Rgba8);
        opaque.pixels.chunks_exact_mut(4).for_each(|p| p[3] = 255);
        scene.images.push(opaque);
        scene.images.push(gradient("rgb", 16, 16, PixelFormat::Rgb8));
        for image in 0..3 {
            scene.textures.push(Texture { name: String::new(), image, sampler: Sampler::default() });
        }
        scene.materials.push(Material {
            alpha_mode: AlphaMode::Mask { cutoff: 0.3 },
            double_sided: true,
            base_color_factor: Vec4::new(0.5, 0.25, 1.0, 0.75),
            ..textured_material("leaves", 0)
        });
        scene.materials.push(Material { alpha_mode: AlphaMode::Blend, ..textured_material("glass", 1) });
        scene.materials.push(textured_material("wall", 2));
        for m in 0..3 {
            scene.push_mesh(quad(&format!("quad {m}"), m, m as f32));
        }

        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        let materials: Vec<_> = gltf.document.materials().collect();
        assert_eq!(materials[0].alpha_mode(), gltf::material::AlphaMode::Mask);
        assert_eq!(materials[0].alpha_cutoff(), Some(0.3));
        assert!(materials[0].double_sided());
        assert_eq!(materials[0].pbr_metallic_roughness().base_color_factor(), [0.5, 0.25, 1.0, 0.75]);
        assert_eq!(materials[1].alpha_mode(), gltf::material::AlphaMode::Blend);
        assert_eq!(materials[1].alpha_cutoff(), None);
        // One sampler shared by the three textures; defaults written explicitly.
        assert_eq!(gltf.document.samplers().count(), 1);
        let sampler = gltf.document.samplers().next().ok_or("sampler")?;
        assert_eq!(sampler.mag_filter(), Some(gltf::texture::MagFilter::Linear));
        assert_eq!(sampler.min_filter(), Some(gltf::texture::MinFilter::LinearMipmapLinear));
        assert_eq!(sampler.wrap_s(), gltf::texture::WrappingMode::Repeat);

        let (png, mime_type) = image_bytes(&gltf, 0)?;
        assert_eq!(mime_type, "image/png");
        let decoded = image::load_from_memory_with_format(png, image::ImageFormat::Png)?;
        assert_eq!(decoded.color(), image::ColorType::Rgba8);
        assert_eq!(decoded.as_bytes(), scene.images[0].pixels.as_slice());

        // JPEG: real alpha stays PNG; opaque RGBA and RGB become JPEG.
        let options = ExportOptions { image_encoding: ImageEncoding::Jpeg { quality: 90 }, ..ExportOptions::default() };
        let gltf = parse(&write_glb(&scene, &options)?)?;
        let mimes: Vec<&str> = (0..3).map(|i| image_bytes(&gltf, i).map(|(_, m)| m)).collect::<Result<_, _>>()?;
        assert_eq!(mimes, ["image/png", "image/jpeg", "image/jpeg"]);
        for i in 1..3 {
            let (jpeg, _) = image_bytes(&gltf, i)?;
            assert_eq!(&jpeg[..2], &[0xFF, 0xD8], "JPEG SOI marker");
            let decoded = image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg)?;
            assert_eq!((decoded.width(), decoded.height()), (scene.images[i].width, scene.images[i].height));
        }

        let bad = ExportOptions { image_encoding: ImageEncoding::Jpeg { quality: 0 }, ..ExportOptions::default() };
        assert!(matches!(write_glb(&scene, &bad), Err(ExportError::JpegQuality { quality: 0 })));
        Ok(())
    }

    #[test]
    fn vertex_colours() -> TestResult {
        let mut scene = Scene::default();
        scene.materials.push(Material { base_color_factor: Vec4::new(2.0, 0.5, -1.0, 1.0), ..Material::default() });
        let mut mesh = quad("coloured", 0, 0.0);
        mesh.uvs = None;
        mesh.normals = None;
        let colors = vec![
            Vec4::new(1.0, 0.0, 0.0, 1.0),
            Vec4::new(0.0, 1.0, 0.0, 0.5),
            Vec4::new(0.0, 0.0, 1.0, 0.0),
            Vec4::new(1.5, -0.25, 0.125, 1.0), // clamped on export
        ];
        mesh.colors = Some(colors.clone());
        scene.push_mesh(mesh);

        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        assert_eq!(gltf.document.images().count(), 0);
        assert_eq!(gltf.document.textures().count(), 0);
        let primitive = gltf.document.meshes().next().ok_or("mesh")?.primitives().next().ok_or("primitive")?;
        let semantics: Vec<_> = primitive.attributes().map(|(s, _)| s).collect();
        assert_eq!(semantics, vec![Semantic::Positions, Semantic::Colors(0)]);
        let accessor = primitive.get(&Semantic::Colors(0)).ok_or("COLOR_0")?;
        assert_eq!(accessor.data_type(), gltf::accessor::DataType::F32);
        assert_eq!(accessor.dimensions(), gltf::accessor::Dimensions::Vec4);
        assert!(!accessor.normalized());
        let reader = primitive.reader(|_| gltf.blob.as_deref());
        let read: Vec<Vec4> = reader.read_colors(0).ok_or("read colours")?.into_rgba_f32().map(Vec4::from).collect();
        let want: Vec<Vec4> = colors.iter().map(|c| c.clamp(Vec4::ZERO, Vec4::ONE)).collect();
        assert_eq!(read, want);
        let material = gltf.document.materials().next().ok_or("material")?;
        assert_eq!(material.pbr_metallic_roughness().base_color_factor(), [1.0, 0.5, 0.0, 1.0]);
        Ok(())
    }

    #[test]
    fn unlit_material() -> TestResult {
        let mut scene = textured_quad_scene();
        scene.materials[0].unlit = true;
        scene.materials.push(Material { name: "lit".to_owned(), ..Material::default() });
        scene.push_mesh(Mesh { uvs: None, ..quad("lit", 1, 5.0) });
        let bytes = write_glb(&scene, &ExportOptions::default())?;
        let gltf = parse(&bytes)?;
        assert_eq!(gltf.document.extensions_used().collect::<Vec<_>>(), vec![UNLIT]);
        assert_eq!(gltf.document.extensions_required().count(), 0);
        let materials: Vec<_> = gltf.document.materials().collect();
        assert!(materials[0].unlit());
        assert!(!materials[1].unlit());
        let text = json_chunk(&bytes)?;
        assert!(text.contains(r#""extensions":{"KHR_materials_unlit":{}}"#), "{text}");
        Ok(())
    }

    #[test]
    fn large_mesh_uses_u32_indices() -> TestResult {
        // 257 x 257 = 66 049 vertices: more than u16 indices can address (65 535 is restart).
        let n = 257u32;
        let mut mesh = Mesh { name: "grid".to_owned(), ..Mesh::default() };
        for z in 0..n {
            for x in 0..n {
                mesh.positions.push(Vec3::new(x as f32 * 0.5, (x + z) as f32 * 0.01, -(z as f32) * 0.25));
            }
        }
        for z in 0..n - 1 {
            for x in 0..n - 1 {
                let i = z * n + x;
                mesh.triangles.push([i, i + 1, i + n + 1]);
                mesh.triangles.push([i, i + n + 1, i + n]);
            }
        }
        let mut scene = Scene { materials: vec![Material::default()], ..Scene::default() };
        scene.push_mesh(mesh);
        // Exactly 65 535 vertices still fits u16 (largest index 65 534).
        let small = Mesh {
            name: "small".to_owned(),
            positions: (0..65_535).map(|i| Vec3::new(i as f32, 0.0, (i % 7) as f32)).collect(),
            triangles: vec![[0, 65_534, 65_533]],
            ..Mesh::default()
        };
        scene.push_mesh(small);

        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        let meshes: Vec<_> = gltf.document.meshes().collect();
        let primitive = meshes[0].primitives().next().ok_or("primitive")?;
        let indices = primitive.indices().ok_or("indices")?;
        assert_eq!(indices.data_type(), gltf::accessor::DataType::U32);
        assert_eq!(indices.count(), scene.meshes[0].triangles.len() * 3);
        let positions = primitive.get(&Semantic::Positions).ok_or("POSITION")?;
        assert_eq!(f64s(positions.min()), Some(vec![0.0, 0.0, -64.0]));
        assert_eq!(f64s(positions.max()), Some(vec![128.0, f64::from(512.0f32 * 0.01), 0.0]));
        let reader = primitive.reader(|_| gltf.blob.as_deref());
        let read: Vec<u32> = reader.read_indices().ok_or("read indices")?.into_u32().collect();
        let want: Vec<u32> = scene.meshes[0].triangles.iter().flatten().copied().collect();
        assert_eq!(read, want);

        let primitive = meshes[1].primitives().next().ok_or("primitive")?;
        assert_eq!(primitive.indices().map(|a| a.data_type()), Some(gltf::accessor::DataType::U16));
        let reader = primitive.reader(|_| gltf.blob.as_deref());
        let read: Vec<u32> = reader.read_indices().ok_or("read indices")?.into_u32().collect();
        assert_eq!(read, vec![0, 65_534, 65_533]);
        Ok(())
    }

    #[test]
    fn skips_empty_meshes_and_pads_unaligned_views() -> TestResult {
        let mut scene = textured_quad_scene();
        scene.push_mesh(Mesh { name: "empty".to_owned(), positions: vec![Vec3::ZERO; 3], ..Mesh::default() });
        // One triangle: 6 bytes of u16 indices, so the next view needs padding.
        let triangle = Mesh {
            name: "triangle".to_owned(),
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::NEG_Z],
            normals: Some(vec![Vec3::Y; 3]),
            triangles: vec![[0, 1, 2]],
            ..Mesh::default()
        };
        scene.push_mesh(triangle);
        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        let names: Vec<_> = gltf.document.nodes().map(|n| n.name().map(str::to_owned)).collect();
        assert_eq!(names, vec![Some(scene.meshes[0].name.clone()), Some("triangle".to_owned())]);
        assert_eq!(gltf.document.meshes().count(), 2);
        let index_view = gltf.document.accessors().nth(4).ok_or("accessor")?.view().ok_or("view")?;
        assert_eq!(index_view.length(), 6);
        Ok(())
    }

    #[test]
    fn deterministic() -> TestResult {
        let mut scene = textured_quad_scene();
        scene.materials[0].unlit = true;
        scene.meshes[0].colors = Some(vec![Vec4::splat(0.5); 4]);
        let options = ExportOptions { generator: "test".to_owned(), ..ExportOptions::default() };
        let a = write_glb(&scene, &options)?;
        let b = write_glb(&scene.clone(), &options)?;
        assert_eq!(a, b);
        let jpeg = ExportOptions { image_encoding: ImageEncoding::Jpeg { quality: 80 }, ..options };
        assert_eq!(write_glb(&scene, &jpeg)?, write_glb(&scene, &jpeg)?);
        Ok(())
    }

    #[test]
    fn repairs_normals() -> TestResult {
        let mut scene = textured_quad_scene();
        scene.meshes[0].normals = Some(vec![Vec3::new(0.0, 2.0, 0.0), Vec3::ZERO, Vec3::NAN, Vec3::new(0.6, 0.8, 0.0)]);
        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        let primitive = gltf.document.meshes().next().ok_or("mesh")?.primitives().next().ok_or("primitive")?;
        let reader = primitive.reader(|_| gltf.blob.as_deref());
        let normals: Vec<Vec3> = reader.read_normals().ok_or("read normals")?.map(Vec3::from).collect();
        // Rescaled; replaced by the face normal (+Y for this quad); kept as is.
        assert_eq!(normals, vec![Vec3::Y, Vec3::Y, Vec3::Y, Vec3::new(0.6, 0.8, 0.0)]);
        Ok(())
    }

    #[test]
    fn textured_material_without_uvs_gets_an_untextured_copy() -> TestResult {
        let mut scene = textured_quad_scene();
        scene.push_mesh(Mesh { uvs: None, ..quad("no uvs", 0, 1.0) });
        scene.push_mesh(Mesh { uvs: None, ..quad("no uvs either", 0, 3.0) });
        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        let materials: Vec<_> = gltf.document.materials().collect();
        assert_eq!(materials.len(), 2);
        assert!(materials[0].pbr_metallic_roughness().base_color_texture().is_some());
        assert!(materials[1].pbr_metallic_roughness().base_color_texture().is_none());
        assert_eq!(materials[1].name(), Some("facade (no texture coordinates)"));
        let used: Vec<_> =
            gltf.document.meshes().filter_map(|m| m.primitives().next().and_then(|p| p.material().index())).collect();
        assert_eq!(used, vec![0, 1, 1]);
        Ok(())
    }

    /// A scene with no triangles (say, only skipped points and lines) still gives a valid GLB.
    fn no_triangles_scene() -> Scene {
        let mut scene = textured_quad_scene();
        scene.meshes[0].triangles.clear();
        scene
    }

    #[test]
    fn scenes_without_triangles() -> TestResult {
        let gltf = parse(&write_glb(&Scene::default(), &ExportOptions::default())?)?;
        assert_eq!(gltf.document.nodes().count(), 0);
        assert_eq!(gltf.document.buffers().count(), 0);
        assert_eq!(gltf.document.scenes().count(), 0);

        let scene = no_triangles_scene();
        let gltf = parse(&write_glb(&scene, &ExportOptions::default())?)?;
        assert_eq!(gltf.document.meshes().count(), 0);
        assert_eq!(gltf.document.accessors().count(), 0);
        assert_eq!(gltf.document.materials().count(), 1);
        let (png, mime_type) = image_bytes(&gltf, 0)?;
        assert_eq!(mime_type, "image/png");
        assert_eq!(image::load_from_memory(png)?.as_bytes(), scene.images[0].pixels.as_slice());
        Ok(())
    }

    #[test]
    fn rejects_bad_scenes() {
        let options = ExportOptions::default();
        let mut scene = textured_quad_scene();
        scene.meshes[0].material = 7;
        assert!(matches!(write_glb(&scene, &options), Err(ExportError::InvalidScene { .. })));
        let mut scene = textured_quad_scene();
        if let Some(uvs) = scene.meshes[0].uvs.as_mut() {
            uvs[2].x = f32::INFINITY;
        }
        let err = write_glb(&scene, &options).err();
        assert!(
            matches!(&err, Some(ExportError::NonFinite { what, .. }) if what.contains("TEXCOORD_0 of vertex 2")),
            "{err:?}"
        );
    }

    /// Not a unit test: writes sample GLBs for the Khronos validator, e.g.
    /// `GLB_SAMPLES_DIR=/tmp/glb cargo test -p ref-import export::tests::write_validator_samples -- --ignored`
    /// then `node tools/gltf-validate/validate.mjs --strict /tmp/glb/*.glb`.
    #[test]
    #[ignore = "writes files for the external validator"]
    fn write_validator_samples() -> TestResult {
        let dir = std::env::var_os("GLB_SAMPLES_DIR")
            .map_or_else(|| std::env::temp_dir().join("ref-import-export-samples"), std::path::PathBuf::from);
        std::fs::create_dir_all(&dir)?;

        let mut everything = textured_quad_scene();
        everything.images.push(gradient("leaves", 7, 5, PixelFormat::Rgba8));
        everything.textures.push(Texture { name: "leaves".to_owned(), image: 1, sampler: Sampler::default() });
        everything.materials.push(Material {
            alpha_mode: AlphaMode::Mask { cutoff: 0.4 },
            double_sided: true,
            unlit: true,
            ..textured_material("leaves", 1)
        });
        everything.materials.push(Material { alpha_mode: AlphaMode::Blend, ..Material::default() });
        everything.push_mesh(quad("leaves", 1, 4.0));
        let mut coloured = quad("coloured", 2, 6.0);
        coloured.uvs = None;
        coloured.colors = Some(vec![Vec4::new(1.0, 0.0, 0.0, 1.0), Vec4::ONE, Vec4::splat(0.5), Vec4::ZERO]);
        everything.push_mesh(coloured);
        everything.push_mesh(Mesh { uvs: None, ..quad("textured material, no uvs", 0, 8.0) });
        everything.push_mesh(Mesh { name: "empty".to_owned(), ..Mesh::default() });
        let mut grid = Mesh { name: "grid".to_owned(), ..Mesh::default() };
        let n = 300u32;
        for z in 0..n {
            for x in 0..n {
                grid.positions.push(Vec3::new(x as f32 * 0.1, ((x * z) % 13) as f32 * 0.03, z as f32 * -0.1));
            }
        }
        grid.normals = Some(vec![Vec3::new(0.0, 3.0, 0.0); grid.positions.len()]);
        for z in 0..n - 1 {
            for x in 0..n - 1 {
                let i = z * n + x;
                grid.triangles.push([i, i + n + 1, i + 1]);
                grid.triangles.push([i, i + n, i + n + 1]);
            }
        }
        grid.material = 2;
        everything.push_mesh(grid);

        let samples = [
            ("quad-png.glb", textured_quad_scene(), ExportOptions::default()),
            ("empty.glb", Scene::default(), ExportOptions::default()),
            ("no-triangles.glb", no_triangles_scene(), ExportOptions::default()),
            ("everything-png.glb", everything.clone(), ExportOptions::default()),
            (
                "everything-jpeg.glb",
                everything,
                ExportOptions { image_encoding: ImageEncoding::Jpeg { quality: 85 }, ..ExportOptions::default() },
            ),
        ];
        for (name, scene, options) in samples {
            let bytes = write_glb(&scene, &options)?;
            parse(&bytes)?;
            std::fs::write(dir.join(name), bytes)?;
        }
        println!("wrote samples to {}", dir.display());
        Ok(())
    }
}
