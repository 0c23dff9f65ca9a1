//! Stage 1: a `tileset.json` parsed into typed tiles (serde), with its version checked. Unknown
//! properties (`extras`, `metadata`, `properties`, optional extensions) are ignored on purpose:
//! real tilesets carry many.

use crate::TilesError;
use crate::volume::Volume;
use glam::DMat4;
use serde::Deserialize;
use std::path::Path;

/// Required 3D Tiles extensions that this reader implements: 1.0's glTF content (`.glb` /
/// `.gltf` tile contents, read as 1.1 reads them). Any other required extension (the 1.0
/// drafts of implicit tiling and multiple contents among them, whose properties sit under
/// `extensions`) is refused.
const SUPPORTED_REQUIRED: &[&str] = &["3DTILES_content_gltf"];

#[derive(Debug, Deserialize)]
pub(crate) struct TilesetJson {
    pub asset: AssetJson,
    pub root: TileJson,
    #[serde(default, rename = "extensionsRequired")]
    pub extensions_required: Vec<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct AssetJson {
    pub version: String,
}

#[derive(Debug, Deserialize)]
pub(crate) struct TileJson {
    #[serde(rename = "boundingVolume")]
    pub bounding_volume: VolumeJson,
    #[serde(rename = "geometricError")]
    pub geometric_error: f64,
    pub refine: Option<String>,
    pub transform: Option<Vec<f64>>,
    pub content: Option<ContentJson>,
    pub contents: Option<Vec<ContentJson>>,
    #[serde(default)]
    pub children: Vec<TileJson>,
    #[serde(rename = "implicitTiling")]
    pub implicit_tiling: Option<ImplicitJson>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct VolumeJson {
    #[serde(rename = "box")]
    pub box_: Option<Vec<f64>>,
    pub region: Option<Vec<f64>>,
    pub sphere: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct ContentJson {
    pub uri: Option<String>,
    /// The pre-1.0 name of `uri`.
    pub url: Option<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct ImplicitJson {
    #[serde(rename = "subdivisionScheme")]
    pub subdivision_scheme: String,
    #[serde(rename = "subtreeLevels")]
    pub subtree_levels: u32,
    #[serde(rename = "availableLevels")]
    pub available_levels: Option<u32>,
    /// The draft extension's name: the deepest level (availableLevels - 1).
    #[serde(rename = "maximumLevel")]
    pub maximum_level: Option<u32>,
    pub subtrees: SubtreesJson,
}

#[derive(Debug, Deserialize)]
pub(crate) struct SubtreesJson {
    pub uri: String,
}

/// How a tile's children add to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Refine {
    /// Children replace the parent.
    Replace,
    /// Children are drawn with the parent.
    Add,
}

/// Parses a tileset JSON file and checks its version and required extensions.
pub(crate) fn parse(path: &Path, bytes: &[u8]) -> Result<TilesetJson, TilesError> {
    let json_err = |problem: String| TilesError::TilesetJson { path: path.to_owned(), problem };
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| json_err(e.to_string()))?;
    let version = value.pointer("/asset/version").and_then(|v| v.as_str()).map(str::to_owned);
    match version.as_deref() {
        None => return Err(json_err("asset.version is missing (is this a tileset.json?)".into())),
        Some("0.0" | "1.0" | "1.1") => {}
        Some(v) => return Err(TilesError::UnsupportedVersion { path: path.to_owned(), version: v.to_owned() }),
    }
    let tileset: TilesetJson = serde_json::from_value(value).map_err(|e| json_err(e.to_string()))?;
    if let Some(ext) = tileset.extensions_required.iter().find(|e| !SUPPORTED_REQUIRED.contains(&e.as_str())) {
        return Err(TilesError::UnsupportedExtension { path: path.to_owned(), extension: ext.clone() });
    }
    Ok(tileset)
}

impl TileJson {
    /// The bounding volume, checked.
    pub fn volume(&self, path: &Path, tile: &str) -> Result<Volume, TilesError> {
        let bad =
            |problem: String| TilesError::BoundingVolume { path: path.to_owned(), tile: tile.to_owned(), problem };
        let v = &self.bounding_volume;
        match (&v.box_, &v.region, &v.sphere) {
            (Some(b), _, _) => Volume::from_box(b).map_err(bad),
            (None, Some(r), _) => Volume::from_region(r).map_err(bad),
            (None, None, Some(s)) => Volume::from_sphere(s).map_err(bad),
            (None, None, None) => Err(bad("none of box, region or sphere is given".into())),
        }
    }

    /// The tile's `transform` (column-major 4x4), identity when absent.
    pub fn transform(&self, path: &Path, tile: &str) -> Result<DMat4, TilesError> {
        let Some(t) = &self.transform else { return Ok(DMat4::IDENTITY) };
        let bad = |problem: String| crate::TilesError::bad_tile(path, tile, problem);
        let array: [f64; 16] =
            t.as_slice().try_into().map_err(|_| bad(format!("transform has {} numbers, 16 expected", t.len())))?;
        if array.iter().any(|v| !v.is_finite()) {
            return Err(bad("transform has a non-finite number".into()));
        }
        let m = DMat4::from_cols_array(&array);
        let det = m.determinant();
        if det.abs() < 1e-300 || !det.is_finite() {
            return Err(bad("transform is singular".into()));
        }
        Ok(m)
    }

    /// The refinement, inherited when absent.
    pub fn refine(&self, path: &Path, tile: &str, inherited: Refine) -> Result<Refine, TilesError> {
        match self.refine.as_deref() {
            None => Ok(inherited),
            Some(r) if r.eq_ignore_ascii_case("REPLACE") => Ok(Refine::Replace),
            Some(r) if r.eq_ignore_ascii_case("ADD") => Ok(Refine::Add),
            Some(r) => {
                Err(crate::TilesError::bad_tile(path, tile, format!("refine is '{r}' (REPLACE or ADD expected)")))
            }
        }
    }

    /// The geometric error, checked.
    pub fn geometric_error(&self, path: &Path, tile: &str) -> Result<f64, TilesError> {
        let e = self.geometric_error;
        if !e.is_finite() || e < 0.0 {
            return Err(crate::TilesError::bad_tile(
                path,
                tile,
                format!("geometricError {e} is not a finite number >= 0"),
            ));
        }
        Ok(e)
    }

    /// The content URIs (`content` then `contents`), in order.
    pub fn content_uris(&self, path: &Path, tile: &str) -> Result<Vec<String>, TilesError> {
        let mut out = Vec::new();
        for (i, c) in self.content.iter().chain(self.contents.iter().flatten()).enumerate() {
            match c.uri.as_ref().or(c.url.as_ref()) {
                Some(u) => out.push(u.clone()),
                None => return Err(crate::TilesError::bad_tile(path, tile, format!("content {i} has no uri"))),
            }
        }
        Ok(out)
    }
}
