//! A COLMAP database (`database.db`) beside the text model: the same cameras, rigs, frames and
//! images under the same ids, with keypoints, descriptors, matches and verified two-view
//! geometries, so COLMAP (`point_triangulator`) and pycolmap (`triangulate_points`) can
//! triangulate the scene on the ground-truth poses, or a user can run their own mapper on it.
//!
//! The tables are COLMAP 4's (pycolmap 4.2), created with its own statements:
//! - `cameras` (`model` is COLMAP's model id: `PINHOLE` 1, `OPENCV` 4, `FULL_OPENCV` 6; `params`
//!   the model's parameters as little-endian f64; `prior_focal_length` 1, the focal length is
//!   known), `rigs` and `rig_sensors` (the reference sensor in `rigs`, every other camera in
//!   `rig_sensors` with `sensor_from_rig` as seven f64 `qw qx qy qz tx ty tz`, NULL when no pose
//!   measured its mount), `frames` and `frame_data` (each image of a pose, `sensor_type` 0 for a
//!   camera), `images` (the image path relative to the dataset root as `name`);
//! - `keypoints`: N x 2 f32 `x y` in COLMAP's pixel convention, the centre of the top-left pixel
//!   at `(0.5, 0.5)`: our pixel-index keypoints plus 0.5;
//! - `descriptors` (SIFT only, `type` 0): N x 128 u8, COLMAP's quantisation of unit
//!   descriptors `min(255, round(512 d))`. Other methods' descriptors (float, signed, other
//!   widths) have no COLMAP form and are left out: COLMAP's matchers cannot use them, its
//!   triangulator does not need them;
//! - `matches`: the mutual nearest neighbours of each pair as `u32` index pairs, and
//!   `two_view_geometries`: the RANSAC inliers of a fundamental matrix (Sampson distance, 4 px,
//!   COLMAP's default `max_error`), `config` 3 (`UNCALIBRATED`) with `F` as nine row-major f64,
//!   or `config` 1 (`DEGENERATE`) and no inliers below [`DatabaseSettings::min_inliers`].
//!   `pair_id = 2147483647 * id1 + id2` with `id1 < id2`, the columns swapped when the pair is
//!   stored the other way.
//!
//! Pairs ([`database_pairs`]): within each trajectory, each camera's images at poses up to
//! `overlap` apart (the views that share most of the ground), and each query image with its
//! ground-truth positives (+-2 image indices) in every camera of its reference rig, the pairs
//! the benchmark retrieves, so query and reference images end up in the same tracks.
//!
//! The file is built under a temporary name in the output folder and renamed into place when
//! complete, like every other output.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::PublishError;
use crate::export::ColmapModel;
use glam::DAffine3;
use ref_dataset_format::{Dataset, FormatError};
use ref_features::Features;
use ref_match::{GeometricModel, MatchConfig, RansacConfig};

/// COLMAP's largest image id plus one, the base of its pair ids.
const PAIR_ID_BASE: i64 = 2_147_483_647;
/// COLMAP's `TwoViewGeometry::ConfigurationType`: too few inliers.
const CONFIG_DEGENERATE: i64 = 1;
/// COLMAP's `TwoViewGeometry::ConfigurationType`: a fundamental matrix.
const CONFIG_UNCALIBRATED: i64 = 3;
/// COLMAP's `SensorType::CAMERA`.
const SENSOR_CAMERA: i64 = 0;
/// COLMAP's `FeatureExtractorType::SIFT`, the type of u8 SIFT descriptors.
const DESCRIPTORS_SIFT: i64 = 0;
/// Pose-index distance of the within-trajectory pairs by default.
pub const DEFAULT_OVERLAP: u32 = 2;

/// How the database's matches are made.
#[derive(Debug, Clone, PartialEq)]
pub struct DatabaseSettings {
    /// Within a trajectory, pair each camera's images up to this many poses apart.
    pub overlap: u32,
    /// Mutual nearest neighbours (no ratio test by default, as the benchmark matches).
    pub matcher: MatchConfig,
    /// The verification: a fundamental matrix by default (4 px Sampson distance, 0.999
    /// confidence, 10,000 iterations: COLMAP's two-view defaults).
    pub ransac: RansacConfig,
    /// Fewer inliers than this and the pair's geometry is stored as degenerate, with none
    /// (COLMAP's `min_num_inliers`, 15).
    pub min_inliers: usize,
    /// Store u8 descriptors (SIFT only: 128-D unit descriptors).
    pub descriptors: bool,
}

impl Default for DatabaseSettings {
    fn default() -> Self {
        DatabaseSettings {
            overlap: DEFAULT_OVERLAP,
            matcher: MatchConfig::default(),
            ransac: RansacConfig {
                threshold_px: 4.0,
                confidence: 0.999,
                max_iterations: 10_000,
                seed: 0,
                local_optimisation: true,
                model: GeometricModel::Fundamental,
                verifier: ref_match::Verifier::LoRansac,
            },
            min_inliers: 15,
            descriptors: false,
        }
    }
}

/// The matches of one image pair and their verified subset.
#[derive(Debug, Clone, PartialEq)]
pub struct PairGeometry {
    /// Image ids, `image1 < image2`.
    pub image1: u32,
    /// The second image.
    pub image2: u32,
    /// Keypoint indices `[in image1, in image2]` of every match.
    pub matches: Vec<[u32; 2]>,
    /// The matches that agree with the fundamental matrix (empty when too few).
    pub inliers: Vec<[u32; 2]>,
    /// The fundamental matrix when verified: `x2ᵀ F x1 = 0`, row-major, for our pixel-index
    /// keypoints (the database stores it for COLMAP's, [`to_colmap_fundamental`]).
    pub fundamental: Option<[f64; 9]>,
}

/// A fundamental matrix fitted to pixel-index points, for points with 0.5 added (COLMAP's
/// keypoints): `F' = Tᵀ F T` with `T` the shift by -0.5.
pub fn to_colmap_fundamental(f: &[f64; 9]) -> [f64; 9] {
    // x = x' - 0.5 (both images): x'ᵀ_2 (Tᵀ F T) x'_1 with T = [[1,0,-0.5],[0,1,-0.5],[0,0,1]].
    let t = [1.0, 0.0, -0.5, 0.0, 1.0, -0.5, 0.0, 0.0, 1.0];
    let mul = |a: &[f64; 9], b: &[f64; 9]| {
        let mut c = [0.0; 9];
        for r in 0..3 {
            for k in 0..3 {
                c[3 * r + k] = (0..3).map(|j| a[3 * r + j] * b[3 * j + k]).sum();
            }
        }
        c
    };
    let tt = [t[0], t[3], t[6], t[1], t[4], t[7], t[2], t[5], t[8]];
    mul(&mul(&tt, f), &t)
}

/// The image pairs to match (see the module docs), each `(smaller id, larger id)`, sorted,
/// without repeats. Query pairs need the query and its reference both in the model.
pub fn database_pairs(ds: &Dataset, model: &ColmapModel, overlap: u32) -> Vec<(u32, u32)> {
    let mut pairs = BTreeSet::new();
    let mut add = |a: u32, b: u32| {
        if a != b {
            pairs.insert((a.min(b), a.max(b)));
        }
    };
    let mut by_camera: BTreeMap<(usize, usize), Vec<(u32, u32)>> = BTreeMap::new();
    for i in &model.images {
        by_camera.entry((i.trajectory, i.camera_index)).or_default().push((i.pose_index, i.id));
    }
    for views in by_camera.values_mut() {
        views.sort_unstable();
        for (k, (pose, id)) in views.iter().enumerate() {
            for (other_pose, other) in &views[k + 1..] {
                if other_pose - pose > overlap {
                    break;
                }
                add(*id, *other);
            }
        }
    }
    let ids: BTreeMap<&str, &crate::export::ModelImage> = model.images.iter().map(|i| (i.name.as_str(), i)).collect();
    for (q, r) in ds.query_pairs() {
        for qv in q.views.iter().filter(|v| v.camera_index == 0) {
            let Some(qi) = ids.get(qv.image.as_str()) else { continue };
            for rv in r.views.iter().filter(|v| v.image_index.abs_diff(qv.image_index) <= 2) {
                if let Some(ri) = ids.get(rv.image.as_str()) {
                    add(qi.id, ri.id);
                }
            }
        }
    }
    pairs.into_iter().collect()
}

/// Matches two images' features (mutual nearest neighbours) and verifies the matches with a
/// fundamental matrix. `a` belongs to `image1`, `b` to `image2`.
pub fn match_pair(
    image1: u32,
    image2: u32,
    a: &Features,
    b: &Features,
    settings: &DatabaseSettings,
) -> Result<PairGeometry, PublishError> {
    let invalid = |e: ref_match::Error| PublishError::Invalid {
        what: format!("images {image1} and {image2}"),
        problem: format!("cannot be matched: {e}"),
    };
    let found = ref_match::match_features(a, b, &settings.matcher).map_err(invalid)?;
    let matches: Vec<[u32; 2]> = found.iter().map(|m| [m.query, m.reference]).collect();
    let points = ref_match::correspondences(&found, a, b).map_err(invalid)?;
    let verified = ref_match::verify(&points, &settings.ransac).map_err(invalid)?;
    let (inliers, fundamental) = match verified {
        Some(v) if v.inliers.len() >= settings.min_inliers => {
            (v.inliers.iter().map(|&k| matches[k as usize]).collect(), Some(v.model))
        }
        _ => (Vec::new(), None),
    };
    Ok(PairGeometry { image1, image2, matches, inliers, fundamental })
}

/// COLMAP's keypoints of one image: `x y` plus 0.5 (see the module docs).
pub fn colmap_keypoints(f: &Features) -> Vec<[f32; 2]> {
    f.keypoints.iter().map(|k| [k.x + 0.5, k.y + 0.5]).collect()
}

/// COLMAP's u8 SIFT descriptors of unit descriptors: `min(255, round(512 d))`, N x D row-major.
pub fn colmap_descriptors(f: &Features) -> Vec<u8> {
    f.descriptors.iter().map(|&d| (512.0 * d).round().clamp(0.0, 255.0) as u8).collect()
}

/// What the database stores for one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DatabaseImage {
    /// COLMAP keypoints ([`colmap_keypoints`]).
    pub keypoints: Vec<[f32; 2]>,
    /// u8 descriptors, `keypoints.len()` rows of `width` ([`colmap_descriptors`]), if stored.
    pub descriptors: Option<(usize, Vec<u8>)>,
}

/// A database file's counts, for reports.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct DatabaseReport {
    /// The file.
    pub path: PathBuf,
    /// Images with keypoints.
    pub images: usize,
    /// Keypoints in all images.
    pub keypoints: usize,
    /// Pairs with matches stored.
    pub pairs: usize,
    /// Matches in all pairs.
    pub matches: usize,
    /// Pairs verified (at least `min_inliers` inliers).
    pub verified_pairs: usize,
    /// Inliers in all verified pairs.
    pub inliers: usize,
}

/// COLMAP 4.0's table definitions (what pycolmap 4.2.1's `Database.open` creates).
const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS rigs   (rig_id               INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    ref_sensor_id        INTEGER                             NOT NULL,    ref_sensor_type      INTEGER                             NOT NULL);
CREATE UNIQUE INDEX IF NOT EXISTS rig_ref_sensor_assignment ON    rigs(ref_sensor_id, ref_sensor_type);
CREATE TABLE IF NOT EXISTS rig_sensors   (rig_id               INTEGER                             NOT NULL,    sensor_id            INTEGER                             NOT NULL,    sensor_type          INTEGER                             NOT NULL,    sensor_from_rig      BLOB,FOREIGN KEY(rig_id) REFERENCES rigs(rig_id) ON DELETE CASCADE);
CREATE UNIQUE INDEX IF NOT EXISTS rig_sensor_assignment ON    rig_sensors(sensor_id, sensor_type);
CREATE TABLE IF NOT EXISTS cameras   (camera_id            INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    model                INTEGER                             NOT NULL,    width                INTEGER                             NOT NULL,    height               INTEGER                             NOT NULL,    params               BLOB,    prior_focal_length   INTEGER                             NOT NULL);
CREATE TABLE IF NOT EXISTS frames   (frame_id             INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    rig_id               INTEGER                             NOT NULL,    FOREIGN KEY(rig_id) REFERENCES rigs(rig_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS frame_data   (frame_id             INTEGER                             NOT NULL,    data_id              INTEGER                             NOT NULL,    sensor_id            INTEGER                             NOT NULL,    sensor_type          INTEGER                             NOT NULL,    FOREIGN KEY(frame_id) REFERENCES frames(frame_id) ON DELETE CASCADE);
CREATE UNIQUE INDEX IF NOT EXISTS frame_sensor_assignment ON    frame_data(data_id, sensor_type);
CREATE TABLE IF NOT EXISTS images   (image_id   INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    name       TEXT                                NOT NULL UNIQUE,    camera_id  INTEGER                             NOT NULL,    CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),    FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS pose_priors   (pose_prior_id              INTEGER  PRIMARY KEY  NOT NULL,    corr_data_id               INTEGER               NOT NULL,    corr_sensor_id             INTEGER               NOT NULL,    corr_sensor_type           INTEGER               NOT NULL,    position                   BLOB,    position_covariance        BLOB,    gravity                    BLOB,    coordinate_system          INTEGER               NOT NULL);
CREATE UNIQUE INDEX IF NOT EXISTS pose_prior_data_assignment ON    pose_priors(corr_data_id, corr_sensor_id, corr_sensor_type);
CREATE TABLE IF NOT EXISTS keypoints   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,    FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors   (image_id      INTEGER  PRIMARY KEY  NOT NULL,    type          INTEGER               NOT NULL,    rows          INTEGER               NOT NULL,    cols          INTEGER               NOT NULL,    data          BLOB,    FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB,    config   INTEGER               NOT NULL,    F        BLOB,    E        BLOB,    H        BLOB,    qvec     BLOB,    tvec     BLOB,    camera1  BLOB,    camera2  BLOB);
";

/// A row count as SQLite's integer (counts of things held in memory fit).
fn count(n: usize) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

fn f64_blob(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn u32_blob(rows: &[[u32; 2]]) -> Vec<u8> {
    rows.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

/// `qw qx qy qz tx ty tz` (qw >= 0) as COLMAP stores a `Rigid3d`.
fn rigid_blob(a: &DAffine3) -> Vec<u8> {
    f64_blob(&crate::export::colmap_rigid(a))
}

/// Writes `path` (a new COLMAP database, replacing any file there) with the model's cameras,
/// rigs, frames and images under the model's ids, the images' features (by image id) and the
/// pairs' matches and geometries.
pub fn write_database(
    path: &Path,
    model: &ColmapModel,
    features: &BTreeMap<u32, DatabaseImage>,
    pairs: &[PairGeometry],
) -> Result<DatabaseReport, PublishError> {
    let file = ref_dataset_format::AtomicFile::create(path)?;
    let fail = |e: rusqlite::Error| {
        PublishError::Format(FormatError::Write { path: path.to_owned(), problem: format!("cannot write: {e}") })
    };
    let mut report = DatabaseReport { path: path.to_owned(), ..DatabaseReport::default() };
    {
        let mut db = rusqlite::Connection::open(file.temporary()).map_err(fail)?;
        // A new file built in one transaction: the journal can stay in memory, and nothing is
        // synced until the whole file is (by the rename below).
        db.execute_batch("PRAGMA journal_mode = MEMORY; PRAGMA synchronous = OFF;").map_err(fail)?;
        db.execute_batch(SCHEMA).map_err(fail)?;
        let tx = db.transaction().map_err(fail)?;
        {
            let mut camera = tx
                .prepare("INSERT INTO cameras (camera_id, model, width, height, params, prior_focal_length) VALUES (?1, ?2, ?3, ?4, ?5, 1)")
                .map_err(fail)?;
            for c in &model.cameras {
                let (_, id, params) = c.colmap();
                camera
                    .execute(rusqlite::params![c.id, id, c.camera.width, c.camera.height, f64_blob(&params)])
                    .map_err(fail)?;
            }
            let mut rig = tx
                .prepare("INSERT INTO rigs (rig_id, ref_sensor_id, ref_sensor_type) VALUES (?1, ?2, ?3)")
                .map_err(fail)?;
            let mut sensor = tx
                .prepare(
                    "INSERT INTO rig_sensors (rig_id, sensor_id, sensor_type, sensor_from_rig) VALUES (?1, ?2, ?3, ?4)",
                )
                .map_err(fail)?;
            for r in &model.rigs {
                rig.execute(rusqlite::params![r.id, r.ref_camera_id, SENSOR_CAMERA]).map_err(fail)?;
                for (id, mount) in &r.sensors {
                    sensor
                        .execute(rusqlite::params![r.id, id, SENSOR_CAMERA, mount.as_ref().map(rigid_blob)])
                        .map_err(fail)?;
                }
            }
            let mut image =
                tx.prepare("INSERT INTO images (image_id, name, camera_id) VALUES (?1, ?2, ?3)").map_err(fail)?;
            for i in &model.images {
                image.execute(rusqlite::params![i.id, i.name, i.camera_id]).map_err(fail)?;
            }
            let mut frame = tx.prepare("INSERT INTO frames (frame_id, rig_id) VALUES (?1, ?2)").map_err(fail)?;
            let mut data = tx
                .prepare("INSERT INTO frame_data (frame_id, data_id, sensor_id, sensor_type) VALUES (?1, ?2, ?3, ?4)")
                .map_err(fail)?;
            for f in &model.frames {
                frame.execute(rusqlite::params![f.id, f.rig_id]).map_err(fail)?;
                for (camera, image) in &f.data {
                    data.execute(rusqlite::params![f.id, image, camera, SENSOR_CAMERA]).map_err(fail)?;
                }
            }
            let mut keypoints = tx
                .prepare("INSERT INTO keypoints (image_id, rows, cols, data) VALUES (?1, ?2, 2, ?3)")
                .map_err(fail)?;
            let mut descriptors = tx
                .prepare("INSERT INTO descriptors (image_id, type, rows, cols, data) VALUES (?1, ?2, ?3, ?4, ?5)")
                .map_err(fail)?;
            for (id, f) in features {
                let blob: Vec<u8> = f.keypoints.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
                keypoints.execute(rusqlite::params![id, count(f.keypoints.len()), blob]).map_err(fail)?;
                if let Some((width, d)) = &f.descriptors {
                    descriptors
                        .execute(rusqlite::params![id, DESCRIPTORS_SIFT, count(f.keypoints.len()), count(*width), d])
                        .map_err(fail)?;
                }
                report.images += 1;
                report.keypoints += f.keypoints.len();
            }
            let mut matches =
                tx.prepare("INSERT INTO matches (pair_id, rows, cols, data) VALUES (?1, ?2, 2, ?3)").map_err(fail)?;
            let mut geometry = tx
                .prepare("INSERT INTO two_view_geometries (pair_id, rows, cols, data, config, F) VALUES (?1, ?2, 2, ?3, ?4, ?5)")
                .map_err(fail)?;
            for p in pairs {
                // Stored with the smaller id first (COLMAP's pair id), the columns swapped.
                let (a, b, swap) =
                    if p.image1 < p.image2 { (p.image1, p.image2, false) } else { (p.image2, p.image1, true) };
                let order = |rows: &[[u32; 2]]| -> Vec<[u32; 2]> {
                    rows.iter().map(|&[x, y]| if swap { [y, x] } else { [x, y] }).collect()
                };
                let pair_id = PAIR_ID_BASE * i64::from(a) + i64::from(b);
                matches
                    .execute(rusqlite::params![pair_id, count(p.matches.len()), u32_blob(&order(&p.matches))])
                    .map_err(fail)?;
                let config = if p.fundamental.is_some() { CONFIG_UNCALIBRATED } else { CONFIG_DEGENERATE };
                let f = p.fundamental.map(|f| {
                    let f = to_colmap_fundamental(&f);
                    // Stored as image a to image b: transposed when the pair was swapped.
                    let f = if swap { [f[0], f[3], f[6], f[1], f[4], f[7], f[2], f[5], f[8]] } else { f };
                    f64_blob(&f)
                });
                geometry
                    .execute(rusqlite::params![
                        pair_id,
                        count(p.inliers.len()),
                        u32_blob(&order(&p.inliers)),
                        config,
                        f
                    ])
                    .map_err(fail)?;
                report.pairs += 1;
                report.matches += p.matches.len();
                if p.fundamental.is_some() {
                    report.verified_pairs += 1;
                    report.inliers += p.inliers.len();
                }
            }
        }
        tx.commit().map_err(fail)?;
        db.close().map_err(|(_, e)| fail(e))?;
    }
    file.commit()?;
    Ok(report)
}

/// Matches and verifies every pair (in parallel; the result is in the pairs' order, the same
/// for any thread count), calling `done` after each. Every image of a pair must have features.
pub fn match_pairs(
    pairs: &[(u32, u32)],
    features: &BTreeMap<u32, Features>,
    settings: &DatabaseSettings,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<PairGeometry>, PublishError> {
    use rayon::prelude::*;
    let get = |id: u32| {
        features.get(&id).ok_or_else(|| PublishError::Invalid {
            what: format!("image {id}"),
            problem: "has no features to match".into(),
        })
    };
    pairs
        .par_iter()
        .map(|&(a, b)| {
            let r = match_pair(a, b, get(a)?, get(b)?, settings);
            done();
            r
        })
        .collect()
}

/// What the database stores of each image's features: COLMAP keypoints, and u8 descriptors
/// with `descriptors` (128-D SIFT descriptors only; others are refused).
pub fn database_images(
    features: &BTreeMap<u32, Features>,
    descriptors: bool,
) -> Result<BTreeMap<u32, DatabaseImage>, PublishError> {
    features
        .iter()
        .map(|(&id, f)| {
            let d = match descriptors {
                false => None,
                true if f.dim == 128 => Some((128, colmap_descriptors(f))),
                true => {
                    return Err(PublishError::Invalid {
                        what: format!("image {id}"),
                        problem: format!("{}-D descriptors have no COLMAP form (SIFT's 128-D only)", f.dim),
                    });
                }
            };
            Ok((id, DatabaseImage { keypoints: colmap_keypoints(f), descriptors: d }))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::{ModelCamera, ModelImage};

    fn apply(f: &[f64; 9], a: [f64; 2], b: [f64; 2]) -> f64 {
        let fa = [f[0] * a[0] + f[1] * a[1] + f[2], f[3] * a[0] + f[4] * a[1] + f[5], f[6] * a[0] + f[7] * a[1] + f[8]];
        b[0] * fa[0] + b[1] * fa[1] + fa[2]
    }

    #[test]
    fn the_fundamental_matrix_moves_with_the_half_pixel() {
        // A pure translation along x: F = [t]x with t = (1, 0, 0): points on the same row match.
        let f = [0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0];
        let (a, b) = ([10.0, 20.0], [35.0, 20.0]);
        assert!(apply(&f, a, b).abs() < 1e-12);
        let g = to_colmap_fundamental(&f);
        assert!(apply(&g, [10.5, 20.5], [35.5, 20.5]).abs() < 1e-12);
        // A general F: x2ᵀ F x1 is preserved under the shift.
        let f = [0.1, -0.3, 2.0, 0.7, 0.05, -1.0, -0.4, 1.2, 0.3];
        let (a, b) = ([3.0, 7.0], [11.0, -2.0]);
        let g = to_colmap_fundamental(&f);
        assert!((apply(&f, a, b) - apply(&g, [3.5, 7.5], [11.5, -1.5])).abs() < 1e-12);
        // Negative control: the unshifted matrix does not fit the shifted points.
        assert!((apply(&f, a, b) - apply(&f, [3.5, 7.5], [11.5, -1.5])).abs() > 1e-3);
    }

    #[test]
    fn a_pair_stored_the_other_way_is_swapped_to_colmaps_pair_id() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let camera = ref_raster::Camera::pinhole(8, 6, 10.0, DAffine3::IDENTITY);
        let image = |id: u32| ModelImage {
            id,
            name: format!("x/{id}.png"),
            camera_id: 1,
            cam_from_world: DAffine3::IDENTITY,
            trajectory: 0,
            camera_index: 0,
            pose_index: id,
            image_index: id,
        };
        let model = ColmapModel {
            cameras: vec![ModelCamera { id: 1, camera, lens: None }],
            images: vec![image(1), image(2)],
            ..ColmapModel::default()
        };
        let features: BTreeMap<u32, DatabaseImage> = [1, 2]
            .into_iter()
            .map(|id| (id, DatabaseImage { keypoints: vec![[0.5, 0.5]; 3], descriptors: None }))
            .collect();
        let f = [0.1, -0.3, 2.0, 0.7, 0.05, -1.0, -0.4, 1.2, 0.3];
        let pair = PairGeometry {
            image1: 2,
            image2: 1,
            matches: vec![[0, 1], [2, 0]],
            inliers: vec![[0, 1]; 15],
            fundamental: Some(f),
        };
        let path = dir.path().join("database.db");
        let report = write_database(&path, &model, &features, &[pair]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((report.images, report.keypoints, report.pairs, report.verified_pairs), (2, 6, 1, 1));
        let db = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let (pair_id, data): (i64, Vec<u8>) = db
            .query_row("SELECT pair_id, data FROM matches", [], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(pair_id, PAIR_ID_BASE + 2, "ids 1 < 2");
        assert_eq!(data, u32_blob(&[[1, 0], [0, 2]]), "columns swapped");
        let (config, blob): (i64, Vec<u8>) = db
            .query_row("SELECT config, F FROM two_view_geometries", [], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(config, CONFIG_UNCALIBRATED);
        let stored: Vec<f64> =
            blob.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        // Image 1 to image 2 now: the transpose of the COLMAP-shifted matrix.
        let g = to_colmap_fundamental(&f);
        let t = [g[0], g[3], g[6], g[1], g[4], g[7], g[2], g[5], g[8]];
        assert_eq!(stored, t.to_vec());
        // Nothing else is left beside the database (the temporary was renamed).
        let names: Vec<_> =
            std::fs::read_dir(dir.path()).into_iter().flatten().flatten().map(|e| e.file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("database.db")]);
    }
}
