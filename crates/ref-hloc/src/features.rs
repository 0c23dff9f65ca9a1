//! `features.h5`: one group per image (see the crate docs for the layout).
//!
//! Reading converts every float width to float32 (hloc writes float16 by default), takes
//! `scales` as the keypoint scale (1 without it) and `scores` as the scores (1 without them:
//! detector-free methods have none), transposes the D x N descriptors into our N x D rows and
//! renormalises a row whose L2 norm is off 1 by more than [`NORM_TOLERANCE`] (float16 storage
//! moves norms by about 1e-3; rows already of unit norm, as ours are, are kept bit for bit).
//! Writing stores float32 `keypoints` (N x 2), `descriptors` (D x N), `scores`, `scales`, and
//! `image_size` (int64 `[width, height]`, as hloc's), plus our `orientations_deg` and
//! `octaves` when the method has them (hloc ignores datasets it does not know).

use std::path::{Path, PathBuf};

use hdf5_metno::{Dataset, Group};
use ref_features::{Features, Keypoint};

use crate::{Error, Pending, check_storage, file_error, group_error, path_exists};

/// A descriptor row whose norm differs from 1 by more than this is divided by its norm.
pub const NORM_TOLERANCE: f32 = 1e-5;

/// The sizes of one image's features, read without their values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    /// Keypoints.
    pub count: usize,
    /// Descriptor length.
    pub dim: usize,
}

/// An hloc features file opened for reading.
pub struct FeaturesFile {
    path: PathBuf,
    file: hdf5_metno::File,
}

impl std::fmt::Debug for FeaturesFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FeaturesFile({})", self.path.display())
    }
}

fn dataset(path: &Path, group: &Group, name: &str, image: &str) -> Result<Option<Dataset>, Error> {
    if !group.link_exists(name) {
        return Ok(None);
    }
    group.dataset(name).map(Some).map_err(|e| group_error(path, image, format!("`{name}` is not a dataset: {e}")))
}

impl FeaturesFile {
    /// Opens `path` read-only.
    pub fn open(path: &Path) -> Result<FeaturesFile, Error> {
        ref_files::regular_file(path, u64::MAX).map_err(|e| file_error(path, e))?;
        let file = hdf5_metno::File::open(path).map_err(|e| file_error(path, format!("not an HDF5 file: {e}")))?;
        Ok(FeaturesFile { path: path.to_path_buf(), file })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the file has a group for `image`.
    pub fn contains(&self, image: &str) -> bool {
        path_exists(&self.file, image)
    }

    /// Every image of the file (groups holding `keypoints`), sorted: hloc's `list_h5_names`.
    pub fn names(&self) -> Result<Vec<String>, Error> {
        let mut out = Vec::new();
        let mut stack = vec![String::new()];
        while let Some(prefix) = stack.pop() {
            let g = if prefix.is_empty() { self.file.group("/") } else { self.file.group(&prefix) }
                .map_err(|e| group_error(&self.path, &prefix, e.to_string()))?;
            for m in g.member_names().map_err(|e| group_error(&self.path, &prefix, e.to_string()))? {
                let full = if prefix.is_empty() { m.clone() } else { format!("{prefix}/{m}") };
                if m == "keypoints" {
                    out.push(prefix.clone());
                } else if g.group(&m).is_ok() {
                    stack.push(full);
                }
            }
        }
        out.sort();
        Ok(out)
    }

    fn group(&self, image: &str) -> Result<Group, Error> {
        if !self.contains(image) {
            return Err(group_error(&self.path, image, "not in the file"));
        }
        self.file.group(image).map_err(|e| group_error(&self.path, image, format!("not a group: {e}")))
    }

    /// Checks the layout of `image`'s group and returns its sizes, reading no values.
    pub fn shape(&self, image: &str) -> Result<Shape, Error> {
        let g = self.group(image)?;
        self.shape_of(&g, image)
    }

    fn shape_of(&self, g: &Group, image: &str) -> Result<Shape, Error> {
        let bad = |p: String| group_error(&self.path, image, p);
        let kp = dataset(&self.path, g, "keypoints", image)?.ok_or_else(|| bad("has no `keypoints`".into()))?;
        let ks = kp.shape();
        if ks.len() != 2 || ks[1] != 2 {
            return Err(bad(format!("`keypoints` has shape {ks:?}, expected N x 2 ([x, y] per keypoint)")));
        }
        let n = ks[0];
        let de = dataset(&self.path, g, "descriptors", image)?.ok_or_else(|| bad("has no `descriptors`".into()))?;
        let ds = de.shape();
        if ds.len() != 2 || ds[1] != n {
            let hint = if ds.len() == 2 && ds[0] == n {
                " (hloc stores descriptors D x N: write `descriptors.T`)"
            } else {
                ""
            };
            return Err(bad(format!("`descriptors` has shape {ds:?} for {n} keypoints, expected D x {n}{hint}")));
        }
        if ds[0] == 0 {
            return Err(bad("`descriptors` have dimension 0".into()));
        }
        for name in ["scores", "scales", "orientations_deg", "octaves"] {
            if let Some(d) = dataset(&self.path, g, name, image)? {
                let s = d.shape();
                if s != [n] {
                    return Err(bad(format!("`{name}` has shape {s:?}, expected [{n}] (one per keypoint)")));
                }
            }
        }
        if let Some(d) = dataset(&self.path, g, "image_size", image)?
            && d.shape() != [2]
        {
            return Err(bad(format!("`image_size` has shape {:?}, expected [2] ([width, height])", d.shape())));
        }
        Ok(Shape { count: n, dim: ds[0] })
    }

    fn floats(&self, g: &Group, name: &str, image: &str) -> Result<Option<Vec<f32>>, Error> {
        let Some(d) = dataset(&self.path, g, name, image)? else { return Ok(None) };
        check_storage(&self.path, image, name, &d)?;
        let v = d
            .read_raw::<f32>()
            .map_err(|e| group_error(&self.path, image, format!("`{name}` cannot be read as numbers: {e}")))?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(group_error(&self.path, image, format!("`{name}` value {i} is {}", v[i])));
        }
        Ok(Some(v))
    }

    /// Reads `image`'s features, checked and converted (see the module docs).
    pub fn read(&self, image: &str) -> Result<Features, Error> {
        let g = self.group(image)?;
        let Shape { count: n, dim } = self.shape_of(&g, image)?;
        let bad = |p: String| group_error(&self.path, image, p);
        let kp = self.floats(&g, "keypoints", image)?.unwrap_or_default();
        let de = self.floats(&g, "descriptors", image)?.unwrap_or_default();
        let scores = self.floats(&g, "scores", image)?.unwrap_or_else(|| vec![1.0; n]);
        let scales = self.floats(&g, "scales", image)?.unwrap_or_else(|| vec![1.0; n]);
        let orientations_deg = self.floats(&g, "orientations_deg", image)?.unwrap_or_default();
        let octaves = match dataset(&self.path, &g, "octaves", image)? {
            Some(d) => {
                check_storage(&self.path, image, "octaves", &d)?;
                d.read_raw::<i32>().map_err(|e| bad(format!("`octaves` cannot be read as integers: {e}")))?
            }
            None => Vec::new(),
        };
        let image_size = match dataset(&self.path, &g, "image_size", image)? {
            Some(d) => {
                check_storage(&self.path, image, "image_size", &d)?;
                let v = d.read_raw::<f64>().map_err(|e| bad(format!("`image_size` cannot be read: {e}")))?;
                let ok = |x: f64| x >= 0.0 && x <= f64::from(u32::MAX) && x.fract() == 0.0;
                if !v.iter().all(|&x| ok(x)) {
                    return Err(bad(format!("`image_size` is {v:?}, not two pixel counts")));
                }
                [v[0] as u32, v[1] as u32]
            }
            None => [0, 0],
        };
        // D x N column-major in hloc's terms: value (d, i) is de[d * n + i].
        let mut descriptors = vec![0f32; n * dim];
        for d in 0..dim {
            for i in 0..n {
                descriptors[i * dim + d] = de[d * n + i];
            }
        }
        for (i, row) in descriptors.chunks_exact_mut(dim.max(1)).enumerate() {
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            if norm.is_nan() || norm <= 0.0 {
                return Err(bad(format!("descriptor {i} is zero")));
            }
            if (norm - 1.0).abs() > NORM_TOLERANCE {
                row.iter_mut().for_each(|v| *v /= norm);
            }
        }
        let features = Features {
            image_size,
            keypoints: kp.chunks_exact(2).zip(&scales).map(|(p, &s)| Keypoint { x: p[0], y: p[1], scale: s }).collect(),
            scores,
            descriptors,
            dim,
            orientations_deg,
            octaves,
        };
        features.validate().map_err(|e| bad(e.to_string()))?;
        Ok(features)
    }
}

/// Writes an hloc features file (at a temporary name until [`FeaturesWriter::finish`]).
#[derive(Debug)]
pub struct FeaturesWriter {
    pending: Pending,
}

fn write_f32(path: &Path, g: &Group, image: &str, name: &str, shape: &[usize], v: &[f32]) -> Result<(), Error> {
    let d = g
        .new_dataset::<f32>()
        .shape(shape.to_vec())
        .create(name)
        .map_err(|e| group_error(path, image, format!("cannot create `{name}`: {e}")))?;
    d.write_raw(v).map_err(|e| group_error(path, image, format!("cannot write `{name}`: {e}")))
}

impl FeaturesWriter {
    /// Starts `path` (replaced when finished).
    pub fn create(path: &Path) -> Result<FeaturesWriter, Error> {
        Ok(FeaturesWriter { pending: Pending::create(path)? })
    }

    /// Writes `image`'s group (intermediate groups for the `/` in its name, as h5py does).
    pub fn write(&mut self, image: &str, f: &Features) -> Result<(), Error> {
        f.validate()?;
        let path = self.pending.path.clone();
        let file = self.pending.file()?;
        if path_exists(file, image) {
            return Err(group_error(&path, image, "written twice"));
        }
        let g = file.create_group(image).map_err(|e| group_error(&path, image, format!("cannot create: {e}")))?;
        let n = f.len();
        let kp: Vec<f32> = f.keypoints.iter().flat_map(|k| [k.x, k.y]).collect();
        write_f32(&path, &g, image, "keypoints", &[n, 2], &kp)?;
        let mut de = vec![0f32; n * f.dim];
        for i in 0..n {
            for d in 0..f.dim {
                de[d * n + i] = f.descriptors[i * f.dim + d];
            }
        }
        write_f32(&path, &g, image, "descriptors", &[f.dim, n], &de)?;
        write_f32(&path, &g, image, "scores", &[n], &f.scores)?;
        let scales: Vec<f32> = f.keypoints.iter().map(|k| k.scale).collect();
        write_f32(&path, &g, image, "scales", &[n], &scales)?;
        if !f.orientations_deg.is_empty() {
            write_f32(&path, &g, image, "orientations_deg", &[n], &f.orientations_deg)?;
        }
        let fail = |what: &str, e: hdf5_metno::Error| group_error(&path, image, format!("cannot write `{what}`: {e}"));
        if !f.octaves.is_empty() {
            let d = g.new_dataset::<i32>().shape([n]).create("octaves").map_err(|e| fail("octaves", e))?;
            d.write_raw(f.octaves.as_slice()).map_err(|e| fail("octaves", e))?;
        }
        let size = [i64::from(f.image_size[0]), i64::from(f.image_size[1])];
        let d = g.new_dataset::<i64>().shape([2]).create("image_size").map_err(|e| fail("image_size", e))?;
        d.write_raw(size.as_slice()).map_err(|e| fail("image_size", e))?;
        Ok(())
    }

    /// Closes the file and moves it to its name.
    pub fn finish(self) -> Result<PathBuf, Error> {
        self.pending.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn sample(n: usize, dim: usize, seed: u32) -> Features {
        let mut descriptors = Vec::new();
        for i in 0..n {
            let row: Vec<f32> = (0..dim).map(|d| ((i * 7 + d * 3) as u32 ^ seed) as f32 % 11.0 + 0.5).collect();
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            descriptors.extend(row.iter().map(|v| v / norm));
        }
        Features {
            image_size: [64, 48],
            keypoints: (0..n).map(|i| Keypoint { x: i as f32 * 1.5, y: 3.25, scale: 2.0 + i as f32 }).collect(),
            scores: (0..n).map(|i| 1.0 / (1.0 + i as f32)).collect(),
            descriptors,
            dim,
            orientations_deg: (0..n).map(|i| i as f32).collect(),
            octaves: (0..n).map(|i| i as i32 - 1).collect(),
        }
    }

    #[test]
    fn features_round_trip_exactly_under_nested_names() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("features.h5");
        let (a, b) = (sample(5, 4, 1), sample(0, 4, 2));
        let mut w = FeaturesWriter::create(&p).unwrap_or_else(|e| panic!("{e}"));
        w.write("brown/cam3_yaw45/00005.png", &a).unwrap_or_else(|e| panic!("{e}"));
        w.write("yellow/cam0_yaw0/00001.png", &b).unwrap_or_else(|e| panic!("{e}"));
        let again = w.write("brown/cam3_yaw45/00005.png", &a).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(again.contains("written twice"), "{again}");
        w.finish().unwrap_or_else(|e| panic!("{e}"));
        let r = FeaturesFile::open(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.names().unwrap_or_default(), vec!["brown/cam3_yaw45/00005.png", "yellow/cam0_yaw0/00001.png"]);
        assert_eq!(r.read("brown/cam3_yaw45/00005.png").unwrap_or_else(|e| panic!("{e}")), a);
        assert_eq!(r.read("yellow/cam0_yaw0/00001.png").unwrap_or_else(|e| panic!("{e}")), b);
        assert_eq!(r.shape("brown/cam3_yaw45/00005.png").ok(), Some(Shape { count: 5, dim: 4 }));
        let missing = r.read("brown/cam3_yaw45/00006.png").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(missing.contains("group `brown/cam3_yaw45/00006.png`: not in the file"), "{missing}");
        assert!(!r.contains("nothing/here"));
    }

    #[test]
    fn transposed_descriptors_and_bad_shapes_name_the_group() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("bad.h5");
        {
            let f = hdf5_metno::File::create(&p).unwrap_or_else(|e| panic!("{e}"));
            let g = f.create_group("a/x.png").unwrap_or_else(|e| panic!("{e}"));
            write_f32(&p, &g, "a/x.png", "keypoints", &[3, 2], &[0.0; 6]).unwrap_or_else(|e| panic!("{e}"));
            write_f32(&p, &g, "a/x.png", "descriptors", &[3, 4], &[0.5; 12]).unwrap_or_else(|e| panic!("{e}"));
            let g = f.create_group("b.png").unwrap_or_else(|e| panic!("{e}"));
            write_f32(&p, &g, "b.png", "keypoints", &[3, 3], &[0.0; 9]).unwrap_or_else(|e| panic!("{e}"));
        }
        let r = FeaturesFile::open(&p).unwrap_or_else(|e| panic!("{e}"));
        let e = r.read("a/x.png").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("group `a/x.png`") && e.contains("D x N"), "{e}");
        let e = r.shape("b.png").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("group `b.png`") && e.contains("N x 2"), "{e}");
        let e = FeaturesFile::open(&dir.path().join("none.h5")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("none.h5"), "{e}");
    }
}
