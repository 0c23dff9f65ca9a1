//! Flow as NumPy `.npy` (format 1.0): little-endian float32, C order, shape `(H, W, 2)`.
//!
//! Written here rather than through `ref-weights` (which holds a general `.npy` writer) to keep
//! this crate off that crate's checkpoint dependencies; the format is twenty lines. NaN is
//! always written as the canonical quiet NaN, so equal flows give equal bytes.

/// Encodes a `width x height` flow (row-major, `[x, y]` per pixel).
pub fn encode_flow_npy(flow: &[[f32; 2]], width: u32, height: u32) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}, 2), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + flow.len() * 8);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for f in flow {
        for v in f {
            let v = if v.is_nan() { f32::NAN } else { *v };
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Decodes what [`encode_flow_npy`] writes: `(width, height, flow)`, or why it cannot.
pub fn decode_flow_npy(bytes: &[u8]) -> Result<(u32, u32, Vec<[f32; 2]>), String> {
    if bytes.len() < 10 || &bytes[..8] != b"\x93NUMPY\x01\x00" {
        return Err("not a version 1.0 .npy file".into());
    }
    let len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = bytes.get(10..10 + len).ok_or("truncated header")?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text")?;
    if !header.contains("'descr': '<f4'") || !header.contains("'fortran_order': False") {
        return Err(format!("not little-endian float32 in C order: {header}"));
    }
    let shape = header
        .split_once("'shape': (")
        .and_then(|(_, rest)| rest.split_once(')'))
        .map(|(dims, _)| {
            dims.split(',')
                .map(str::trim)
                .filter(|d| !d.is_empty())
                .map(str::parse::<u32>)
                .collect::<Result<Vec<u32>, _>>()
        })
        .ok_or("no shape")?
        .map_err(|e| format!("bad shape: {e}"))?;
    let [h, w, 2]: [u32; 3] = <[u32; 3]>::try_from(shape).map_err(|s| format!("shape {s:?} is not (H, W, 2)"))? else {
        return Err("the last axis is not 2".into());
    };
    let data = &bytes[10 + len..];
    if data.len() != w as usize * h as usize * 8 {
        return Err(format!("{} data bytes for shape ({h}, {w}, 2)", data.len()));
    }
    let flow = data
        .chunks_exact(8)
        .map(|c| [f32::from_le_bytes([c[0], c[1], c[2], c[3]]), f32::from_le_bytes([c[4], c[5], c[6], c[7]])])
        .collect();
    Ok((w, h, flow))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_with_nan_and_an_aligned_header() {
        let flow = vec![[1.5, -2.0], [f32::NAN, f32::NAN], [3.0, 4.25], [0.0, 7.0], [9.0, 1.0], [2.0, 2.0]];
        let bytes = encode_flow_npy(&flow, 3, 2);
        let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
        assert_eq!((10 + header_len) % 64, 0);
        let (w, h, back) = decode_flow_npy(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((w, h), (3, 2));
        assert_eq!(back[0], [1.5, -2.0]);
        assert!(back[1][0].is_nan() && back[1][1].is_nan());
        assert_eq!(back[5], [2.0, 2.0]);
        assert!(decode_flow_npy(&bytes[..bytes.len() - 1]).is_err());
    }
}
