//! NumPy `.npy` files (format versions 1, 2 and 3), little-endian and C order only.
//!
//! Written headers are byte-identical to what NumPy 2 writes (`np.save`), so a file read and
//! written back is unchanged.

use std::path::Path;

use crate::error::Error;
use crate::fsio;
use crate::tensor::{DType, Tensor};

const MAGIC: &[u8] = b"\x93NUMPY";
/// NumPy pads the header so that the data starts at a multiple of this.
const ARRAY_ALIGN: usize = 64;
/// NumPy leaves room for the first axis to grow to this many digits.
const GROWTH_AXIS_MAX_DIGITS: usize = 21;

/// Reads one `.npy` file.
pub fn read_npy(path: &Path) -> Result<Tensor, Error> {
    decode(path, &fsio::read(path)?)
}

/// The bytes of one `.npy` file (`path` names it in errors). `bfloat16` has no NumPy dtype and
/// is refused.
pub fn encode_npy(path: &Path, tensor: &Tensor) -> Result<Vec<u8>, Error> {
    encode(path, tensor)
}

pub(crate) fn looks_like(data: &[u8]) -> bool {
    data.starts_with(MAGIC)
}

fn descr(dtype: DType) -> Option<&'static str> {
    Some(match dtype {
        DType::F16 => "<f2",
        DType::F32 => "<f4",
        DType::F64 => "<f8",
        DType::I64 => "<i8",
        DType::I32 => "<i4",
        DType::I16 => "<i2",
        DType::I8 => "|i1",
        DType::U8 => "|u1",
        DType::Bool => "|b1",
        DType::BF16 => return None,
    })
}

fn parse_descr(path: &Path, d: &str) -> Result<DType, Error> {
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let (order, code) = d.split_at(d.len().min(1));
    let dtype = match code {
        "f2" => DType::F16,
        "f4" => DType::F32,
        "f8" => DType::F64,
        "i8" => DType::I64,
        "i4" => DType::I32,
        "i2" => DType::I16,
        "i1" => DType::I8,
        "u1" => DType::U8,
        "b1" => DType::Bool,
        _ => return Err(Error::dtype(path, &name, format!("npy dtype '{d}' is not supported"))),
    };
    match order {
        "<" | "=" => Ok(dtype),
        "|" if dtype.size_bytes() == 1 => Ok(dtype),
        ">" if dtype.size_bytes() == 1 => Ok(dtype),
        _ => Err(Error::dtype(
            path,
            &name,
            format!("npy dtype '{d}' is big-endian or malformed; only little-endian is read"),
        )),
    }
}

/// Python's `repr` of a shape tuple: `()`, `(3,)`, `(2, 3)`.
fn shape_repr(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(usize::to_string).collect::<Vec<_>>().join(", ")),
    }
}

pub(crate) fn encode(path: &Path, t: &Tensor) -> Result<Vec<u8>, Error> {
    let Some(descr) = descr(t.dtype) else {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        return Err(Error::dtype(path, &name, format!("{} has no npy dtype", t.dtype)));
    };
    let expected = t.numel() * t.dtype.size_bytes();
    if t.data_bytes().len() != expected {
        return Err(Error::TensorSize {
            dtype: t.dtype,
            shape: t.shape.clone(),
            expected,
            actual: t.data_bytes().len(),
        });
    }
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {}, }}", shape_repr(&t.shape));
    if let Some(first) = t.shape.first() {
        header.push_str(&" ".repeat(GROWTH_AXIS_MAX_DIGITS.saturating_sub(first.to_string().len())));
    }
    // Same as numpy.lib.format._wrap_header: version 1 when the length fits a u16, else 2.
    let hlen = header.len() + 1;
    let pad_for = |len_bytes: usize| ARRAY_ALIGN - (MAGIC.len() + 2 + len_bytes + hlen) % ARRAY_ALIGN;
    let (version, len_bytes) = if hlen + pad_for(2) <= usize::from(u16::MAX) { (1u8, 2) } else { (2u8, 4) };
    let pad = pad_for(len_bytes);
    let mut out = Vec::with_capacity(MAGIC.len() + 2 + len_bytes + hlen + pad + expected);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[version, 0]);
    let total = hlen + pad;
    if version == 1 {
        out.extend_from_slice(&u16::try_from(total).unwrap_or(u16::MAX).to_le_bytes());
    } else {
        out.extend_from_slice(&u32::try_from(total).unwrap_or(u32::MAX).to_le_bytes());
    }
    out.extend_from_slice(header.as_bytes());
    out.extend(std::iter::repeat_n(b' ', pad));
    out.push(b'\n');
    out.extend_from_slice(t.data_bytes());
    Ok(out)
}

pub(crate) fn decode(path: &Path, data: &[u8]) -> Result<Tensor, Error> {
    let bad = |reason: String| Error::format(path, reason);
    if !looks_like(data) || data.len() < 10 {
        return Err(bad("not an npy file (no \\x93NUMPY magic)".into()));
    }
    let (major, minor) = (data[6], data[7]);
    let (hlen, start) = match major {
        1 => (usize::from(u16::from_le_bytes([data[8], data[9]])), 10),
        2 | 3 if data.len() >= 12 => (u32::from_le_bytes([data[8], data[9], data[10], data[11]]) as usize, 12),
        _ => return Err(bad(format!("npy format version {major}.{minor} is not supported"))),
    };
    let header = data.get(start..start + hlen).ok_or_else(|| bad("truncated npy header".into()))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("npy header is not text".into()))?;
    let h = Header::parse(header).ok_or_else(|| bad(format!("malformed npy header {:?}", header.trim_end())))?;
    if h.fortran_order {
        return Err(bad("fortran_order=True is not supported: save a C-contiguous array".into()));
    }
    let dtype = parse_descr(path, &h.descr)?;
    let body = &data[start + hlen..];
    let expected = h.shape.iter().try_fold(dtype.size_bytes(), |a, &d| a.checked_mul(d));
    if expected != Some(body.len()) {
        return Err(bad(format!(
            "npy data is {} bytes, the header ({}, shape {:?}) needs {}",
            body.len(),
            h.descr,
            h.shape,
            expected.map_or_else(|| "more than fits in memory".to_string(), |e| e.to_string())
        )));
    }
    Tensor::new(dtype, h.shape, body.to_vec())
}

/// The header dict, e.g. `{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }`.
#[derive(Debug, PartialEq)]
struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

impl Header {
    /// A small parser for the Python literal NumPy writes: string keys; string, bool and
    /// int-tuple values. Structured dtypes (a list as `descr`) are refused.
    fn parse(text: &str) -> Option<Header> {
        let mut p = Lit { s: text.trim().as_bytes(), i: 0 };
        p.eat(b'{')?;
        let (mut descr, mut fortran, mut shape) = (None, None, None);
        loop {
            p.ws();
            if p.peek()? == b'}' {
                break;
            }
            let key = p.string()?;
            p.ws();
            p.eat(b':')?;
            p.ws();
            match key.as_str() {
                "descr" => descr = Some(p.string()?),
                "fortran_order" => fortran = Some(p.boolean()?),
                "shape" => shape = Some(p.int_tuple()?),
                _ => return None,
            }
            p.ws();
            if p.peek()? == b',' {
                p.i += 1;
            }
        }
        Some(Header { descr: descr?, fortran_order: fortran?, shape: shape? })
    }
}

struct Lit<'a> {
    s: &'a [u8],
    i: usize,
}

impl Lit<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    fn ws(&mut self) {
        while self.peek().is_some_and(|c| c.is_ascii_whitespace()) {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> Option<()> {
        (self.peek()? == c).then(|| self.i += 1)
    }

    fn string(&mut self) -> Option<String> {
        let q = self.peek().filter(|&c| c == b'\'' || c == b'"')?;
        self.i += 1;
        let start = self.i;
        while self.peek()? != q {
            self.i += 1;
        }
        let s = std::str::from_utf8(&self.s[start..self.i]).ok()?.to_string();
        self.i += 1;
        Some(s)
    }

    fn boolean(&mut self) -> Option<bool> {
        for (word, v) in [(&b"True"[..], true), (&b"False"[..], false)] {
            if self.s[self.i..].starts_with(word) {
                self.i += word.len();
                return Some(v);
            }
        }
        None
    }

    fn int_tuple(&mut self) -> Option<Vec<usize>> {
        self.eat(b'(')?;
        let mut out = Vec::new();
        loop {
            self.ws();
            match self.peek()? {
                b')' => {
                    self.i += 1;
                    return Some(out);
                }
                b',' => self.i += 1,
                c if c.is_ascii_digit() => {
                    let start = self.i;
                    while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                        self.i += 1;
                    }
                    out.push(std::str::from_utf8(&self.s[start..self.i]).ok()?.parse().ok()?);
                    // NumPy < 2 on some platforms wrote `3L`.
                    if self.peek() == Some(b'L') {
                        self.i += 1;
                    }
                }
                _ => return None,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_parse_in_the_forms_numpy_writes() {
        let h = Header::parse("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }          \n");
        assert_eq!(h, Some(Header { descr: "<f4".into(), fortran_order: false, shape: vec![2, 3] }));
        let h = Header::parse("{\"shape\": (), \"descr\": \"|b1\", \"fortran_order\": True}");
        assert_eq!(h, Some(Header { descr: "|b1".into(), fortran_order: true, shape: vec![] }));
        assert_eq!(
            Header::parse("{'descr': '<f4', 'fortran_order': False, 'shape': (5,), }").map(|h| h.shape),
            Some(vec![5])
        );
        assert_eq!(Header::parse("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (5,), }"), None);
        assert_eq!(Header::parse("{'descr': '<f4', 'shape': (5,), }"), None);
    }

    #[test]
    fn written_headers_are_aligned_and_match_numpy() -> Result<(), Error> {
        let p = Path::new("x.npy");
        // `np.save` of np.zeros((2, 3), np.float32): the header NumPy 2.x writes.
        let t = Tensor::from_f32(vec![2, 3], &[0.0; 6])?;
        let bytes = encode(p, &t)?;
        let want = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
        assert_eq!(&bytes[..10], b"\x93NUMPY\x01\x00\x76\x00");
        assert_eq!(&bytes[10..10 + want.len()], want.as_bytes());
        assert_eq!(bytes.len(), 128 + 24);
        assert_eq!(bytes[127], b'\n');
        assert_eq!(decode(p, &bytes)?, t);
        // A shape long enough for a version 2 header.
        let t = Tensor::new(DType::U8, vec![1; 25_000], vec![9])?;
        let bytes = encode(p, &t)?;
        assert_eq!(bytes[6], 2);
        assert_eq!((bytes.len() - 1) % ARRAY_ALIGN, 0);
        assert_eq!(decode(p, &bytes)?, t);
        Ok(())
    }

    #[test]
    fn unsupported_npy_files_are_refused() -> Result<(), Error> {
        let p = Path::new("x.npy");
        let good = encode(p, &Tensor::from_f32(vec![2], &[1.0, 2.0])?)?;
        // Replaces a same-length piece of the header.
        let swap = |from: &str, to: &str| -> Vec<u8> {
            let at = good.windows(from.len()).position(|w| w == from.as_bytes()).unwrap_or_else(|| panic!("{from}"));
            let mut out = good.clone();
            out[at..at + to.len()].copy_from_slice(to.as_bytes());
            out
        };
        let fortran = swap("False", "True ");
        assert!(matches!(decode(p, &fortran), Err(Error::Format { reason, .. }) if reason.contains("fortran_order")));
        let big = swap("'<f4'", "'>f4'");
        assert!(matches!(decode(p, &big), Err(Error::DType { .. })));
        let complex = swap("'<f4'", "'<c8'");
        assert!(matches!(decode(p, &complex), Err(Error::DType { .. })));
        assert!(matches!(decode(p, &good[..good.len() - 1]), Err(Error::Format { .. })));
        assert!(matches!(decode(p, &good[..20]), Err(Error::Format { .. })));
        assert!(encode(p, &Tensor::new(DType::BF16, vec![1], vec![0, 0])?).is_err());
        Ok(())
    }
}
