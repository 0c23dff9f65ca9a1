//! A safe subset of the pickle virtual machine (protocols 0 to 5).
//!
//! The machine builds a symbolic object graph and never calls anything. `GLOBAL` only records a
//! name; `REDUCE` / `NEWOBJ` of a known callable (`collections.OrderedDict`,
//! `torch._utils._rebuild_tensor_v2`, `torch._utils._rebuild_parameter`, ...) is interpreted by the
//! rules in `callables`, and any other callable gives an opaque object that only names its
//! class. A short denylist of callables whose only use in a pickle is to run code (`os.system`,
//! `builtins.eval`, `subprocess.*`, ...) is refused with [`Error::UnsupportedPickle`]: a tripwire
//! that names the suspicious global. Safety does not depend on that list: nothing is ever executed.
//!
//! Lists and dicts live in a [`Heap`] and are referenced by index, so that a container memoised
//! before it is filled (`EMPTY_DICT BINPUT ... SETITEMS`, the usual order) is shared like in Python.

use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use crate::error::Error;
use crate::storage::{StorageRef, TensorRef};
use crate::value::Value;

mod callables;
mod machine;
mod opcodes;
mod text;

use machine::Machine;

/// One object on the machine's stack.
#[derive(Debug, Clone)]
pub(crate) enum Obj {
    None,
    Bool(bool),
    Int(i128),
    /// An integer wider than 128 bits: kept opaque.
    BigInt,
    Float(f64),
    Str(Rc<str>),
    Bytes(Rc<[u8]>),
    Tuple(Rc<[Obj]>),
    /// Index into [`Heap::lists`] (also sets).
    List(usize),
    /// Index into [`Heap::dicts`] (also `OrderedDict`, `defaultdict`).
    Dict(usize),
    /// A class or function reference, `module.name`; never resolved.
    Global(Rc<(String, String)>),
    /// A storage from a persistent id.
    Storage(Rc<StorageRef>),
    /// A tensor view from `_rebuild_tensor_v2` and friends.
    Tensor(Rc<TensorRef>),
    /// An opaque instance, named by its class (or by the callable that would have built it).
    Object(Rc<str>),
}

impl Obj {
    /// The Python type, for messages.
    pub(crate) fn kind(&self) -> &'static str {
        match self {
            Obj::None => "None",
            Obj::Bool(_) => "bool",
            Obj::Int(_) | Obj::BigInt => "int",
            Obj::Float(_) => "float",
            Obj::Str(_) => "str",
            Obj::Bytes(_) => "bytes",
            Obj::Tuple(_) => "tuple",
            Obj::List(_) => "list",
            Obj::Dict(_) => "dict",
            Obj::Global(_) => "global",
            Obj::Storage(_) => "storage",
            Obj::Tensor(_) => "tensor",
            Obj::Object(_) => "object",
        }
    }

    /// A string from `str` or a Python 2 `str` (bytes).
    fn text(&self) -> Option<String> {
        match self {
            Obj::Str(s) => Some(s.to_string()),
            Obj::Bytes(b) => Some(String::from_utf8_lossy(b).into_owned()),
            _ => None,
        }
    }

    fn int(&self) -> Option<i128> {
        match self {
            Obj::Int(i) => Some(*i),
            Obj::Bool(b) => Some(i128::from(*b)),
            _ => None,
        }
    }
}

/// The containers of one unpickled stream.
#[derive(Debug, Default)]
pub(crate) struct Heap {
    pub lists: Vec<Vec<Obj>>,
    pub dicts: Vec<Vec<(Obj, Obj)>>,
}

/// Most nested levels [`Heap::to_value`] follows; deeper (or cyclic) parts become opaque.
const MAX_DEPTH: usize = 64;
/// Most nodes one [`Heap::to_value`] call produces (a guard against shared-reference blow-up).
const MAX_NODES: usize = 1 << 22;

impl Heap {
    /// A plain value; tensors, storages and instances become opaque [`Value::Object`]s.
    pub fn to_value(&self, obj: &Obj) -> Value {
        let mut budget = MAX_NODES;
        self.value_at(obj, 0, &mut budget)
    }

    fn value_at(&self, obj: &Obj, depth: usize, budget: &mut usize) -> Value {
        if depth > MAX_DEPTH || *budget == 0 {
            return Value::Object { class: "<nested too deep or too large>".into() };
        }
        *budget -= 1;
        let mut seq = |items: &[Obj]| items.iter().map(|o| self.value_at(o, depth + 1, budget)).collect::<Vec<_>>();
        match obj {
            Obj::None => Value::None,
            Obj::Bool(b) => Value::Bool(*b),
            Obj::Int(i) => {
                i64::try_from(*i).map_or_else(|_| Value::Object { class: "builtins.int".into() }, Value::Int)
            }
            Obj::BigInt => Value::Object { class: "builtins.int".into() },
            Obj::Float(f) => Value::Float(*f),
            Obj::Str(s) => Value::Str(s.to_string()),
            Obj::Bytes(b) => Value::Bytes(b.to_vec()),
            Obj::Tuple(items) => Value::Tuple(seq(items)),
            Obj::List(id) => Value::List(seq(&self.lists[*id])),
            Obj::Dict(id) => Value::Dict(
                self.dicts[*id]
                    .iter()
                    .map(|(k, v)| (self.value_at(k, depth + 1, budget), self.value_at(v, depth + 1, budget)))
                    .collect(),
            ),
            Obj::Global(g) => Value::Object { class: format!("{}.{}", g.0, g.1) },
            Obj::Storage(s) => Value::Object { class: s.type_name.clone() },
            Obj::Tensor(_) => Value::Object { class: "torch.Tensor".into() },
            Obj::Object(class) => Value::Object { class: class.to_string() },
        }
    }
}

/// The result of running one pickle stream to its `STOP`.
#[derive(Debug)]
pub(crate) struct Unpickled {
    pub root: Obj,
    pub heap: Heap,
    /// Every storage a persistent id named, in order of appearance (repeats included).
    pub storages: Vec<Rc<StorageRef>>,
    /// Byte offset just past the `STOP` opcode.
    pub end: usize,
}

/// Runs the pickle that starts at `data[start]`. `stream` names it in errors (`"the file"`,
/// `"archive/data.pkl"`); offsets in errors are offsets into `data`.
pub(crate) fn unpickle(path: &Path, stream: &str, data: &[u8], start: usize) -> Result<Unpickled, Error> {
    let mut m = Machine {
        path,
        stream,
        data,
        pos: start,
        op_pos: start,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        heap: Heap::default(),
        storages: Vec::new(),
    };
    let root = m.run()?;
    Ok(Unpickled { root, heap: m.heap, storages: m.storages, end: m.pos })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(bytes: &[u8]) -> Result<Value, Error> {
        let u = unpickle(Path::new("t.pkl"), "the file", bytes, 0)?;
        assert_eq!(u.end, bytes.len());
        Ok(u.heap.to_value(&u.root))
    }

    fn s(v: &str) -> Value {
        Value::Str(v.into())
    }

    // The fixtures below were written by CPython 3.11's `pickle.dumps`; each comment gives the object.

    /// `{'a': [1, -2, 3.5, None, True], 'b': (b'xy', 'é'), 'big': 2**70, 'neg': -70000}`, protocol 2.
    const PROTO2: &[u8] = b"\x80\x02}q\x00(X\x01\x00\x00\x00aq\x01]q\x02(K\x01J\xfe\xff\xff\xffG@\x0c\x00\x00\x00\x00\x00\x00N\x88eX\x01\x00\x00\x00bq\x03c_codecs\nencode\nq\x04X\x02\x00\x00\x00xyq\x05X\x06\x00\x00\x00latin1q\x06\x86q\x07Rq\x08X\x02\x00\x00\x00\xc3\xa9q\t\x86q\nX\x03\x00\x00\x00bigq\x0b\x8a\t\x00\x00\x00\x00\x00\x00\x00\x00@X\x03\x00\x00\x00negq\x0cJ\x90\xee\xfe\xffu.";

    /// The same object, protocol 0 (text opcodes).
    const PROTO0: &[u8] = b"(dp0\nVa\np1\n(lp2\nI1\naI-2\naF3.5\naNaI01\nasVb\np3\n(c_codecs\nencode\np4\n(Vxy\np5\nVlatin1\np6\ntp7\nRp8\nV\xe9\np9\ntp10\nsVbig\np11\nL1180591620717411303424L\nsVneg\np12\nI-70000\ns.";

    /// The same object, protocol 4 (FRAME, MEMOIZE, SHORT_BINUNICODE, SHORT_BINBYTES).
    const PROTO4: &[u8] = b"\x80\x04\x95K\x00\x00\x00\x00\x00\x00\x00}\x94(\x8c\x01a\x94]\x94(K\x01J\xfe\xff\xff\xffG@\x0c\x00\x00\x00\x00\x00\x00N\x88e\x8c\x01b\x94C\x02xy\x94\x8c\x02\xc3\xa9\x94\x86\x94\x8c\x03big\x94\x8a\x09\x00\x00\x00\x00\x00\x00\x00\x00@\x8c\x03neg\x94J\x90\xee\xfe\xffu.";

    fn expected() -> Value {
        Value::Dict(vec![
            (
                s("a"),
                Value::List(vec![Value::Int(1), Value::Int(-2), Value::Float(3.5), Value::None, Value::Bool(true)]),
            ),
            (s("b"), Value::Tuple(vec![Value::Bytes(b"xy".to_vec()), s("é")])),
            (s("big"), Value::Object { class: "builtins.int".into() }),
            (s("neg"), Value::Int(-70000)),
        ])
    }

    #[test]
    fn protocols_0_2_and_4_give_the_same_value() -> Result<(), Error> {
        assert_eq!(run(PROTO2)?, expected());
        assert_eq!(run(PROTO0)?, expected());
        assert_eq!(run(PROTO4)?, expected());
        Ok(())
    }

    /// `argparse.Namespace(lr=0.001, name='x')` (NEWOBJ + BUILD), and a shared list:
    /// `l = [1]; [l, l]` whose second reference is a BINGET of the memoised list.
    #[test]
    fn instances_are_opaque_and_memo_references_are_shared() -> Result<(), Error> {
        let ns = b"\x80\x02cargparse\nNamespace\nq\x00)\x81q\x01}q\x02(X\x02\x00\x00\x00lrq\x03G?PbM\xd2\xf1\xa9\xfcX\x04\x00\x00\x00nameq\x04X\x01\x00\x00\x00xq\x05ub.";
        assert_eq!(run(ns)?, Value::Object { class: "argparse.Namespace".into() });
        let shared = b"\x80\x02]q\x00(]q\x01K\x01ah\x01e.";
        let one = Value::List(vec![Value::Int(1)]);
        assert_eq!(run(shared)?, Value::List(vec![one.clone(), one]));
        // A list appended to itself: the cycle is cut, not followed forever.
        let cyclic = b"\x80\x02]q\x00h\x00a.";
        assert!(matches!(run(cyclic)?, Value::List(_)));
        Ok(())
    }

    #[test]
    fn ordered_and_default_dicts_are_dicts() -> Result<(), Error> {
        // collections.OrderedDict([('k', 1)]) as Python 2 and 3 pickle it, and defaultdict(list, {'k': 1}).
        let od = b"\x80\x02ccollections\nOrderedDict\nq\x00]q\x01]q\x02(U\x01kq\x03K\x01ea\x85q\x04Rq\x05.";
        let od3 = b"\x80\x02ccollections\nOrderedDict\nq\x00)Rq\x01X\x01\x00\x00\x00kq\x02K\x01s.";
        let dd = b"\x80\x02ccollections\ndefaultdict\nq\x00c__builtin__\nlist\nq\x01\x85q\x02Rq\x03X\x01\x00\x00\x00kq\x04K\x01s.";
        let want = Value::Dict(vec![(s("k"), Value::Int(1))]);
        assert_eq!(run(od)?, want);
        assert_eq!(run(od3)?, want);
        assert_eq!(run(dd)?, want);
        Ok(())
    }

    #[test]
    fn forbidden_globals_are_refused_without_running() {
        // `os.system('echo pwned')` via GLOBAL + REDUCE, and `builtins.eval` via STACK_GLOBAL.
        let os_system = b"\x80\x02cos\nsystem\nq\x00X\x0b\x00\x00\x00echo pwnedq\x01\x85q\x02Rq\x03.";
        match run(os_system) {
            Err(Error::UnsupportedPickle { what, offset, .. }) => {
                assert!(what.contains("os.system"), "{what}");
                assert_eq!(offset, 2);
            }
            other => panic!("expected UnsupportedPickle, got {other:?}"),
        }
        let eval = b"\x80\x04\x8c\x08builtins\x8c\x04eval\x93\x8c\x011\x85R.";
        assert!(matches!(run(eval), Err(Error::UnsupportedPickle { what, .. }) if what.contains("builtins.eval")));
        let posix = b"\x80\x02cposix\nsystem\n.";
        assert!(matches!(run(posix), Err(Error::UnsupportedPickle { .. })));
        // A harmless unknown callable becomes an opaque object.
        let other = b"\x80\x02cnumpy.core.multiarray\nscalar\nK\x01\x85R.";
        assert_eq!(run(other).ok(), Some(Value::Object { class: "numpy.core.multiarray.scalar".into() }));
    }

    #[test]
    fn malformed_and_truncated_pickles_are_errors() {
        let cases: &[&[u8]] = &[
            b"\x80\x02]q\x00(K\x01",         // truncated: no STOP
            b"\x80\x02X\xff\x00\x00\x00ab.", // string longer than the data
            b"\x80\x02a.",                   // APPEND on an empty stack
            b"\x80\x02h\x05.",               // memo key never stored
            b"\x80\x02e.",                   // APPENDS without MARK
            b"\x80\x02\x82\x01.",            // EXT1
            b"\x80\x02\xff.",                // not an opcode
        ];
        for c in cases {
            let e = run(c).err();
            assert!(e.is_some(), "{c:?} should fail");
            assert!(e.is_some_and(|e| e.to_string().starts_with("t.pkl:")));
        }
    }

    #[test]
    fn torch_tensor_rebuild_is_symbolic() -> Result<(), Error> {
        // _rebuild_tensor_v2(('storage', torch.HalfStorage, 'k', 'cuda:0', 6), 2, (2, 2), (1, 2), False, OrderedDict())
        // wrapped in _rebuild_parameter(tensor, True, OrderedDict()).
        let p = b"\x80\x02ctorch._utils\n_rebuild_parameter\nctorch._utils\n_rebuild_tensor_v2\n((X\x07\x00\x00\x00storagectorch\nHalfStorage\nX\x01\x00\x00\x00kX\x06\x00\x00\x00cuda:0K\x06tQK\x02K\x02K\x02\x86K\x01K\x02\x86\x89ccollections\nOrderedDict\n)RtR\x88ccollections\nOrderedDict\n)R\x87R.";
        let u = unpickle(Path::new("t.pkl"), "the file", p, 0)?;
        let Obj::Tensor(t) = &u.root else { panic!("not a tensor: {:?}", u.root) };
        assert_eq!((t.offset, t.shape.as_slice(), t.stride.as_slice()), (2, &[2, 2][..], &[1, 2][..]));
        assert_eq!((t.storage.key.as_str(), t.storage.location.as_str(), t.storage.numel), ("k", "cuda:0", 6));
        assert_eq!(t.storage.kind.dtype, Some(crate::tensor::DType::F16));
        assert_eq!(u.storages.len(), 1);
        Ok(())
    }
}
