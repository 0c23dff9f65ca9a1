//! safetensors files: read with the `safetensors` crate, written here so that the bytes are
//! deterministic.
//!
//! `safetensors::serialize` takes the metadata as a `HashMap`, whose iteration order changes from
//! run to run, so two saves of the same data with two or more metadata keys differ. This writer
//! produces the same layout as the crate (tensors sorted by dtype alignment, then name; header
//! padded with spaces to 8 bytes) with the metadata keys sorted. A test checks that it matches the
//! crate byte for byte where the crate is deterministic (at most one metadata key).

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors};

use crate::checkpoint::{Checkpoint, Format};
use crate::error::Error;
use crate::tensor::{DType, Tensor};
use crate::value::Value;

fn to_st(d: DType) -> Dtype {
    match d {
        DType::F16 => Dtype::F16,
        DType::BF16 => Dtype::BF16,
        DType::F32 => Dtype::F32,
        DType::F64 => Dtype::F64,
        DType::I64 => Dtype::I64,
        DType::I32 => Dtype::I32,
        DType::I16 => Dtype::I16,
        DType::I8 => Dtype::I8,
        DType::U8 => Dtype::U8,
        DType::Bool => Dtype::BOOL,
    }
}

fn from_st(d: Dtype) -> Option<DType> {
    Some(match d {
        Dtype::F16 => DType::F16,
        Dtype::BF16 => DType::BF16,
        Dtype::F32 => DType::F32,
        Dtype::F64 => DType::F64,
        Dtype::I64 => DType::I64,
        Dtype::I32 => DType::I32,
        Dtype::I16 => DType::I16,
        Dtype::I8 => DType::I8,
        Dtype::U8 => DType::U8,
        Dtype::BOOL => DType::Bool,
        _ => return None,
    })
}

/// The safetensors name of a dtype (`"F32"`, `"BOOL"`, ...).
fn st_name(d: DType) -> &'static str {
    match d {
        DType::F16 => "F16",
        DType::BF16 => "BF16",
        DType::F32 => "F32",
        DType::F64 => "F64",
        DType::I64 => "I64",
        DType::I32 => "I32",
        DType::I16 => "I16",
        DType::I8 => "I8",
        DType::U8 => "U8",
        DType::Bool => "BOOL",
    }
}

pub(crate) fn looks_like(data: &[u8]) -> bool {
    let Some(n) = data.get(..8) else { return false };
    let n = u64::from_le_bytes([n[0], n[1], n[2], n[3], n[4], n[5], n[6], n[7]]);
    data.get(8) == Some(&b'{') && n <= (data.len() - 8) as u64
}

pub(crate) fn load(path: &Path, data: &[u8]) -> Result<Checkpoint, Error> {
    let (n, meta) = SafeTensors::read_metadata(data).map_err(|e| Error::format(path, format!("safetensors: {e}")))?;
    let body = &data[8 + n..];
    let mut entries = Vec::new();
    for name in meta.offset_keys() {
        let Some(info) = meta.info(&name) else {
            return Err(Error::format(path, format!("safetensors: no header entry for '{name}'")));
        };
        let Some(dtype) = from_st(info.dtype) else {
            return Err(Error::dtype(path, &name, format!("safetensors dtype {:?} is not supported", info.dtype)));
        };
        let (a, b) = info.data_offsets;
        let bytes = body.get(a..b).ok_or_else(|| Error::shape(path, &name, "data offsets outside the file"))?;
        let t = Tensor::new(dtype, info.shape.clone(), bytes.to_vec())
            .map_err(|e| Error::shape(path, &name, e.to_string()))?;
        entries.push((name, t));
    }
    let extra =
        meta.metadata().iter().flatten().map(|(k, v)| (k.clone(), Value::Str(v.clone()))).collect::<BTreeMap<_, _>>();
    Checkpoint::new(path, Format::Safetensors, entries, extra)
}

/// The bytes of a safetensors file of `entries`, the same for the same input (write them with
/// `ref_dataset_format::write_atomic`); `path` names the file in errors.
///
/// Tensors are laid out like the `safetensors` crate does (by dtype alignment, then by name), so
/// the order of `entries` does not matter; names must be unique. `metadata` goes to `__metadata__`
/// with its keys sorted.
pub fn encode_safetensors(
    path: &Path,
    entries: &[(String, Tensor)],
    metadata: Option<BTreeMap<String, String>>,
) -> Result<Vec<u8>, Error> {
    encode(path, entries, metadata.as_ref())
}

fn json_str(s: &str) -> String {
    // A `&str` always serialises.
    serde_json::to_string(s).unwrap_or_default()
}

pub(crate) fn encode(
    path: &Path,
    entries: &[(String, Tensor)],
    metadata: Option<&BTreeMap<String, String>>,
) -> Result<Vec<u8>, Error> {
    let mut order: Vec<&(String, Tensor)> = entries.iter().collect();
    order.sort_by(|(ln, lt), (rn, rt)| to_st(rt.dtype).cmp(&to_st(lt.dtype)).then(ln.cmp(rn)));
    if let Some(w) = order.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(Error::format(path, format!("tensor name '{}' appears twice", w[0].0)));
    }
    let mut header = String::from("{");
    let mut first = true;
    let mut sep = |h: &mut String| {
        if !std::mem::take(&mut first) {
            h.push(',');
        }
    };
    if let Some(meta) = metadata {
        sep(&mut header);
        let items: Vec<String> = meta.iter().map(|(k, v)| format!("{}:{}", json_str(k), json_str(v))).collect();
        header.push_str(&format!("\"__metadata__\":{{{}}}", items.join(",")));
    }
    let mut offset = 0usize;
    for (name, t) in &order {
        let expected = t.numel() * t.dtype.size_bytes();
        if t.data_bytes().len() != expected {
            return Err(Error::shape(
                path,
                name,
                format!("{} bytes for {} {:?}", t.data_bytes().len(), t.dtype, t.shape),
            ));
        }
        let shape: Vec<String> = t.shape.iter().map(usize::to_string).collect();
        sep(&mut header);
        header.push_str(&format!(
            "{}:{{\"dtype\":\"{}\",\"shape\":[{}],\"data_offsets\":[{},{}]}}",
            json_str(name),
            st_name(t.dtype),
            shape.join(","),
            offset,
            offset + expected
        ));
        offset += expected;
    }
    header.push('}');
    let padded = header.len().next_multiple_of(8);
    let mut out = Vec::with_capacity(8 + padded + offset);
    out.extend_from_slice(&(padded as u64).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend(std::iter::repeat_n(b' ', padded - header.len()));
    for (_, t) in &order {
        out.extend_from_slice(t.data_bytes());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use safetensors::tensor::TensorView;

    use super::*;

    fn sample() -> Result<Vec<(String, Tensor)>, Error> {
        Ok(vec![
            ("z.weight".into(), Tensor::from_f32(vec![2, 3], &[1., 2., 3., 4., 5., 6.])?),
            ("bn.num_batches_tracked".into(), Tensor::from_i64(vec![], &[1000])?),
            ("a \"quoted\" name".into(), Tensor::new(DType::U8, vec![3], vec![1, 2, 3])?),
            ("h".into(), Tensor::new(DType::F16, vec![1], vec![0, 0x3c])?),
            ("flag".into(), Tensor::new(DType::Bool, vec![2], vec![1, 0])?),
        ])
    }

    #[test]
    fn matches_the_safetensors_crate_where_it_is_deterministic() -> Result<(), Box<dyn std::error::Error>> {
        let entries = sample()?;
        let p = Path::new("x.safetensors");
        for meta in [None, Some(BTreeMap::from([("net".to_string(), "Quad_L2Net_ConfCFS()".to_string())]))] {
            let views: Vec<(String, TensorView<'_>)> = entries
                .iter()
                .map(|(n, t)| Ok((n.clone(), TensorView::new(to_st(t.dtype), t.shape.clone(), t.data_bytes())?)))
                .collect::<Result<_, safetensors::SafeTensorError>>()?;
            let hmeta: Option<HashMap<String, String>> = meta.clone().map(|m| m.into_iter().collect());
            let theirs = safetensors::serialize(views, hmeta)?;
            assert_eq!(encode(p, &entries, meta.as_ref())?, theirs);
        }
        Ok(())
    }

    #[test]
    fn round_trip_keeps_every_tensor_and_the_metadata() -> Result<(), Error> {
        let entries = sample()?;
        let meta = BTreeMap::from([("b".to_string(), "2".to_string()), ("a".to_string(), "1\n\"x\"".to_string())]);
        let p = Path::new("x.safetensors");
        let bytes = encode(p, &entries, Some(&meta))?;
        assert!(looks_like(&bytes));
        let ck = load(p, &bytes)?;
        assert_eq!(ck.len(), entries.len());
        for (n, t) in &entries {
            assert_eq!(ck.get(n), Some(t), "{n}");
        }
        assert_eq!(ck.extra.get("a"), Some(&Value::Str("1\n\"x\"".into())));
        let dup = vec![entries[0].clone(), entries[0].clone()];
        assert!(encode(p, &dup, None).is_err());
        Ok(())
    }
}
