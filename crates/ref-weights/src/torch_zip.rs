//! The `torch.save` zip format (torch >= 1.6): `<prefix>/data.pkl` (the pickle),
//! `<prefix>/data/<key>` (raw little-endian storage bytes), `<prefix>/byteorder`, `<prefix>/version`.
//! Members are stored uncompressed; the prefix is the archive's top folder, whatever its name.

use std::collections::HashMap;
use std::io::{Cursor, Read};
use std::path::Path;

use zip::ZipArchive;
use zip::result::ZipError;

use crate::error::Error;
use crate::pickle::unpickle;
use crate::state_dict::{Located, locate};
use crate::storage::materialize;
use crate::torch_legacy::Entries;

type Archive<'a> = ZipArchive<Cursor<&'a [u8]>>;

fn member(zip: &mut Archive<'_>, path: &Path, name: &str) -> Result<Option<Vec<u8>>, Error> {
    let mut f = match zip.by_name(name) {
        Ok(f) => f,
        Err(ZipError::FileNotFound) => return Ok(None),
        Err(e) => {
            return Err(Error::format(path, format!("zip member {name}: {e} (torch stores members uncompressed)")));
        }
    };
    let mut buf = Vec::new();
    f.read_to_end(&mut buf).map_err(|e| Error::format(path, format!("zip member {name}: {e}")))?;
    Ok(Some(buf))
}

pub(crate) fn read(path: &Path, data: &[u8]) -> Result<Entries, Error> {
    let mut zip = ZipArchive::new(Cursor::new(data))
        .map_err(|e| Error::format(path, format!("not a readable zip archive: {e}")))?;
    let names: Vec<String> = zip.file_names().filter_map(Result::ok).map(|n| n.into_owned()).collect();
    let pkl = names
        .iter()
        .filter(|n| n.as_str() == "data.pkl" || n.strip_suffix("/data.pkl").is_some_and(|p| !p.contains('/')))
        .min_by_key(|n| n.len())
        .ok_or_else(|| Error::format(path, "a zip archive without <prefix>/data.pkl: not a torch checkpoint"))?
        .clone();
    let prefix = &pkl[..pkl.len() - "data.pkl".len()];
    if let Some(order) = member(&mut zip, path, &format!("{prefix}byteorder"))?
        && order.trim_ascii() != b"little"
    {
        return Err(Error::format(path, "saved with big-endian byte order, which is not supported"));
    }
    let pickle = member(&mut zip, path, &pkl)?.ok_or_else(|| Error::format(path, format!("cannot read {pkl}")))?;
    let u = unpickle(path, &pkl, &pickle, 0)?;
    let Located { tensors, extra } = locate(path, &u)?;
    let mut storages: HashMap<String, Vec<u8>> = HashMap::new();
    let mut entries = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let key = &t.storage.key;
        if !storages.contains_key(key) {
            let member_name = format!("{prefix}data/{key}");
            let Some(bytes) = member(&mut zip, path, &member_name)? else {
                return Err(Error::format(path, format!("tensor '{name}': storage member {member_name} is missing")));
            };
            storages.insert(key.clone(), bytes);
        }
        entries.push((name.clone(), materialize(path, &name, &t, &storages[key])?));
    }
    Ok((entries, extra))
}
