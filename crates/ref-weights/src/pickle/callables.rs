//! What the machine does with globals: the denylist, and the symbolic meaning of `REDUCE` /
//! `NEWOBJ` for the callables torch checkpoints use, and of torch's storage persistent ids.

use std::rc::Rc;

use super::Obj;
use super::machine::Machine;
use crate::error::Error;
use crate::storage::{StorageKind, StorageRef, TensorRef, storage_kind, torch_dtype};
use crate::tensor::DType;

/// Modules whose callables exist to run code, touch the system or load more code.
const FORBIDDEN_MODULES: &[&str] = &[
    "os",
    "posix",
    "nt",
    "subprocess",
    "sys",
    "shutil",
    "socket",
    "importlib",
    "imp",
    "pickle",
    "_pickle",
    "cPickle",
    "marshal",
    "runpy",
    "code",
    "codeop",
    "pty",
    "ctypes",
    "webbrowser",
    "multiprocessing",
    "signal",
    "pdb",
    "bdb",
    "asyncio",
    "threading",
    "_thread",
    "thread",
    "commands",
    "popen2",
    "platform",
    "tempfile",
    "io",
    "_io",
    "urllib",
    "urllib2",
    "http",
    "httplib",
    "ftplib",
    "smtplib",
    "telnetlib",
    "timeit",
    "types",
    "inspect",
    "site",
    "zipimport",
    "torch.hub",
    "torch.jit",
    "torch.serialization",
    "torch.ops",
    "torch._ops",
];

/// Single callables that run code or reach arbitrary attributes.
const FORBIDDEN_GLOBALS: &[(&str, &str)] = &[
    ("builtins", "eval"),
    ("builtins", "exec"),
    ("builtins", "execfile"),
    ("builtins", "compile"),
    ("builtins", "open"),
    ("builtins", "file"),
    ("builtins", "__import__"),
    ("builtins", "getattr"),
    ("builtins", "setattr"),
    ("builtins", "delattr"),
    ("builtins", "globals"),
    ("builtins", "locals"),
    ("builtins", "vars"),
    ("builtins", "input"),
    ("builtins", "raw_input"),
    ("builtins", "breakpoint"),
    ("builtins", "exit"),
    ("builtins", "quit"),
    ("builtins", "help"),
    ("builtins", "reload"),
    ("builtins", "apply"),
    ("operator", "attrgetter"),
    ("operator", "methodcaller"),
    ("functools", "partial"),
    ("functools", "reduce"),
    ("torch", "load"),
];

/// Python 2 module names as Python 3 knows them.
pub(super) fn normalize_module(module: &str) -> &str {
    match module {
        "__builtin__" => "builtins",
        "copy_reg" => "copyreg",
        other => other,
    }
}

pub(super) fn is_forbidden(module: &str, name: &str) -> bool {
    let module = normalize_module(module);
    FORBIDDEN_MODULES.iter().any(|m| module == *m || module.strip_prefix(m).is_some_and(|rest| rest.starts_with('.')))
        || FORBIDDEN_GLOBALS.iter().any(|(m, n)| module == *m && name == *n)
}

impl Machine<'_> {
    /// `cls.__new__(cls, *args)`: a dict or list for those builtins, otherwise an opaque object.
    pub(super) fn new_object(&mut self, cls: &Obj, _args: &Obj) -> Obj {
        match cls {
            Obj::Global(g) => match (g.0.as_str(), g.1.as_str()) {
                ("collections", "OrderedDict" | "defaultdict") | ("builtins", "dict") => self.new_dict(Vec::new()),
                ("builtins", "list" | "set" | "frozenset") => self.new_list(Vec::new()),
                (m, n) => Obj::Object(format!("{m}.{n}").into()),
            },
            other => Obj::Object(format!("<instance of a {}>", other.kind()).into()),
        }
    }

    /// `func(*args)`, interpreted symbolically for the callables torch checkpoints use.
    pub(super) fn reduce(&mut self, func: &Obj, args: &Obj) -> Result<Obj, Error> {
        let Obj::Global(g) = func else {
            return Ok(Obj::Object(format!("<result of calling a {}>", func.kind()).into()));
        };
        let Obj::Tuple(a) = args else {
            return Err(self.malformed(format!("REDUCE arguments are a {}, not a tuple", args.kind())));
        };
        let (module, name) = (g.0.as_str(), g.1.as_str());
        Ok(match (module, name) {
            ("collections", "OrderedDict") | ("builtins", "dict") => {
                let pairs = match a.first() {
                    Some(items) => self.pairs_of(items)?,
                    None => Vec::new(),
                };
                self.new_dict(pairs)
            }
            // defaultdict(factory[, items]): the factory is only a name.
            ("collections", "defaultdict") => {
                let pairs = match a.get(1) {
                    Some(items) => self.pairs_of(items)?,
                    None => Vec::new(),
                };
                self.new_dict(pairs)
            }
            ("builtins", "list" | "set" | "frozenset") => {
                let items = a.first().map(|o| self.items_of(o)).transpose()?.unwrap_or_default();
                self.new_list(items)
            }
            ("builtins", "tuple") | ("torch", "Size") => {
                let items = a.first().map(|o| self.items_of(o)).transpose()?.unwrap_or_default();
                Obj::Tuple(items.into())
            }
            // Python 3 pickles `bytes` for protocol < 3 as `_codecs.encode(str, 'latin1')`.
            ("_codecs", "encode") => match (a.first(), a.get(1).and_then(Obj::text)) {
                (Some(Obj::Str(s)), Some(enc)) if enc == "latin1" || enc == "latin-1" => {
                    let b: Option<Vec<u8>> = s.chars().map(|c| u8::try_from(u32::from(c)).ok()).collect();
                    Obj::Bytes(b.ok_or_else(|| self.malformed("_codecs.encode: not latin-1"))?.into())
                }
                (Some(Obj::Str(s)), _) => Obj::Bytes(s.as_bytes().into()),
                _ => Obj::Object("_codecs.encode".into()),
            },
            ("torch._utils", "_rebuild_tensor" | "_rebuild_tensor_v2") => self.rebuild_tensor(name, a, None)?,
            ("torch._utils", "_rebuild_tensor_v3") => {
                let dtype = match a.get(6) {
                    Some(Obj::Global(d)) => torch_dtype(&d.0, &d.1),
                    _ => None,
                };
                let Some(dtype) = dtype else {
                    return Err(self.unsupported("_rebuild_tensor_v3 with an unknown dtype"));
                };
                self.rebuild_tensor(name, a, Some(dtype))?
            }
            ("torch._utils", "_rebuild_parameter" | "_rebuild_parameter_with_state") => match a.first() {
                Some(t @ Obj::Tensor(_)) => t.clone(),
                _ => return Err(self.malformed(format!("{name} without a tensor"))),
            },
            ("torch._tensor", "_rebuild_from_type" | "_rebuild_from_type_v2") => match (a.first(), a.get(2)) {
                (Some(f), Some(inner)) => self.reduce(f, inner)?,
                _ => return Err(self.malformed(format!("{name} with {} arguments", a.len()))),
            },
            _ => Obj::Object(format!("{module}.{name}").into()),
        })
    }

    /// The elements of a tuple or list.
    pub(super) fn items_of(&self, obj: &Obj) -> Result<Vec<Obj>, Error> {
        match obj {
            Obj::Tuple(t) => Ok(t.to_vec()),
            Obj::List(id) => Ok(self.heap.lists[*id].clone()),
            other => Err(self.malformed(format!("expected a sequence, got a {}", other.kind()))),
        }
    }

    /// `(key, value)` pairs from a dict, or from a sequence of 2-item sequences.
    pub(super) fn pairs_of(&self, obj: &Obj) -> Result<Vec<(Obj, Obj)>, Error> {
        if let Obj::Dict(id) = obj {
            return Ok(self.heap.dicts[*id].clone());
        }
        self.items_of(obj)?
            .iter()
            .map(|pair| match self.items_of(pair)?.as_slice() {
                [k, v] => Ok((k.clone(), v.clone())),
                _ => Err(self.malformed("dict items are not pairs")),
            })
            .collect()
    }

    /// `_rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])`
    /// and its older / newer forms, as a view description.
    pub(super) fn rebuild_tensor(&self, name: &str, a: &[Obj], dtype_override: Option<DType>) -> Result<Obj, Error> {
        let bad = |what: &str| self.malformed(format!("{name}: {what}"));
        let (Some(Obj::Storage(storage)), Some(offset), Some(size), Some(stride)) =
            (a.first(), a.get(1), a.get(2), a.get(3))
        else {
            return Err(bad("expected (storage, storage_offset, size, stride, ...)"));
        };
        let offset = offset.int().and_then(|v| u64::try_from(v).ok()).ok_or_else(|| bad("storage_offset"))?;
        let dims = |o: &Obj| -> Result<Vec<usize>, Error> {
            self.items_of(o)?
                .iter()
                .map(|d| d.int().and_then(|v| usize::try_from(v).ok()).ok_or_else(|| bad("size/stride entry")))
                .collect()
        };
        let (shape, stride) = (dims(size)?, dims(stride)?);
        if shape.len() != stride.len() {
            return Err(bad("size and stride differ in rank"));
        }
        Ok(Obj::Tensor(Rc::new(TensorRef { storage: (**storage).clone(), offset, shape, stride, dtype_override })))
    }

    /// A persistent id: torch's `('storage', storage_type, key, location, numel[, view_metadata])`.
    pub(super) fn persistent(&mut self, pid: &Obj) -> Result<Obj, Error> {
        let Obj::Tuple(t) = pid else {
            return Err(self.unsupported(format!("persistent id of type {}", pid.kind())));
        };
        match t.first().and_then(Obj::text).as_deref() {
            Some("storage") => {}
            // Legacy full-model saves record module source code; it is kept opaque, never run.
            Some("module") => return Ok(Obj::Object("<module source>".into())),
            other => return Err(self.unsupported(format!("persistent id {other:?}"))),
        }
        let bad = |what: &str| self.malformed(format!("storage persistent id: {what}"));
        let Some(Obj::Global(ty)) = t.get(1) else {
            return Err(bad("no storage type"));
        };
        let type_name = format!("{}.{}", ty.0, ty.1);
        let kind = match (storage_kind(&ty.0, &ty.1), torch_dtype(&ty.0, &ty.1)) {
            (Some(k), _) => k,
            (None, Some(d)) => StorageKind { dtype: Some(d), elem_size: d.size_bytes() },
            (None, None) => return Err(self.unsupported(format!("storage type {type_name}"))),
        };
        let key = t.get(2).and_then(Obj::text).ok_or_else(|| bad("key"))?;
        let location = t.get(3).and_then(Obj::text).ok_or_else(|| bad("location"))?;
        let numel = t.get(4).and_then(Obj::int).and_then(|v| u64::try_from(v).ok()).ok_or_else(|| bad("numel"))?;
        let view = match t.get(5) {
            None | Some(Obj::None) => None,
            Some(Obj::Tuple(v)) => match (v.get(1).and_then(Obj::int), v.get(2).and_then(Obj::int)) {
                (Some(off), Some(size)) => Some((
                    u64::try_from(off).map_err(|_| bad("view offset"))?,
                    u64::try_from(size).map_err(|_| bad("view size"))?,
                )),
                _ => return Err(bad("view metadata")),
            },
            Some(other) => return Err(bad(&format!("view metadata is a {}", other.kind()))),
        };
        let s = Rc::new(StorageRef { key, type_name, kind, location, numel, view });
        self.storages.push(Rc::clone(&s));
        Ok(Obj::Storage(s))
    }
}
