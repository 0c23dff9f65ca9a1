//! The one way this project writes a file: into a temporary name in the destination folder,
//! synced to disk, then renamed over the destination, so a reader sees the old file or the
//! complete new one and never half of one. A failed write removes its temporary file.
//!
//! Temporary names are `.<name>.<pid>@<host>.<nanos>.<n>.tmp` (`<host>`: 8 hex digits of a hash
//! of the host name): hidden, ending in `.tmp` (dataset listings skip them), and unique per
//! host, process, call and moment, so shards on machines sharing a folder never write the same
//! temporary file. A run killed with SIGKILL cannot remove its temporary files; the next run
//! that takes the folder removes those of processes of this host that no longer run
//! ([`remove_stale_temporaries`], called by [`crate::DirLock::acquire`]), and never another
//! host's or a live process's.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::FormatError;

/// A fresh temporary name beside `path`, its folder created.
pub fn temporary_sibling(path: &Path) -> Result<PathBuf, FormatError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| FormatError::write(dir, format!("cannot create folder: {e}")))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_owned());
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    Ok(dir.join(format!(".{name}.{}@{}.{nanos}.{n}.tmp", std::process::id(), host_tag())))
}

/// 8 hex digits naming this host in temporary names.
fn host_tag() -> &'static str {
    static TAG: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TAG.get_or_init(|| crate::hash::sha256_hex(crate::lock::host().as_bytes())[..8].to_owned())
}

/// The process id of a temporary name written on this host (`None`: not a temporary name, or
/// another host's).
fn temporary_of_this_host(file_name: &str) -> Option<u32> {
    let inner = file_name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let mut parts = inner.rsplitn(4, '.');
    let (_n, _nanos, owner) = (parts.next()?, parts.next()?, parts.next()?);
    parts.next().filter(|name| !name.is_empty())?;
    let (pid, tag) = owner.split_once('@')?;
    (tag == host_tag()).then(|| pid.parse().ok()).flatten()
}

/// Removes the temporary files that runs of this host which no longer run left under `dir`
/// (in its subfolders too when `recursive`); the number removed. Links are not followed.
pub fn remove_stale_temporaries(dir: &Path, recursive: bool) -> usize {
    let mut removed = 0;
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let Ok(kind) = e.file_type() else { continue };
            if kind.is_dir() {
                if recursive {
                    stack.push(e.path());
                }
                continue;
            }
            let Some(pid) = temporary_of_this_host(&e.file_name().to_string_lossy()) else { continue };
            if kind.is_file()
                && pid != std::process::id()
                && !crate::lock::alive(pid)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// Writes `bytes` to `path` atomically (see the module docs). The folder is created if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FormatError> {
    let mut file = AtomicFile::create(path)?;
    file.write_all(bytes).map_err(|e| FormatError::write(path, format!("cannot write: {e}")))?;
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
        let file = std::fs::File::create(&tmp).map_err(|e| FormatError::write(path, format!("cannot write: {e}")))?;
        Ok(AtomicFile { target: path.to_owned(), tmp, file: Some(std::io::BufWriter::new(file)) })
    }

    /// The temporary file's path.
    pub fn temporary(&self) -> &Path {
        &self.tmp
    }

    /// The destination's path (what error messages name: the temporary name means nothing to
    /// a user).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> Result<(), FormatError> {
        let Some(buffered) = self.file.take() else { return Ok(()) };
        let file = buffered
            .into_inner()
            .map_err(|e| FormatError::write(&self.target, format!("cannot write: {}", e.error())))?;
        file.sync_all().map_err(|e| FormatError::write(&self.target, format!("cannot write: {e}")))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.target)
            .map_err(|e| FormatError::write(&self.target, format!("cannot rename into place: {e}")))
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
    fn temporaries_of_dead_processes_of_this_host_are_swept_and_no_others() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let sub = dir.path().join("a/b");
        std::fs::create_dir_all(&sub).unwrap_or_else(|e| panic!("{e}"));
        let mine = temporary_sibling(&sub.join("x.png")).unwrap_or_else(|e| panic!("{e}"));
        let name = mine.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        assert_eq!(temporary_of_this_host(&name), Some(std::process::id()), "{name}");
        let mut child = std::process::Command::new("true").spawn().unwrap_or_else(|e| panic!("{e}"));
        let dead = child.id();
        let _ = child.wait();
        let tag = host_tag();
        let stale = [
            sub.join(format!(".x.png.{dead}@{tag}.1.0.tmp")),
            dir.path().join(format!(".m.json.{dead}@{tag}.5.2.tmp")),
        ];
        let kept = [
            mine.clone(),                                        // a live process (this one)
            sub.join(format!(".x.png.{dead}@0000000g.1.0.tmp")), // another host
            sub.join(format!(".x.png.{dead}.1.0.tmp")),          // no host: not ours to judge
            sub.join(format!("x.png.{dead}@{tag}.1.0.tmp")),     // not hidden: not a temporary name
            sub.join(format!(".x.png.{dead}@{tag}.1.0.tmpx")),
        ];
        for p in stale.iter().chain(&kept) {
            std::fs::write(p, b"partial").unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(remove_stale_temporaries(dir.path(), false), 1, "only the top folder");
        assert_eq!(remove_stale_temporaries(dir.path(), true), 1);
        assert!(stale.iter().all(|p| !p.exists()));
        assert!(kept.iter().all(|p| p.exists()), "only a dead process's temporaries of this host go");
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
