//! hloc's pair lists: `name0 name1` per line (`pairs.txt`), blank lines and `#` comments
//! ignored.

use std::path::Path;

use crate::{Error, file_error};

/// Parses a pair list; `path` names the file in errors.
pub fn parse_pairs(path: &Path, text: &str) -> Result<Vec<(String, String)>, Error> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        match (it.next(), it.next(), it.next()) {
            (Some(a), Some(b), None) => out.push((a.to_string(), b.to_string())),
            _ => return Err(file_error(path, format!("line {}: expected `name0 name1`, got `{line}`", k + 1))),
        }
    }
    Ok(out)
}

/// Reads a pair list.
pub fn read_pairs(path: &Path) -> Result<Vec<(String, String)>, Error> {
    let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| file_error(path, e))?;
    parse_pairs(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_parse_and_bad_lines_are_named() {
        let p = Path::new("pairs.txt");
        let got = parse_pairs(p, "# c\na.png b.png\n\n c.png  d.png \n").unwrap_or_default();
        assert_eq!(got, vec![("a.png".into(), "b.png".into()), ("c.png".into(), "d.png".into())]);
        let err = parse_pairs(p, "a.png\n").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("pairs.txt: line 1"), "{err}");
    }
}
