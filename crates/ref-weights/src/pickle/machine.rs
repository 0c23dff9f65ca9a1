//! The opcode loop: reading arguments, the stack and its marks, the memo.

use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use super::callables::{is_forbidden, normalize_module};
use super::opcodes as op;
use super::text::{decode_long, decode_raw_unicode_escape, py2_str, unquote_python_string};
use super::{Heap, Obj};
use crate::error::Error;
use crate::storage::StorageRef;

/// The stack machine over one pickle stream; see the module docs.
pub(super) struct Machine<'a> {
    pub(super) path: &'a Path,
    pub(super) stream: &'a str,
    pub(super) data: &'a [u8],
    pub(super) pos: usize,
    /// Offset of the opcode being run, for errors.
    pub(super) op_pos: usize,
    pub(super) stack: Vec<Obj>,
    /// Stack lengths at each `MARK`.
    pub(super) marks: Vec<usize>,
    pub(super) memo: HashMap<u64, Obj>,
    pub(super) heap: Heap,
    pub(super) storages: Vec<Rc<StorageRef>>,
}

impl<'a> Machine<'a> {
    pub(super) fn malformed(&self, reason: impl std::fmt::Display) -> Error {
        Error::format(self.path, format!("malformed pickle at byte {} of {}: {reason}", self.op_pos, self.stream))
    }

    pub(super) fn unsupported(&self, what: impl Into<String>) -> Error {
        Error::UnsupportedPickle {
            path: self.path.to_path_buf(),
            stream: self.stream.to_string(),
            what: what.into(),
            offset: self.op_pos,
        }
    }

    pub(super) fn take(&mut self, n: usize) -> Result<&'a [u8], Error> {
        let left = self.data.len() - self.pos;
        if n > left {
            return Err(Error::format(
                self.path,
                format!(
                    "truncated pickle: the opcode at byte {} of {} needs {n} more bytes, {left} are left",
                    self.op_pos, self.stream
                ),
            ));
        }
        let data: &'a [u8] = self.data;
        let s = &data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub(super) fn u8(&mut self) -> Result<u8, Error> {
        Ok(self.take(1)?[0])
    }

    pub(super) fn u16(&mut self) -> Result<u16, Error> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    pub(super) fn u32(&mut self) -> Result<u32, Error> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub(super) fn u64(&mut self) -> Result<u64, Error> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }

    pub(super) fn len_u64(&mut self) -> Result<usize, Error> {
        let n = self.u64()?;
        usize::try_from(n).map_err(|_| self.malformed(format!("length {n} does not fit in memory")))
    }

    /// A text argument up to `\n` (protocol 0 opcodes), without the newline.
    pub(super) fn line(&mut self) -> Result<&'a [u8], Error> {
        let data: &'a [u8] = self.data;
        let rest = &data[self.pos..];
        let Some(n) = rest.iter().position(|&b| b == b'\n') else {
            return Err(Error::format(
                self.path,
                format!("truncated pickle: the opcode at byte {} of {} has no end of line", self.op_pos, self.stream),
            ));
        };
        self.pos += n + 1;
        Ok(&rest[..n])
    }

    pub(super) fn line_str(&mut self) -> Result<String, Error> {
        let line = self.line()?;
        match std::str::from_utf8(line) {
            Ok(s) => Ok(s.trim_end_matches('\r').to_string()),
            Err(_) => Err(self.malformed("text argument is not UTF-8")),
        }
    }

    pub(super) fn utf8(&self, bytes: &[u8]) -> Result<Obj, Error> {
        match std::str::from_utf8(bytes) {
            Ok(s) => Ok(Obj::Str(s.into())),
            Err(_) => Err(self.malformed("string is not UTF-8")),
        }
    }

    pub(super) fn push(&mut self, obj: Obj) {
        self.stack.push(obj);
    }

    pub(super) fn floor(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    pub(super) fn pop(&mut self) -> Result<Obj, Error> {
        if self.stack.len() <= self.floor() {
            return Err(self.malformed("stack underflow"));
        }
        self.stack.pop().ok_or_else(|| self.malformed("stack underflow"))
    }

    pub(super) fn top_mut(&mut self) -> Result<&mut Obj, Error> {
        if self.stack.len() <= self.floor() {
            return Err(self.malformed("stack underflow"));
        }
        let at = self.stack.len() - 1;
        Ok(&mut self.stack[at])
    }

    /// The items pushed since the last `MARK`, removing the mark.
    pub(super) fn pop_mark(&mut self) -> Result<Vec<Obj>, Error> {
        let Some(mark) = self.marks.pop() else {
            return Err(self.malformed("no MARK on the stack"));
        };
        Ok(self.stack.split_off(mark))
    }

    pub(super) fn memo_get(&self, key: u64) -> Result<Obj, Error> {
        self.memo.get(&key).cloned().ok_or_else(|| self.malformed(format!("memo key {key} was never stored")))
    }

    pub(super) fn memo_put(&mut self, key: u64) -> Result<(), Error> {
        let top = self.stack.last().cloned().ok_or_else(|| self.malformed("PUT on an empty stack"))?;
        self.memo.insert(key, top);
        Ok(())
    }

    pub(super) fn new_list(&mut self, items: Vec<Obj>) -> Obj {
        self.heap.lists.push(items);
        Obj::List(self.heap.lists.len() - 1)
    }

    pub(super) fn new_dict(&mut self, items: Vec<(Obj, Obj)>) -> Obj {
        self.heap.dicts.push(items);
        Obj::Dict(self.heap.dicts.len() - 1)
    }

    pub(super) fn global(&self, module: String, name: String) -> Result<Obj, Error> {
        if is_forbidden(&module, &name) {
            return Err(self.unsupported(format!("global {module}.{name} (forbidden: it exists to run code)")));
        }
        Ok(Obj::Global(Rc::new((normalize_module(&module).to_string(), name))))
    }

    /// Appends `items` to the list (or set) on top of the stack. Opaque list subclasses swallow them.
    pub(super) fn extend_top(&mut self, items: Vec<Obj>) -> Result<(), Error> {
        match self.top_mut()?.clone() {
            Obj::List(id) => self.heap.lists[id].extend(items),
            Obj::Object(_) => {}
            other => return Err(self.malformed(format!("APPEND to a {}", other.kind()))),
        }
        Ok(())
    }

    /// Sets `pairs` on the dict on top of the stack. Opaque dict subclasses swallow them.
    pub(super) fn set_items_top(&mut self, items: Vec<Obj>) -> Result<(), Error> {
        if !items.len().is_multiple_of(2) {
            return Err(self.malformed("SETITEMS with an odd number of items"));
        }
        let mut pairs = Vec::with_capacity(items.len() / 2);
        let mut it = items.into_iter();
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            pairs.push((k, v));
        }
        match self.top_mut()?.clone() {
            Obj::Dict(id) => self.heap.dicts[id].extend(pairs),
            Obj::Object(_) => {}
            other => return Err(self.malformed(format!("SETITEM on a {}", other.kind()))),
        }
        Ok(())
    }

    pub(super) fn run(&mut self) -> Result<Obj, Error> {
        loop {
            self.op_pos = self.pos;
            let code = self.u8()?;
            match code {
                op::PROTO => {
                    let proto = self.u8()?;
                    if proto > 5 {
                        return Err(self.unsupported(format!("pickle protocol {proto}")));
                    }
                }
                op::FRAME => {
                    self.take(8)?;
                }
                op::STOP => return self.pop(),
                op::MARK => self.marks.push(self.stack.len()),
                op::POP => {
                    if self.stack.len() > self.floor() {
                        self.pop()?;
                    } else {
                        self.pop_mark()?;
                    }
                }
                op::POP_MARK => {
                    self.pop_mark()?;
                }
                op::DUP => {
                    let top = self.top_mut()?.clone();
                    self.push(top);
                }
                op::NONE => self.push(Obj::None),
                op::NEWTRUE => self.push(Obj::Bool(true)),
                op::NEWFALSE => self.push(Obj::Bool(false)),
                op::INT => {
                    let s = self.line_str()?;
                    let v = match s.as_str() {
                        "00" => Obj::Bool(false),
                        "01" => Obj::Bool(true),
                        _ => self.parse_int(&s)?,
                    };
                    self.push(v);
                }
                op::LONG => {
                    let s = self.line_str()?;
                    let v = self.parse_int(s.trim_end_matches('L'))?;
                    self.push(v);
                }
                op::BININT => {
                    let v = self.u32()? as i32;
                    self.push(Obj::Int(i128::from(v)));
                }
                op::BININT1 => {
                    let v = self.u8()?;
                    self.push(Obj::Int(i128::from(v)));
                }
                op::BININT2 => {
                    let v = self.u16()?;
                    self.push(Obj::Int(i128::from(v)));
                }
                op::LONG1 => {
                    let n = usize::from(self.u8()?);
                    let v = decode_long(self.take(n)?);
                    self.push(v);
                }
                op::LONG4 => {
                    let n = self.u32()? as i32;
                    let n = usize::try_from(n).map_err(|_| self.malformed("negative LONG4 length"))?;
                    let v = decode_long(self.take(n)?);
                    self.push(v);
                }
                op::FLOAT => {
                    let s = self.line_str()?;
                    let v = s.trim().parse::<f64>().map_err(|_| self.malformed(format!("bad FLOAT {s:?}")))?;
                    self.push(Obj::Float(v));
                }
                op::BINFLOAT => {
                    let b = self.take(8)?;
                    let v = f64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
                    self.push(Obj::Float(v));
                }
                op::STRING => {
                    let line = self.line()?.to_vec();
                    let bytes = unquote_python_string(&line).ok_or_else(|| self.malformed("bad STRING literal"))?;
                    self.push(py2_str(bytes));
                }
                op::BINSTRING => {
                    let n = self.u32()? as i32;
                    let n = usize::try_from(n).map_err(|_| self.malformed("negative BINSTRING length"))?;
                    let b = self.take(n)?.to_vec();
                    self.push(py2_str(b));
                }
                op::SHORT_BINSTRING => {
                    let n = usize::from(self.u8()?);
                    let b = self.take(n)?.to_vec();
                    self.push(py2_str(b));
                }
                op::UNICODE => {
                    let line = self.line()?.to_vec();
                    let s = decode_raw_unicode_escape(&line).ok_or_else(|| self.malformed("bad UNICODE literal"))?;
                    self.push(Obj::Str(s.into()));
                }
                op::BINUNICODE => {
                    let n = self.u32()? as usize;
                    let b = self.take(n)?;
                    let v = self.utf8(b)?;
                    self.push(v);
                }
                op::SHORT_BINUNICODE => {
                    let n = usize::from(self.u8()?);
                    let b = self.take(n)?;
                    let v = self.utf8(b)?;
                    self.push(v);
                }
                op::BINUNICODE8 => {
                    let n = self.len_u64()?;
                    let b = self.take(n)?;
                    let v = self.utf8(b)?;
                    self.push(v);
                }
                op::BINBYTES => {
                    let n = self.u32()? as usize;
                    let b: Rc<[u8]> = self.take(n)?.into();
                    self.push(Obj::Bytes(b));
                }
                op::SHORT_BINBYTES => {
                    let n = usize::from(self.u8()?);
                    let b: Rc<[u8]> = self.take(n)?.into();
                    self.push(Obj::Bytes(b));
                }
                op::BINBYTES8 | op::BYTEARRAY8 => {
                    let n = self.len_u64()?;
                    let b: Rc<[u8]> = self.take(n)?.into();
                    self.push(Obj::Bytes(b));
                }
                op::EMPTY_TUPLE => self.push(Obj::Tuple(Rc::new([]))),
                op::TUPLE => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items.into()));
                }
                op::TUPLE1 | op::TUPLE2 | op::TUPLE3 => {
                    let n = usize::from(code - op::TUPLE1 + 1);
                    if self.stack.len() < self.floor() + n {
                        return Err(self.malformed("stack underflow"));
                    }
                    let items = self.stack.split_off(self.stack.len() - n);
                    self.push(Obj::Tuple(items.into()));
                }
                op::EMPTY_LIST | op::EMPTY_SET => {
                    let l = self.new_list(Vec::new());
                    self.push(l);
                }
                op::LIST | op::FROZENSET => {
                    let items = self.pop_mark()?;
                    let l = self.new_list(items);
                    self.push(l);
                }
                op::APPEND => {
                    let v = self.pop()?;
                    self.extend_top(vec![v])?;
                }
                op::APPENDS | op::ADDITEMS => {
                    let items = self.pop_mark()?;
                    self.extend_top(items)?;
                }
                op::EMPTY_DICT => {
                    let d = self.new_dict(Vec::new());
                    self.push(d);
                }
                op::DICT => {
                    let items = self.pop_mark()?;
                    let d = self.new_dict(Vec::new());
                    self.push(d);
                    self.set_items_top(items)?;
                }
                op::SETITEM => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    self.set_items_top(vec![k, v])?;
                }
                op::SETITEMS => {
                    let items = self.pop_mark()?;
                    self.set_items_top(items)?;
                }
                op::PUT => {
                    let s = self.line_str()?;
                    let key = s.parse::<u64>().map_err(|_| self.malformed(format!("bad PUT key {s:?}")))?;
                    self.memo_put(key)?;
                }
                op::BINPUT => {
                    let key = u64::from(self.u8()?);
                    self.memo_put(key)?;
                }
                op::LONG_BINPUT => {
                    let key = u64::from(self.u32()?);
                    self.memo_put(key)?;
                }
                op::MEMOIZE => {
                    let key = self.memo.len() as u64;
                    self.memo_put(key)?;
                }
                op::GET => {
                    let s = self.line_str()?;
                    let key = s.parse::<u64>().map_err(|_| self.malformed(format!("bad GET key {s:?}")))?;
                    let v = self.memo_get(key)?;
                    self.push(v);
                }
                op::BINGET => {
                    let key = u64::from(self.u8()?);
                    let v = self.memo_get(key)?;
                    self.push(v);
                }
                op::LONG_BINGET => {
                    let key = u64::from(self.u32()?);
                    let v = self.memo_get(key)?;
                    self.push(v);
                }
                op::GLOBAL => {
                    let module = self.line_str()?;
                    let name = self.line_str()?;
                    let g = self.global(module, name)?;
                    self.push(g);
                }
                op::STACK_GLOBAL => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (Obj::Str(module), Obj::Str(name)) = (module, name) else {
                        return Err(self.malformed("STACK_GLOBAL needs two strings"));
                    };
                    let g = self.global(module.to_string(), name.to_string())?;
                    self.push(g);
                }
                op::REDUCE => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    let v = self.reduce(&func, &args)?;
                    self.push(v);
                }
                op::NEWOBJ => {
                    let args = self.pop()?;
                    let cls = self.pop()?;
                    let v = self.new_object(&cls, &args);
                    self.push(v);
                }
                op::NEWOBJ_EX => {
                    let _kwargs = self.pop()?;
                    let args = self.pop()?;
                    let cls = self.pop()?;
                    let v = self.new_object(&cls, &args);
                    self.push(v);
                }
                op::INST => {
                    let module = self.line_str()?;
                    let name = self.line_str()?;
                    let g = self.global(module, name)?;
                    let args = self.pop_mark()?;
                    let v = self.new_object(&g, &Obj::Tuple(args.into()));
                    self.push(v);
                }
                op::OBJ => {
                    let mut items = self.pop_mark()?;
                    if items.is_empty() {
                        return Err(self.malformed("OBJ without a class"));
                    }
                    let cls = items.remove(0);
                    let v = self.new_object(&cls, &Obj::Tuple(items.into()));
                    self.push(v);
                }
                op::BUILD => {
                    // `obj.__setstate__(state)` or `obj.__dict__.update(state)`: the state of an
                    // opaque object is not kept, and an `OrderedDict`'s `_metadata` is not needed.
                    let _state = self.pop()?;
                    self.top_mut()?;
                }
                op::PERSID => {
                    let s = self.line_str()?;
                    let v = self.persistent(&Obj::Str(s.into()))?;
                    self.push(v);
                }
                op::BINPERSID => {
                    let pid = self.pop()?;
                    let v = self.persistent(&pid)?;
                    self.push(v);
                }
                op::EXT1 | op::EXT2 | op::EXT4 => return Err(self.unsupported("opcode EXT (extension registry)")),
                op::NEXT_BUFFER | op::READONLY_BUFFER => {
                    return Err(self.unsupported("opcode NEXT_BUFFER / READONLY_BUFFER (out-of-band buffers)"));
                }
                other => return Err(self.unsupported(format!("opcode {other:#04x}"))),
            }
        }
    }

    pub(super) fn parse_int(&self, s: &str) -> Result<Obj, Error> {
        let s = s.trim();
        match s.parse::<i128>() {
            Ok(v) => Ok(Obj::Int(v)),
            Err(_) if !s.is_empty() && s.trim_start_matches('-').bytes().all(|b| b.is_ascii_digit()) => Ok(Obj::BigInt),
            Err(_) => Err(self.malformed(format!("bad integer {s:?}"))),
        }
    }
}
