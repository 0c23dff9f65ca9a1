//! Materials, textures, samplers and images. Only images that a base colour texture uses are
//! decoded (normal or occlusion maps are not needed by the renderer), in parallel.

use super::buffers::read_uri;
use crate::{ImportError, decode::decode_image};
use glam::{Vec2, Vec4};
use gltf::json::{self, validation::Checked};
use rayon::prelude::*;
use ref_scene::{AlphaMode, Filter, Image, Material, MinFilter, Sampler, Texture, TextureRef, TextureTransform, Wrap};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

/// Materials in glTF order, then the glTF default material (for primitives without one).
#[derive(Debug)]
pub struct Materials {
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    /// glTF image index of each scene image, in scene order (decoded by [`decode_images`]).
    pub image_sources: Vec<usize>,
}

impl Materials {
    /// Index of the default material.
    pub fn default_material(&self) -> u32 {
        (self.materials.len() - 1) as u32
    }
}

fn sampler(root: &json::Root, texture: &json::Texture, path: &Path, element: &str) -> Result<Sampler, ImportError> {
    let Some(index) = texture.sampler else { return Ok(Sampler::default()) };
    let s = root.samplers.get(index.value()).ok_or_else(|| {
        ImportError::invalid(
            path,
            element,
            format!("sampler {} does not exist ({} defined)", index.value(), root.samplers.len()),
        )
    })?;
    let wrap = |w: &Checked<json::texture::WrappingMode>| match w {
        Checked::Valid(json::texture::WrappingMode::ClampToEdge) => Ok(Wrap::ClampToEdge),
        Checked::Valid(json::texture::WrappingMode::MirroredRepeat) => Ok(Wrap::MirroredRepeat),
        Checked::Valid(json::texture::WrappingMode::Repeat) => Ok(Wrap::Repeat),
        Checked::Invalid => {
            Err(ImportError::invalid(path, format!("samplers[{}]", index.value()), "invalid wrap mode"))
        }
    };
    use json::texture::{MagFilter as JMag, MinFilter as JMin};
    let mag_filter = match s.mag_filter {
        Some(Checked::Valid(JMag::Nearest)) => Filter::Nearest,
        _ => Filter::Linear,
    };
    let min_filter = match s.min_filter {
        Some(Checked::Valid(JMin::Nearest)) => MinFilter::Nearest,
        Some(Checked::Valid(JMin::Linear)) => MinFilter::Linear,
        Some(Checked::Valid(JMin::NearestMipmapNearest)) => MinFilter::NearestMipmapNearest,
        Some(Checked::Valid(JMin::LinearMipmapNearest)) => MinFilter::LinearMipmapNearest,
        Some(Checked::Valid(JMin::NearestMipmapLinear)) => MinFilter::NearestMipmapLinear,
        _ => MinFilter::LinearMipmapLinear,
    };
    Ok(Sampler { mag_filter, min_filter, wrap_s: wrap(&s.wrap_s)?, wrap_t: wrap(&s.wrap_t)? })
}

/// The image's own name, else its file URI; `None` for an unnamed embedded image.
fn image_name(image: &json::Image) -> Option<String> {
    image.name.clone().or_else(|| image.uri.clone().filter(|u| !u.starts_with("data:")))
}

/// How messages name image `index`: `3 ('wall.png')`, or `3 (embedded)`.
fn image_label(index: usize, image: &json::Image) -> String {
    match image_name(image) {
        Some(name) => format!("{index} ('{name}')"),
        None => format!("{index} (embedded)"),
    }
}

/// The image's bytes and its label for messages.
fn image_bytes<'b>(
    path: &Path,
    root: &json::Root,
    buffers: &'b [Cow<'b, [u8]>],
    index: usize,
) -> Result<(String, Cow<'b, [u8]>), ImportError> {
    let element = format!("images[{index}]");
    let image = root.images.get(index).ok_or_else(|| {
        ImportError::invalid(path, &element, format!("image {index} does not exist ({} defined)", root.images.len()))
    })?;
    let label = image_label(index, image);
    match (&image.uri, image.buffer_view) {
        (Some(uri), _) => {
            let bytes = read_uri(path, &element, uri, ref_files::MAX_TEXTURE_FILE_BYTES).map_err(|e| match e {
                ImportError::Reference { file, source, .. } => ImportError::Image {
                    path: path.to_owned(),
                    image: label.clone(),
                    problem: format!("cannot read {}: {source}", file.display()),
                },
                other => other,
            })?;
            Ok((label, Cow::Owned(bytes)))
        }
        (None, Some(view)) => {
            let v = root.buffer_views.get(view.value()).ok_or_else(|| {
                ImportError::invalid(path, &element, format!("bufferView {} does not exist", view.value()))
            })?;
            let data = buffers.get(v.buffer.value()).ok_or_else(|| {
                ImportError::invalid(path, format!("bufferViews[{}]", view.value()), "buffer does not exist")
            })?;
            let start = v.byte_offset.map_or(0, |o| o.0);
            let bytes = start
                .checked_add(v.byte_length.0)
                .filter(|&e| e <= data.len() as u64)
                .map(|end| Cow::Borrowed(&data[start as usize..end as usize]))
                .ok_or_else(|| {
                    ImportError::invalid(
                        path,
                        format!("bufferViews[{}]", view.value()),
                        "runs past the end of its buffer",
                    )
                })?;
            Ok((label, bytes))
        }
        (None, None) => Err(ImportError::invalid(path, element, "has neither a uri nor a bufferView")),
    }
}

fn transform(info: &json::texture::Info) -> (u32, Option<TextureTransform>) {
    let t = info.extensions.as_ref().and_then(|e| e.texture_transform.as_ref());
    match t {
        Some(t) => (
            t.tex_coord.unwrap_or(info.tex_coord),
            Some(TextureTransform {
                offset: Vec2::from_array(t.offset.0),
                rotation_rad: t.rotation.0,
                scale: Vec2::from_array(t.scale.0),
            }),
        ),
        None => (info.tex_coord, None),
    }
}

pub fn build(path: &Path, root: &json::Root) -> Result<Materials, ImportError> {
    let mut textures = Vec::new();
    let mut texture_of: BTreeMap<usize, u32> = BTreeMap::new();
    let mut image_of: BTreeMap<usize, u32> = BTreeMap::new();
    let mut materials = Vec::with_capacity(root.materials.len() + 1);
    for (i, m) in root.materials.iter().enumerate() {
        let element = format!("materials[{i}]");
        let pbr = &m.pbr_metallic_roughness;
        let base_color_texture = match &pbr.base_color_texture {
            None => None,
            Some(info) => {
                let t = info.index.value();
                let tex = root.textures.get(t).ok_or_else(|| {
                    ImportError::invalid(
                        path,
                        format!("{element}.pbrMetallicRoughness.baseColorTexture"),
                        format!("texture {t} does not exist ({} defined)", root.textures.len()),
                    )
                })?;
                let scene_texture = match texture_of.get(&t) {
                    Some(&s) => s,
                    None => {
                        let img = tex.source.value();
                        if img >= root.images.len() {
                            return Err(ImportError::invalid(
                                path,
                                format!("textures[{t}].source"),
                                format!("image {img} does not exist ({} defined)", root.images.len()),
                            ));
                        }
                        let next = image_of.len() as u32;
                        let image = *image_of.entry(img).or_insert(next);
                        let s = textures.len() as u32;
                        textures.push(Texture {
                            name: tex.name.clone().unwrap_or_else(|| format!("texture {t}")),
                            image,
                            sampler: sampler(root, tex, path, &format!("textures[{t}].sampler"))?,
                        });
                        texture_of.insert(t, s);
                        s
                    }
                };
                let (tex_coord, transform) = transform(info);
                Some(TextureRef { texture: scene_texture, tex_coord, transform })
            }
        };
        let alpha_mode = match m.alpha_mode {
            Checked::Valid(json::material::AlphaMode::Mask) => {
                AlphaMode::Mask { cutoff: m.alpha_cutoff.map_or(0.5, |c| c.0) }
            }
            Checked::Valid(json::material::AlphaMode::Blend) => AlphaMode::Blend,
            _ => AlphaMode::Opaque,
        };
        let f = pbr.base_color_factor.0;
        materials.push(Material {
            name: m.name.clone().unwrap_or_else(|| format!("material {i}")),
            base_color_factor: Vec4::from_array(f),
            base_color_texture,
            alpha_mode,
            double_sided: m.double_sided,
            unlit: m.extensions.as_ref().is_some_and(|e| e.unlit.is_some()),
        });
    }
    materials.push(Material::default());

    let mut order: Vec<(u32, usize)> = image_of.iter().map(|(&img, &s)| (s, img)).collect();
    order.sort_unstable();
    Ok(Materials { materials, textures, image_sources: order.into_iter().map(|(_, img)| img).collect() })
}

/// Decodes the used images in parallel; order (and so indices) is fixed by `image_sources`.
pub fn decode_images(
    path: &Path,
    root: &json::Root,
    buffers: &[Cow<'_, [u8]>],
    sources: &[usize],
) -> Result<Vec<Image>, ImportError> {
    sources
        .par_iter()
        .map(|&img| {
            let (label, bytes) = image_bytes(path, root, buffers, img)?;
            let name = root.images.get(img).and_then(image_name).unwrap_or_else(|| format!("image {img}"));
            decode_image(&name, &bytes).map_err(|problem| ImportError::Image {
                path: path.to_owned(),
                image: label,
                problem,
            })
        })
        .collect()
}
