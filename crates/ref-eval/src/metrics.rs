//! From rankings to recall: Recall@N per angle and overall, and recall by geometric overlap.

use std::collections::BTreeMap;

use crate::EvalConfig;

/// One query's retrieval among one candidate set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Retrieval {
    pub query_index: u32,
    /// Yaw of the candidate camera (`None` in the pooled protocol).
    pub yaw_deg: Option<f64>,
    /// The ten best candidates: `(camera, image_index, inliers)`, most inliers first, ties by
    /// lower image_index (then camera).
    pub top: Vec<(String, u32, u32)>,
    /// 1-based rank of the best correct candidate (`None` if no candidate is correct).
    pub first_correct_rank: Option<usize>,
    /// Ground-truth overlap of the top-1 candidate with the query.
    pub top1_overlap: f32,
}

impl Retrieval {
    pub fn correct_at(&self, n: usize) -> bool {
        self.first_correct_rank.is_some_and(|r| r <= n)
    }
}

/// Recall figures for a group of retrievals.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecallRow {
    /// `"0"`, `"15"`, ... or `"mean"` / `"pooled"`.
    pub label: String,
    pub queries: usize,
    /// Recall@N in percent, keyed by N.
    pub recall_at: BTreeMap<usize, f64>,
    /// Percent of top-1 candidates overlapping the query by at least the threshold, keyed by
    /// the threshold as text.
    pub recall_overlap: BTreeMap<String, f64>,
}

/// Ranks candidates: most inliers first, ties by lower image_index then camera name.
pub fn rank(candidates: &mut [(String, u32, u32)]) {
    candidates.sort_by(|a, b| b.2.cmp(&a.2).then(a.1.cmp(&b.1)).then(a.0.cmp(&b.0)));
}

/// A retrieval from ranked candidates.
pub fn retrieval(
    query_index: u32,
    yaw_deg: Option<f64>,
    ranked: &[(String, u32, u32)],
    tolerance: u32,
    overlap_of: impl Fn(&str, u32) -> f32,
) -> Retrieval {
    let first_correct_rank = ranked.iter().position(|c| c.1.abs_diff(query_index) <= tolerance).map(|p| p + 1);
    let top1_overlap = ranked.first().map_or(0.0, |c| overlap_of(&c.0, c.1));
    Retrieval { query_index, yaw_deg, top: ranked.iter().take(10).cloned().collect(), first_correct_rank, top1_overlap }
}

/// Recall over a group.
pub fn recall_row(label: &str, group: &[&Retrieval], cfg: &EvalConfig) -> RecallRow {
    let n = group.len().max(1) as f64;
    let recall_at = cfg
        .recall_at
        .iter()
        .map(|&k| (k, 100.0 * group.iter().filter(|r| r.correct_at(k)).count() as f64 / n))
        .collect();
    let recall_overlap = cfg
        .overlap_thresholds
        .iter()
        .map(|&t| (format!("{t}"), 100.0 * group.iter().filter(|r| r.top1_overlap >= t).count() as f64 / n))
        .collect();
    RecallRow { label: label.into(), queries: group.len(), recall_at, recall_overlap }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranking_ties_and_recall_at_n_is_monotone() {
        let mut c = vec![("c".to_string(), 7, 10), ("c".into(), 3, 10), ("c".into(), 12, 50), ("c".into(), 1, 2)];
        rank(&mut c);
        assert_eq!(c.iter().map(|x| x.1).collect::<Vec<_>>(), vec![12, 3, 7, 1]);
        let r = retrieval(5, Some(0.0), &c, 2, |_, i| if i == 12 { 0.0 } else { 0.5 });
        assert_eq!(r.first_correct_rank, Some(2));
        assert!(!r.correct_at(1) && r.correct_at(2) && r.correct_at(10));
        let cfg = EvalConfig::default();
        let row = recall_row("0", &[&r], &cfg);
        assert_eq!(row.recall_at[&1], 0.0);
        assert_eq!(row.recall_at[&5], 100.0);
        let v: Vec<f64> = row.recall_at.values().copied().collect();
        assert!(v.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(row.recall_overlap["0.1"], 0.0);
    }
}
