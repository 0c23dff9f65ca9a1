//! hloc's exchange files, the field's way of handing features and matches between tools:
//!
//! - `features.h5` ([`features`]): one group per image, named by the image's path (a name with
//!   `/` is a path of nested groups, as h5py creates it), holding `keypoints` (N x 2 float,
//!   pixel-index coordinates as ours: the centre of the top-left pixel is `(0, 0)`),
//!   `descriptors` (**D x N** float: transposed against our N x D rows), `scores` (N) and
//!   optionally `image_size` (`[width, height]`) and `scales` (N, the DoG extractor's). hloc
//!   stores them as float16 by default (`as_half`); every float width is read.
//! - `matches.h5` ([`matches`]): one group per image pair holding `matches0` (for each
//!   keypoint of the first image the index of its match in the second, or -1; hloc writes
//!   int16) and `matching_scores0`. Current hloc names a pair `names_to_pair(name0, name1)` =
//!   `name0.replace('/', '-') + '/' + name1.replace('/', '-')` (two nested groups); older files
//!   used `_` as the separator (one flat group). Both are read, in either order, as hloc's
//!   `find_pair` does ([`names`]).
//! - pair lists ([`pairs`]): `name0 name1` per line.
//!
//! Data flow: `ref-eval` reads features (and matches) of the benchmark's images through
//! [`features::FeaturesFile`] and [`matches::MatchesFile`]; `ref-dataset extract --out x.h5`
//! writes one [`features::FeaturesWriter`] file for a whole dataset. This crate is the only
//! one that touches HDF5 (through `hdf5-metno`, over Debian's `libhdf5`).

pub mod features;
pub mod matches;
pub mod names;
pub mod pairs;

pub use features::{FeaturesFile, FeaturesWriter, Shape};
pub use matches::{MatchesFile, MatchesWriter, PairMatch};
pub use names::{PairNaming, names_to_pair, names_to_pair_old};

use std::path::{Path, PathBuf};

/// Errors of this crate; each names the file and, where there is one, the group.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file cannot be opened, created or written.
    #[error("{path}: {problem}")]
    File { path: PathBuf, problem: String },
    /// A group is missing or holds something else than hloc's layout.
    #[error("{path}: group `{group}`: {problem}")]
    Group { path: PathBuf, group: String, problem: String },
    /// Features that cannot be written (inconsistent lengths).
    #[error(transparent)]
    Features(#[from] ref_features::Error),
}

pub(crate) fn file_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::File { path: path.to_path_buf(), problem: e.to_string() }
}

pub(crate) fn group_error(path: &Path, group: &str, problem: impl Into<String>) -> Error {
    Error::Group { path: path.to_path_buf(), group: group.to_string(), problem: problem.into() }
}

/// Checks that a dataset's stored bytes can hold its values before they are read: a compact or
/// contiguous dataset stores exactly `values x type size` bytes (a chunked one, possibly
/// compressed, any number). libhdf5 1.10 trusts the header: a compact dataset whose header
/// declares 16 x 2 values but holds no bytes made `H5Dread` copy from a null pointer (a crash
/// the `hloc` fuzz target found, `tests/fuzz_findings.rs`).
pub(crate) fn check_storage(path: &Path, group: &str, name: &str, d: &hdf5_metno::Dataset) -> Result<(), Error> {
    use hdf5_metno::dataset::Layout;
    if !matches!(d.layout(), Layout::Compact | Layout::Contiguous) {
        return Ok(());
    }
    let values: u64 = d.shape().iter().map(|&n| n as u64).product();
    let size = d.dtype().map(|t| t.size() as u64).map_err(|e| group_error(path, group, format!("`{name}`: {e}")))?;
    let want = values.saturating_mul(size);
    let stored = d.storage_size();
    if stored != want {
        return Err(group_error(
            path,
            group,
            format!("`{name}` declares {values} values of {size} bytes but stores {stored} bytes: the file is damaged"),
        ));
    }
    Ok(())
}

/// Most groups and datasets [`walk`] visits.
pub const MAX_OBJECTS: usize = 1_000_000;

/// Walks every group and dataset of an HDF5 file reading only metadata (names, shapes, types,
/// layouts, stored sizes), as opening and listing it for features or matches would: returns
/// the objects seen. libhdf5 1.10 can crash (a null read in its metadata cache) on a damaged
/// symbol table while listing a group; `ref-dataset` runs this in a child process first, so
/// such a file is refused with an error instead of taking the command down.
pub fn walk(path: &Path) -> Result<usize, Error> {
    ref_files::regular_file(path, u64::MAX).map_err(|e| file_error(path, e))?;
    let file = hdf5_metno::File::open(path).map_err(|e| file_error(path, format!("not an HDF5 file: {e}")))?;
    let mut seen = 0usize;
    let mut stack = vec![String::from("/")];
    while let Some(name) = stack.pop() {
        let g = file.group(&name).map_err(|e| group_error(path, &name, e.to_string()))?;
        for m in g.member_names().map_err(|e| group_error(path, &name, e.to_string()))? {
            seen += 1;
            if seen > MAX_OBJECTS {
                return Err(file_error(path, format!("more than {MAX_OBJECTS} groups and datasets")));
            }
            let full = if name == "/" { m.clone() } else { format!("{name}/{m}") };
            if let Ok(d) = g.dataset(&m) {
                // `check_storage` reads the layout, and shape and type only for the layouts it
                // checks: read them for every dataset, as a reader would.
                let _ = (d.shape(), d.dtype().map(|t| t.size()));
                check_storage(path, &name, &m, &d)?;
            } else if g.group(&m).is_ok() {
                stack.push(full);
            }
        }
    }
    Ok(seen)
}

/// Whether the path of groups `name` (segments joined by `/`) exists under the file's root.
/// Checked segment by segment: HDF5 1.10 reports a missing intermediate group as an error.
pub(crate) fn path_exists(file: &hdf5_metno::File, name: &str) -> bool {
    let mut prefix = String::new();
    for seg in name.split('/') {
        if seg.is_empty() || seg == "." {
            return false;
        }
        if !prefix.is_empty() {
            prefix.push('/');
        }
        prefix.push_str(seg);
        if !file.link_exists(&prefix) {
            return false;
        }
    }
    !prefix.is_empty()
}

/// A file being written at a temporary name beside its final one, renamed by `finish`, so
/// that an interrupted write never leaves a partial file under the final name.
pub(crate) struct Pending {
    pub(crate) path: PathBuf,
    pub(crate) tmp: PathBuf,
    pub(crate) file: Option<hdf5_metno::File>,
}

impl Pending {
    pub(crate) fn create(path: &Path) -> Result<Pending, Error> {
        let name = path.file_name().ok_or_else(|| file_error(path, "not a file name"))?.to_string_lossy();
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| file_error(dir, format!("cannot create folder: {e}")))?;
        let tmp = dir.join(format!(".{name}.{}.partial", std::process::id()));
        let file = hdf5_metno::File::create(&tmp).map_err(|e| file_error(&tmp, e))?;
        Ok(Pending { path: path.to_path_buf(), tmp, file: Some(file) })
    }

    pub(crate) fn file(&self) -> Result<&hdf5_metno::File, Error> {
        self.file.as_ref().ok_or_else(|| file_error(&self.path, "already finished"))
    }

    pub(crate) fn finish(mut self) -> Result<PathBuf, Error> {
        if let Some(f) = self.file.take() {
            f.close().map_err(|e| file_error(&self.tmp, e))?;
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| file_error(&self.path, format!("cannot rename: {e}")))?;
        Ok(self.path.clone())
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(f) = self.file.take() {
            drop(f);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

impl std::fmt::Debug for Pending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Pending({})", self.path.display())
    }
}
