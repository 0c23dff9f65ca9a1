//! The feature file: one safetensors file per image and method.
//!
//! Tensors (little-endian float32):
//! - `keypoints`: `N x 3`, rows `[x, y, scale]` in the crate's pixel convention;
//! - `scores`: `N`;
//! - `descriptors`: `N x D`, unit rows;
//! - `orientations_deg` (float32 `N`) and `octaves` (int32 `N`): present when the method has
//!   them (SIFT: OpenCV's `angle` and packed `octave`).
//!
//! The safetensors metadata holds one key, `ref_features`, whose value is the JSON of
//! [`FeatureFile`] without the tensors: format version, method, fingerprint, image name and
//! size. One key keeps the header byte-identical from run to run. In Python:
//! `safetensors.numpy.load_file(p)` gives the arrays and
//! `json.loads(safetensors.safe_open(p, "np").metadata()["ref_features"])` the rest.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};

use crate::{Error, Features, Keypoint};

/// Format identifier written into every file.
pub const FORMAT: &str = "ref-features/1";
const META_KEY: &str = "ref_features";

/// Header of a feature file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureHeader {
    pub format: String,
    /// Method name (`r2d2`, `ref`, ...).
    pub method: String,
    /// The extractor's fingerprint (weights and settings).
    pub fingerprint: String,
    /// The image the features came from, as given.
    pub image: String,
    pub width: u32,
    pub height: u32,
    pub count: usize,
    pub dim: usize,
    /// The sha256 of the image's file, when the writer knew it (the feature cache does): a
    /// reader that expects features of a given image can tell another image's file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_sha256: Option<String>,
    /// Checksum of the file's content: [`crate::fingerprint_hash`] over this header's JSON
    /// (without this field) and every tensor's bytes in name order. Verified on reading when
    /// present, so flipped bytes anywhere are refused; files written before it existed have
    /// none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

/// The checksum of a header (its `checksum` left out) and the tensors' bytes.
fn checksum_of(header: &FeatureHeader, tensors: &[(&str, &[u8])]) -> Result<String, Error> {
    let bare = FeatureHeader { checksum: None, ..header.clone() };
    let json = serde_json::to_string(&bare).map_err(|e| Error::Shape(e.to_string()))?;
    let mut parts: Vec<&[u8]> = vec![json.as_bytes()];
    for (name, bytes) in tensors {
        parts.push(name.as_bytes());
        parts.push(bytes);
    }
    Ok(crate::fingerprint_hash(&parts))
}

/// A feature file: header plus features.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureFile {
    pub header: FeatureHeader,
    pub features: Features,
}

fn f32_bytes(v: impl IntoIterator<Item = f32>) -> Vec<u8> {
    v.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// Serialises features to safetensors bytes.
pub fn to_bytes(method: &str, fingerprint: &str, image: &str, f: &Features) -> Result<Vec<u8>, Error> {
    to_bytes_of(method, fingerprint, image, None, f)
}

/// [`to_bytes`], recording the sha256 of the image's file in the header.
pub fn to_bytes_of(
    method: &str,
    fingerprint: &str,
    image: &str,
    image_sha256: Option<&str>,
    f: &Features,
) -> Result<Vec<u8>, Error> {
    f.validate()?;
    let n = f.len();
    let mut header = FeatureHeader {
        format: FORMAT.into(),
        method: method.into(),
        fingerprint: fingerprint.into(),
        image: image.into(),
        width: f.image_size[0],
        height: f.image_size[1],
        count: n,
        dim: f.dim,
        image_sha256: image_sha256.map(str::to_owned),
        checksum: None,
    };
    let kp = f32_bytes(f.keypoints.iter().flat_map(|k| [k.x, k.y, k.scale]));
    let sc = f32_bytes(f.scores.iter().copied());
    let de = f32_bytes(f.descriptors.iter().copied());
    let or = f32_bytes(f.orientations_deg.iter().copied());
    let oc: Vec<u8> = f.octaves.iter().flat_map(|o| o.to_le_bytes()).collect();
    let shape_err = |e: safetensors::SafeTensorError| Error::Shape(e.to_string());
    let mut tensors = vec![
        ("descriptors", TensorView::new(Dtype::F32, vec![n, f.dim], &de).map_err(shape_err)?),
        ("keypoints", TensorView::new(Dtype::F32, vec![n, 3], &kp).map_err(shape_err)?),
        ("scores", TensorView::new(Dtype::F32, vec![n], &sc).map_err(shape_err)?),
    ];
    if !f.orientations_deg.is_empty() {
        tensors.push(("orientations_deg", TensorView::new(Dtype::F32, vec![n], &or).map_err(shape_err)?));
    }
    if !f.octaves.is_empty() {
        tensors.push(("octaves", TensorView::new(Dtype::I32, vec![n], &oc).map_err(shape_err)?));
    }
    let mut named: Vec<(&str, &[u8])> = vec![("descriptors", &de), ("keypoints", &kp), ("scores", &sc)];
    if !f.orientations_deg.is_empty() {
        named.push(("orientations_deg", &or));
    }
    if !f.octaves.is_empty() {
        named.push(("octaves", &oc));
    }
    named.sort_by_key(|t| t.0);
    header.checksum = Some(checksum_of(&header, &named)?);
    let json = serde_json::to_string(&header).map_err(|e| Error::Shape(e.to_string()))?;
    let meta = HashMap::from([(META_KEY.to_string(), json)]);
    safetensors::serialize(tensors, Some(meta)).map_err(shape_err)
}

fn f32_tensor(path: &Path, st: &safetensors::SafeTensors, name: &str, shape: &[usize]) -> Result<Vec<f32>, Error> {
    let bad = |reason: String| Error::Format { path: path.to_path_buf(), reason };
    let t = st.tensor(name).map_err(|e| bad(format!("tensor `{name}`: {e}")))?;
    if t.dtype() != Dtype::F32 {
        return Err(bad(format!("tensor `{name}` is {:?}, expected F32", t.dtype())));
    }
    if t.shape() != shape {
        return Err(bad(format!("tensor `{name}` has shape {:?}, expected {shape:?}", t.shape())));
    }
    Ok(t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
}

/// Parses feature-file bytes; `path` names the file in errors.
pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<FeatureFile, Error> {
    let bad = |reason: String| Error::Format { path: path.to_path_buf(), reason };
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
    let json = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(META_KEY))
        .ok_or_else(|| bad(format!("no `{META_KEY}` metadata (not written by ref-dataset?)")))?;
    let header: FeatureHeader = serde_json::from_str(json).map_err(|e| bad(format!("metadata: {e}")))?;
    if header.format != FORMAT {
        return Err(bad(format!("format `{}`, this build reads `{FORMAT}`", header.format)));
    }
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
    if let Some(want) = &header.checksum {
        let mut named = st.tensors();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let refs: Vec<(&str, &[u8])> = named.iter().map(|(n, t)| (n.as_str(), t.data())).collect();
        if checksum_of(&header, &refs)? != *want {
            return Err(bad("checksum mismatch: the file is damaged".into()));
        }
    }
    let (n, d) = (header.count, header.dim);
    let kp = f32_tensor(path, &st, "keypoints", &[n, 3])?;
    let scores = f32_tensor(path, &st, "scores", &[n])?;
    let descriptors = f32_tensor(path, &st, "descriptors", &[n, d])?;
    let has = |name: &str| st.names().contains(&name);
    let orientations_deg =
        if has("orientations_deg") { f32_tensor(path, &st, "orientations_deg", &[n])? } else { Vec::new() };
    let octaves = if has("octaves") {
        let t = st.tensor("octaves").map_err(|e| bad(format!("tensor `octaves`: {e}")))?;
        if t.dtype() != Dtype::I32 || t.shape() != [n] {
            return Err(bad(format!("tensor `octaves` is {:?} {:?}, expected I32 [{n}]", t.dtype(), t.shape())));
        }
        t.data().chunks_exact(4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
    } else {
        Vec::new()
    };
    let features = Features {
        image_size: [header.width, header.height],
        keypoints: kp.chunks_exact(3).map(|k| Keypoint { x: k[0], y: k[1], scale: k[2] }).collect(),
        scores,
        descriptors,
        dim: d,
        orientations_deg,
        octaves,
    };
    features.validate().map_err(|e| bad(e.to_string()))?;
    Ok(FeatureFile { header, features })
}

/// Reads only a feature file's header (the safetensors JSON header's metadata), without its
/// tensors or checksum: enough to tell which image and configuration a file holds.
pub fn read_header(path: &Path) -> Result<FeatureHeader, Error> {
    use std::io::Read as _;
    let bad = |reason: String| Error::Format { path: path.to_path_buf(), reason };
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let mut f = ref_files::open_regular(path, ref_files::MAX_DATASET_FILE_BYTES).map_err(io)?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).map_err(|_| bad("shorter than a safetensors header".into()))?;
    let n = u64::from_le_bytes(len);
    // safetensors' own limit on a header.
    if n > 100_000_000 {
        return Err(bad(format!("header of {n} bytes, more than safetensors allows")));
    }
    let mut json = vec![0u8; n as usize];
    f.read_exact(&mut json).map_err(|_| bad("truncated in its header".into()))?;
    let v: serde_json::Value = serde_json::from_slice(&json).map_err(|e| bad(format!("header: {e}")))?;
    let meta = v
        .get("__metadata__")
        .and_then(|m| m.get(META_KEY))
        .and_then(|m| m.as_str())
        .ok_or_else(|| bad(format!("no `{META_KEY}` metadata (not written by ref-dataset?)")))?;
    let header: FeatureHeader = serde_json::from_str(meta).map_err(|e| bad(format!("metadata: {e}")))?;
    if header.format != FORMAT {
        return Err(bad(format!("format `{}`, this build reads `{FORMAT}`", header.format)));
    }
    Ok(header)
}

/// Reads a feature file.
pub fn read_features(path: &Path) -> Result<FeatureFile, Error> {
    let bytes = ref_files::read_regular(path, ref_files::MAX_DATASET_FILE_BYTES)
        .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    from_bytes(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact_and_deterministic() {
        let f = Features {
            image_size: [64, 48],
            keypoints: vec![Keypoint { x: 1.5, y: 2.0, scale: 32.0 }, Keypoint { x: 3.0, y: 4.25, scale: 38.05 }],
            scores: vec![0.9, 0.8],
            descriptors: vec![0.6, 0.8, 0.0, 0.0, 1.0, 0.0],
            dim: 3,
            orientations_deg: vec![12.5, 359.0],
            octaves: vec![-1, 0x0001_0201],
        };
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("b.safetensors");
        let b1 = to_bytes("r2d2", "fp", "img.png", &f).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(&p, &b1).unwrap_or_else(|e| panic!("{e}"));
        let back = read_features(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.features, f);
        assert_eq!(back.header.method, "r2d2");
        assert_eq!(read_header(&p).unwrap_or_else(|e| panic!("{e}")), back.header, "the header alone");
        let cut = dir.path().join("cut.safetensors");
        std::fs::write(&cut, &b1[..20]).unwrap_or_else(|e| panic!("{e}"));
        let e = read_header(&cut).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("cut.safetensors") && e.contains("truncated in its header"), "{e}");
        assert_eq!(to_bytes("r2d2", "fp", "img.png", &f).unwrap_or_default(), b1, "the same bytes every time");
        // Any changed byte is refused by the checksum: in the header (a name that still
        // parses), in a tensor.
        let at = b1.windows(7).position(|w| w == b"img.png").unwrap_or_else(|| panic!("name in the header"));
        let mut named = b1.clone();
        named[at + 6] = b'x';
        let e = from_bytes(Path::new("n"), &named).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("checksum mismatch"), "{e}");
        let mut flipped = b1.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        let e = from_bytes(Path::new("t"), &flipped).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("checksum mismatch"), "{e}");
        let recorded = String::from_utf8_lossy(&b1).contains("\\\"checksum\\\"");
        assert!(recorded, "the header records its checksum");
    }

    #[test]
    fn garbage_is_refused_with_the_path() {
        let err = from_bytes(Path::new("x.safetensors"), b"not a file").err().map(|e| e.to_string());
        assert!(err.is_some_and(|e| e.starts_with("x.safetensors")));
        let empty = Features::empty([4, 4], 8);
        let bytes = to_bytes("sift", "", "i", &empty).unwrap_or_default();
        let back = from_bytes(Path::new("e"), &bytes).map(|f| f.features.len()).unwrap_or(99);
        assert_eq!(back, 0);
    }
}
