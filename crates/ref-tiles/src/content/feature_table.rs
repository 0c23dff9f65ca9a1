//! Feature tables of b3dm and i3dm: a JSON header whose properties are values or
//! `{ "byteOffset": n }` references into the binary body. Every reference is bounds-checked.

use crate::TilesError;
use crate::subtree::trim_padding;
use glam::DVec3;
use serde_json::{Map, Value};
use std::path::Path;

/// A parsed feature table.
pub(crate) struct FeatureTable<'a> {
    json: Map<String, Value>,
    bin: &'a [u8],
    path: &'a Path,
    format: &'static str,
}

impl<'a> FeatureTable<'a> {
    pub fn parse(path: &'a Path, format: &'static str, json: &[u8], bin: &'a [u8]) -> Result<Self, TilesError> {
        let json = trim_padding(json);
        let map = if json.is_empty() {
            Map::new()
        } else {
            match serde_json::from_slice::<Value>(json) {
                Ok(Value::Object(m)) => m,
                Ok(_) => return Err(TilesError::feature_table(path, format, "JSON is not an object")),
                Err(e) => return Err(TilesError::feature_table(path, format, format!("invalid JSON: {e}"))),
            }
        };
        Ok(FeatureTable { json: map, bin, path, format })
    }

    fn err(&self, problem: String) -> TilesError {
        TilesError::feature_table(self.path, self.format, problem)
    }

    /// The binary body bytes `[offset, offset + len)` of property `name`.
    fn binary(&self, name: &str, v: &Value, len: u64) -> Result<&'a [u8], TilesError> {
        let offset = v
            .get("byteOffset")
            .and_then(Value::as_u64)
            .ok_or_else(|| self.err(format!("{name}: expected a value or {{\"byteOffset\": n}}")))?;
        let end = offset.checked_add(len).filter(|&e| e <= self.bin.len() as u64);
        match end {
            Some(end) => Ok(&self.bin[offset as usize..end as usize]),
            None => Err(self.err(format!(
                "{name}: {len} bytes at byteOffset {offset} are past the end of the binary body ({} bytes)",
                self.bin.len()
            ))),
        }
    }

    /// A global unsigned integer (`BATCH_LENGTH`, `INSTANCES_LENGTH`).
    pub fn global_u32(&self, name: &str) -> Result<Option<u32>, TilesError> {
        let Some(v) = self.json.get(name) else { return Ok(None) };
        if let Some(n) = v.as_u64() {
            return u32::try_from(n).map(Some).map_err(|_| self.err(format!("{name} = {n} is too large")));
        }
        if v.is_object() {
            let b = self.binary(name, v, 4)?;
            return Ok(Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]])));
        }
        Err(self.err(format!("{name} is not an unsigned integer")))
    }

    /// A global boolean (`EAST_NORTH_UP`).
    pub fn global_bool(&self, name: &str) -> Result<bool, TilesError> {
        match self.json.get(name) {
            None => Ok(false),
            Some(Value::Bool(b)) => Ok(*b),
            Some(_) => Err(self.err(format!("{name} is not a boolean"))),
        }
    }

    /// A global 3-vector (`RTC_CENTER`, `QUANTIZED_VOLUME_OFFSET`): a JSON array, or float32
    /// (or `"componentType": "DOUBLE"`) values in the binary body.
    pub fn global_vec3(&self, name: &str) -> Result<Option<DVec3>, TilesError> {
        let Some(v) = self.json.get(name) else { return Ok(None) };
        let out = if let Some(a) = v.as_array() {
            let nums: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
            if nums.len() != 3 || a.len() != 3 {
                return Err(self.err(format!("{name} must be an array of 3 numbers")));
            }
            DVec3::new(nums[0], nums[1], nums[2])
        } else if v.is_object() {
            let double = v.get("componentType").and_then(Value::as_str) == Some("DOUBLE");
            if double {
                let b = self.binary(name, v, 24)?;
                let f = |i: usize| f64::from_le_bytes(b[i * 8..i * 8 + 8].try_into().unwrap_or([0; 8]));
                DVec3::new(f(0), f(1), f(2))
            } else {
                let b = self.binary(name, v, 12)?;
                let f = |i: usize| f64::from(f32::from_le_bytes([b[i * 4], b[i * 4 + 1], b[i * 4 + 2], b[i * 4 + 3]]));
                DVec3::new(f(0), f(1), f(2))
            }
        } else {
            return Err(self.err(format!("{name} must be an array of 3 numbers")));
        };
        if !out.is_finite() {
            return Err(self.err(format!("{name} is not finite")));
        }
        Ok(Some(out))
    }

    /// A per-instance property: `count` elements of `size` bytes in the binary body.
    pub fn per_instance(&self, name: &str, count: u32, size: u64) -> Result<Option<&'a [u8]>, TilesError> {
        let Some(v) = self.json.get(name) else { return Ok(None) };
        if !v.is_object() {
            return Err(self.err(format!("{name} must reference the binary body ({{\"byteOffset\": n}})")));
        }
        self.binary(name, v, u64::from(count) * size).map(Some)
    }
}

/// Little-endian f32 number `i` of `b` (bounds checked by the caller's slice length).
pub(crate) fn f32_at(b: &[u8], i: usize) -> f64 {
    b.get(i * 4..i * 4 + 4).map_or(0.0, |s| f64::from(f32::from_le_bytes([s[0], s[1], s[2], s[3]])))
}

/// Little-endian u16 number `i` of `b`.
pub(crate) fn u16_at(b: &[u8], i: usize) -> u16 {
    b.get(i * 2..i * 2 + 2).map_or(0, |s| u16::from_le_bytes([s[0], s[1]]))
}

/// Little-endian u32 at byte offset `o` (0 past the end: callers check lengths first).
pub(crate) fn u32_le(b: &[u8], o: usize) -> u32 {
    b.get(o..o + 4).map_or(0, |s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}
