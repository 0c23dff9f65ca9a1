//! Stage 2 (implicit tiling): `.subtree` files, binary (`subt` header, JSON chunk, binary
//! chunk) or plain JSON, decoded into availability bitstreams or constants and checked for
//! consistency (content only where a tile is; a child subtree only below an available tile;
//! every bitstream long enough for the subtree's levels).
//!
//! Indexing (3D Tiles 1.1 implicit tiling): tiles of a subtree are numbered level by level,
//! `index = (b^l - 1) / (b - 1) + morton(x, y[, z])` for local level `l`, branching `b` (4 for
//! a quadtree, 8 for an octree), bit `i` is `byte[i / 8] >> (i % 8) & 1`; child subtrees are
//! numbered by the Morton index of their root at local level `subtreeLevels`.

use crate::files::Files;
use crate::{TilesError, TilesOptions};
use serde::Deserialize;
use std::path::Path;

/// One availability: a constant or a bitstream.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Availability {
    /// Every bit the same.
    Constant(bool),
    /// Bits, least significant first.
    Bits(Vec<u8>),
}

impl Availability {
    pub fn get(&self, i: u64) -> bool {
        match self {
            Availability::Constant(c) => *c,
            Availability::Bits(b) => {
                usize::try_from(i / 8).ok().and_then(|byte| b.get(byte)).is_some_and(|v| (v >> (i % 8)) & 1 == 1)
            }
        }
    }

    fn count(&self, n_bits: u64) -> Option<u64> {
        match self {
            Availability::Constant(c) => Some(if *c { n_bits } else { 0 }),
            Availability::Bits(_) => Some((0..n_bits).filter(|&i| self.get(i)).count() as u64),
        }
    }
}

/// A decoded subtree.
#[derive(Clone, Debug)]
pub(crate) struct Subtree {
    pub tiles: Availability,
    /// One per content of the implicit tile.
    pub contents: Vec<Availability>,
    pub child_subtrees: Availability,
}

#[derive(Deserialize)]
struct SubtreeJson {
    #[serde(default)]
    buffers: Vec<BufferJson>,
    #[serde(default, rename = "bufferViews")]
    buffer_views: Vec<ViewJson>,
    #[serde(rename = "tileAvailability")]
    tile_availability: AvailabilityJson,
    #[serde(default, rename = "contentAvailability")]
    content_availability: Vec<AvailabilityJson>,
    #[serde(rename = "childSubtreeAvailability")]
    child_subtree_availability: AvailabilityJson,
}

#[derive(Deserialize)]
struct BufferJson {
    #[serde(rename = "byteLength")]
    byte_length: u64,
    uri: Option<String>,
}

#[derive(Deserialize)]
struct ViewJson {
    buffer: usize,
    #[serde(default, rename = "byteOffset")]
    byte_offset: u64,
    #[serde(rename = "byteLength")]
    byte_length: u64,
}

#[derive(Deserialize)]
struct AvailabilityJson {
    bitstream: Option<usize>,
    /// The draft extension's name of `bitstream`.
    #[serde(rename = "bufferView")]
    buffer_view: Option<usize>,
    constant: Option<u8>,
    #[serde(rename = "availableCount")]
    available_count: Option<u64>,
}

/// Tiles in a subtree of `levels` levels with branching `b`: `(b^levels - 1) / (b - 1)`.
pub(crate) fn tiles_in(levels: u32, branching: u64) -> u64 {
    (branching.pow(levels) - 1) / (branching - 1)
}

/// First index of local level `l`.
pub(crate) fn level_offset(l: u32, branching: u64) -> u64 {
    tiles_in(l, branching)
}

/// Morton index of local coordinates (x in the lowest bit).
pub(crate) fn morton(x: u64, y: u64, z: u64, octree: bool) -> u64 {
    let mut m = 0u64;
    for bit in 0..21 {
        if octree {
            m |= ((x >> bit) & 1) << (3 * bit) | ((y >> bit) & 1) << (3 * bit + 1) | ((z >> bit) & 1) << (3 * bit + 2);
        } else {
            m |= ((x >> bit) & 1) << (2 * bit) | ((y >> bit) & 1) << (2 * bit + 1);
        }
    }
    m
}

/// What the implicit tiling says every subtree is.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shape {
    /// `subtreeLevels`.
    pub levels: u32,
    /// Content templates of the implicit tile.
    pub contents: usize,
    /// Octree (else quadtree).
    pub octree: bool,
}

/// Parses and checks one subtree file (`bytes` read from `path`) of the given shape.
pub(crate) fn parse(
    files: &Files,
    path: &Path,
    bytes: &[u8],
    shape: Shape,
    options: &TilesOptions,
    warnings: &mut Vec<String>,
) -> Result<Subtree, TilesError> {
    let Shape { levels: subtree_levels, contents: n_contents, octree } = shape;
    let bad = |problem: String| TilesError::subtree(path, problem);
    let (json_bytes, bin): (&[u8], &[u8]) = if bytes.starts_with(b"subt") {
        if bytes.len() < 24 {
            return Err(bad(format!("file has {} bytes, the header needs 24", bytes.len())));
        }
        let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        let u64_at = |o: usize| u64::from(u32_at(o)) | (u64::from(u32_at(o + 4)) << 32);
        let version = u32_at(4);
        if version != 1 {
            return Err(bad(format!("version {version} (1 expected)")));
        }
        let (json_len, bin_len) = (u64_at(8), u64_at(16));
        let total = 24u64.checked_add(json_len).and_then(|t| t.checked_add(bin_len));
        if total.is_none_or(|t| t > bytes.len() as u64) {
            return Err(bad(format!(
                "header declares {json_len} bytes of JSON and {bin_len} of binary, the file has {} after the header",
                bytes.len() - 24
            )));
        }
        let json_end = 24 + json_len as usize;
        (&bytes[24..json_end], &bytes[json_end..json_end + bin_len as usize])
    } else {
        (bytes, &[])
    };
    let json_bytes = trim_padding(json_bytes);
    let json: SubtreeJson = serde_json::from_slice(json_bytes).map_err(|e| bad(format!("invalid JSON: {e}")))?;

    // Buffers: the first without a URI is the binary chunk; others are files beside it.
    let mut buffers: Vec<Vec<u8>> = Vec::with_capacity(json.buffers.len());
    let mut internal_used = false;
    for (i, b) in json.buffers.iter().enumerate() {
        match &b.uri {
            None => {
                if internal_used {
                    return Err(bad(format!(
                        "buffers[{i}] has no uri, but the binary chunk is taken by an earlier buffer"
                    )));
                }
                internal_used = true;
                if b.byte_length > bin.len() as u64 {
                    return Err(bad(format!(
                        "buffers[{i}] declares {} bytes, the binary chunk has {}",
                        b.byte_length,
                        bin.len()
                    )));
                }
                buffers.push(bin[..b.byte_length as usize].to_vec());
            }
            Some(uri) => {
                let file = files.resolve(path, uri)?;
                let (_, data) = files.read(path, uri, &file, options.max_json_bytes, "subtree buffer")?;
                if (data.len() as u64) < b.byte_length {
                    return Err(bad(format!(
                        "buffers[{i}] ({uri}) declares {} bytes, the file has {}",
                        b.byte_length,
                        data.len()
                    )));
                }
                buffers.push(data);
            }
        }
    }
    let view = |i: usize, what: &str| -> Result<Vec<u8>, TilesError> {
        let v = json.buffer_views.get(i).ok_or_else(|| bad(format!("{what}: bufferView {i} does not exist")))?;
        let buf = buffers
            .get(v.buffer)
            .ok_or_else(|| bad(format!("bufferViews[{i}]: buffer {} does not exist", v.buffer)))?;
        let end = v.byte_offset.checked_add(v.byte_length).filter(|&e| e <= buf.len() as u64);
        let Some(end) = end else {
            return Err(bad(format!(
                "bufferViews[{i}]: bytes {}..+{} are past the end of buffer {} ({} bytes)",
                v.byte_offset,
                v.byte_length,
                v.buffer,
                buf.len()
            )));
        };
        Ok(buf[v.byte_offset as usize..end as usize].to_vec())
    };
    let branching: u64 = if octree { 8 } else { 4 };
    let tile_bits = tiles_in(subtree_levels, branching);
    let child_bits = branching.pow(subtree_levels);
    let mut decode = |a: &AvailabilityJson, what: &str, n_bits: u64| -> Result<Availability, TilesError> {
        let out = match (a.bitstream.or(a.buffer_view), a.constant) {
            (Some(i), _) => {
                let bits = view(i, what)?;
                let need = n_bits.div_ceil(8);
                if (bits.len() as u64) < need {
                    return Err(bad(format!(
                        "{what} bitstream is too short: {} bytes, {need} needed for {n_bits} bits ({subtree_levels} levels)",
                        bits.len()
                    )));
                }
                Availability::Bits(bits)
            }
            (None, Some(0)) => Availability::Constant(false),
            (None, Some(1)) => Availability::Constant(true),
            (None, Some(c)) => return Err(bad(format!("{what}: constant is {c} (0 or 1 expected)"))),
            (None, None) => return Err(bad(format!("{what}: neither bitstream nor constant is given"))),
        };
        if let (Some(declared), Some(counted)) = (a.available_count, out.count(n_bits))
            && declared != counted
        {
            warnings.push(format!("{}: {what}: availableCount is {declared}, the bits say {counted}", path.display()));
        }
        Ok(out)
    };
    let tiles = decode(&json.tile_availability, "tileAvailability", tile_bits)?;
    if json.content_availability.len() != n_contents {
        return Err(bad(format!(
            "contentAvailability has {} entries for the tile's {n_contents} content template(s)",
            json.content_availability.len()
        )));
    }
    let mut contents = Vec::with_capacity(n_contents);
    for (i, c) in json.content_availability.iter().enumerate() {
        contents.push(decode(c, &format!("contentAvailability[{i}]"), tile_bits)?);
    }
    let child_subtrees = decode(&json.child_subtree_availability, "childSubtreeAvailability", child_bits)?;

    // Consistency.
    if !tiles.get(0) && !matches!(tiles, Availability::Constant(false)) {
        return Err(bad("the subtree's root tile is not available".into()));
    }
    for (i, c) in contents.iter().enumerate() {
        if let Some(index) = first_violation(c, &tiles, tile_bits, |j| j) {
            return Err(bad(format!(
                "inconsistent availability: contentAvailability[{i}] has content at tile index {index} where tileAvailability has no tile"
            )));
        }
    }
    let last_level = level_offset(subtree_levels - 1, branching);
    let shift = if octree { 3 } else { 2 };
    if let Some(index) = first_violation(&child_subtrees, &tiles, child_bits, |j| last_level + (j >> shift)) {
        return Err(bad(format!(
            "inconsistent availability: child subtree {index} is available below a tile that is not (tile index {})",
            last_level + (index >> shift)
        )));
    }
    Ok(Subtree { tiles, contents, child_subtrees })
}

/// The first bit `j < n_bits` set in `a` whose tile `parent(j)` is unset in `tiles`.
fn first_violation(a: &Availability, tiles: &Availability, n_bits: u64, parent: impl Fn(u64) -> u64) -> Option<u64> {
    match (a, tiles) {
        (Availability::Constant(false), _) | (_, Availability::Constant(true)) => None,
        // Both constants: a is all ones, tiles all zeros.
        (Availability::Constant(true), Availability::Constant(false)) => (n_bits > 0).then_some(0),
        // One is a bitstream at least n_bits long (checked), so this loop is bounded by the file.
        _ => (0..n_bits).find(|&j| a.get(j) && !tiles.get(parent(j))),
    }
}

/// JSON chunks are padded with spaces (and some writers use NULs).
pub(crate) fn trim_padding(b: &[u8]) -> &[u8] {
    let end =
        b.iter().rposition(|&c| c != b' ' && c != 0 && c != b'\n' && c != b'\r' && c != b'\t').map_or(0, |i| i + 1);
    &b[..end]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_x_lowest() {
        assert_eq!(morton(1, 0, 0, false), 1);
        assert_eq!(morton(0, 1, 0, false), 2);
        assert_eq!(morton(3, 3, 0, false), 15);
        assert_eq!(morton(2, 1, 0, false), 6);
        assert_eq!(morton(0, 0, 1, true), 4);
        assert_eq!(tiles_in(3, 4), 21);
        assert_eq!(level_offset(2, 4), 5);
        assert_eq!(tiles_in(2, 8), 9);
    }

    #[test]
    fn bits_are_least_significant_first() {
        let a = Availability::Bits(vec![0x0d, 0x32, 0x01]);
        let set: Vec<u64> = (0..21).filter(|&i| a.get(i)).collect();
        assert_eq!(set, vec![0, 2, 3, 9, 12, 13, 16]);
        assert!(!a.get(1000));
    }
}
