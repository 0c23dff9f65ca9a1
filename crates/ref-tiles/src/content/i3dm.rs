//! Instanced 3D Model (`i3dm`): one glTF (embedded, or named by a URI) placed
//! `INSTANCES_LENGTH` times. Per instance, in the tile's Z-up frame:
//! `tile_from_model = T(RTC_CENTER + position) * R * S`, where
//! - position is `POSITION` (float32 VEC3) or `POSITION_QUANTIZED` (uint16 VEC3) scaled by
//!   `QUANTIZED_VOLUME_SCALE / 65535` plus `QUANTIZED_VOLUME_OFFSET`;
//! - R has columns right, up and right x up (Cesium: the model's x goes right, y up, z
//!   forward) from `NORMAL_UP` / `NORMAL_RIGHT` or their oct-encoded `_OCT32P` forms; else,
//!   with `EAST_NORTH_UP`, the east-north-up frame at the instance's position in the tileset
//!   frame (expressed back in the tile frame); else identity;
//! - S is `SCALE` times `SCALE_NON_UNIFORM`.
//!
//! The model itself arrives through the Y-up-to-Z-up rotation (the caller applies it). The
//! batch table and `BATCH_ID` are ignored.

use super::b3dm::sections;
use super::feature_table::{FeatureTable, f32_at, u16_at, u32_le};
use crate::{TilesError, geo};
use glam::{DMat3, DMat4, DVec2, DVec3};
use std::path::Path;

/// Where the glTF of an i3dm is.
#[derive(Debug)]
pub(crate) enum GltfSource<'a> {
    /// Binary glTF in the file.
    Embedded(&'a [u8]),
    /// A URI relative to the i3dm.
    Uri(String),
}

#[derive(Debug)]
pub(crate) struct I3dm<'a> {
    pub gltf: GltfSource<'a>,
    /// `tile_from_model` per instance (Z-up model frame).
    pub instances: Vec<DMat4>,
}

/// Decodes an oct-encoded unit vector (`_OCT32P`: two uint16 in [0, 65535]).
fn oct_decode(x: u16, y: u16) -> DVec3 {
    let v = DVec2::new(f64::from(x), f64::from(y)) / 65535.0 * 2.0 - 1.0;
    let mut n = DVec3::new(v.x, v.y, 1.0 - v.x.abs() - v.y.abs());
    if n.z < 0.0 {
        let (ox, oy) = (n.x, n.y);
        n.x = (1.0 - oy.abs()) * if ox >= 0.0 { 1.0 } else { -1.0 };
        n.y = (1.0 - ox.abs()) * if oy >= 0.0 { 1.0 } else { -1.0 };
    }
    n.normalize_or_zero()
}

pub(crate) fn parse<'a>(
    path: &Path,
    bytes: &'a [u8],
    world_from_tile: &DMat4,
    warnings: &mut Vec<String>,
) -> Result<I3dm<'a>, TilesError> {
    let ([ft_json, ft_bin, _, _], body) = sections(path, "i3dm", bytes, 32)?;
    let ft_err = |p: String| TilesError::feature_table(path, "i3dm", p);
    let gltf_format = u32_le(bytes, 28);
    let gltf = match gltf_format {
        1 if body.is_empty() => {
            return Err(TilesError::corrupt(path, "i3dm", "gltfFormat 1 but no glTF follows the tables"));
        }
        1 => GltfSource::Embedded(body),
        0 => {
            let uri = String::from_utf8_lossy(body).trim_end_matches(['\0', ' ']).trim().to_owned();
            if uri.is_empty() {
                return Err(TilesError::corrupt(path, "i3dm", "gltfFormat 0 but the glTF URI is empty"));
            }
            GltfSource::Uri(uri)
        }
        f => {
            return Err(TilesError::corrupt(
                path,
                "i3dm",
                format!("gltfFormat {f} (0 = URI or 1 = embedded expected)"),
            ));
        }
    };
    let ft = FeatureTable::parse(path, "i3dm", ft_json, ft_bin)?;
    let n = ft
        .global_u32("INSTANCES_LENGTH")?
        .ok_or_else(|| ft_err("required semantic INSTANCES_LENGTH is missing".into()))?;
    let rtc = ft.global_vec3("RTC_CENTER")?.unwrap_or(DVec3::ZERO);

    let positions: Vec<DVec3> = if let Some(b) = ft.per_instance("POSITION", n, 12)? {
        (0..n as usize).map(|i| DVec3::new(f32_at(b, 3 * i), f32_at(b, 3 * i + 1), f32_at(b, 3 * i + 2))).collect()
    } else if let Some(b) = ft.per_instance("POSITION_QUANTIZED", n, 6)? {
        let offset = ft.global_vec3("QUANTIZED_VOLUME_OFFSET")?;
        let scale = ft.global_vec3("QUANTIZED_VOLUME_SCALE")?;
        let (Some(offset), Some(scale)) = (offset, scale) else {
            return Err(ft_err("POSITION_QUANTIZED needs QUANTIZED_VOLUME_OFFSET and QUANTIZED_VOLUME_SCALE".into()));
        };
        (0..n as usize)
            .map(|i| {
                let q = DVec3::new(
                    f64::from(u16_at(b, 3 * i)),
                    f64::from(u16_at(b, 3 * i + 1)),
                    f64::from(u16_at(b, 3 * i + 2)),
                );
                offset + q / 65535.0 * scale
            })
            .collect()
    } else {
        return Err(ft_err("required semantic POSITION (or POSITION_QUANTIZED) is missing".into()));
    };
    if positions.iter().any(|p| !p.is_finite()) {
        return Err(ft_err("POSITION has a non-finite value".into()));
    }

    let read_normals = |plain: &str, oct: &str| -> Result<Option<Vec<DVec3>>, TilesError> {
        if let Some(b) = ft.per_instance(plain, n, 12)? {
            return Ok(Some(
                (0..n as usize)
                    .map(|i| DVec3::new(f32_at(b, 3 * i), f32_at(b, 3 * i + 1), f32_at(b, 3 * i + 2)))
                    .collect(),
            ));
        }
        if let Some(b) = ft.per_instance(oct, n, 4)? {
            return Ok(Some((0..n as usize).map(|i| oct_decode(u16_at(b, 2 * i), u16_at(b, 2 * i + 1))).collect()));
        }
        Ok(None)
    };
    let ups = read_normals("NORMAL_UP", "NORMAL_UP_OCT32P")?;
    let rights = read_normals("NORMAL_RIGHT", "NORMAL_RIGHT_OCT32P")?;
    if ups.is_some() != rights.is_some() {
        return Err(ft_err("NORMAL_UP and NORMAL_RIGHT must be given together".into()));
    }
    let east_north_up = ft.global_bool("EAST_NORTH_UP")?;
    let scales = ft.per_instance("SCALE", n, 4)?;
    let non_uniform = ft.per_instance("SCALE_NON_UNIFORM", n, 12)?;

    let world_linear = DMat3::from_mat4(*world_from_tile);
    let tile_from_world_linear = world_linear.inverse();
    let mut off_globe = false;
    let mut instances = Vec::with_capacity(n as usize);
    for i in 0..n as usize {
        let p = rtc + positions[i];
        let rotation = match (&ups, &rights) {
            (Some(u), Some(r)) => {
                let (up, right) = (u[i].normalize_or_zero(), r[i].normalize_or_zero());
                DMat3::from_cols(right, up, right.cross(up))
            }
            _ if east_north_up => {
                let p_world = world_from_tile.transform_point3(p);
                if geo::looks_like_ecef(p_world) {
                    let (lon, lat, _) = geo::geodetic_from_ecef(p_world);
                    tile_from_world_linear * geo::ecef_from_enu_rotation(lon, lat)
                } else {
                    off_globe = true;
                    DMat3::IDENTITY
                }
            }
            _ => DMat3::IDENTITY,
        };
        let mut scale = DVec3::ONE;
        if let Some(b) = scales {
            scale *= f32_at(b, i);
        }
        if let Some(b) = non_uniform {
            scale *= DVec3::new(f32_at(b, 3 * i), f32_at(b, 3 * i + 1), f32_at(b, 3 * i + 2));
        }
        let m = DMat4::from_mat3_translation(rotation * DMat3::from_diagonal(scale), p);
        if !m.is_finite() {
            return Err(ft_err(format!("instance {i} has a non-finite transform")));
        }
        instances.push(m);
    }
    if off_globe {
        warnings.push(format!(
            "{}: EAST_NORTH_UP instances are not on the globe (tileset frame is not ECEF): left unrotated",
            path.display()
        ));
    }
    Ok(I3dm { gltf, instances })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn i3dm(ft_json: &str, ft_bin: &[u8], glb: &[u8]) -> Vec<u8> {
        let mut ft = ft_json.as_bytes().to_vec();
        while !(32 + ft.len()).is_multiple_of(8) {
            ft.push(b' ');
        }
        let len = 32 + ft.len() + ft_bin.len() + glb.len();
        let mut out = b"i3dm".to_vec();
        for v in [1, len as u32, ft.len() as u32, ft_bin.len() as u32, 0, 0, 1] {
            out.extend(v.to_le_bytes());
        }
        out.extend(ft);
        out.extend(ft_bin);
        out.extend(glb);
        out
    }

    fn floats(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|f| f.to_le_bytes()).collect()
    }

    #[test]
    fn positions_orientations_and_scales() {
        let mut bin = floats(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        bin.extend(floats(&[0.0, 0.0, 1.0, 0.0, 0.0, 1.0])); // up = +z
        bin.extend(floats(&[0.0, 1.0, 0.0, 0.0, 1.0, 0.0])); // right = +y
        bin.extend(floats(&[2.0, 3.0]));
        let json = r#"{"INSTANCES_LENGTH":2,"POSITION":{"byteOffset":0},"NORMAL_UP":{"byteOffset":24},"NORMAL_RIGHT":{"byteOffset":48},"SCALE":{"byteOffset":72},"RTC_CENTER":[10,0,0]}"#;
        let bytes = i3dm(json, &bin, b"glTF");
        let mut w = Vec::new();
        let t = parse(Path::new("t.i3dm"), &bytes, &DMat4::IDENTITY, &mut w).unwrap();
        assert_eq!(t.instances.len(), 2);
        let m = t.instances[1];
        // model x -> right (+y) scaled by 3, model y -> up (+z), translation rtc + position.
        assert!((m.transform_point3(DVec3::ZERO) - DVec3::new(14.0, 5.0, 6.0)).length() < 1e-9);
        assert!((m.transform_vector3(DVec3::X) - DVec3::new(0.0, 3.0, 0.0)).length() < 1e-6);
        assert!((m.transform_vector3(DVec3::Y) - DVec3::new(0.0, 0.0, 3.0)).length() < 1e-6);
    }

    #[test]
    fn missing_and_out_of_range_semantics_are_named() {
        let bytes = i3dm(r#"{"POSITION":{"byteOffset":0}}"#, &[0; 12], b"glTF");
        let e = parse(Path::new("t.i3dm"), &bytes, &DMat4::IDENTITY, &mut Vec::new()).unwrap_err().to_string();
        assert!(e.contains("INSTANCES_LENGTH"), "{e}");
        let bytes = i3dm(r#"{"INSTANCES_LENGTH":5,"POSITION":{"byteOffset":0}}"#, &[0; 12], b"glTF");
        let e = parse(Path::new("t.i3dm"), &bytes, &DMat4::IDENTITY, &mut Vec::new()).unwrap_err().to_string();
        assert!(e.contains("t.i3dm") && e.contains("POSITION") && e.contains("past the end"), "{e}");
    }

    #[test]
    fn oct_decoding_gives_unit_axes() {
        assert!((oct_decode(65535, 32767) - DVec3::X).length() < 1e-3);
        assert!((oct_decode(32767, 32767) - DVec3::Z).length() < 1e-3);
        assert!((oct_decode(0, 0).z + 1.0).abs() < 1e-3);
    }
}
