//! Reading input files with bounds: only regular files (a special file such as `/dev/zero`,
//! or a link to one, is refused before anything is read), and never more than a stated number
//! of bytes, so a hostile reference cannot make an import read without end.

use std::io::Read as _;
use std::path::Path;

/// Largest scene file (glTF JSON, GLB, OBJ, MTL) read.
pub const MAX_SCENE_FILE_BYTES: u64 = 16 << 30;
/// Largest encoded texture file read.
pub const MAX_TEXTURE_FILE_BYTES: u64 = 1 << 30;

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

/// Checks that `path` is a regular file (following links) of at most `limit` bytes; its size.
pub fn regular_file(path: &Path, limit: u64) -> std::io::Result<u64> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(invalid("not a regular file (a device, pipe or folder, or a link to one)".to_owned()));
    }
    if meta.len() > limit {
        return Err(invalid(format!("{} bytes, over the limit of {limit} bytes for this file", meta.len())));
    }
    Ok(meta.len())
}

/// Reads a regular file of at most `limit` bytes.
pub fn read_regular(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    let size = regular_file(path, limit)?;
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    std::fs::File::open(path)?.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(invalid(format!("grew past the limit of {limit} bytes while being read")));
    }
    Ok(bytes)
}

/// Reads the first `max` bytes of a regular file (all of it when shorter): a glTF buffer needs
/// only its declared `byteLength`, whatever follows it.
pub fn read_prefix(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    regular_file(path, u64::MAX)?;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.take(max).read_to_end(&mut bytes)?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_files_and_links_to_them_are_refused_and_sizes_bounded() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let file = dir.path().join("f.bin");
        std::fs::write(&file, [7u8; 100]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(read_regular(&file, 100).map(|b| b.len()).ok(), Some(100));
        let e = read_regular(&file, 99).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("100 bytes, over the limit of 99"), "{e}");
        assert_eq!(read_prefix(&file, 10).map(|b| b.len()).ok(), Some(10));
        let link = dir.path().join("zero");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap_or_else(|e| panic!("{e}"));
        for p in [Path::new("/dev/zero"), link.as_path(), dir.path()] {
            let e = read_regular(p, u64::MAX).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("not a regular file"), "{}: {e}", p.display());
            assert!(read_prefix(p, 10).is_err(), "{}", p.display());
        }
    }
}
