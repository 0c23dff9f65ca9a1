//! Depth images: 16-bit PNG in fixed units, or NumPy `.npy` float32 metres.
//!
//! Depth is camera-frame z (along the optical axis) in metres, `0` where the pixel shows sky.
//! In a 16-bit PNG a pixel holds `round(depth / unit_m)`; `65535` marks a depth beyond the
//! range (`65535 * unit_m` or more), never a valid depth.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::FormatError;

/// How depth is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthFormat {
    /// 16-bit greyscale PNG, `unit_m` per step (`<index>.depth.png`).
    Png16,
    /// NumPy float32 metres, exact (`<index>.depth.npy`).
    Npy,
    /// No depth files (ground truth by overlap is then unavailable).
    None,
}

impl DepthFormat {
    /// File name suffix after the image index.
    pub fn suffix(self) -> Option<&'static str> {
        match self {
            DepthFormat::Png16 => Some(".depth.png"),
            DepthFormat::Npy => Some(".depth.npy"),
            DepthFormat::None => None,
        }
    }
}

/// Value marking "beyond range" in 16-bit depth.
pub const PNG16_BEYOND: u16 = u16::MAX;

/// The units offered for 16-bit depth, metres: the smallest that covers the range is used.
pub const PNG16_UNITS_M: [f64; 9] = [0.001, 0.002, 0.004, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2];

/// The finest unit of [`PNG16_UNITS_M`] under which `max_depth_m` is still below
/// [`PNG16_BEYOND`].
pub fn png16_unit_for(max_depth_m: f64) -> f64 {
    PNG16_UNITS_M
        .iter()
        .copied()
        .find(|u| max_depth_m / u < f64::from(PNG16_BEYOND) - 1.0)
        .unwrap_or(PNG16_UNITS_M[PNG16_UNITS_M.len() - 1])
}

/// Encodes depth as a 16-bit greyscale PNG; also returns the number of pixels beyond range.
pub fn encode_png16(depth_m: &[f32], width: u32, height: u32, unit_m: f64) -> Result<(Vec<u8>, u64), FormatError> {
    let mut beyond = 0u64;
    let values: Vec<u16> = depth_m
        .iter()
        .map(|&d| {
            let q = (f64::from(d) / unit_m).round();
            if d <= 0.0 {
                0
            } else if q >= f64::from(PNG16_BEYOND) {
                beyond += 1;
                PNG16_BEYOND
            } else {
                // A tiny positive depth stays 1 unit: 0 means sky.
                (q as u16).max(1)
            }
        })
        .collect();
    let png =
        crate::image::encode_png_gray16(&values, width, height).map_err(|e| FormatError::invalid("depth image", e))?;
    Ok((png, beyond))
}

/// Encodes depth as a `.npy` file: float32 little-endian, shape `(height, width)`.
pub fn encode_npy(depth_m: &[f32], width: u32, height: u32) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + depth_m.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for d in depth_m {
        out.extend_from_slice(&d.to_le_bytes());
    }
    out
}

/// Reads a depth file written by this module back into metres (`0` = sky; beyond-range PNG
/// pixels become `f32::INFINITY`). Returns `(width, height, depth_m)`.
pub fn read_depth(path: &Path, format: DepthFormat, unit_m: f64) -> Result<(u32, u32, Vec<f32>), FormatError> {
    let bytes =
        ref_files::read_regular(path, ref_files::MAX_DATASET_FILE_BYTES).map_err(|e| FormatError::io(path, e))?;
    match format {
        DepthFormat::Png16 => {
            let (w, h, values) = crate::image::decode_png_gray16(&bytes).map_err(|e| FormatError::io(path, e))?;
            let depth = values
                .into_iter()
                .map(|v| match v {
                    0 => 0.0,
                    PNG16_BEYOND => f32::INFINITY,
                    v => (f64::from(v) * unit_m) as f32,
                })
                .collect();
            Ok((w, h, depth))
        }
        DepthFormat::Npy => decode_npy(&bytes).ok_or_else(|| FormatError::io(path, "not a float32 (H, W) .npy file")),
        DepthFormat::None => Err(FormatError::io(path, "the dataset stores no depth")),
    }
}

fn decode_npy(bytes: &[u8]) -> Option<(u32, u32, Vec<f32>)> {
    if bytes.get(..8)? != b"\x93NUMPY\x01\x00" {
        return None;
    }
    let len = usize::from(u16::from_le_bytes([*bytes.get(8)?, *bytes.get(9)?]));
    let header = std::str::from_utf8(bytes.get(10..10 + len)?).ok()?;
    if !header.contains("'descr': '<f4'") || !header.contains("'fortran_order': False") {
        return None;
    }
    let shape = header.split("'shape': (").nth(1)?.split(')').next()?;
    let mut dims = shape.split(',').map(str::trim).filter(|s| !s.is_empty()).map(str::parse::<u32>);
    let (h, w) = (dims.next()?.ok()?, dims.next()?.ok()?);
    let data = bytes.get(10 + len..)?;
    if data.len() != w as usize * h as usize * 4 {
        return None;
    }
    Some((w, h, data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png16_round_trips_within_half_a_unit_and_marks_sky_and_range() {
        let depth: Vec<f32> = vec![0.0, 0.0005, 1.234, 120.5, 130.9, 1000.0];
        let unit = png16_unit_for(131.0);
        assert_eq!(unit, 0.002);
        let (png, beyond) = encode_png16(&depth, 3, 2, unit).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(beyond, 1);
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("d.png");
        std::fs::write(&path, png).unwrap_or_else(|e| panic!("{e}"));
        let (w, h, back) = read_depth(&path, DepthFormat::Png16, unit).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((w, h), (3, 2));
        assert_eq!(back[0], 0.0);
        // A tiny positive depth stays positive (1 unit), never "sky".
        assert!(back[1] > 0.0);
        for k in 2..5 {
            assert!((back[k] - depth[k]).abs() <= (unit / 2.0) as f32 + 1e-5, "{} vs {}", back[k], depth[k]);
        }
        assert!(back[5].is_infinite());
    }

    #[test]
    fn npy_round_trips_exactly_with_an_aligned_header() {
        let depth: Vec<f32> = (0..12).map(|k| k as f32 * 0.37).collect();
        let bytes = encode_npy(&depth, 4, 3);
        let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
        assert_eq!((10 + header_len) % 64, 0);
        assert_eq!(decode_npy(&bytes), Some((4, 3, depth)));
        assert_eq!(decode_npy(&bytes[..bytes.len() - 1]), None);
    }
}
