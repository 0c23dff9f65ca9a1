//! SHA-256 of bytes, of files (streamed) and of scene content: the manifest's checksums and the
//! scene hash a dataset records.

use sha2::{Digest, Sha256};
use std::io::Read as _;
use std::path::Path;

use crate::FormatError;

/// Lower-case hex SHA-256 of bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lower-case hex SHA-256 of a file and its length in bytes.
pub fn sha256_file(path: &Path) -> Result<(String, u64), FormatError> {
    let mut file = std::fs::File::open(path).map_err(|e| FormatError::io(path, e))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut total = 0u64;
    loop {
        let n = file.read(&mut buf).map_err(|e| FormatError::io(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        total += n as u64;
    }
    Ok((hex(&hasher.finalize()), total))
}

/// A SHA-256 computed over data arriving in pieces.
#[derive(Clone, Debug, Default)]
pub struct Sha256Hasher(Sha256);

impl Sha256Hasher {
    /// An empty hash.
    pub fn new() -> Sha256Hasher {
        Sha256Hasher(Sha256::new())
    }

    /// Adds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }

    /// The lower-case hex digest.
    pub fn finish_hex(self) -> String {
        hex(&self.0.finalize())
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of what a scene renders from: every mesh's name, material, positions, UVs,
/// colours, normals and triangles, every material, texture and image (decoded pixels). Two
/// files that load to the same scene hash the same; any change to geometry or pixels changes
/// it.
pub fn scene_hash(scene: &ref_scene::Scene) -> String {
    let mut h = Sha256::new();
    let mut put = |tag: &str, bytes: &[u8]| {
        h.update(tag.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    for m in &scene.meshes {
        put("mesh", m.name.as_bytes());
        put("material", &m.material.to_le_bytes());
        put("positions", &floats(m.positions.iter().flat_map(|p| p.to_array())));
        put("normals", &floats(m.normals.iter().flatten().flat_map(|p| p.to_array())));
        put("uvs", &floats(m.uvs.iter().flatten().flat_map(|p| p.to_array())));
        put("colors", &floats(m.colors.iter().flatten().flat_map(|p| p.to_array())));
        let tris: Vec<u8> = m.triangles.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
        put("triangles", &tris);
    }
    for m in &scene.materials {
        put("material", format!("{m:?}").as_bytes());
    }
    for t in &scene.textures {
        put("texture", format!("{t:?}").as_bytes());
    }
    for i in &scene.images {
        put("image", format!("{} {}x{} {:?}", i.name, i.width, i.height, i.format).as_bytes());
        put("pixels", &i.pixels);
    }
    hex(&h.finalize())
}

fn floats(v: impl Iterator<Item = f32>) -> Vec<u8> {
    v.flat_map(f32::to_le_bytes).collect()
}
