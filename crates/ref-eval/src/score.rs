//! Scoring one query-reference pair: mutual nearest neighbours per extractor, the ensemble when
//! there are several, and RANSAC. The score is the inlier count.

use ref_features::Features;
use ref_match::{Correspondence, EnsemblePart, Verification, correspondences, ensemble, match_features, verify};

use crate::{EvalConfig, EvalError};

/// The outcome for one pair.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairResult {
    /// Tentative matches (after the ensemble's selection).
    pub matches: usize,
    /// RANSAC inliers (0 when no model was found).
    pub inliers: u32,
    /// The correspondences RANSAC saw, and its result (kept only when asked for).
    pub correspondences: Vec<Correspondence>,
    pub verification: Option<Verification>,
}

/// Scores a pair. `parts[k]` holds extractor `k`'s features on the query and the reference.
/// One part: MNN then RANSAC. Several: RoRD's ensemble (MNN per extractor, pooled, the
/// `ensemble_keep_fraction` most similar kept) then RANSAC.
pub fn score_pair(
    parts: &[(&Features, &Features)],
    cfg: &EvalConfig,
    keep_details: bool,
) -> Result<PairResult, EvalError> {
    let corr = if parts.len() == 1 {
        let (q, r) = parts[0];
        let m = match_features(q, r, &cfg.matching)?;
        correspondences(&m, q, r)?
    } else {
        let lists = parts.iter().map(|(q, r)| match_features(q, r, &cfg.matching)).collect::<Result<Vec<_>, _>>()?;
        let ep =
            parts.iter().zip(&lists).map(|((q, r), m)| EnsemblePart::new(q, r, m)).collect::<Result<Vec<_>, _>>()?;
        ensemble(&ep, cfg.ensemble_keep_fraction).iter().map(|p| p.correspondence()).collect()
    };
    verified(corr, cfg, keep_details)
}

/// Scores a pair from given matches (a stored matcher's, [`crate::source::MatchStore`])
/// instead of MNN: RANSAC on the matched keypoints.
pub fn score_matches(
    query: &Features,
    reference: &Features,
    matches: &[ref_match::Match],
    cfg: &EvalConfig,
    keep_details: bool,
) -> Result<PairResult, EvalError> {
    let corr = correspondences(matches, query, reference)?;
    verified(corr, cfg, keep_details)
}

/// RANSAC on a pair's correspondences: the inlier count, with the details when asked for.
fn verified(corr: Vec<Correspondence>, cfg: &EvalConfig, keep_details: bool) -> Result<PairResult, EvalError> {
    let v = verify(&corr, &cfg.ransac)?;
    let inliers = v.as_ref().map_or(0, |v| v.inliers.len() as u32);
    let matches = corr.len();
    Ok(if keep_details {
        PairResult { matches, inliers, correspondences: corr, verification: v }
    } else {
        PairResult { matches, inliers, correspondences: Vec::new(), verification: None }
    })
}
