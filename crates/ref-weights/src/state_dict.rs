//! Finding the tensors in an unpickled torch checkpoint, and the plain values beside them.
//!
//! `torch.save(model.state_dict())` pickles a dict of tensors. Training scripts wrap it:
//! R2D2 saves `{'net': str, 'state_dict': OrderedDict}`, RoRD `{'model': state_dict, 'args':
//! Namespace, 'epoch_idx': int, 'optimizer': ...}`. The tensors come from `'state_dict'` or
//! `'model'` when one of them is a dict, otherwise from the top-level dict itself.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::Error;
use crate::pickle::{Obj, Unpickled};
use crate::storage::TensorRef;
use crate::value::Value;

/// Keys under which a wrapper dict holds the state dict, in order of preference.
const CONTAINER_KEYS: [&str; 2] = ["state_dict", "model"];

/// The tensor views of a checkpoint, in insertion order, and its non-tensor values.
#[derive(Debug)]
pub(crate) struct Located {
    pub tensors: Vec<(String, TensorRef)>,
    pub extra: BTreeMap<String, Value>,
}

fn key_is(key: &Obj, name: &str) -> bool {
    matches!(key, Obj::Str(s) if &**s == name)
}

fn key_string(u: &Unpickled, key: &Obj) -> String {
    match u.heap.to_value(key) {
        Value::Str(s) => s,
        Value::Int(i) => i.to_string(),
        other => format!("{other:?}"),
    }
}

pub(crate) fn locate(path: &Path, u: &Unpickled) -> Result<Located, Error> {
    let root = match &u.root {
        Obj::Dict(id) => *id,
        Obj::Object(class) => {
            return Err(Error::format(
                path,
                format!("the checkpoint holds an instance of {class}, not a dict of tensors (a whole pickled model?)"),
            ));
        }
        other => {
            return Err(Error::format(path, format!("the checkpoint holds a {}, not a dict of tensors", other.kind())));
        }
    };
    let items = &u.heap.dicts[root];
    let container =
        CONTAINER_KEYS.iter().find_map(|name| items.iter().find(|(k, v)| key_is(k, name) && matches!(v, Obj::Dict(_))));
    let mut extra = BTreeMap::new();
    let (dict, container_name) = match container {
        Some((ck, Obj::Dict(id))) => {
            for (k, v) in items.iter().filter(|(k, _)| !std::ptr::eq(k, ck)) {
                extra.insert(key_string(u, k), u.heap.to_value(v));
            }
            (*id, key_string(u, ck))
        }
        _ => (root, String::new()),
    };
    let mut tensors = Vec::new();
    for (k, v) in &u.heap.dicts[dict] {
        let Obj::Str(name) = k else {
            return Err(Error::format(path, format!("a state dict key is {:?}, not a string", u.heap.to_value(k))));
        };
        match v {
            Obj::Tensor(t) => tensors.push((name.to_string(), (**t).clone())),
            Obj::Object(class) if class.starts_with("torch._utils._rebuild") => {
                return Err(Error::dtype(
                    path,
                    name,
                    format!("tensors built by {class} (quantized, sparse, ...) are not supported"),
                ));
            }
            other => {
                let key =
                    if extra.contains_key(&**name) { format!("{container_name}.{name}") } else { name.to_string() };
                extra.insert(key, u.heap.to_value(other));
            }
        }
    }
    Ok(Located { tensors, extra })
}
