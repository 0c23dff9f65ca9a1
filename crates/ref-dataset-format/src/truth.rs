//! `<query>/ground_truth.json`: for every query its true reference, the +-tolerance positive
//! set and the geometric overlap with the reference images (computed by `ref-capture`).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

use crate::FormatError;

/// The `format` of the file.
pub const FORMAT: &str = "ref-dataset.ground-truth/1";

/// How overlaps are measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OverlapConfig {
    /// Grid step over the query image, pixels.
    pub stride_px: u32,
    /// Depth agreement, metres, added to the relative part.
    pub abs_tolerance_m: f64,
    /// Depth agreement as a fraction of the depth.
    pub rel_tolerance: f64,
    /// Overlaps below this fraction are not listed.
    pub min_fraction: f64,
    /// The +- index tolerance of the positive set.
    pub index_tolerance: u32,
}

impl Default for OverlapConfig {
    fn default() -> Self {
        OverlapConfig {
            stride_px: 8,
            abs_tolerance_m: 0.25,
            rel_tolerance: 0.005,
            min_fraction: 0.01,
            index_tolerance: 2,
        }
    }
}

/// One query's ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QueryTruth {
    /// The query's image_index.
    pub image_index: u32,
    /// Its pose index along the query trajectory.
    pub pose_index: u32,
    /// Index of the reference pose with the nearest camera centre.
    pub true_reference: u32,
    /// Distance to it in 3D, metres.
    pub distance_m: f64,
    /// Horizontal distance to it, metres.
    pub ground_distance_m: f64,
    /// Heading of the query minus heading of the true reference, degrees in (-180, 180].
    pub heading_difference_deg: f64,
    /// Reference indices within the index tolerance of the true one.
    pub positives: Vec<u32>,
    /// Per reference camera: `[reference image_index, overlap fraction]`, by index, only
    /// overlaps of at least `min_fraction`.
    pub overlap: BTreeMap<String, Vec<(u32, f32)>>,
}

/// The file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// [`FORMAT`] (absent in files of dataset layout 1).
    #[serde(default)]
    pub format: String,
    /// Query trajectory.
    pub query: String,
    /// Reference trajectory.
    pub reference: String,
    /// Query camera whose images are the queries.
    pub query_camera: String,
    /// Reference poses.
    pub reference_poses: u32,
    /// How overlaps were measured (absent when the dataset has no depth).
    pub overlap_config: Option<OverlapConfig>,
    /// What the fields mean.
    pub description: String,
    /// Every query.
    pub queries: Vec<QueryTruth>,
}

/// What the fields mean, as written into every file.
pub const DESCRIPTION: &str = "true_reference: reference pose with the nearest camera centre; positives: \
                               true_reference +- index_tolerance; overlap[camera]: [reference image_index, fraction \
                               of the query's non-sky pixels (grid of stride_px) that the reference image sees, \
                               unoccluded within abs_tolerance_m + rel_tolerance * depth], for fractions >= \
                               min_fraction";

impl GroundTruth {
    /// The file's bytes.
    pub fn to_json(&self) -> Result<Vec<u8>, FormatError> {
        serde_json::to_vec_pretty(self).map_err(|e| FormatError::invalid("ground truth", e.to_string()))
    }

    /// Reads a ground-truth file.
    pub fn read(path: &Path) -> Result<GroundTruth, FormatError> {
        let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| FormatError::io(path, e))?;
        let gt: GroundTruth = serde_json::from_str(&text)
            .map_err(|e| FormatError::damaged(path, format!("not a ground-truth file: {e}")))?;
        if !gt.format.is_empty() && gt.format != FORMAT {
            return Err(FormatError::damaged(path, format!("format `{}`; this build reads {FORMAT}", gt.format)));
        }
        Ok(gt)
    }
}
