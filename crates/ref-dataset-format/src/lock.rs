//! A lock on an output folder, so two runs never write one dataset, results folder or
//! training state at once (they would lose each other's manifest entries).
//!
//! The lock is a file `.ref-dataset.lock` (or `.ref-dataset.<name>.lock` for a part of a folder,
//! such as one shard's manifest) holding the holder's process id, host and command, written under
//! a temporary name and hard-linked into place (which fails where the lock exists), so a lock is
//! never seen without its holder. It is removed when the [`DirLock`] is dropped. A lock whose
//! process is gone (same host, no `/proc/<pid>`) was left by a killed run: it is taken over, with
//! a warning. A live holder's lock is an error naming the process, so the second run changes
//! nothing. Taking a lock removes the temporary files that killed runs of this host left in the
//! folder ([`crate::atomic::remove_stale_temporaries`]). A folder the lock itself created is
//! removed with the lock when nothing was written into it (a run refused before its first file
//! leaves no folder behind).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::FormatError;

/// A held lock; dropping it releases the folder.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
    /// The folder, when acquiring the lock created it.
    created: Option<PathBuf>,
    /// A stale lock of a killed run that this one took over (for a warning).
    pub took_over: Option<String>,
    /// Temporary files of killed runs removed from the folder on taking the lock.
    pub removed_temporaries: usize,
}

/// The lock file's name for `part` of a folder (`None`: the whole folder).
pub fn lock_name(part: Option<&str>) -> String {
    match part {
        Some(p) => format!(".ref-dataset.{p}.lock"),
        None => ".ref-dataset.lock".to_owned(),
    }
}

pub(crate) fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown-host".into())
}

/// Whether process `pid` of this host is running (`true` where that cannot be told).
pub(crate) fn alive(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    Path::new(&format!("/proc/{pid}")).exists()
}

/// `(pid, host, command)` of a lock file's text.
fn holder(text: &str) -> (Option<u32>, String, String) {
    let field = |k: &str| text.lines().find_map(|l| l.strip_prefix(k)).map(str::trim).unwrap_or_default().to_owned();
    (field("pid=").parse().ok(), field("host="), field("command="))
}

/// Creates the lock file `path` holding `text`, failing with `AlreadyExists` where it exists.
/// The text is written under a temporary name first and hard-linked into place, so whoever
/// finds the lock finds its holder written (a lock created empty and then filled would be seen
/// holder-less by a run that reads it in between). On a file system without hard links the lock
/// is created in place and filled; [`read_holder`] then waits out the empty moment.
fn create_complete(path: &Path, text: &str) -> std::io::Result<()> {
    let write = |f: &mut std::fs::File| f.write_all(text.as_bytes()).and_then(|()| f.sync_all());
    let tmp = crate::atomic::temporary_sibling(path).map_err(|e| std::io::Error::other(e.to_string()))?;
    let linked =
        std::fs::File::create(&tmp).and_then(|mut f| write(&mut f)).and_then(|()| std::fs::hard_link(&tmp, path));
    let _ = std::fs::remove_file(&tmp);
    match linked {
        Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => {
            let mut f = std::fs::OpenOptions::new().write(true).create_new(true).open(path)?;
            write(&mut f).inspect_err(|_| {
                let _ = std::fs::remove_file(path); // never leave a holder-less lock behind
            })
        }
        r => r,
    }
}

/// A lock file's text; an empty one (only possible where the lock was created in place) is
/// read again for up to a second, the time its creator needs to fill it.
/// `None`: the lock is gone (released since).
fn read_holder(path: &Path) -> Option<String> {
    for _ in 0..100 {
        match std::fs::read_to_string(path) {
            Ok(t) if !t.is_empty() => return Some(t),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
            _ => std::thread::sleep(std::time::Duration::from_millis(10)),
        }
    }
    Some(String::new())
}

/// Removes the stale lock `path` whose text was `seen`, unless another run took it over first:
/// the file is moved aside (atomic, so only one run gets any one lock file) and put back if it
/// is no longer the stale one.
fn remove_if_unchanged(path: &Path, seen: &str) -> Result<(), FormatError> {
    let aside = crate::atomic::temporary_sibling(path)?;
    if std::fs::rename(path, &aside).is_err() {
        return Ok(()); // gone already: someone else removed it
    }
    if std::fs::read_to_string(&aside).is_ok_and(|t| t != seen) {
        let _ = std::fs::hard_link(&aside, path); // a live run's fresh lock: restored
    }
    let _ = std::fs::remove_file(&aside);
    Ok(())
}

impl DirLock {
    /// Locks `dir` (created if needed), or `part` of it, for `command` (shown to whoever finds
    /// the folder locked).
    pub fn acquire(dir: &Path, part: Option<&str>, command: &str) -> Result<DirLock, FormatError> {
        let created = (!dir.exists()).then(|| dir.to_owned());
        std::fs::create_dir_all(dir).map_err(|e| FormatError::write(dir, format!("cannot create folder: {e}")))?;
        let path = dir.join(lock_name(part));
        let me = host();
        let text = format!("pid={}\nhost={me}\ncommand={command}\n", std::process::id());
        let mut took_over = None;
        for _ in 0..64 {
            match create_complete(&path, &text) {
                Ok(()) => {
                    // Only now may the folder's temporaries be judged: no live run of this
                    // host is writing the locked part, and dead processes' files are garbage.
                    let removed_temporaries = crate::atomic::remove_stale_temporaries(dir, true);
                    return Ok(DirLock { path, created, took_over, removed_temporaries });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let Some(found) = read_holder(&path) else {
                        continue; // released between our attempt and the read
                    };
                    let (pid, host, other) = holder(&found);
                    let stale = pid.is_some_and(|p| host == me && !alive(p) && p != std::process::id());
                    if !stale {
                        let who = match pid {
                            Some(p) => format!("process {p} on {host}"),
                            None => "another run".to_owned(),
                        };
                        return Err(FormatError::Locked {
                            path: dir.to_owned(),
                            problem: format!(
                                "in use by `{other}` ({who}); wait for it to finish (if it is gone, remove {})",
                                path.display()
                            ),
                        });
                    }
                    remove_if_unchanged(&path, &found)?;
                    took_over = Some(format!(
                        "{}: took over the lock of `{other}` (process {} on {host}, no longer running)",
                        dir.display(),
                        pid.unwrap_or_default()
                    ));
                }
                Err(e) => return Err(FormatError::write(&path, format!("cannot create the lock: {e}"))),
            }
        }
        Err(FormatError::Locked { path: dir.to_owned(), problem: "the lock keeps being taken".into() })
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        if let Some(dir) = &self.created {
            // Only succeeds while the folder is empty.
            let _ = std::fs::remove_dir(dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_holder_refuses_a_dead_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let first = DirLock::acquire(dir.path(), None, "render").unwrap_or_else(|e| panic!("{e}"));
        let e = DirLock::acquire(dir.path(), None, "eval").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("in use by `render`") && e.contains(&format!("process {}", std::process::id())), "{e}");
        // Another part of the folder is independent.
        let part = DirLock::acquire(dir.path(), Some("brown.shard0of2"), "render").unwrap_or_else(|e| panic!("{e}"));
        drop(first);
        assert!(!dir.path().join(".ref-dataset.lock").exists(), "released on drop");
        // A lock left by a process that no longer runs is taken over.
        let mut child = std::process::Command::new("true").spawn().unwrap_or_else(|e| panic!("{e}"));
        let dead = child.id();
        let _ = child.wait();
        std::fs::write(dir.path().join(".ref-dataset.lock"), format!("pid={dead}\nhost={}\ncommand=killed\n", host()))
            .unwrap_or_else(|e| panic!("{e}"));
        let again = DirLock::acquire(dir.path(), None, "render").unwrap_or_else(|e| panic!("{e}"));
        assert!(again.took_over.as_deref().is_some_and(|w| w.contains("killed")), "{:?}", again.took_over);
        drop(part);
        drop(again);
        // A folder the lock created, still empty, goes with it; one with files stays.
        let fresh = dir.path().join("new");
        drop(DirLock::acquire(&fresh, None, "render").unwrap_or_else(|e| panic!("{e}")));
        assert!(!fresh.exists(), "an empty folder the lock made is removed");
        let lock = DirLock::acquire(&fresh, None, "render").unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(fresh.join("manifest.json"), b"{}").unwrap_or_else(|e| panic!("{e}"));
        drop(lock);
        assert!(fresh.join("manifest.json").is_file(), "a folder with files stays");
    }

    #[test]
    fn runs_racing_for_a_lock_always_see_its_holder() {
        // Regression: the lock was created empty and then written, so a run reading it in
        // between reported "in use by `` (another run)". Threads of this process stand in for
        // runs (a holder of this process is never judged stale).
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let refusals = std::sync::atomic::AtomicUsize::new(0);
        std::thread::scope(|s| {
            for t in 0..6 {
                let (dir, refusals) = (dir.path(), &refusals);
                s.spawn(move || {
                    for _ in 0..300 {
                        match DirLock::acquire(dir, None, &format!("run {t}")) {
                            Ok(lock) => drop(lock),
                            Err(e) => {
                                let e = e.to_string();
                                assert!(e.contains("in use by `run ") && e.contains("(process "), "{e}");
                                refusals.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            }
                        }
                    }
                });
            }
        });
        assert!(!dir.path().join(".ref-dataset.lock").exists(), "released");
        let left: Vec<_> =
            std::fs::read_dir(dir.path()).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
        assert!(left.is_empty(), "nothing left beside: {left:?}");
        eprintln!("{} refusals", refusals.into_inner());
    }
}
