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
    let limit = ref_files::MAX_DATASET_FILE_BYTES;
    let mut file = ref_files::open_regular(path, limit).map_err(|e| FormatError::io(path, e))?;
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
    ref_files::past_limit(total, limit).map_err(|e| FormatError::io(path, e))?;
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
    let mut h = SceneHasher::default();
    for m in &scene.meshes {
        h.mesh(m, m.material);
    }
    for m in &scene.materials {
        h.material(m);
    }
    for t in &scene.textures {
        h.texture(t);
    }
    for i in &scene.images {
        h.image(i);
    }
    h.finish()
}

/// [`scene_hash`] fed piece by piece, for a scene that is never whole in memory (tiles
/// streamed one at a time): give every mesh, then every material, every texture and every
/// image, each in the whole scene's order and with the whole scene's indices, and the hash is
/// the whole scene's.
#[derive(Default)]
pub struct SceneHasher {
    h: Sha256,
}

impl std::fmt::Debug for SceneHasher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SceneHasher")
    }
}

impl SceneHasher {
    fn put(&mut self, tag: &str, bytes: &[u8]) {
        self.h.update(tag.as_bytes());
        self.h.update((bytes.len() as u64).to_le_bytes());
        self.h.update(bytes);
    }

    /// A mesh, with its material index in the whole scene.
    pub fn mesh(&mut self, m: &ref_scene::Mesh, material: u32) {
        self.put("mesh", m.name.as_bytes());
        self.put("material", &material.to_le_bytes());
        self.put("positions", &floats(m.positions.iter().flat_map(|p| p.to_array())));
        self.put("normals", &floats(m.normals.iter().flatten().flat_map(|p| p.to_array())));
        self.put("uvs", &floats(m.uvs.iter().flatten().flat_map(|p| p.to_array())));
        self.put("colors", &floats(m.colors.iter().flatten().flat_map(|p| p.to_array())));
        let tris: Vec<u8> = m.triangles.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
        self.put("triangles", &tris);
    }

    /// A material (its texture index the whole scene's).
    pub fn material(&mut self, m: &ref_scene::Material) {
        self.put("material", format!("{m:?}").as_bytes());
    }

    /// A texture (its image index the whole scene's).
    pub fn texture(&mut self, t: &ref_scene::Texture) {
        self.put("texture", format!("{t:?}").as_bytes());
    }

    /// An image.
    pub fn image(&mut self, i: &ref_scene::Image) {
        self.put("image", format!("{} {}x{} {:?}", i.name, i.width, i.height, i.format).as_bytes());
        self.put("pixels", &i.pixels);
    }

    /// The hash, hex.
    pub fn finish(self) -> String {
        hex(&self.h.finalize())
    }
}

fn floats(v: impl Iterator<Item = f32>) -> Vec<u8> {
    v.flat_map(f32::to_le_bytes).collect()
}
