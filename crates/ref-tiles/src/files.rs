//! Stage 0: URIs to files, and bounded reads.
//!
//! Every file is read through [`Files`]: a URI is resolved relative to the file that holds it,
//! must stay inside the root folder (the folder of the top-level `tileset.json`): no scheme
//! (`http(s)` gives "remote content not supported"), no absolute path, no `..` above the root,
//! no link pointing out of it. Only regular files are read, and never more than the limit for
//! their kind (checked on the size before reading and again while reading).

use crate::TilesError;
use std::io::Read as _;
use std::path::{Component, Path, PathBuf};

/// The root folder and the rule above.
#[derive(Debug)]
pub(crate) struct Files {
    /// Canonical root folder.
    root: PathBuf,
}

/// Percent-decodes a URI path (`%20` -> space); `None` for a bad escape or non-UTF-8 result.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = bytes.get(i + 1..i + 3)?;
            let hex = std::str::from_utf8(hex).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The scheme of a URI (`http` of `http://...`), if it has one. A single letter before the
/// colon is a Windows drive, not a scheme.
fn scheme(uri: &str) -> Option<&str> {
    let colon = uri.find(':')?;
    let head = &uri[..colon];
    let is_scheme = head.len() > 1
        && head.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && head.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'));
    is_scheme.then_some(head)
}

/// The URI without its query (`?v=2`) and fragment.
pub(crate) fn strip_query(uri: &str) -> &str {
    let end = uri.find(['?', '#']).unwrap_or(uri.len());
    &uri[..end]
}

impl Files {
    /// The rule for the folder holding `tileset` (which must exist).
    pub(crate) fn new(tileset: &Path) -> Result<(Files, PathBuf), TilesError> {
        let canonical = tileset.canonicalize().map_err(|source| TilesError::Io { path: tileset.to_owned(), source })?;
        let root = canonical.parent().map(Path::to_owned).unwrap_or_else(|| PathBuf::from("/"));
        Ok((Files { root }, canonical))
    }

    /// The path of `file` relative to the root, with `/` separators (for reports).
    pub(crate) fn relative(&self, file: &Path) -> String {
        let rel = file.strip_prefix(&self.root).unwrap_or(file);
        rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect::<Vec<_>>().join("/")
    }

    /// Resolves `uri` written in `referrer` (a file inside the root) to a path inside the root.
    /// The file need not exist.
    pub(crate) fn resolve(&self, referrer: &Path, uri: &str) -> Result<PathBuf, TilesError> {
        let bad = |problem: &str| TilesError::BadUri {
            referrer: referrer.to_owned(),
            uri: uri.to_owned(),
            problem: problem.to_owned(),
        };
        let trimmed = uri.trim();
        if trimmed.is_empty() {
            return Err(bad("empty URI"));
        }
        if let Some(s) = scheme(trimmed) {
            let s = s.to_ascii_lowercase();
            if s == "http" || s == "https" {
                return Err(TilesError::RemoteContent { referrer: referrer.to_owned(), uri: uri.to_owned() });
            }
            return Err(bad(&format!("URI scheme '{s}:' is not supported (relative file paths are)")));
        }
        let decoded = percent_decode(strip_query(trimmed)).ok_or_else(|| bad("bad percent escape in URI"))?;
        if decoded.contains('\0') {
            return Err(bad("URI contains a NUL character"));
        }
        let is_drive = decoded.len() >= 2 && decoded.as_bytes()[1] == b':';
        if decoded.starts_with('/') || decoded.starts_with('\\') || is_drive {
            return Err(bad("absolute paths are not allowed: URIs must be relative to the tileset's folder"));
        }
        let base = referrer.parent().unwrap_or(&self.root);
        let base_rel = base.strip_prefix(&self.root).map_err(|_| bad("the referencing file is outside the root"))?;
        let mut parts: Vec<String> = base_rel
            .components()
            .filter_map(|c| match c {
                Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
                _ => None,
            })
            .collect();
        for part in decoded.split(['/', '\\']) {
            match part {
                "" | "." => {}
                ".." => {
                    if parts.pop().is_none() {
                        return Err(bad(&format!("leaves the tileset's folder {}", self.root.display())));
                    }
                }
                p => parts.push(p.to_owned()),
            }
        }
        if parts.is_empty() {
            return Err(bad("names the tileset's folder, not a file"));
        }
        let mut path = self.root.clone();
        path.extend(parts);
        Ok(path)
    }

    /// Reads `file` (from [`Files::resolve`]; `uri` as written in `referrer`), at most `limit`
    /// bytes. Returns the canonical path and the bytes.
    pub(crate) fn read(
        &self,
        referrer: &Path,
        uri: &str,
        file: &Path,
        limit: u64,
        what: &'static str,
    ) -> Result<(PathBuf, Vec<u8>), TilesError> {
        let canonical = match file.canonicalize() {
            Ok(c) => c,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(TilesError::MissingFile {
                    referrer: referrer.to_owned(),
                    uri: uri.to_owned(),
                    file: file.to_owned(),
                });
            }
            Err(source) => return Err(TilesError::Io { path: file.to_owned(), source }),
        };
        if !canonical.starts_with(&self.root) {
            return Err(TilesError::BadUri {
                referrer: referrer.to_owned(),
                uri: uri.to_owned(),
                problem: format!("{} is a link to a file outside the tileset's folder", file.display()),
            });
        }
        read_bounded(&canonical, limit, what).map(|bytes| (canonical, bytes))
    }
}

/// Reads a regular file of at most `limit` bytes.
pub(crate) fn read_bounded(path: &Path, limit: u64, what: &'static str) -> Result<Vec<u8>, TilesError> {
    let io = |source| TilesError::Io { path: path.to_owned(), source };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(TilesError::NotAFile { path: path.to_owned() });
    }
    if meta.len() > limit {
        return Err(TilesError::TooLarge { path: path.to_owned(), size: meta.len(), limit, what });
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::with_capacity(usize::try_from(meta.len()).unwrap_or(0));
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(TilesError::TooLarge { path: path.to_owned(), size: bytes.len() as u64, limit, what });
    }
    Ok(bytes)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn files() -> (tempfile::TempDir, Files, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("a/b")).unwrap();
        std::fs::write(dir.path().join("tileset.json"), "{}").unwrap();
        let (files, ts) = Files::new(&dir.path().join("tileset.json")).unwrap();
        (dir, files, ts)
    }

    #[test]
    fn relative_uris_resolve_inside_the_root() {
        let (_d, f, ts) = files();
        let p = f.resolve(&ts, "a/b/../c%20d.b3dm?v=3#x").unwrap();
        assert_eq!(f.relative(&p), "a/c d.b3dm");
        let inner = f.resolve(&ts, "a/b/t.json").unwrap();
        assert_eq!(f.relative(&f.resolve(&inner, "../../x.glb").unwrap()), "x.glb");
    }

    #[test]
    fn escaping_absolute_and_remote_uris_are_refused() {
        let (_d, f, ts) = files();
        for (uri, want) in [
            ("../x.b3dm", "leaves the tileset's folder"),
            ("a/../../x.b3dm", "leaves"),
            ("/etc/passwd", "absolute"),
            ("C:\\x.b3dm", "absolute"),
            ("http://example.com/t.b3dm", "remote content not supported"),
            ("HTTPS://example.com/t.b3dm", "remote content not supported"),
            ("data:application/octet-stream;base64,AAAA", "scheme"),
            ("a%zz.b3dm", "percent"),
            ("", "empty"),
        ] {
            let e = f.resolve(&ts, uri).unwrap_err().to_string();
            assert!(e.contains(want), "{uri}: {e}");
            assert!(e.contains("tileset.json"), "{uri}: {e}");
        }
    }

    #[test]
    fn reads_are_bounded_and_regular_files_only() {
        let (d, f, ts) = files();
        std::fs::write(d.path().join("big.bin"), vec![0u8; 100]).unwrap();
        let p = f.resolve(&ts, "big.bin").unwrap();
        assert!(matches!(f.read(&ts, "big.bin", &p, 99, "tile content"), Err(TilesError::TooLarge { .. })));
        assert_eq!(f.read(&ts, "big.bin", &p, 100, "tile content").unwrap().1.len(), 100);
        let dir = f.resolve(&ts, "a/b").unwrap();
        assert!(matches!(f.read(&ts, "a/b", &dir, 100, "tile content"), Err(TilesError::NotAFile { .. })));
        let missing = f.resolve(&ts, "nope.b3dm").unwrap();
        let e = f.read(&ts, "nope.b3dm", &missing, 100, "tile content").unwrap_err();
        assert!(matches!(e, TilesError::MissingFile { .. }) && e.to_string().contains("nope.b3dm"), "{e}");
    }
}
