//! Reading input files with bounds: only regular files (a special file such as `/dev/zero`,
//! a pipe or a folder, or a link to one, is refused before anything is read), and never more
//! than a stated number of bytes, so a hostile path or reference cannot make a command read
//! without end. Every crate that reads a file a user names (scenes, textures, checkpoints,
//! dataset files, configuration) reads it through here, with one of the limits below.

use std::io::Read as _;
use std::path::Path;

/// Largest scene file (glTF JSON, GLB, OBJ, MTL) read.
pub const MAX_SCENE_FILE_BYTES: u64 = 16 << 30;
/// Largest encoded texture file read.
pub const MAX_TEXTURE_FILE_BYTES: u64 = 1 << 30;
/// Largest network checkpoint read (`.pt`/`.pth`, safetensors, `.npy`): four times the
/// largest public local-feature checkpoint family, far above R2D2's 2 MB.
pub const MAX_CHECKPOINT_BYTES: u64 = 4 << 30;
/// Largest dataset file read back (an image, a depth map, a feature file, an archive member).
pub const MAX_DATASET_FILE_BYTES: u64 = 4 << 30;
/// Largest text file read (trajectory, rig, conditions, method configuration, manifest, CSV,
/// pair list, training log).
pub const MAX_TEXT_FILE_BYTES: u64 = 1 << 30;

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

/// Opens a regular file of at most `limit` bytes for streaming; the reader stops one byte past
/// the limit, so a file that grows while it is read cannot be read without end (check the count
/// with [`past_limit`]).
pub fn open_regular(path: &Path, limit: u64) -> std::io::Result<std::io::Take<std::fs::File>> {
    regular_file(path, limit)?;
    Ok(std::fs::File::open(path)?.take(limit.saturating_add(1)))
}

/// The error for a streamed file that went past its limit after [`open_regular`].
pub fn past_limit(read: u64, limit: u64) -> std::io::Result<()> {
    if read > limit {
        return Err(invalid(format!("grew past the limit of {limit} bytes while being read")));
    }
    Ok(())
}

/// Reads a regular file of at most `limit` bytes.
pub fn read_regular(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    let size = regular_file(path, limit)?;
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    std::fs::File::open(path)?.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    past_limit(bytes.len() as u64, limit)?;
    Ok(bytes)
}

/// Reads a regular UTF-8 text file of at most `limit` bytes.
pub fn read_text(path: &Path, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_regular(path, limit)?).map_err(|e| {
        std::io::Error::new(std::io::ErrorKind::InvalidData, format!("not UTF-8 text: {}", e.utf8_error()))
    })
}

/// Reads the first `max` bytes of a regular file (all of it when shorter): a glTF buffer needs
/// only its declared `byteLength`, whatever follows it.
pub fn read_prefix(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    regular_file(path, u64::MAX)?;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.take(max).read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// The 1-based line and column (in characters) of byte `offset` of `text`, for one-line
/// parse errors ("line 3, column 9: ...") instead of a parser's multi-line excerpt.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// A parser's error as one line: "line L, column C: message" for an error at byte `span.start`
/// of `text` (no position when the parser gives none).
pub fn located(text: &str, span: Option<std::ops::Range<usize>>, message: &str) -> String {
    match span {
        Some(r) => {
            let (line, column) = line_column(text, r.start);
            format!("line {line}, column {column}: {}", message.trim())
        }
        None => message.trim().to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_count_from_one() {
        assert_eq!(line_column("ab\ncdé\nx", 0), (1, 1));
        assert_eq!(line_column("ab\ncdé\nx", 3), (2, 1));
        assert_eq!(line_column("ab\ncdé\nx", 8), (3, 1));
        assert_eq!(line_column("ab\ncdé\nx", 6), (2, 3), "inside a two-byte character");
        assert_eq!(line_column("ab", 99), (1, 3));
        assert_eq!(located("a\nbc", Some(3..4), "bad\n"), "line 2, column 2: bad");
        assert_eq!(located("a", None, " bad "), "bad");
    }

    #[test]
    fn special_files_and_links_to_them_are_refused_and_sizes_bounded() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let file = dir.path().join("f.bin");
        std::fs::write(&file, [0xffu8; 100]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(read_regular(&file, 100).map(|b| b.len()).ok(), Some(100));
        let e = read_regular(&file, 99).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("100 bytes, over the limit of 99"), "{e}");
        assert_eq!(read_prefix(&file, 10).map(|b| b.len()).ok(), Some(10));
        let e = read_text(&file, 100).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("not UTF-8"), "{e}");
        std::fs::write(&file, "text").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(read_text(&file, 4).ok().as_deref(), Some("text"));
        let mut bytes = Vec::new();
        let n = open_regular(&file, 3).map(|mut r| r.read_to_end(&mut bytes));
        assert!(n.is_err(), "a 4-byte file is over a 3-byte limit");
        assert!(past_limit(5, 4).is_err() && past_limit(4, 4).is_ok());
        let link = dir.path().join("zero");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap_or_else(|e| panic!("{e}"));
        for p in [Path::new("/dev/zero"), link.as_path(), dir.path()] {
            let e = read_regular(p, u64::MAX).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("not a regular file"), "{}: {e}", p.display());
            assert!(read_prefix(p, 10).is_err(), "{}", p.display());
            assert!(read_text(p, 10).is_err(), "{}", p.display());
            assert!(open_regular(p, 10).is_err(), "{}", p.display());
        }
    }
}
