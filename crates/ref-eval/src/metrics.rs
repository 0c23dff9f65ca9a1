//! From rankings to recall: Recall@N per angle and overall, recall by geometric overlap and
//! recall within ground distances, each with its 95 % confidence interval ([`crate::interval`]).
//!
//! Intervals: a group of one angle (or the pooled protocol's one group) has one retrieval per
//! query, and the queries are independent trials: the Wilson score interval. The `mean` row
//! pools every query at every angle, and a query's retrievals at different angles are not
//! independent (the same place, the same image): its interval is a percentile bootstrap over
//! queries (each resample draws the queries with replacement and keeps all of a drawn query's
//! angles; `bootstrap_resamples`, `bootstrap_seed`), widened to at least the Wilson interval
//! of the pooled count, since a percentile bootstrap collapses to a point when every query
//! has the same outcome.

use std::collections::BTreeMap;

use crate::EvalConfig;
use crate::interval::{Interval, Z_95, cluster_bootstrap, wilson};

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
    /// Ground distance (x/z of the Y-up world) in metres from the query camera's centre to the
    /// top-1 candidate camera's centre (`None` in files written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top1_ground_distance_m: Option<f64>,
    /// Per ground distance threshold (metres, as text: `"10"`), the 1-based rank of the best
    /// candidate whose camera centre is within it of the query camera's; absent when none is.
    #[serde(default)]
    pub first_within_m_rank: BTreeMap<String, usize>,
}

impl Retrieval {
    pub fn correct_at(&self, n: usize) -> bool {
        self.first_correct_rank.is_some_and(|r| r <= n)
    }

    /// One of the `n` best candidates is within the ground distance keyed `key`.
    pub fn within_at(&self, key: &str, n: usize) -> bool {
        self.first_within_m_rank.get(key).is_some_and(|&r| r <= n)
    }
}

/// The key of a ground distance threshold in maps and file columns: `10.0` is `"10"`, `12.5`
/// is `"12.5"` (the same text as the overlap thresholds' keys).
pub fn threshold_key(t_m: f64) -> String {
    format!("{t_m}")
}

/// Recall figures for a group of retrievals. Recalls and interval bounds are in percent.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecallRow {
    /// `"0"`, `"15"`, ... or `"mean"` / `"pooled"`.
    pub label: String,
    /// Retrievals in the group (queries, or queries x angles for `mean`).
    pub queries: usize,
    /// Recall@N in percent, keyed by N.
    pub recall_at: BTreeMap<usize, f64>,
    /// Percent of top-1 candidates overlapping the query by at least the threshold, keyed by
    /// the threshold as text.
    pub recall_overlap: BTreeMap<String, f64>,
    /// How the intervals of this row were computed (empty in files written before them).
    #[serde(default)]
    pub ci95_method: String,
    /// 95 % interval of each `recall_at`.
    #[serde(default)]
    pub recall_at_ci95: BTreeMap<usize, Interval>,
    /// 95 % interval of each `recall_overlap`.
    #[serde(default)]
    pub recall_overlap_ci95: BTreeMap<String, Interval>,
    /// Percent of queries with one of the N best candidates' cameras within the ground
    /// distance of the query camera: keyed by the distance in metres as text, then by N.
    #[serde(default)]
    pub recall_within_m: BTreeMap<String, BTreeMap<usize, f64>>,
    /// 95 % interval of each `recall_within_m`.
    #[serde(default)]
    pub recall_within_m_ci95: BTreeMap<String, BTreeMap<usize, Interval>>,
}

/// Ranks candidates: most inliers first, ties by lower image_index then camera name.
pub fn rank(candidates: &mut [(String, u32, u32)]) {
    candidates.sort_by(|a, b| b.2.cmp(&a.2).then(a.1.cmp(&b.1)).then(a.0.cmp(&b.0)));
}

/// A retrieval from ranked candidates. `overlap_of(camera, image_index)` is a candidate's
/// ground-truth overlap with the query, `ground_distance_m(camera, image_index)` the ground
/// distance from the query camera to the candidate's camera (`None` when unknown: never
/// within a threshold).
pub fn retrieval(
    query_index: u32,
    yaw_deg: Option<f64>,
    ranked: &[(String, u32, u32)],
    cfg: &EvalConfig,
    overlap_of: impl Fn(&str, u32) -> f32,
    ground_distance_m: impl Fn(&str, u32) -> Option<f64>,
) -> Retrieval {
    let first_correct_rank =
        ranked.iter().position(|c| c.1.abs_diff(query_index) <= cfg.index_tolerance).map(|p| p + 1);
    let top1_overlap = ranked.first().map_or(0.0, |c| overlap_of(&c.0, c.1));
    let distances: Vec<Option<f64>> = ranked.iter().map(|c| ground_distance_m(&c.0, c.1)).collect();
    let first_within_m_rank = cfg
        .distance_thresholds_m
        .iter()
        .filter_map(|&t| {
            let rank = distances.iter().position(|d| d.is_some_and(|d| d <= t))?;
            Some((threshold_key(t), rank + 1))
        })
        .collect();
    Retrieval {
        query_index,
        yaw_deg,
        top: ranked.iter().take(10).cloned().collect(),
        first_correct_rank,
        top1_overlap,
        top1_ground_distance_m: distances.first().copied().flatten(),
        first_within_m_rank,
    }
}

/// How a group's trials relate, which decides its intervals.
#[derive(Debug, Clone, Copy)]
enum Trials {
    /// One retrieval per query: independent trials, Wilson.
    Independent,
    /// Several retrievals per query: bootstrap over queries, hull with Wilson.
    ByQuery { resamples: usize, seed: u64 },
}

impl Trials {
    fn describe(self, group: &[&Retrieval]) -> String {
        match self {
            Trials::Independent => format!("wilson over {} queries", group.len()),
            Trials::ByQuery { resamples, seed } => {
                let queries: std::collections::BTreeSet<u32> = group.iter().map(|r| r.query_index).collect();
                format!(
                    "percentile bootstrap over {} queries ({resamples} resamples, seed {seed}), hull with wilson over {} retrievals",
                    queries.len(),
                    group.len()
                )
            }
        }
    }

    /// Percent of `group` that `hit`, and its 95 % interval.
    fn figure(self, group: &[&Retrieval], hit: impl Fn(&Retrieval) -> bool) -> (f64, Interval) {
        let k = group.iter().filter(|r| hit(r)).count();
        let pct = 100.0 * k as f64 / group.len().max(1) as f64;
        let w = wilson(k, group.len(), Z_95);
        match self {
            Trials::Independent => (pct, w),
            Trials::ByQuery { resamples, seed } => {
                // Clusters in query order, so every figure of the row sees the same resamples.
                let mut by_query: BTreeMap<u32, (usize, usize)> = BTreeMap::new();
                for r in group {
                    let c = by_query.entry(r.query_index).or_default();
                    c.0 += usize::from(hit(r));
                    c.1 += 1;
                }
                let clusters: Vec<(usize, usize)> = by_query.into_values().collect();
                (pct, cluster_bootstrap(&clusters, resamples, seed).hull(w))
            }
        }
    }
}

fn row(label: &str, group: &[&Retrieval], cfg: &EvalConfig, trials: Trials) -> RecallRow {
    let mut r = RecallRow {
        label: label.into(),
        queries: group.len(),
        recall_at: BTreeMap::new(),
        recall_overlap: BTreeMap::new(),
        ci95_method: trials.describe(group),
        recall_at_ci95: BTreeMap::new(),
        recall_overlap_ci95: BTreeMap::new(),
        recall_within_m: BTreeMap::new(),
        recall_within_m_ci95: BTreeMap::new(),
    };
    for &n in &cfg.recall_at {
        let (v, ci) = trials.figure(group, |x| x.correct_at(n));
        r.recall_at.insert(n, v);
        r.recall_at_ci95.insert(n, ci);
    }
    for &t in &cfg.overlap_thresholds {
        let (v, ci) = trials.figure(group, |x| x.top1_overlap >= t);
        r.recall_overlap.insert(format!("{t}"), v);
        r.recall_overlap_ci95.insert(format!("{t}"), ci);
    }
    for &t in &cfg.distance_thresholds_m {
        let key = threshold_key(t);
        for &n in &cfg.recall_at {
            let (v, ci) = trials.figure(group, |x| x.within_at(&key, n));
            r.recall_within_m.entry(key.clone()).or_default().insert(n, v);
            r.recall_within_m_ci95.entry(key.clone()).or_default().insert(n, ci);
        }
    }
    r
}

/// Recall over a group with one retrieval per query (one angle, or the pooled protocol), with
/// Wilson intervals.
pub fn recall_row(label: &str, group: &[&Retrieval], cfg: &EvalConfig) -> RecallRow {
    row(label, group, cfg, Trials::Independent)
}

/// The `mean` row over every retrieval of the per-angle protocol (the mean over angles, each
/// angle having every query), with the bootstrap-over-queries intervals of the module docs.
pub fn mean_row(group: &[&Retrieval], cfg: &EvalConfig) -> RecallRow {
    row("mean", group, cfg, Trials::ByQuery { resamples: cfg.bootstrap_resamples, seed: cfg.bootstrap_seed })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_distance(_: &str, _: u32) -> Option<f64> {
        None
    }

    #[test]
    fn ranking_ties_and_recall_at_n_is_monotone() {
        let mut c = vec![("c".to_string(), 7, 10), ("c".into(), 3, 10), ("c".into(), 12, 50), ("c".into(), 1, 2)];
        rank(&mut c);
        assert_eq!(c.iter().map(|x| x.1).collect::<Vec<_>>(), vec![12, 3, 7, 1]);
        let cfg = EvalConfig::default();
        let r = retrieval(5, Some(0.0), &c, &cfg, |_, i| if i == 12 { 0.0 } else { 0.5 }, no_distance);
        assert_eq!(r.first_correct_rank, Some(2));
        assert!(!r.correct_at(1) && r.correct_at(2) && r.correct_at(10));
        let row = recall_row("0", &[&r], &cfg);
        assert_eq!(row.recall_at[&1], 0.0);
        assert_eq!(row.recall_at[&5], 100.0);
        let v: Vec<f64> = row.recall_at.values().copied().collect();
        assert!(v.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(row.recall_overlap["0.1"], 0.0);
        // No distances known: never within any threshold.
        assert!(r.first_within_m_rank.is_empty() && r.top1_ground_distance_m.is_none());
        assert_eq!(row.recall_within_m["10"][&10], 0.0);
    }

    #[test]
    fn recall_within_ground_distances() {
        // Candidates 12 m, 30 m, 8 m and 20 m from the query camera, in rank order.
        let c = vec![("c".to_string(), 12, 50), ("c".into(), 30, 40), ("c".into(), 8, 30), ("c".into(), 20, 20)];
        let cfg = EvalConfig {
            recall_at: vec![1, 2, 3],
            distance_thresholds_m: vec![10.0, 12.5, 25.0],
            ..EvalConfig::default()
        };
        let r = retrieval(100, Some(0.0), &c, &cfg, |_, _| 0.0, |_, i| Some(f64::from(i)));
        assert_eq!(r.top1_ground_distance_m, Some(12.0));
        assert_eq!(r.first_within_m_rank.get("10"), Some(&3));
        assert_eq!(r.first_within_m_rank.get("12.5"), Some(&1));
        assert_eq!(r.first_within_m_rank.get("25"), Some(&1));
        let far = retrieval(101, Some(0.0), &c[1..2], &cfg, |_, _| 0.0, |_, i| Some(f64::from(i)));
        assert!(far.first_within_m_rank.is_empty());
        let row = recall_row("0", &[&r, &far], &cfg);
        assert_eq!(row.recall_within_m["10"][&1], 0.0);
        assert_eq!(row.recall_within_m["10"][&3], 50.0);
        assert_eq!(row.recall_within_m["25"][&1], 50.0);
        // Wilson on 1 of 2.
        let ci = row.recall_within_m_ci95["25"][&1];
        assert_eq!(ci, wilson(1, 2, Z_95));
        // Monotone in N for every threshold, and every figure has an interval holding it.
        for (key, by_n) in &row.recall_within_m {
            let v: Vec<f64> = by_n.values().copied().collect();
            assert!(v.windows(2).all(|w| w[0] <= w[1]), "{key}: {v:?}");
            for (n, x) in by_n {
                let ci = row.recall_within_m_ci95[key][n];
                assert!(ci.lo <= *x && *x <= ci.hi);
            }
        }
    }

    #[test]
    fn mean_row_intervals_account_for_queries_repeated_over_angles() {
        // 20 queries at 8 angles; queries 0..10 right at every angle, 10..20 wrong at every
        // angle: 80 of 160 retrievals, but only 20 independent outcomes.
        let cfg = EvalConfig::default();
        let mut all = Vec::new();
        for a in 0..8 {
            for q in 0..20u32 {
                let idx = if q < 10 { 1000 * q } else { 1000 * q + 500 };
                let c = vec![("c".to_string(), idx, 10)];
                all.push(retrieval(1000 * q, Some(f64::from(a) * 15.0), &c, &cfg, |_, _| 1.0, no_distance));
            }
        }
        let group: Vec<&Retrieval> = all.iter().collect();
        let mean = mean_row(&group, &cfg);
        assert_eq!(mean.queries, 160);
        assert_eq!(mean.recall_at[&1], 50.0);
        let ci = mean.recall_at_ci95[&1];
        let naive = wilson(80, 160, Z_95);
        let per_query = wilson(10, 20, Z_95);
        assert!(ci.lo < naive.lo && ci.hi > naive.hi, "{ci:?} vs {naive:?}");
        // About as wide as 10 of 20 independent queries (the bootstrap is a little narrower).
        assert!((ci.hi - ci.lo) > 0.8 * (per_query.hi - per_query.lo), "{ci:?} vs {per_query:?}");
        assert!(mean.ci95_method.contains("bootstrap over 20 queries"), "{}", mean.ci95_method);
        // Deterministic.
        assert_eq!(mean, mean_row(&group, &cfg));
        // All correct: the bootstrap alone is a point; the hull with Wilson keeps a width.
        let right: Vec<Retrieval> = all.iter().filter(|r| r.correct_at(1)).cloned().collect();
        let m = mean_row(&right.iter().collect::<Vec<_>>(), &cfg);
        assert_eq!(m.recall_at[&1], 100.0);
        assert_eq!(m.recall_at_ci95[&1], wilson(80, 80, Z_95));
        assert!(m.recall_at_ci95[&1].lo < 100.0);
    }
}
