//! Buffers and URIs: the GLB BIN chunk, `data:` URIs (base64) and external files resolved
//! relative to the glTF file, percent-decoded.

use crate::ImportError;
use base64::Engine as _;
use gltf::json;
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// Where a URI points.
pub enum UriTarget {
    /// Decoded `data:` payload.
    Data(Vec<u8>),
    /// A file next to the glTF.
    File(PathBuf),
}

/// Interprets a glTF URI; `element` names it for errors.
pub fn resolve_uri(gltf_path: &Path, element: &str, uri: &str) -> Result<UriTarget, ImportError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (header, payload) = rest
            .split_once(',')
            .ok_or_else(|| ImportError::invalid(gltf_path, element, "data URI has no ',' separator"))?;
        if !header.ends_with(";base64") {
            return Err(ImportError::invalid(gltf_path, element, "data URI is not base64-encoded"));
        }
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(payload.trim())
            .map_err(|e| ImportError::invalid(gltf_path, element, format!("invalid base64 in data URI: {e}")))?;
        return Ok(UriTarget::Data(bytes));
    }
    if uri.contains("://") {
        return Err(ImportError::invalid(
            gltf_path,
            element,
            format!("URI '{uri}' is not a local file (download it and point the URI at the local copy)"),
        ));
    }
    let decoded = percent_encoding::percent_decode_str(uri).decode_utf8().map_err(|_| {
        ImportError::invalid(gltf_path, element, format!("URI '{uri}' is not valid UTF-8 after percent-decoding"))
    })?;
    let dir = gltf_path.parent().unwrap_or_else(|| Path::new("."));
    Ok(UriTarget::File(dir.join(decoded.as_ref())))
}

/// Reads a URI's bytes (a file or a data URI): at most `max` bytes of a file, which must be a
/// regular file.
pub fn read_uri(gltf_path: &Path, element: &str, uri: &str, max: u64) -> Result<Vec<u8>, ImportError> {
    match resolve_uri(gltf_path, element, uri)? {
        UriTarget::Data(bytes) => Ok(bytes),
        UriTarget::File(file) => ref_files::read_prefix(&file, max).map_err(|source| ImportError::Reference {
            path: gltf_path.to_owned(),
            element: element.to_owned(),
            file,
            source,
        }),
    }
}

/// Loads every buffer and checks it holds its declared `byteLength`.
/// The GLB BIN chunk is borrowed, not copied (it can be hundreds of megabytes).
pub fn load_buffers<'a>(
    gltf_path: &Path,
    root: &json::Root,
    bin: Option<&'a [u8]>,
) -> Result<Vec<Cow<'a, [u8]>>, ImportError> {
    let mut out = Vec::with_capacity(root.buffers.len());
    for (i, buffer) in root.buffers.iter().enumerate() {
        let element = format!("buffers[{i}]");
        let declared = buffer.byte_length.0;
        let bytes = match (&buffer.uri, i, bin) {
            (Some(uri), _, _) => Cow::Owned(read_uri(gltf_path, &element, uri, declared)?),
            (None, 0, Some(bin)) => Cow::Borrowed(bin),
            (None, _, _) => {
                return Err(ImportError::invalid(
                    gltf_path,
                    element,
                    "has no URI and is not the GLB-stored buffer (the file has no BIN chunk for it)",
                ));
            }
        };
        if (bytes.len() as u64) < declared {
            return Err(ImportError::invalid(
                gltf_path,
                element,
                format!("declares byteLength {declared} but its data holds only {} bytes", bytes.len()),
            ));
        }
        out.push(bytes);
    }
    Ok(out)
}
