//! The ensemble of several extractors' matches on one image pair, as RoRD evaluates its
//! RoRD + D2-Net ensemble (`getPerspKeypoints2` in `lib/extractMatchTop.py` of
//! UditSinghParihar/RoRD), generalised to any number of extractors:
//!
//! 1. each extractor's mutual nearest neighbours with their cosine similarities
//!    (RoRD's `mnn_matcher_scorer`, our [`crate::mutual_nearest_neighbours`]);
//! 2. the lists are pooled and the `floor(keep_fraction * pooled)` most similar matches kept
//!    (RoRD: `torch.topk(full_dist, len(full_dist) // 2)`, so `keep_fraction = 0.5`);
//! 3. each kept match is mapped back to its own extractor's keypoints, and the union goes to
//!    RANSAC ([`crate::verify`] on [`PooledMatch::correspondence`]).
//!
//! RoRD's `topk` leaves the order of equal similarities unspecified; here ties are broken by
//! extractor index, then query index, so the result is deterministic. The output keeps RoRD's
//! concatenation order: all kept matches of extractor 0 (most similar first), then extractor 1's,
//! and so on.

use crate::{Correspondence, Error, Match};
use ref_features::Features;
use serde::{Deserialize, Serialize};

/// One extractor's contribution: its features on the query and reference images and its
/// matches between them.
#[derive(Debug, Clone, Copy)]
pub struct EnsemblePart<'a> {
    query: &'a Features,
    reference: &'a Features,
    matches: &'a [Match],
}

impl<'a> EnsemblePart<'a> {
    /// Checks that every match names keypoints the features have.
    pub fn new(query: &'a Features, reference: &'a Features, matches: &'a [Match]) -> Result<Self, Error> {
        for (index, m) in matches.iter().enumerate() {
            for (side, k, f) in [("query", m.query, query), ("reference", m.reference, reference)] {
                if k as usize >= f.keypoints.len() {
                    return Err(Error::MatchIndex { index, side, keypoint: k, count: f.keypoints.len() });
                }
            }
        }
        Ok(EnsemblePart { query, reference, matches })
    }
}

/// A match kept by the ensemble, with the keypoint coordinates it connects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PooledMatch {
    /// Index of the part (extractor) it comes from.
    pub model: u16,
    /// The match, in that extractor's keypoint indices.
    pub m: Match,
    /// Query keypoint `[x, y]`.
    pub a: [f64; 2],
    /// Reference keypoint `[x, y]`.
    pub b: [f64; 2],
}

impl PooledMatch {
    /// The correspondence RANSAC takes.
    pub fn correspondence(&self) -> Correspondence {
        Correspondence { a: self.a, b: self.b }
    }
}

/// Pools the parts' matches, keeps the `floor(keep_fraction * total)` most similar (ties: lower
/// part index, then lower query index) and maps them to coordinates; grouped by part in part
/// order, most similar first within a part. `keep_fraction` is clamped to `[0, 1]` (NaN keeps
/// nothing); RoRD uses 0.5.
///
/// # Panics
/// With more than 65536 parts (the part index is a `u16`).
pub fn ensemble(parts: &[EnsemblePart<'_>], keep_fraction: f64) -> Vec<PooledMatch> {
    assert!(parts.len() <= usize::from(u16::MAX) + 1, "at most 65536 ensemble parts");
    let mut pooled: Vec<(u16, Match)> =
        parts.iter().enumerate().flat_map(|(k, p)| p.matches.iter().map(move |&m| (k as u16, m))).collect();
    pooled
        .sort_by(|x, y| y.1.similarity.total_cmp(&x.1.similarity).then(x.0.cmp(&y.0)).then(x.1.query.cmp(&y.1.query)));
    let fraction = if keep_fraction.is_nan() { 0.0 } else { keep_fraction.clamp(0.0, 1.0) };
    // Exact for any realistic count (< 2^53).
    let keep = ((pooled.len() as f64) * fraction).floor() as usize;
    pooled.truncate(keep.min(pooled.len()));
    // Stable: within a part, the similarity order stays.
    pooled.sort_by_key(|&(k, _)| k);
    pooled
        .into_iter()
        .map(|(k, m)| {
            let p = &parts[usize::from(k)];
            // Indices were checked by EnsemblePart::new.
            let (qa, rb) = (p.query.keypoints[m.query as usize], p.reference.keypoints[m.reference as usize]);
            PooledMatch { model: k, m, a: [f64::from(qa.x), f64::from(qa.y)], b: [f64::from(rb.x), f64::from(rb.y)] }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ref_features::Keypoint;

    fn features(xs: &[f32]) -> Features {
        Features {
            image_size: [100, 100],
            keypoints: xs.iter().map(|&x| Keypoint { x, y: x + 0.5, scale: 1.0 }).collect(),
            scores: vec![1.0; xs.len()],
            descriptors: vec![1.0; xs.len()],
            dim: 1,
            orientations_deg: Vec::new(),
            octaves: Vec::new(),
        }
    }

    fn m(query: u32, reference: u32, similarity: f32) -> Match {
        Match { query, reference, similarity }
    }

    #[test]
    fn keeps_the_most_similar_half_grouped_by_part() {
        let (q0, r0) = (features(&[0.0, 1.0, 2.0]), features(&[10.0, 11.0, 12.0]));
        let (q1, r1) = (features(&[20.0, 21.0]), features(&[30.0, 31.0]));
        let l0 = [m(0, 2, 0.5), m(1, 0, 0.9), m(2, 1, 0.7)];
        let l1 = [m(0, 1, 0.8), m(1, 0, 0.6)];
        let parts = [
            EnsemblePart::new(&q0, &r0, &l0).unwrap_or_else(|e| panic!("{e}")),
            EnsemblePart::new(&q1, &r1, &l1).unwrap_or_else(|e| panic!("{e}")),
        ];
        // 5 pooled, keep 2: 0.9 (part 0) and 0.8 (part 1).
        let kept = ensemble(&parts, 0.5);
        assert_eq!(kept.len(), 2);
        assert_eq!((kept[0].model, kept[0].m), (0, l0[1]));
        assert_eq!((kept[0].a, kept[0].b), ([1.0, 1.5], [10.0, 10.5]));
        assert_eq!((kept[1].model, kept[1].m), (1, l1[0]));
        assert_eq!((kept[1].a, kept[1].b), ([20.0, 20.5], [31.0, 31.5]));
        // All of them: part 0 first, most similar first within it.
        let all: Vec<(u16, f32)> = ensemble(&parts, 1.0).iter().map(|p| (p.model, p.m.similarity)).collect();
        assert_eq!(all, vec![(0, 0.9), (0, 0.7), (0, 0.5), (1, 0.8), (1, 0.6)]);
        assert!(ensemble(&parts, 0.0).is_empty());
        assert!(ensemble(&parts, f64::NAN).is_empty());
        assert_eq!(ensemble(&parts, 7.0).len(), 5);
    }

    #[test]
    fn ties_break_by_part_then_query() {
        let (q, r) = (features(&[0.0, 1.0, 2.0]), features(&[0.0, 1.0, 2.0]));
        let l0 = [m(2, 0, 0.5), m(1, 1, 0.5)];
        let l1 = [m(0, 2, 0.5)];
        let parts = [
            EnsemblePart::new(&q, &r, &l0).unwrap_or_else(|e| panic!("{e}")),
            EnsemblePart::new(&q, &r, &l1).unwrap_or_else(|e| panic!("{e}")),
        ];
        let kept: Vec<(u16, u32)> = ensemble(&parts, 0.67).iter().map(|p| (p.model, p.m.query)).collect();
        assert_eq!(kept, vec![(0, 1), (0, 2)]);
    }

    #[test]
    fn out_of_range_matches_are_an_error() {
        let (q, r) = (features(&[0.0]), features(&[0.0, 1.0]));
        assert!(EnsemblePart::new(&q, &r, &[m(0, 2, 1.0)]).is_err());
        assert!(EnsemblePart::new(&q, &r, &[m(1, 0, 1.0)]).is_err());
        assert!(EnsemblePart::new(&q, &r, &[m(0, 1, 1.0)]).is_ok());
    }
}
