//! Batched 3D Model (`b3dm`): a 28-byte header, feature table (JSON + binary), batch table
//! (JSON + binary, ignored) and a binary glTF. The feature table must give `BATCH_LENGTH`;
//! `RTC_CENTER`, when present, translates the (Z-up) model.

use super::feature_table::{FeatureTable, u32_le};
use crate::TilesError;
use glam::DVec3;
use std::path::Path;

/// A section length this large is the first bytes of a glTF or JSON: the pre-1.0 legacy
/// header (Cesium uses the same test).
const LEGACY_HINT: u32 = 570_425_344;

/// The parts of a b3dm.
#[derive(Debug)]
pub(crate) struct B3dm<'a> {
    pub rtc_center: Option<DVec3>,
    pub glb: &'a [u8],
}

/// The header of a b3dm/i3dm: checks magic, version and that `header + sections` fit in the
/// declared `byteLength`, which must fit in the file. Returns the sections and the rest.
pub(crate) fn sections<'a>(
    path: &Path,
    format: &'static str,
    bytes: &'a [u8],
    header_len: usize,
) -> Result<([&'a [u8]; 4], &'a [u8]), TilesError> {
    let corrupt = |p: String| TilesError::corrupt(path, format, p);
    if bytes.len() < header_len {
        return Err(corrupt(format!("file has {} bytes, the header needs {header_len}", bytes.len())));
    }
    let version = u32_le(bytes, 4);
    if version != 1 {
        return Err(corrupt(format!("version {version} (1 expected)")));
    }
    let byte_length = u32_le(bytes, 8) as usize;
    if byte_length > bytes.len() || byte_length < header_len {
        return Err(corrupt(format!("header declares byteLength {byte_length}, the file has {} bytes", bytes.len())));
    }
    let lens = [u32_le(bytes, 12), u32_le(bytes, 16), u32_le(bytes, 20), u32_le(bytes, 24)];
    let total: u64 = header_len as u64 + lens.iter().map(|&l| u64::from(l)).sum::<u64>();
    if total > byte_length as u64 {
        let hint = if lens.iter().any(|&l| l >= LEGACY_HINT) { " (a pre-1.0 legacy header?)" } else { "" };
        return Err(TilesError::feature_table(
            path,
            format,
            format!(
                "lengths out of range: feature table JSON {} + binary {}, batch table JSON {} + binary {} bytes after the {header_len}-byte header exceed byteLength {byte_length}{hint}",
                lens[0], lens[1], lens[2], lens[3]
            ),
        ));
    }
    let mut at = header_len;
    let mut out: [&[u8]; 4] = [&[]; 4];
    for (slot, &len) in out.iter_mut().zip(&lens) {
        *slot = &bytes[at..at + len as usize];
        at += len as usize;
    }
    Ok((out, &bytes[at..byte_length]))
}

pub(crate) fn parse<'a>(path: &Path, bytes: &'a [u8]) -> Result<B3dm<'a>, TilesError> {
    let ([ft_json, ft_bin, _bt_json, _bt_bin], glb) = sections(path, "b3dm", bytes, 28)?;
    let ft = FeatureTable::parse(path, "b3dm", ft_json, ft_bin)?;
    if ft.global_u32("BATCH_LENGTH")?.is_none() {
        return Err(TilesError::feature_table(path, "b3dm", "required semantic BATCH_LENGTH is missing"));
    }
    let rtc_center = ft.global_vec3("RTC_CENTER")?;
    if glb.is_empty() {
        return Err(TilesError::corrupt(path, "b3dm", "no glTF after the feature and batch tables"));
    }
    Ok(B3dm { rtc_center, glb })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod tests {
    use super::*;

    /// A b3dm with the given feature table JSON and glTF bytes.
    pub fn b3dm(ft_json: &str, glb: &[u8]) -> Vec<u8> {
        let mut ft = ft_json.as_bytes().to_vec();
        while !(28 + ft.len()).is_multiple_of(8) {
            ft.push(b' ');
        }
        let len = 28 + ft.len() + glb.len();
        let mut out = b"b3dm".to_vec();
        for v in [1, len as u32, ft.len() as u32, 0, 0, 0] {
            out.extend(v.to_le_bytes());
        }
        out.extend(ft);
        out.extend(glb);
        out
    }

    #[test]
    fn rtc_center_and_glb_are_found() {
        let bytes = b3dm(r#"{"BATCH_LENGTH":0,"RTC_CENTER":[1,2,3]}"#, b"glTFxxxx");
        let b = parse(Path::new("t.b3dm"), &bytes).unwrap();
        assert_eq!(b.rtc_center, Some(DVec3::new(1.0, 2.0, 3.0)));
        assert_eq!(b.glb, b"glTFxxxx");
    }

    #[test]
    fn damaged_headers_and_tables_are_named() {
        let good = b3dm(r#"{"BATCH_LENGTH":0}"#, b"glTFxxxx");
        let mut long = good.clone();
        long[12..16].copy_from_slice(&10_000u32.to_le_bytes());
        let e = parse(Path::new("t.b3dm"), &long).unwrap_err().to_string();
        assert!(e.contains("t.b3dm") && e.contains("out of range"), "{e}");
        let e = parse(Path::new("t.b3dm"), &b3dm(r#"{"RTC_CENTER":[1,2,3]}"#, b"glTF")).unwrap_err().to_string();
        assert!(e.contains("BATCH_LENGTH"), "{e}");
        let e = parse(Path::new("t.b3dm"), &b3dm(r#"{"BATCH_LENGTH":0,"#, b"glTF")).unwrap_err().to_string();
        assert!(e.contains("invalid JSON"), "{e}");
        let e = parse(Path::new("t.b3dm"), &b3dm(r#"{"BATCH_LENGTH":0,"RTC_CENTER":[1,2]}"#, b"glTF")).unwrap_err();
        assert!(e.to_string().contains("RTC_CENTER"), "{e}");
        for n in 0..good.len() {
            let _ = parse(Path::new("t.b3dm"), &good[..n]);
        }
    }
}
