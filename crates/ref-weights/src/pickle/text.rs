//! Decoding of pickle literals: Python 2 strings, protocol 0 text arguments, `LONG1` / `LONG4`.

use super::Obj;

/// A Python 2 `str`: text when it is UTF-8 (torch loads them with `encoding='utf-8'`), else bytes.
pub(super) fn py2_str(bytes: Vec<u8>) -> Obj {
    match String::from_utf8(bytes) {
        Ok(s) => Obj::Str(s.into()),
        Err(e) => Obj::Bytes(e.into_bytes().into()),
    }
}

/// Two's complement, little-endian (`LONG1`, `LONG4`).
pub(super) fn decode_long(bytes: &[u8]) -> Obj {
    if bytes.is_empty() {
        return Obj::Int(0);
    }
    if bytes.len() > 16 {
        return Obj::BigInt;
    }
    let negative = bytes[bytes.len() - 1] & 0x80 != 0;
    let mut buf = [if negative { 0xff } else { 0 }; 16];
    buf[..bytes.len()].copy_from_slice(bytes);
    Obj::Int(i128::from_le_bytes(buf))
}

/// The body of a protocol 0 `STRING` argument: a quoted Python 2 literal with backslash escapes.
pub(super) fn unquote_python_string(line: &[u8]) -> Option<Vec<u8>> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    let q = *line.first()?;
    if !(q == b'\'' || q == b'"') || line.len() < 2 || *line.last()? != q {
        return None;
    }
    let body = &line[1..line.len() - 1];
    let mut out = Vec::with_capacity(body.len());
    let mut i = 0;
    while i < body.len() {
        let c = body[i];
        i += 1;
        if c != b'\\' {
            out.push(c);
            continue;
        }
        let e = *body.get(i)?;
        i += 1;
        match e {
            b'n' => out.push(b'\n'),
            b't' => out.push(b'\t'),
            b'r' => out.push(b'\r'),
            b'a' => out.push(7),
            b'b' => out.push(8),
            b'f' => out.push(12),
            b'v' => out.push(11),
            b'\\' | b'\'' | b'"' => out.push(e),
            b'\n' => {}
            b'x' => {
                let hex = std::str::from_utf8(body.get(i..i + 2)?).ok()?;
                out.push(u8::from_str_radix(hex, 16).ok()?);
                i += 2;
            }
            b'0'..=b'7' => {
                let mut v = u32::from(e - b'0');
                for _ in 0..2 {
                    match body.get(i) {
                        Some(d @ b'0'..=b'7') => {
                            v = v * 8 + u32::from(d - b'0');
                            i += 1;
                        }
                        _ => break,
                    }
                }
                out.push(u8::try_from(v & 0xff).ok()?);
            }
            other => {
                out.push(b'\\');
                out.push(other);
            }
        }
    }
    Some(out)
}

/// Python's `raw-unicode-escape`: Latin-1 bytes, except `\uXXXX` and `\UXXXXXXXX`.
pub(super) fn decode_raw_unicode_escape(line: &[u8]) -> Option<String> {
    let mut out = String::with_capacity(line.len());
    let mut i = 0;
    while i < line.len() {
        let c = line[i];
        if c == b'\\' && matches!(line.get(i + 1), Some(b'u' | b'U')) {
            let n = if line[i + 1] == b'u' { 4 } else { 8 };
            let hex = std::str::from_utf8(line.get(i + 2..i + 2 + n)?).ok()?;
            out.push(char::from_u32(u32::from_str_radix(hex, 16).ok()?)?);
            i += 2 + n;
        } else {
            out.push(char::from(c));
            i += 1;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn python2_strings_and_escapes() {
        assert_eq!(unquote_python_string(b"'a\\nb\\x41\\101\\''"), Some(b"a\nbAA'".to_vec()));
        assert_eq!(decode_raw_unicode_escape(b"caf\xe9 \\u20ac"), Some("café €".to_string()));
        assert!(matches!(decode_long(&[0xff]), Obj::Int(-1)));
        assert!(matches!(decode_long(&[0x00, 0x80]), Obj::Int(-32768)));
    }
}
