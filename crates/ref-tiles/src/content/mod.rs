//! Stage 4: tile contents, recognised by their first bytes (`b3dm`, `i3dm`, `cmpt`, `pnts`,
//! `glTF`, or JSON glTF), each turned into glTF models with the transforms that place them in
//! the tile's frame (`tile_from_gltf`, which includes the Y-up-to-Z-up rotation). Point clouds
//! and unknown formats are skipped with a warning.

mod b3dm;
mod feature_table;
mod gltf;
mod i3dm;

use crate::files::Files;
use crate::select::Selected;
use crate::{TilesError, TilesOptions};
use glam::{DMat4, DVec3};
use ref_scene::Scene;
use std::path::Path;

/// Composite tiles nested deeper than this are refused.
const MAX_COMPOSITE_DEPTH: u32 = 8;

/// glTF's Y-up frame to 3D Tiles' Z-up frame: `(x, y, z) -> (x, -z, y)` (a +90 degree
/// rotation about x, the matrix the 3D Tiles specification gives).
pub(crate) const Z_UP_FROM_Y_UP: DMat4 = DMat4::from_cols_array(&[
    1.0, 0.0, 0.0, 0.0, //
    0.0, 0.0, 1.0, 0.0, //
    0.0, -1.0, 0.0, 0.0, //
    0.0, 0.0, 0.0, 1.0,
]);

/// What a content file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ContentKind {
    /// Batched 3D Model.
    B3dm,
    /// Instanced 3D Model.
    I3dm,
    /// Composite of other tiles.
    Cmpt,
    /// Binary glTF.
    Glb,
    /// JSON glTF.
    Gltf,
    /// Point cloud: skipped (the renderer draws triangles).
    Pnts,
    /// Anything else: skipped.
    Unknown,
}

/// One glTF model and where its copies go.
#[derive(Debug)]
pub(crate) struct Part {
    pub scene: Scene,
    /// `tile_from_gltf` per placed copy (one, or one per i3dm instance).
    pub tile_from_gltf: Vec<DMat4>,
}

/// A content file, loaded.
#[derive(Debug)]
pub(crate) struct Loaded {
    pub kind: ContentKind,
    pub parts: Vec<Part>,
    /// Placed copies of models (i3dm: `INSTANCES_LENGTH`; b3dm and glTF: 1; skipped: 0).
    pub instances: usize,
    /// Skipped point clouds / unknown contents (kept apart: the scene validator needs them).
    pub skipped_points: bool,
    pub warnings: Vec<String>,
}

/// Reads and decodes the content of a selected tile.
pub(crate) fn load(files: &Files, sel: &Selected, options: &TilesOptions) -> Result<Loaded, TilesError> {
    let (path, bytes) = files.read(&sel.tileset, &sel.uri, &sel.file, options.max_content_bytes, "tile content")?;
    let mut loaded = Loaded {
        kind: ContentKind::Unknown,
        parts: Vec::new(),
        instances: 0,
        skipped_points: false,
        warnings: Vec::new(),
    };
    loaded.kind = load_bytes(files, &path, &bytes, sel, options, 0, &mut loaded)?;
    Ok(loaded)
}

fn load_bytes(
    files: &Files,
    path: &Path,
    bytes: &[u8],
    sel: &Selected,
    options: &TilesOptions,
    depth: u32,
    out: &mut Loaded,
) -> Result<ContentKind, TilesError> {
    let magic = bytes.get(..4).unwrap_or(&[]);
    match magic {
        b"b3dm" => {
            let b = b3dm::parse(path, bytes)?;
            let (scene, rtc) = gltf::import(files, path, b.glb, &mut out.warnings)?;
            let t = DMat4::from_translation(b.rtc_center.unwrap_or(DVec3::ZERO) + rtc) * Z_UP_FROM_Y_UP;
            out.parts.push(Part { scene, tile_from_gltf: vec![t] });
            out.instances += 1;
            Ok(ContentKind::B3dm)
        }
        b"i3dm" => {
            let t = i3dm::parse(path, bytes, &sel.world_from_tile, &mut out.warnings)?;
            let (scene, rtc) = match t.gltf {
                i3dm::GltfSource::Embedded(glb) => gltf::import(files, path, glb, &mut out.warnings)?,
                i3dm::GltfSource::Uri(uri) => {
                    let file = files.resolve(path, &uri)?;
                    let (gltf_path, gltf_bytes) =
                        files.read(path, &uri, &file, options.max_content_bytes, "tile content")?;
                    gltf::import(files, &gltf_path, &gltf_bytes, &mut out.warnings)?
                }
            };
            let model = DMat4::from_translation(rtc) * Z_UP_FROM_Y_UP;
            out.instances += t.instances.len();
            out.parts.push(Part { scene, tile_from_gltf: t.instances.iter().map(|m| *m * model).collect() });
            Ok(ContentKind::I3dm)
        }
        b"cmpt" => {
            if depth >= MAX_COMPOSITE_DEPTH {
                return Err(TilesError::corrupt(
                    path,
                    "cmpt",
                    format!("composites nested deeper than {MAX_COMPOSITE_DEPTH}"),
                ));
            }
            let corrupt = |p: String| TilesError::corrupt(path, "cmpt", p);
            let u32_at = |o: usize| bytes.get(o..o + 4).map_or(0, |s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
            if bytes.len() < 16 {
                return Err(corrupt(format!("file has {} bytes, the header needs 16", bytes.len())));
            }
            if u32_at(4) != 1 {
                return Err(corrupt(format!("version {} (1 expected)", u32_at(4))));
            }
            let byte_length = u32_at(8) as usize;
            if byte_length > bytes.len() || byte_length < 16 {
                return Err(corrupt(format!(
                    "header declares byteLength {byte_length}, the file has {} bytes",
                    bytes.len()
                )));
            }
            let tiles = u32_at(12);
            let mut at = 16usize;
            for i in 0..tiles {
                if at + 12 > byte_length {
                    return Err(corrupt(format!("inner tile {i} starts at byte {at}, past the end ({byte_length})")));
                }
                let len = u32_at(at + 8) as usize;
                if len < 12 || at + len > byte_length {
                    return Err(corrupt(format!(
                        "inner tile {i} declares {len} bytes at byte {at}, past the end ({byte_length})"
                    )));
                }
                load_bytes(files, path, &bytes[at..at + len], sel, options, depth + 1, out)?;
                at += len;
            }
            Ok(ContentKind::Cmpt)
        }
        b"pnts" => {
            out.skipped_points = true;
            out.warnings.push(format!("{}: point cloud (pnts) skipped: the renderer draws triangles", path.display()));
            Ok(ContentKind::Pnts)
        }
        b"glTF" => {
            let (scene, rtc) = gltf::import(files, path, bytes, &mut out.warnings)?;
            out.parts.push(Part { scene, tile_from_gltf: vec![DMat4::from_translation(rtc) * Z_UP_FROM_Y_UP] });
            out.instances += 1;
            Ok(ContentKind::Glb)
        }
        _ if bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{') => {
            let value: Option<serde_json::Value> = serde_json::from_slice(bytes).ok();
            if value.as_ref().is_some_and(|v| v.get("root").is_some() && v.get("asset").is_some()) {
                out.warnings.push(format!(
                    "{}: a tileset JSON used as content without a .json name: skipped (name it *.json)",
                    path.display()
                ));
                return Ok(ContentKind::Unknown);
            }
            let (scene, rtc) = gltf::import(files, path, bytes, &mut out.warnings)?;
            out.parts.push(Part { scene, tile_from_gltf: vec![DMat4::from_translation(rtc) * Z_UP_FROM_Y_UP] });
            out.instances += 1;
            Ok(ContentKind::Gltf)
        }
        _ => {
            let shown: String = magic.iter().map(|&b| if b.is_ascii_graphic() { b as char } else { '.' }).collect();
            out.warnings.push(format!("{}: unknown tile content format (magic '{shown}'): skipped", path.display()));
            Ok(ContentKind::Unknown)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_up_to_z_up_is_the_specified_rotation() {
        // glTF +Y (up) becomes tile +Z; glTF +Z (towards the viewer) becomes tile -Y.
        assert_eq!(Z_UP_FROM_Y_UP.transform_vector3(DVec3::Y), DVec3::Z);
        assert_eq!(Z_UP_FROM_Y_UP.transform_vector3(DVec3::Z), -DVec3::Y);
        assert_eq!(Z_UP_FROM_Y_UP.transform_vector3(DVec3::X), DVec3::X);
    }
}
