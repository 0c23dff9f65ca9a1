//! The GLB container: 12-byte header, a JSON chunk, an optional BIN chunk.
//!
//! Parsed by hand (it is 30 lines) so that every malformed length gets a precise message and
//! no arithmetic can overflow on forged headers.

/// The two chunks of a GLB file.
#[derive(Debug)]
pub struct Glb<'a> {
    pub json: &'a [u8],
    pub bin: Option<&'a [u8]>,
}

const MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

fn u32_at(data: &[u8], at: usize) -> Option<u32> {
    let b = data.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Whether the bytes start like a GLB file.
pub fn is_glb(data: &[u8]) -> bool {
    data.starts_with(MAGIC)
}

/// Splits a GLB file; the error is a problem description.
pub fn parse(data: &[u8]) -> Result<Glb<'_>, String> {
    if data.len() < 12 {
        return Err(format!("truncated GLB: {} bytes, shorter than the 12-byte header", data.len()));
    }
    if !is_glb(data) {
        return Err("not a GLB file (magic is not 'glTF')".to_owned());
    }
    let version = u32_at(data, 4).unwrap_or(0);
    if version != 2 {
        return Err(format!("GLB version {version} is not supported (glTF 2.0 GLB has version 2)"));
    }
    let declared = u32_at(data, 8).unwrap_or(0) as usize;
    if declared > data.len() {
        return Err(format!("truncated GLB: header declares {declared} bytes, file has {}", data.len()));
    }
    if declared < 20 {
        return Err(format!("GLB header declares a length of {declared} bytes, too short for a JSON chunk"));
    }
    let data = &data[..declared];
    let mut at = 12usize;
    let mut json = None;
    let mut bin = None;
    let mut index = 0;
    while at < data.len() {
        let (Some(len), Some(kind)) = (u32_at(data, at), u32_at(data, at + 4)) else {
            return Err(format!("truncated GLB: chunk {index} header at byte {at} is incomplete"));
        };
        let start = at + 8;
        let end = start.checked_add(len as usize).filter(|&e| e <= data.len()).ok_or_else(|| {
            format!("truncated GLB: chunk {index} declares {len} bytes at byte {start}, file has {}", data.len())
        })?;
        let body = &data[start..end];
        match (index, kind) {
            (0, CHUNK_JSON) => json = Some(body),
            (0, _) => return Err("GLB's first chunk is not JSON".to_owned()),
            (1, CHUNK_BIN) => bin = Some(body),
            _ => {} // unknown chunks must be ignored (glTF 2.0, 4.4.3.1)
        }
        index += 1;
        // Chunks are 4-byte aligned.
        at = end.div_ceil(4) * 4;
    }
    let json = json.ok_or_else(|| "GLB has no JSON chunk".to_owned())?;
    Ok(Glb { json, bin })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glb(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
        let mut out = b"glTF".to_vec();
        out.extend(2u32.to_le_bytes());
        out.extend(0u32.to_le_bytes());
        let mut push = |kind: u32, body: &[u8]| {
            out.extend((body.len() as u32).to_le_bytes());
            out.extend(kind.to_le_bytes());
            out.extend(body);
        };
        push(CHUNK_JSON, json);
        if let Some(b) = bin {
            push(CHUNK_BIN, b);
        }
        let n = out.len() as u32;
        out[8..12].copy_from_slice(&n.to_le_bytes());
        out
    }

    #[test]
    fn round_trip_chunks() {
        let f = glb(b"{  }", Some(&[1, 2, 3, 4]));
        let g = parse(&f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.json, b"{  }");
        assert_eq!(g.bin, Some(&[1u8, 2, 3, 4][..]));
    }

    #[test]
    fn truncation_is_reported() {
        let f = glb(b"{}  ", Some(&[0; 64]));
        for cut in [0, 5, 11, 12, 19, 30, f.len() - 1] {
            let err = parse(&f[..cut]).err().unwrap_or_default();
            assert!(err.contains("truncated") || err.contains("short"), "cut {cut}: {err}");
        }
    }

    #[test]
    fn forged_chunk_length_is_reported() {
        let mut f = glb(b"{}  ", None);
        f[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = parse(&f).err().unwrap_or_default();
        assert!(err.contains("chunk 0 declares"), "{err}");
    }
}
