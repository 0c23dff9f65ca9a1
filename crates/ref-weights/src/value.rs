//! Non-tensor values found next to the tensors (`'net'`, `'epoch_idx'`, `'args'`, safetensors metadata).

/// A plain Python value from a checkpoint, as data. Anything that is not plain data (an
/// `argparse.Namespace`, an optimizer, a tensor outside the state dict, a class reference) is an
/// opaque [`Value::Object`] that only names its class.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// `True` / `False`.
    Bool(bool),
    /// An `int` that fits `i64` (larger ones are `Object { class: "builtins.int" }`).
    Int(i64),
    /// A `float`.
    Float(f64),
    /// A `str` (also a Python 2 `str` that is valid UTF-8).
    Str(String),
    /// `bytes` (also a Python 2 `str` that is not valid UTF-8).
    Bytes(Vec<u8>),
    /// A `list` (also a `set`).
    List(Vec<Value>),
    /// A `tuple` (also a `torch.Size`).
    Tuple(Vec<Value>),
    /// A `dict`, `OrderedDict` or `defaultdict`, in insertion order.
    Dict(Vec<(Value, Value)>),
    /// Something opaque: an instance or a class reference, named `module.qualname`
    /// (`argparse.Namespace`, `torch.Tensor`, ...).
    Object {
        /// `module.qualname` of the class (or of the callable that built it).
        class: String,
    },
}

impl Value {
    /// The string, if this is a [`Value::Str`].
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The integer, if this is a [`Value::Int`].
    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }

    /// The number, if this is a [`Value::Float`] or a [`Value::Int`].
    pub fn as_float(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The value under a string key, if this is a [`Value::Dict`].
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Dict(items) => items.iter().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v),
            _ => None,
        }
    }
}
