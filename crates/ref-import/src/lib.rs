//! Scene import and export: glTF 2.0 (`.gltf`, `.glb`) and Wavefront OBJ + MTL into the
//! renderer-ready [`ref_scene::Scene`], and GLB export of a scene.
//!
//! This is the only crate that touches the `gltf`, `tobj` and image-decoding dependencies.
//! Units and axes: glTF is Y-up in metres and imported as is; OBJ has no declared up axis, so
//! [`ImportOptions::up`] says which it is (`Z` for most photogrammetry exports, e.g. Helsinki
//! and UrbanScene3D) and Z-up files are turned into Y-up by `(x, y, z) -> (x, z, -y)`.
//!
//! ```no_run
//! let scene = ref_import::load(std::path::Path::new("city.glb"), &ref_import::ImportOptions::default())?;
//! println!("{} triangles", scene.triangle_count());
//! # Ok::<(), ref_import::ImportError>(())
//! ```

mod decode;
mod error;
pub mod export;
mod gltf;
mod obj;
mod obj_export;

pub use decode::{MAX_IMAGE_BYTES, MAX_IMAGE_SIDE, decode_image};
pub use error::ImportError;
pub use gltf::SUPPORTED_REQUIRED as SUPPORTED_GLTF_EXTENSIONS;
pub mod tiled;

pub use obj::ObjMaterialMode;
pub use obj_export::{ObjExportError, ObjExportOptions, write_obj};

use ref_scene::Scene;
use std::path::Path;

/// Which axis of an OBJ file points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// +Y up (the OBJ convention, and glTF's): no change.
    #[default]
    Y,
    /// +Z up (photogrammetry, GIS): `(x, y, z) -> (x, z, -y)`.
    Z,
}

/// Import settings. glTF files need none: the format fixes axes and units.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImportOptions {
    /// Up axis of OBJ files.
    pub up: UpAxis,
    /// How OBJ materials are shaded.
    pub obj_materials: ObjMaterialMode,
    /// Which level of detail of each tile a tiled scene takes.
    pub lod: tiled::Lod,
    /// How tiles of an OGC 3D Tiles tileset are chosen (read by `ref-tiles`).
    pub tileset: TilesetSelection,
}

/// Tile selection of a 3D Tiles tileset: refine while a tile's screen-space error, seen by
/// the default camera from `distance_m`, exceeds `max_sse_px`; or every leaf (`finest`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TilesetSelection {
    /// Distance from the camera to the content, metres (the flight's altitude above it).
    pub distance_m: f64,
    /// Largest screen-space error a selected tile may have, pixels.
    pub max_sse_px: f64,
    /// Every leaf, whatever its error.
    pub finest: bool,
}

impl Default for TilesetSelection {
    fn default() -> Self {
        TilesetSelection { distance_m: 120.0, max_sse_px: 16.0, finest: false }
    }
}

/// Scene file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Format {
    /// JSON glTF.
    Gltf,
    /// Binary glTF.
    Glb,
    /// Wavefront OBJ.
    Obj,
}

/// The format of `path` from its extension, or from the first bytes for GLB.
pub fn detect_format(path: &Path, head: &[u8]) -> Option<Format> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("glb") => Some(Format::Glb),
        Some("gltf") => Some(Format::Gltf),
        Some("obj") => Some(Format::Obj),
        _ if head.starts_with(b"glTF") => Some(Format::Glb),
        _ => None,
    }
}

/// Loads a scene file (`.gltf`, `.glb` or `.obj`).
pub fn load(path: &Path, options: &ImportOptions) -> Result<Scene, ImportError> {
    let format = detect_format(path, b"").or_else(|| {
        let mut head = [0u8; 4];
        use std::io::Read;
        ref_files::open_regular(path, u64::MAX).ok()?.read_exact(&mut head).ok()?;
        detect_format(path, &head)
    });
    match format {
        Some(Format::Gltf | Format::Glb) => {
            let bytes =
                ref_files::read_regular(path, ref_files::MAX_SCENE_FILE_BYTES).map_err(|e| ImportError::io(path, e))?;
            gltf::import(path, &bytes)
        }
        Some(Format::Obj) => obj::import(path, options),
        None => {
            if !path.exists() {
                return Err(ImportError::io(path, std::io::Error::from(std::io::ErrorKind::NotFound)));
            }
            Err(ImportError::UnknownFormat { path: path.to_owned() })
        }
    }
}

/// Imports glTF or GLB bytes already in memory; `path` names them in messages and anchors
/// relative URIs.
pub fn import_gltf_bytes(path: &Path, bytes: &[u8]) -> Result<Scene, ImportError> {
    gltf::import(path, bytes)
}
