//! The legacy (pre-1.6) `torch.save` format: five pickles in a row, then the raw storages.
//!
//! 1. the magic number `0x1950a86a20f9469cfc6c`;
//! 2. the protocol version 1001;
//! 3. `sys_info` (`{'little_endian': True, 'type_sizes': ...}`);
//! 4. the object, whose storages are persistent ids;
//! 5. the list of storage keys in the order their data follows.
//!
//! Then, for each key: the element count as a little-endian `u64` and `count * element_size` bytes.

use std::collections::HashMap;
use std::path::Path;

use crate::error::Error;
use crate::pickle::{Obj, unpickle};
use crate::state_dict::{Located, locate};
use crate::storage::{StorageRef, materialize};
use crate::tensor::Tensor;
use crate::value::Value;

/// `torch.serialization.MAGIC_NUMBER`.
pub(crate) const MAGIC: i128 = 0x1950a86a20f9469cfc6c;
/// `torch.serialization.PROTOCOL_VERSION`.
const PROTOCOL_VERSION: i128 = 1001;
const STREAM: &str = "the file";

/// Whether `data` starts like a legacy torch file: a protocol-2 pickle of the magic number.
pub(crate) fn looks_like(data: &[u8]) -> bool {
    let mut magic = vec![0x80, 0x02, 0x8a, 0x0a];
    magic.extend_from_slice(&MAGIC.to_le_bytes()[..10]);
    data.starts_with(&magic)
}

pub(crate) type Entries = (Vec<(String, Tensor)>, std::collections::BTreeMap<String, Value>);

pub(crate) fn read(path: &Path, data: &[u8]) -> Result<Entries, Error> {
    let magic = unpickle(path, STREAM, data, 0)?;
    if !matches!(magic.root, Obj::Int(MAGIC)) {
        return Err(Error::format(path, "a pickle without torch's magic number: not a torch checkpoint"));
    }
    let version = unpickle(path, STREAM, data, magic.end)?;
    if !matches!(version.root, Obj::Int(PROTOCOL_VERSION)) {
        return Err(Error::format(path, format!("legacy torch protocol version {:?}, expected 1001", version.root)));
    }
    let sys_info = unpickle(path, STREAM, data, version.end)?;
    if let Obj::Dict(id) = &sys_info.root {
        let little = sys_info.heap.dicts[*id].iter().find(|(k, _)| matches!(k, Obj::Str(s) if &**s == "little_endian"));
        if let Some((_, Obj::Bool(false))) = little {
            return Err(Error::format(path, "saved on a big-endian machine, which is not supported"));
        }
    }
    let main = unpickle(path, STREAM, data, sys_info.end)?;
    let keys = unpickle(path, STREAM, data, main.end)?;
    let Obj::List(id) = &keys.root else {
        return Err(Error::format(path, "the storage key list is missing"));
    };
    let declared: HashMap<&str, &StorageRef> = main.storages.iter().map(|s| (s.key.as_str(), &**s)).collect();
    let mut blobs: HashMap<String, &[u8]> = HashMap::new();
    let mut pos = keys.end;
    for k in &keys.heap.lists[*id] {
        let key = match k {
            Obj::Str(s) => s.to_string(),
            Obj::Bytes(b) => String::from_utf8_lossy(b).into_owned(),
            other => return Err(Error::format(path, format!("a storage key is a {}", other.kind()))),
        };
        let Some(s) = declared.get(key.as_str()) else {
            return Err(Error::format(path, format!("storage '{key}' is listed but no tensor uses it")));
        };
        let truncated = |need: u64| {
            Error::format(
                path,
                format!("truncated: storage '{key}' needs {need} bytes at byte {pos}, the file has {}", data.len()),
            )
        };
        let count = data.get(pos..pos + 8).ok_or_else(|| truncated(8))?;
        let count =
            u64::from_le_bytes([count[0], count[1], count[2], count[3], count[4], count[5], count[6], count[7]]);
        if count != s.numel {
            return Err(Error::format(
                path,
                format!("storage '{key}' holds {count} elements, its persistent id says {}", s.numel),
            ));
        }
        let nbytes = count.checked_mul(s.kind.elem_size as u64).ok_or_else(|| truncated(u64::MAX))?;
        let start = pos + 8;
        let end = usize::try_from(nbytes).ok().and_then(|n| start.checked_add(n)).filter(|&e| e <= data.len());
        let Some(end) = end else {
            return Err(truncated(nbytes));
        };
        blobs.insert(key, &data[start..end]);
        pos = end;
    }
    let Located { tensors, extra } = locate(path, &main)?;
    let mut entries = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let Some(blob) = blobs.get(&t.storage.key) else {
            return Err(Error::format(
                path,
                format!("tensor '{name}' uses storage '{}', whose data the file does not hold", t.storage.key),
            ));
        };
        entries.push((name.clone(), materialize(path, &name, &t, blob)?));
    }
    Ok((entries, extra))
}
