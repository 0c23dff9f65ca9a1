//! The one way this project writes a file: into a temporary name in the destination folder,
//! synced to disk, then renamed over the destination, so a reader sees the old file or the
//! complete new one and never half of one. A failed write removes its temporary file.
//!
//! Temporary names are `.<name>.<pid>.<nanos>.<n>.tmp`: hidden, ending in `.tmp` (dataset
//! listings skip them), and unique per process, call and moment, so shards on machines sharing
//! a folder (where process ids can repeat) never write the same temporary file.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::FormatError;

/// A fresh temporary name beside `path`, its folder created.
pub fn temporary_sibling(path: &Path) -> Result<PathBuf, FormatError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| FormatError::io(dir, format!("cannot create folder: {e}")))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_owned());
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    Ok(dir.join(format!(".{name}.{}.{nanos}.{n}.tmp", std::process::id())))
}

/// Writes `bytes` to `path` atomically (see the module docs). The folder is created if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FormatError> {
    let mut file = AtomicFile::create(path)?;
    file.write_all(bytes).map_err(|e| FormatError::io(file.temporary(), format!("cannot write: {e}")))?;
    file.commit()
}

/// A file being written under a temporary name; [`AtomicFile::commit`] syncs it and renames it
/// into place. Dropped without a commit (an error, a panic), it removes the temporary file.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl AtomicFile {
    /// Starts writing `path`.
    pub fn create(path: &Path) -> Result<AtomicFile, FormatError> {
        let tmp = temporary_sibling(path)?;
        let file = std::fs::File::create(&tmp).map_err(|e| FormatError::io(&tmp, format!("cannot write: {e}")))?;
        Ok(AtomicFile { target: path.to_owned(), tmp, file: Some(std::io::BufWriter::new(file)) })
    }

    /// The temporary file's path (for error messages).
    pub fn temporary(&self) -> &Path {
        &self.tmp
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> Result<(), FormatError> {
        let Some(buffered) = self.file.take() else { return Ok(()) };
        let file = buffered.into_inner().map_err(|e| FormatError::io(&self.tmp, format!("cannot write: {e}")))?;
        file.sync_all().map_err(|e| FormatError::io(&self.tmp, format!("cannot write: {e}")))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.target)
            .map_err(|e| FormatError::io(&self.target, format!("cannot rename into place: {e}")))
    }
}

impl std::io::Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(std::io::Error::other("the file is already committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl std::io::Seek for AtomicFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        match &mut self.file {
            Some(f) => f.seek(pos),
            None => Err(std::io::Error::other("the file is already committed")),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        // Committed files were renamed; anything else is an abandoned temporary file. A failed
        // rename leaves it too, so remove whatever is still there.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_the_file_and_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        // The destination is a folder, so the final rename fails after the data was written.
        let target = dir.path().join("taken");
        std::fs::create_dir(&target).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(target.join("inside"), b"x").unwrap_or_else(|e| panic!("{e}"));
        let e = write_atomic(&target, b"data").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("taken") && e.contains("cannot rename"), "{e}");
        let left: Vec<_> =
            std::fs::read_dir(dir.path()).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
        assert_eq!(left.len(), 1, "temporary file left behind: {left:?}");
        // A complete write replaces the old file in one step.
        let file = dir.path().join("f.json");
        write_atomic(&file, b"old").unwrap_or_else(|e| panic!("{e}"));
        write_atomic(&file, b"new").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(std::fs::read(&file).unwrap_or_default(), b"new");
    }

    #[test]
    fn an_abandoned_file_is_removed() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let target = dir.path().join("big.bin");
        {
            let mut f = AtomicFile::create(&target).unwrap_or_else(|e| panic!("{e}"));
            f.write_all(b"partial").unwrap_or_else(|e| panic!("{e}"));
            // Dropped without commit, as on an error half-way.
        }
        let left = std::fs::read_dir(dir.path()).into_iter().flatten().count();
        assert_eq!(left, 0, "nothing may remain of an uncommitted file");
        assert!(!target.exists());
    }
}
