//! glTF content, prepared for `ref_import` and imported by it. Before import the glTF JSON is
//! checked and, where 3D Tiles producers rely on extensions the importer does not know,
//! rewritten:
//! - `CESIUM_RTC`: its `center` is taken out and returned (the caller translates the model by
//!   it in the Z-up tile frame, as Cesium does), and the extension removed;
//! - `KHR_techniques_webgl` (custom shaders, e.g. the tree billboards of Cesium's samples): the
//!   technique's diffuse texture (`u_diffuse`, or the first texture value) becomes the base
//!   colour texture, the extension is removed, with a warning;
//! - every external `buffers[].uri` and `images[].uri` must stay inside the tileset's folder.
//!
//! The model is imported in its own (Y-up) frame; the caller places it.

use crate::TilesError;
use crate::files::Files;
use crate::subtree::trim_padding;
use glam::DVec3;
use ref_scene::Scene;
use serde_json::Value;
use std::path::Path;

struct Glb<'a> {
    json: &'a [u8],
    bin: Option<&'a [u8]>,
}

fn parse_glb<'a>(path: &Path, bytes: &'a [u8]) -> Result<Glb<'a>, TilesError> {
    let corrupt = |p: String| TilesError::corrupt(path, "glb", p);
    let u32_at = |o: usize| bytes.get(o..o + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
    if bytes.len() < 20 {
        return Err(corrupt(format!("{} bytes is too short for a GLB header", bytes.len())));
    }
    let version = u32_at(4).unwrap_or(0);
    if version != 2 {
        return Err(corrupt(format!(
            "glTF container version {version}: only glTF 2.0 is supported (convert glTF 1.0 tiles first)"
        )));
    }
    let length = u32_at(8).unwrap_or(0) as usize;
    if length > bytes.len() || length < 20 {
        return Err(corrupt(format!("GLB header declares {length} bytes, {} are there", bytes.len())));
    }
    let bytes = &bytes[..length];
    let json_len = u32_at(12).unwrap_or(0) as usize;
    if u32_at(16) != Some(0x4E4F_534A) || 20 + json_len > length {
        return Err(corrupt("first GLB chunk is not a JSON chunk within the file".into()));
    }
    let json = &bytes[20..20 + json_len];
    let mut at = (20 + json_len + 3) & !3;
    let mut bin = None;
    while at + 8 <= length {
        let len = u32_at(at).unwrap_or(0) as usize;
        let kind = u32_at(at + 4).unwrap_or(0);
        let end = at + 8 + len;
        if end > length {
            return Err(corrupt(format!("GLB chunk at byte {at} ({len} bytes) runs past the end")));
        }
        if kind == 0x004E_4942 && bin.is_none() {
            bin = Some(&bytes[at + 8..end]);
        }
        at = (end + 3) & !3;
    }
    Ok(Glb { json, bin })
}

fn write_glb(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
    let mut json = json.to_vec();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin_chunk = Vec::new();
    if let Some(b) = bin {
        let mut b = b.to_vec();
        while !b.len().is_multiple_of(4) {
            b.push(0);
        }
        bin_chunk.extend((b.len() as u32).to_le_bytes());
        bin_chunk.extend(0x004E_4942u32.to_le_bytes());
        bin_chunk.extend(b);
    }
    let total = 12 + 8 + json.len() + bin_chunk.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(0x4E4F_534Au32.to_le_bytes());
    out.extend(json);
    out.extend(bin_chunk);
    out
}

fn remove_extension_name(root: &mut Value, name: &str) {
    for list in ["extensionsRequired", "extensionsUsed"] {
        if let Some(Value::Array(a)) = root.get_mut(list) {
            a.retain(|v| v.as_str() != Some(name));
            if a.is_empty()
                && let Some(o) = root.as_object_mut()
            {
                o.remove(list);
            }
        }
    }
    if let Some(Value::Object(ext)) = root.get_mut("extensions") {
        ext.remove(name);
    }
}

fn uses_extension(root: &Value, name: &str) -> bool {
    ["extensionsRequired", "extensionsUsed"]
        .iter()
        .any(|l| root.get(l).and_then(Value::as_array).is_some_and(|a| a.iter().any(|v| v.as_str() == Some(name))))
        || root.pointer(&format!("/extensions/{name}")).is_some()
}

/// The technique's diffuse texture of each material becomes its base colour texture.
fn convert_techniques(root: &mut Value) {
    let Some(Value::Array(materials)) = root.get_mut("materials") else { return };
    for m in materials {
        let Some(values) = m.pointer("/extensions/KHR_techniques_webgl/values").cloned() else { continue };
        let texture = values
            .get("u_diffuse")
            .filter(|v| v.get("index").is_some())
            .or_else(|| values.as_object().and_then(|o| o.values().find(|v| v.get("index").is_some())))
            .cloned();
        if let Some(Value::Object(ext)) = m.get_mut("extensions") {
            ext.remove("KHR_techniques_webgl");
        }
        if let (Some(t), Some(obj)) = (texture, m.as_object_mut()) {
            let pbr = obj.entry("pbrMetallicRoughness").or_insert_with(|| Value::Object(Default::default()));
            if let Some(pbr) = pbr.as_object_mut() {
                pbr.entry("baseColorTexture").or_insert(t);
            }
        }
    }
}

/// Imports glTF or GLB `bytes` found in (or named by) the content file `path`. Returns the
/// scene in the glTF's own frame and the `CESIUM_RTC` centre (zero without one).
pub(crate) fn import(
    files: &Files,
    path: &Path,
    bytes: &[u8],
    warnings: &mut Vec<String>,
) -> Result<(Scene, DVec3), TilesError> {
    let is_glb = bytes.starts_with(b"glTF");
    let (json_bytes, bin) = if is_glb {
        let g = parse_glb(path, bytes)?;
        (g.json, g.bin)
    } else {
        (bytes, None)
    };
    let mut root: Value = serde_json::from_slice(trim_padding(json_bytes))
        .map_err(|e| TilesError::corrupt(path, "glb", format!("glTF JSON is invalid: {e}")))?;
    let mut changed = false;
    let mut rtc = DVec3::ZERO;
    if uses_extension(&root, "CESIUM_RTC") {
        let center = root.pointer("/extensions/CESIUM_RTC/center").and_then(Value::as_array).cloned();
        let nums: Vec<f64> = center.iter().flatten().filter_map(Value::as_f64).collect();
        if nums.len() != 3 || nums.iter().any(|v| !v.is_finite()) {
            return Err(TilesError::corrupt(path, "glb", "CESIUM_RTC needs a center of 3 finite numbers"));
        }
        rtc = DVec3::new(nums[0], nums[1], nums[2]);
        remove_extension_name(&mut root, "CESIUM_RTC");
        changed = true;
    }
    if uses_extension(&root, "KHR_techniques_webgl") {
        convert_techniques(&mut root);
        remove_extension_name(&mut root, "KHR_techniques_webgl");
        warnings.push(format!(
            "{}: KHR_techniques_webgl shaders ignored: each material's diffuse texture is drawn as its base colour",
            path.display()
        ));
        changed = true;
    }
    for list in ["buffers", "images"] {
        for (i, item) in root.get(list).and_then(Value::as_array).into_iter().flatten().enumerate() {
            if let Some(uri) = item.get("uri").and_then(Value::as_str)
                && !uri.starts_with("data:")
            {
                files.resolve(path, uri).map_err(|e| match e {
                    TilesError::BadUri { referrer, uri, problem } => {
                        TilesError::BadUri { referrer, uri, problem: format!("{list}[{i}]: {problem}") }
                    }
                    other => other,
                })?;
            }
        }
    }
    let rewritten;
    let bytes = if changed {
        let json = serde_json::to_vec(&root).map_err(|e| TilesError::corrupt(path, "glb", e.to_string()))?;
        rewritten = if is_glb { write_glb(&json, bin) } else { json };
        &rewritten[..]
    } else {
        bytes
    };
    let scene = ref_import::import_gltf_bytes(path, bytes)
        .map_err(|source| TilesError::Import { path: path.to_owned(), source })?;
    Ok((scene, rtc))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn glb_round_trip_and_damage() {
        let g = write_glb(br#"{"asset":{"version":"2.0"}}"#, Some(&[1, 2, 3]));
        let p = parse_glb(Path::new("x.glb"), &g).unwrap();
        assert_eq!(trim_padding(p.json), br#"{"asset":{"version":"2.0"}}"#);
        assert_eq!(&p.bin.unwrap()[..3], &[1, 2, 3]);
        for n in 0..g.len() {
            let _ = parse_glb(Path::new("x.glb"), &g[..n]);
        }
        let mut v1 = g.clone();
        v1[4] = 1;
        assert!(parse_glb(Path::new("x.glb"), &v1).err().unwrap().to_string().contains("glTF 2.0"));
    }

    #[test]
    fn techniques_become_base_colour() {
        let mut root: Value = serde_json::from_str(
            r#"{"extensionsRequired":["KHR_techniques_webgl"],"extensionsUsed":["KHR_techniques_webgl"],
                "materials":[{"extensions":{"KHR_techniques_webgl":{"technique":0,"values":{"u_diffuse":{"index":0,"texCoord":0}}}}}]}"#,
        )
        .unwrap();
        convert_techniques(&mut root);
        remove_extension_name(&mut root, "KHR_techniques_webgl");
        assert_eq!(root.pointer("/materials/0/pbrMetallicRoughness/baseColorTexture/index"), Some(&Value::from(0)));
        assert!(root.get("extensionsRequired").is_none());
        assert!(root.pointer("/materials/0/extensions/KHR_techniques_webgl").is_none());
    }
}
