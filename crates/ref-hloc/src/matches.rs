//! `matches.h5`: one group per image pair with `matches0` (int, -1 for no match) and
//! `matching_scores0` (float; 1 without it). A pair is looked up as hloc's `find_pair` does:
//! current names in both orders, then the old `_` names in both orders ([`crate::names`]).
//! A pair found reversed is turned around, so matches always run from the first image asked
//! for to the second.

use std::path::{Path, PathBuf};

use hdf5_metno::Group;

use crate::names::{PairNaming, candidates};
use crate::{Error, Pending, check_storage, file_error, group_error, path_exists};

/// One match: keypoint `first` of the first image with keypoint `second` of the second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMatch {
    pub first: u32,
    pub second: u32,
    pub score: f32,
}

/// An hloc matches file opened for reading.
pub struct MatchesFile {
    path: PathBuf,
    file: hdf5_metno::File,
}

impl std::fmt::Debug for MatchesFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MatchesFile({})", self.path.display())
    }
}

impl MatchesFile {
    /// Opens `path` read-only.
    pub fn open(path: &Path) -> Result<MatchesFile, Error> {
        ref_files::regular_file(path, u64::MAX).map_err(|e| file_error(path, e))?;
        let file = hdf5_metno::File::open(path).map_err(|e| file_error(path, format!("not an HDF5 file: {e}")))?;
        Ok(MatchesFile { path: path.to_path_buf(), file })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The group of the pair and whether it is stored reversed, or `None`.
    pub fn find(&self, name0: &str, name1: &str) -> Option<(String, bool)> {
        candidates(name0, name1).into_iter().find(|(key, _)| path_exists(&self.file, key))
    }

    fn pair_group(&self, name0: &str, name1: &str) -> Result<(String, bool, Group), Error> {
        let (key, reversed) = self.find(name0, name1).ok_or_else(|| {
            group_error(
                &self.path,
                &crate::names::names_to_pair(name0, name1),
                format!("no matches for the pair `{name0}` `{name1}` (in either order, current or old names)"),
            )
        })?;
        let g = self.file.group(&key).map_err(|e| group_error(&self.path, &key, format!("not a group: {e}")))?;
        Ok((key, reversed, g))
    }

    /// Checks the pair's `matches0` against the keypoint counts of the two images (`n0` of
    /// `name0`, `n1` of `name1`), reading no values.
    pub fn check(&self, name0: &str, name1: &str, n0: usize, n1: usize) -> Result<(), Error> {
        let (key, reversed, g) = self.pair_group(name0, name1)?;
        self.len_checked(&key, &g, if reversed { n1 } else { n0 }).map(|_| ())
    }

    fn len_checked(&self, key: &str, g: &Group, n_first: usize) -> Result<usize, Error> {
        let bad = |p: String| group_error(&self.path, key, p);
        let m = g.dataset("matches0").map_err(|_| bad("has no `matches0` dataset".into()))?;
        if m.shape() != [n_first] {
            return Err(bad(format!(
                "`matches0` has shape {:?}, expected [{n_first}] (one entry per keypoint of its first image)",
                m.shape()
            )));
        }
        if g.link_exists("matching_scores0") {
            let s = g.dataset("matching_scores0").map_err(|e| bad(format!("`matching_scores0`: {e}")))?;
            if s.shape() != [n_first] {
                return Err(bad(format!("`matching_scores0` has shape {:?}, expected [{n_first}]", s.shape())));
            }
        }
        Ok(n_first)
    }

    /// The matches from `name0` (with `n0` keypoints) to `name1` (with `n1`), in the order of
    /// `name0`'s keypoints (of `name1`'s when the pair is stored reversed). Indices outside
    /// the keypoints, and a keypoint of the second image matched twice, are errors naming the
    /// pair.
    pub fn read(&self, name0: &str, name1: &str, n0: usize, n1: usize) -> Result<Vec<PairMatch>, Error> {
        let (key, reversed, g) = self.pair_group(name0, name1)?;
        let (n_first, n_second) = if reversed { (n1, n0) } else { (n0, n1) };
        self.len_checked(&key, &g, n_first)?;
        let bad = |p: String| group_error(&self.path, &key, p);
        let d = g.dataset("matches0").map_err(|e| bad(format!("`matches0` is not a dataset: {e}")))?;
        check_storage(&self.path, &key, "matches0", &d)?;
        let m = d.read_raw::<i64>().map_err(|e| bad(format!("`matches0` cannot be read as integers: {e}")))?;
        let scores = if g.link_exists("matching_scores0") {
            let d =
                g.dataset("matching_scores0").map_err(|e| bad(format!("`matching_scores0` is not a dataset: {e}")))?;
            check_storage(&self.path, &key, "matching_scores0", &d)?;
            d.read_raw::<f32>().map_err(|e| bad(format!("`matching_scores0` cannot be read as numbers: {e}")))?
        } else {
            vec![1.0; m.len()]
        };
        let mut taken = vec![false; n_second];
        let mut out = Vec::new();
        for (i, (&j, &s)) in m.iter().zip(&scores).enumerate() {
            if j == -1 {
                continue;
            }
            if j < 0 || j as usize >= n_second {
                return Err(bad(format!(
                    "`matches0[{i}]` is {j}, not -1 or a keypoint index of the second image ({n_second} keypoints)"
                )));
            }
            if std::mem::replace(&mut taken[j as usize], true) {
                return Err(bad(format!("keypoint {j} of the second image is matched twice (`matches0[{i}]`)")));
            }
            let (a, b) = if reversed { (j as u32, i as u32) } else { (i as u32, j as u32) };
            out.push(PairMatch { first: a, second: b, score: s });
        }
        if reversed {
            out.sort_by_key(|m| m.first);
        }
        Ok(out)
    }
}

/// Writes an hloc matches file (at a temporary name until [`MatchesWriter::finish`]).
#[derive(Debug)]
pub struct MatchesWriter {
    pending: Pending,
    naming: PairNaming,
}

impl MatchesWriter {
    /// Starts `path` (replaced when finished), naming pairs with `naming`.
    pub fn create(path: &Path, naming: PairNaming) -> Result<MatchesWriter, Error> {
        Ok(MatchesWriter { pending: Pending::create(path)?, naming })
    }

    /// Writes the pair's `matches0` (one entry per keypoint of `name0`: the index in `name1`
    /// or -1) as int32 and `matching_scores0` as float32.
    pub fn write(&mut self, name0: &str, name1: &str, matches0: &[i32], scores0: &[f32]) -> Result<(), Error> {
        let key = self.naming.key(name0, name1);
        let path = self.pending.path.clone();
        let fail = |what: &str, e: hdf5_metno::Error| group_error(&path, &key, format!("cannot write `{what}`: {e}"));
        if matches0.len() != scores0.len() {
            return Err(group_error(&path, &key, "matches0 and matching_scores0 differ in length"));
        }
        let file = self.pending.file()?;
        if path_exists(file, &key) {
            return Err(group_error(&path, &key, "written twice"));
        }
        let g = file.create_group(&key).map_err(|e| fail("group", e))?;
        let d = g.new_dataset::<i32>().shape([matches0.len()]).create("matches0").map_err(|e| fail("matches0", e))?;
        d.write_raw(matches0).map_err(|e| fail("matches0", e))?;
        let d = g
            .new_dataset::<f32>()
            .shape([scores0.len()])
            .create("matching_scores0")
            .map_err(|e| fail("matching_scores0", e))?;
        d.write_raw(scores0).map_err(|e| fail("matching_scores0", e))
    }

    /// Closes the file and moves it to its name.
    pub fn finish(self) -> Result<PathBuf, Error> {
        self.pending.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_are_found_in_both_namings_and_orders() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let (q, r) = ("yellow/cam0_yaw0/00001.png", "brown/cam1_yaw15/00002.png");
        for naming in [PairNaming::Current, PairNaming::Old] {
            let p = dir.path().join(format!("{naming:?}.h5"));
            let mut w = MatchesWriter::create(&p, naming).unwrap_or_else(|e| panic!("{e}"));
            // Stored as (r, q): r has 3 keypoints, q has 4.
            w.write(r, q, &[2, -1, 0], &[0.9, 0.0, 0.5]).unwrap_or_else(|e| panic!("{e}"));
            w.finish().unwrap_or_else(|e| panic!("{e}"));
            let f = MatchesFile::open(&p).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(f.find(r, q).map(|x| x.1), Some(false));
            assert_eq!(f.find(q, r).map(|x| x.1), Some(true));
            let fw = f.read(r, q, 3, 4).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(fw.iter().map(|m| (m.first, m.second)).collect::<Vec<_>>(), vec![(0, 2), (2, 0)]);
            let back = f.read(q, r, 4, 3).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(
                back.iter().map(|m| (m.first, m.second, m.score)).collect::<Vec<_>>(),
                vec![(0, 2, 0.5), (2, 0, 0.9)]
            );
            f.check(q, r, 4, 3).unwrap_or_else(|e| panic!("{e}"));
            let e = f.check(q, r, 4, 5).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("`matches0` has shape [3], expected [5]"), "{e}");
            let e = f.read(q, r, 2, 3).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("`matches0[0]` is 2"), "{e}");
            let e = f.read(q, "brown/cam1_yaw15/00003.png", 4, 3).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(
                e.contains("no matches for the pair `yellow/cam0_yaw0/00001.png` `brown/cam1_yaw15/00003.png`"),
                "{e}"
            );
        }
    }
}
