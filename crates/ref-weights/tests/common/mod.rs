//! Helpers shared by the integration tests: the `../shared` folder, and builders for small
//! hand-made torch checkpoints (pickle opcodes written one by one, zip and legacy containers).

#![allow(dead_code)] // each test binary uses a different part

use std::io::Write;

#[allow(unused_imports)]
pub use ref_testkit::shared;

/// Encodes and writes a safetensors file (the tests' files need no atomic write).
pub fn save_safetensors(
    path: &std::path::Path,
    entries: &[(String, ref_weights::Tensor)],
    metadata: Option<std::collections::BTreeMap<String, String>>,
) -> Result<(), ref_weights::Error> {
    let bytes = ref_weights::encode_safetensors(path, entries, metadata)?;
    std::fs::write(path, bytes).map_err(|e| ref_weights::Error::Io { path: path.to_owned(), source: e })
}

/// Encodes and writes a `.npy` file.
pub fn write_npy(path: &std::path::Path, tensor: &ref_weights::Tensor) -> Result<(), ref_weights::Error> {
    let bytes = ref_weights::encode_npy(path, tensor)?;
    std::fs::write(path, bytes).map_err(|e| ref_weights::Error::Io { path: path.to_owned(), source: e })
}

/// A protocol 2 pickle written opcode by opcode, like `torch.save` writes it.
#[derive(Debug, Default)]
pub struct Pickle(pub Vec<u8>);

impl Pickle {
    pub fn new() -> Pickle {
        Pickle(vec![0x80, 0x02])
    }
    pub fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    pub fn mark(&mut self) -> &mut Self {
        self.raw(b"(")
    }
    pub fn tuple(&mut self) -> &mut Self {
        self.raw(b"t")
    }
    pub fn empty_dict(&mut self) -> &mut Self {
        self.raw(b"}")
    }
    pub fn empty_list(&mut self) -> &mut Self {
        self.raw(b"]")
    }
    pub fn empty_tuple(&mut self) -> &mut Self {
        self.raw(b")")
    }
    pub fn setitems(&mut self) -> &mut Self {
        self.raw(b"u")
    }
    pub fn setitem(&mut self) -> &mut Self {
        self.raw(b"s")
    }
    pub fn appends(&mut self) -> &mut Self {
        self.raw(b"e")
    }
    pub fn reduce(&mut self) -> &mut Self {
        self.raw(b"R")
    }
    pub fn build(&mut self) -> &mut Self {
        self.raw(b"b")
    }
    pub fn none(&mut self) -> &mut Self {
        self.raw(b"N")
    }
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.raw(if v { b"\x88" } else { b"\x89" })
    }
    pub fn put(&mut self, key: u8) -> &mut Self {
        self.raw(&[b'q', key])
    }
    pub fn get(&mut self, key: u8) -> &mut Self {
        self.raw(&[b'h', key])
    }
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.raw(b"X").raw(&(s.len() as u32).to_le_bytes()).raw(s.as_bytes())
    }
    pub fn int(&mut self, v: i64) -> &mut Self {
        match v {
            0..=255 => self.raw(&[b'K', v as u8]),
            256..=65535 => self.raw(b"M").raw(&(v as u16).to_le_bytes()),
            _ if i32::try_from(v).is_ok() => self.raw(b"J").raw(&(v as i32).to_le_bytes()),
            _ => self.raw(&[0x8a, 8]).raw(&v.to_le_bytes()),
        }
    }
    pub fn float(&mut self, v: f64) -> &mut Self {
        self.raw(b"G").raw(&v.to_be_bytes())
    }
    pub fn global(&mut self, module: &str, name: &str) -> &mut Self {
        self.raw(b"c").raw(module.as_bytes()).raw(b"\n").raw(name.as_bytes()).raw(b"\n")
    }
    pub fn ints(&mut self, v: &[usize]) -> &mut Self {
        self.mark();
        for &d in v {
            self.int(d as i64);
        }
        self.tuple()
    }
    pub fn ordered_dict(&mut self) -> &mut Self {
        self.global("collections", "OrderedDict").empty_tuple().reduce()
    }
    /// `('storage', torch.<ty>, key, location, numel)` followed by BINPERSID.
    pub fn storage(&mut self, ty: &str, key: &str, location: &str, numel: usize) -> &mut Self {
        self.mark().str("storage").global("torch", ty).str(key).str(location).int(numel as i64).tuple().raw(b"Q")
    }
    /// `_rebuild_tensor_v2(<storage>, offset, size, stride, False, OrderedDict())`.
    pub fn tensor(
        &mut self,
        storage: (&str, &str, usize),
        offset: usize,
        size: &[usize],
        stride: &[usize],
    ) -> &mut Self {
        self.global("torch._utils", "_rebuild_tensor_v2").mark();
        self.storage(storage.0, storage.1, "cpu", storage.2);
        self.int(offset as i64).ints(size).ints(stride).bool(false).ordered_dict().tuple().reduce()
    }
    pub fn stop(&mut self) -> Vec<u8> {
        self.raw(b".");
        std::mem::take(&mut self.0)
    }
}

/// A torch zip archive: `<prefix>/data.pkl`, `<prefix>/byteorder`, `<prefix>/data/<key>`, `<prefix>/version`.
pub fn torch_zip(prefix: &str, pkl: &[u8], storages: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut add = |name: String, bytes: &[u8]| {
        zip.start_file(name, opts).unwrap_or_else(|e| panic!("{e}"));
        zip.write_all(bytes).unwrap_or_else(|e| panic!("{e}"));
    };
    add(format!("{prefix}/data.pkl"), pkl);
    add(format!("{prefix}/byteorder"), b"little");
    for (key, bytes) in storages {
        add(format!("{prefix}/data/{key}"), bytes);
    }
    add(format!("{prefix}/version"), b"3\n");
    zip.finish().unwrap_or_else(|e| panic!("{e}")).into_inner()
}

/// A legacy torch file: magic, protocol version, sys_info, `main`, storage keys, then storages
/// given as `(key, element count, bytes)`.
pub fn torch_legacy(main: &[u8], storages: &[(&str, u64, Vec<u8>)]) -> Vec<u8> {
    let mut out = vec![0x80, 0x02, 0x8a, 0x0a];
    out.extend_from_slice(&0x1950a86a20f9469cfc6c_u128.to_le_bytes()[..10]);
    out.push(b'.');
    out.extend_from_slice(b"\x80\x02M\xe9\x03.");
    let mut sys = Pickle::new();
    sys.empty_dict().mark().str("protocol_version").int(1001).str("little_endian").bool(true).setitems();
    out.extend(sys.stop());
    out.extend_from_slice(main);
    let mut keys = Pickle::new();
    keys.empty_list().mark();
    for (k, _, _) in storages {
        keys.str(k);
    }
    keys.appends();
    out.extend(keys.stop());
    for (_, n, bytes) in storages {
        out.extend_from_slice(&n.to_le_bytes());
        out.extend_from_slice(bytes);
    }
    out
}

pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
