//! glTF 2.0 import (`.gltf` with external or embedded buffers, `.glb`).
//!
//! The `gltf` crate's JSON model ([`gltf::json`]) parses the document and checks its indices;
//! buffers, accessors and images are decoded here, because the crate's own importer rejects
//! `KHR_mesh_quantization` files and cannot report which element of a damaged file is wrong.
//! Stages: container -> JSON -> required extensions -> validation -> buffers -> materials ->
//! hierarchy -> primitives -> [`Scene::validate`].

mod accessor;
mod buffers;
pub(crate) mod glb;
mod materials;
mod nodes;
mod primitive;

use crate::ImportError;
use gltf::json;
use rayon::prelude::*;
use ref_scene::{Scene, Warning, WarningKind};
use std::path::Path;

/// Extensions this importer implements (and so accepts in `extensionsRequired`).
pub const SUPPORTED_REQUIRED: &[&str] = &["KHR_mesh_quantization", "KHR_texture_transform", "KHR_materials_unlit"];

/// Extensions that change shading details the renderer does not model; accepted when
/// required, with a warning, because the base colour and geometry stay right.
const IGNORABLE: &[&str] = &[
    "KHR_materials_emissive_strength",
    "KHR_materials_ior",
    "KHR_materials_specular",
    "KHR_materials_clearcoat",
    "KHR_materials_sheen",
    "KHR_materials_iridescence",
    "KHR_materials_anisotropy",
    "KHR_materials_dispersion",
    "KHR_lights_punctual",
    "KHR_materials_variants",
];

fn hint_for(extension: &str) -> &'static str {
    match extension {
        "KHR_draco_mesh_compression" | "EXT_meshopt_compression" => {
            "; decompress the file first, e.g. `npx @gltf-transform/cli copy in.glb out.glb` (which writes uncompressed geometry)"
        }
        "KHR_texture_basisu" | "EXT_texture_webp" | "EXT_texture_avif" => {
            "; convert its textures to PNG or JPEG first, e.g. with `npx @gltf-transform/cli png in.glb out.glb`"
        }
        _ => "",
    }
}

fn check_required_extensions(
    path: &Path,
    value: &serde_json::Value,
    warnings: &mut Vec<Warning>,
) -> Result<(), ImportError> {
    let Some(list) = value.get("extensionsRequired") else { return Ok(()) };
    let Some(list) = list.as_array() else {
        return Err(ImportError::invalid(path, "extensionsRequired", "is not an array"));
    };
    for ext in list {
        let Some(ext) = ext.as_str() else {
            return Err(ImportError::invalid(path, "extensionsRequired", "contains a non-string"));
        };
        if SUPPORTED_REQUIRED.contains(&ext) {
            continue;
        }
        if IGNORABLE.contains(&ext) {
            warnings.push(Warning {
                kind: WarningKind::IgnoredFeature,
                message: format!("required extension {ext} only affects shading that is not modelled; ignored"),
            });
            continue;
        }
        return Err(ImportError::UnsupportedExtension {
            path: path.to_owned(),
            extension: ext.to_owned(),
            hint: hint_for(ext).to_owned(),
        });
    }
    Ok(())
}

fn note_ignored(root: &json::Root, warnings: &mut Vec<Warning>) {
    let mut ignore = |what: String| warnings.push(Warning { kind: WarningKind::IgnoredFeature, message: what });
    if !root.animations.is_empty() {
        ignore(format!("{} animation(s) ignored (the static pose is rendered)", root.animations.len()));
    }
    if !root.cameras.is_empty() {
        ignore(format!("{} camera(s) ignored (the drone rig defines the cameras)", root.cameras.len()));
    }
    for ext in &root.extensions_used {
        let known = SUPPORTED_REQUIRED.contains(&ext.as_str()) || root.extensions_required.contains(ext);
        if !known {
            ignore(format!("optional extension {ext} ignored"));
        }
    }
}

/// A primitive whose POSITION names an accessor that does not exist: `(element, index, count)`.
fn position_out_of_range(v: &serde_json::Value) -> Option<(String, u64, usize)> {
    let len = v.get("accessors").and_then(|a| a.as_array()).map_or(0, Vec::len);
    let meshes = v.get("meshes")?.as_array()?;
    for (m, mesh) in meshes.iter().enumerate() {
        let Some(prims) = mesh.get("primitives").and_then(|p| p.as_array()) else { continue };
        for (p, prim) in prims.iter().enumerate() {
            if let Some(i) = prim.pointer("/attributes/POSITION").and_then(|i| i.as_u64())
                && i >= len as u64
            {
                return Some((format!("meshes[{m}].primitives[{p}].attributes.POSITION"), i, len));
            }
        }
    }
    None
}

/// The first integer above `u32::MAX` outside `extras` and `extensions` (where files keep data
/// of their own), except the byte lengths and offsets and counts gltf-json reads as 64-bit:
/// its element path and value. The path is built only for the value found.
fn oversize_integer(v: &serde_json::Value, key: Option<&str>) -> Option<(String, u64)> {
    match v {
        serde_json::Value::Number(n) => {
            let wide = key.is_some_and(|k| ["byteLength", "byteOffset", "count"].contains(&k));
            n.as_u64().filter(|&x| x > u64::from(u32::MAX) && !wide).map(|x| (String::new(), x))
        }
        serde_json::Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, x)| oversize_integer(x, None).map(|(at, v)| (format!("[{i}]{at}"), v))),
        serde_json::Value::Object(map) => map
            .iter()
            .filter(|(k, _)| k.as_str() != "extras" && k.as_str() != "extensions")
            .find_map(|(k, x)| oversize_integer(x, Some(k)).map(|(at, v)| (format!(".{k}{at}"), v))),
        _ => None,
    }
}

/// Imports glTF or GLB `bytes` read from `path` (used for messages and relative URIs).
pub fn import(path: &Path, bytes: &[u8]) -> Result<Scene, ImportError> {
    let malformed = |problem: String| ImportError::Malformed { path: path.to_owned(), problem };
    let (json_bytes, bin) = if glb::is_glb(bytes) {
        let g = glb::parse(bytes).map_err(malformed)?;
        (g.json, g.bin)
    } else {
        (bytes, None)
    };
    let value: serde_json::Value =
        serde_json::from_slice(json_bytes).map_err(|e| malformed(format!("invalid JSON: {e}")))?;
    let mut warnings = Vec::new();
    if let Some(version) = value.pointer("/asset/version").and_then(|v| v.as_str())
        && !version.starts_with("2.")
    {
        return Err(ImportError::invalid(
            path,
            "asset.version",
            format!("glTF version {version} is not supported (2.x is)"),
        ));
    }
    check_required_extensions(path, &value, &mut warnings)?;
    if let Some((element, v)) = oversize_integer(&value, None) {
        let element = element.trim_start_matches('.');
        // gltf-json reads element indices as u32 and would wrap 2^32 + 1 to 1.
        return Err(ImportError::invalid(path, element, format!("{v} is larger than a glTF index or count can be")));
    }
    if let Some((element, index, len)) = position_out_of_range(&value) {
        // gltf-json's validation indexes the POSITION accessor unchecked and would panic.
        return Err(ImportError::invalid(
            path,
            element,
            format!("refers to accessor {index}, which does not exist ({len} accessors)"),
        ));
    }
    let quantized = ["extensionsUsed", "extensionsRequired"].iter().any(|key| {
        value
            .get(key)
            .and_then(|l| l.as_array())
            .is_some_and(|l| l.iter().any(|e| e.as_str() == Some("KHR_mesh_quantization")))
    });
    drop(value);
    let root: json::Root = json::deserialize::from_slice(json_bytes)
        .map_err(|e| malformed(format!("not a valid glTF 2.0 document: {e}")))?;

    use json::validation::Validate;
    let mut problems = Vec::new();
    root.validate(&root, json::Path::new, &mut |p, e| {
        let p = p();
        if !(matches!(e, json::validation::Error::Unsupported) && p.as_str().starts_with("extensionsRequired")) {
            problems.push((p, e));
        }
    });
    if let Some((p, e)) = problems.into_iter().next() {
        let problem = match e {
            json::validation::Error::IndexOutOfBounds => {
                "refers to an element that does not exist (index out of range)"
            }
            json::validation::Error::Invalid => "has an invalid value",
            json::validation::Error::Missing => "is required but missing",
            json::validation::Error::Oversize => "is larger than this platform can address",
            json::validation::Error::Unsupported => "uses something this importer does not support",
        };
        return Err(ImportError::invalid(path, p.as_str(), problem));
    }
    note_ignored(&root, &mut warnings);

    let buffers = buffers::load_buffers(path, &root, bin)?;
    let mats = materials::build(path, &root)?;
    let hierarchy = nodes::build(path, &root)?;
    let ctx = primitive::Context {
        acc: accessor::Accessors { path, root: &root, buffers: &buffers },
        quantized,
        materials: &mats,
        hierarchy: &hierarchy,
    };
    // Texture decoding (often one large JPEG) overlaps with geometry conversion.
    let (images, outputs) = rayon::join(
        || materials::decode_images(path, &root, &buffers, &mats.image_sources),
        || hierarchy.scene_nodes.par_iter().map(|&n| ctx.node(n)).collect::<Result<Vec<_>, _>>(),
    );
    let outputs = outputs?;
    let images = images?;
    let mut scene = Scene { materials: mats.materials, textures: mats.textures, images, ..Scene::default() };
    let mut degenerate = 0;
    for out in outputs {
        degenerate += out.degenerate;
        warnings.extend(out.warnings);
        for mesh in out.meshes {
            scene.push_mesh(mesh);
        }
    }
    if degenerate > 0 {
        warnings.push(Warning {
            kind: WarningKind::DroppedGeometry,
            message: format!(
                "dropped {degenerate} index-degenerate triangle(s) (repeated vertex; they cover no pixels)"
            ),
        });
    }
    scene.warnings = warnings;
    scene.validate_import().map_err(|source| ImportError::Scene { path: path.to_owned(), source })?;
    Ok(scene)
}
