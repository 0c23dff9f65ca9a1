//! Recall over repeated runs that differ in one thing, above all a network's training seed:
//! per angle, the mean, the sample standard deviation and the range of Recall@N over the runs,
//! and each run's value.
//!
//! With 20 queries per angle one run's 95 % interval is about +-20 points wide, and it says
//! nothing about how much another training run of the same recipe would move the figure; the
//! spread over seeds does. Each run's Recall@N is recomputed from its retrievals (as `eval`
//! computes its rows); the `mean` row is over the angles every run has, so runs with more angles
//! than others still compare on common ground. One run may come in parts (one network's angles
//! evaluated separately), each retrieval counted once.

use std::collections::BTreeMap;

use crate::EvalError;
use crate::compare::{comparable, group_label, percent as pct};
use crate::run::EvalResult;

/// Mean, sample standard deviation and range of one figure over runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stat {
    pub mean: f64,
    /// Sample standard deviation (divisor runs - 1); `None` for one run.
    pub sd: Option<f64>,
    pub min: f64,
    pub max: f64,
    /// Each run's value, in the order the runs were given.
    pub values: Vec<f64>,
}

impl Stat {
    /// `None` for no values.
    pub fn of(values: &[f64]) -> Option<Stat> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = (n > 1).then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Some(Stat { mean, sd, min, max, values: values.to_vec() })
    }
}

/// One angle (or `pooled`, or `mean`) over the runs that have it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpreadRow {
    /// `"0"`, `"15"`, ... (degrees), `"pooled"`, or `"mean"` (over the angles of every run).
    pub label: String,
    /// Indices (into the runs as given) of the runs with this row.
    pub runs: Vec<usize>,
    /// Retrievals per run in this row (the same for every run: checked).
    pub queries: usize,
    /// Recall@N in percent over the runs, keyed by N.
    pub recall_at: BTreeMap<usize, Stat>,
}

/// Recall@N of several runs of one benchmark, side by side.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Spread {
    pub dataset: String,
    /// Each run's method name, in the order given.
    pub methods: Vec<String>,
    /// Per angle (numerically ordered), then `mean` when there is more than one angle.
    pub rows: Vec<SpreadRow>,
    /// The angles of the `mean` row (those every run has).
    pub mean_over: Vec<String>,
    /// Pairs of runs (indices) whose extractors have identical fingerprints: the same
    /// features, so not independent repeats.
    pub same_features: Vec<(usize, usize)>,
}

/// A ranked candidate: (camera, image index, inliers).
type Candidate = (String, u32, u32);

/// Per run and label: (retrievals, correct at each N).
type Counts = BTreeMap<String, (usize, BTreeMap<usize, usize>)>;

/// One run's counts from its parts. A retrieval (angle, query) in two parts must have the same
/// ranked list in both (a repeat of a deterministic run) and counts once.
fn counts(parts: &[EvalResult], ns: &[usize], run: usize) -> Result<Counts, EvalError> {
    let mut c: Counts = BTreeMap::new();
    let mut seen: BTreeMap<(String, u32), &[Candidate]> = BTreeMap::new();
    for q in parts.iter().flat_map(|p| &p.retrievals) {
        let label = group_label(q.yaw_deg);
        if let Some(top) = seen.get(&(label.clone(), q.query_index)) {
            if *top != q.top.as_slice() {
                return Err(EvalError::Config(format!(
                    "run {run}: query {} at angle {label} is in two of its parts with different retrievals",
                    q.query_index
                )));
            }
            continue;
        }
        seen.insert((label.clone(), q.query_index), &q.top);
        let e = c.entry(label).or_insert_with(|| (0, ns.iter().map(|&n| (n, 0)).collect()));
        e.0 += 1;
        for &n in ns {
            *e.1.entry(n).or_default() += usize::from(q.correct_at(n));
        }
    }
    Ok(c)
}

/// The extractors of a run's parts, which must be the same features in every part.
fn extractors(parts: &[EvalResult], run: usize) -> Result<Vec<(String, String)>, EvalError> {
    let fp =
        |r: &EvalResult| r.extractors.iter().map(|e| (e.method.clone(), e.fingerprint.clone())).collect::<Vec<_>>();
    let first = fp(&parts[0]);
    if parts.iter().any(|p| fp(p) != first) {
        return Err(EvalError::Config(format!(
            "run {run}: its parts were evaluated with different features (extractor fingerprints differ)"
        )));
    }
    Ok(first)
}

/// The spread of Recall@N over `runs` (at least two) on one dataset; each run is one `eval`
/// result or several of the same features (the angles of one network evaluated in separate
/// runs). Refuses runs of different datasets, trajectories or protocols, and an angle whose
/// query count differs between runs (another `--max-queries`), since its recalls would not be
/// comparable.
pub fn spread(runs: &[Vec<EvalResult>]) -> Result<Spread, EvalError> {
    let Some(first) = runs.first().filter(|_| runs.len() >= 2).and_then(|r| r.first()) else {
        return Err(EvalError::Config(format!("a spread needs at least two runs, got {}", runs.len())));
    };
    if let Some(i) = runs.iter().position(Vec::is_empty) {
        return Err(EvalError::Config(format!("run {} has no results", i + 1)));
    }
    for r in runs.iter().flatten() {
        comparable(first, r)?;
    }
    let ns: Vec<usize> = first
        .config
        .recall_at
        .iter()
        .copied()
        .filter(|n| runs.iter().flatten().all(|r| r.config.recall_at.contains(n)))
        .collect();
    let per_run: Vec<Counts> = runs.iter().enumerate().map(|(i, r)| counts(r, &ns, i + 1)).collect::<Result<_, _>>()?;
    let features: Vec<Vec<(String, String)>> =
        runs.iter().enumerate().map(|(i, r)| extractors(r, i + 1)).collect::<Result<_, _>>()?;
    let mut labels: Vec<String> = per_run.iter().flat_map(|c| c.keys().cloned()).collect();
    labels.sort_by(|a, b| match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x.total_cmp(&y),
        (Ok(_), Err(_)) => std::cmp::Ordering::Less,
        (Err(_), Ok(_)) => std::cmp::Ordering::Greater,
        (Err(_), Err(_)) => a.cmp(b),
    });
    labels.dedup();
    let mut rows = Vec::new();
    for label in &labels {
        let have: Vec<usize> = (0..runs.len()).filter(|&i| per_run[i].contains_key(label)).collect();
        let queries = per_run[have[0]][label].0;
        if let Some(&i) = have.iter().find(|&&i| per_run[i][label].0 != queries) {
            return Err(EvalError::Config(format!(
                "angle {label}: run {} has {} queries, run {} has {queries}; their recalls are not comparable",
                i + 1,
                per_run[i][label].0,
                have[0] + 1
            )));
        }
        let recall_at = ns
            .iter()
            .filter_map(|&n| {
                let v: Vec<f64> = have.iter().map(|&i| pct(per_run[i][label].1[&n], queries)).collect();
                Stat::of(&v).map(|s| (n, s))
            })
            .collect();
        rows.push(SpreadRow { label: label.clone(), runs: have, queries, recall_at });
    }
    let mean_over: Vec<String> =
        labels.iter().filter(|l| per_run.iter().all(|c| c.contains_key(*l))).cloned().collect();
    if mean_over.len() > 1 {
        let queries: usize = mean_over.iter().map(|l| per_run[0][l].0).sum();
        let recall_at = ns
            .iter()
            .filter_map(|&n| {
                let v: Vec<f64> =
                    per_run.iter().map(|c| pct(mean_over.iter().map(|l| c[l].1[&n]).sum(), queries)).collect();
                Stat::of(&v).map(|s| (n, s))
            })
            .collect();
        rows.push(SpreadRow { label: "mean".into(), runs: (0..runs.len()).collect(), queries, recall_at });
    }
    let mut same_features = Vec::new();
    for i in 0..runs.len() {
        for j in i + 1..runs.len() {
            if !features[i].is_empty() && features[i] == features[j] {
                same_features.push((i, j));
            }
        }
    }
    Ok(Spread {
        dataset: first.dataset.clone(),
        methods: runs.iter().map(|r| r[0].method.clone()).collect(),
        rows,
        mean_over,
        same_features,
    })
}

/// The spread as Markdown: one table per N, a row per angle with the mean, the standard
/// deviation, the range and each run's value.
pub fn markdown(s: &Spread) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let ns: Vec<usize> = s.rows.first().map(|r| r.recall_at.keys().copied().collect()).unwrap_or_default();
    let runs = s.methods.len();
    for n in ns {
        let _ = writeln!(out, "Recall@{n} (%) over {runs} runs on `{}`\n", s.dataset);
        let head: String = (1..=runs).map(|i| format!(" run {i} |")).collect();
        let _ = writeln!(out, "| angle | queries | mean | sd | min-max |{head}");
        let _ = writeln!(out, "|---|---:|---:|---:|---:|{}", "---:|".repeat(runs));
        for row in &s.rows {
            let Some(st) = row.recall_at.get(&n) else { continue };
            let mut cells = vec![String::from("-"); runs];
            for (&i, v) in row.runs.iter().zip(&st.values) {
                cells[i] = format!("{v:.1}");
            }
            let label =
                if row.label == "mean" { format!("mean ({})", s.mean_over.join(", ")) } else { row.label.clone() };
            let _ = writeln!(
                out,
                "| {label} | {} | {:.1} | {} | {:.1}-{:.1} | {} |",
                row.queries,
                st.mean,
                st.sd.map_or_else(|| "-".to_owned(), |d| format!("{d:.1}")),
                st.min,
                st.max,
                cells.join(" | ")
            );
        }
        out.push('\n');
    }
    for &(i, j) in &s.same_features {
        let _ = writeln!(
            out,
            "Runs {} and {} have the same features (identical extractor fingerprints): not independent repeats.",
            i + 1,
            j + 1
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EvalConfig;
    use crate::metrics::retrieval;
    use crate::run::ExtractorRecord;

    /// `queries` queries at each angle; query `q` at angle `yaw` is retrieved correctly when
    /// `correct(yaw, q)`, and otherwise its top-1 is 50 indices away.
    fn run(angles: &[f64], queries: u32, fingerprint: &str, correct: impl Fn(f64, u32) -> bool) -> EvalResult {
        let cfg = EvalConfig { angles_deg: angles.to_vec(), ..EvalConfig::default() };
        let mut retrievals = Vec::new();
        for &yaw in angles {
            for q in 0..queries {
                let idx = 100 + q;
                let top = if correct(yaw, q) { idx } else { idx + 50 };
                let c = vec![("c".to_string(), top, 9)];
                retrievals.push(retrieval(idx, Some(yaw), &c, &cfg, |_, _| 0.3, |_, _| Some(1.0)));
            }
        }
        let mut r = crate::report::tests::fixture(cfg, Vec::new(), retrievals);
        r.extractors = vec![ExtractorRecord { method: "ref".into(), fingerprint: fingerprint.into() }];
        r
    }

    #[test]
    fn the_spread_of_three_seeds_is_computed_per_angle_and_over_the_common_angles() {
        // 4 queries; at 0 degrees all correct in every run; at 45: 1, 2 and 4 of 4 correct.
        let k45 = [1u32, 2, 4];
        let runs: Vec<EvalResult> =
            (0..3).map(|s| run(&[0.0, 45.0], 4, &format!("fp{s}"), |yaw, q| yaw == 0.0 || q < k45[s])).collect();
        let runs: Vec<Vec<EvalResult>> = runs.into_iter().map(|r| vec![r]).collect();
        let sp = spread(&runs).unwrap_or_else(|e| panic!("{e}"));
        let labels: Vec<&str> = sp.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["0", "45", "mean"]);
        let r0 = &sp.rows[0].recall_at[&1];
        assert_eq!((r0.mean, r0.sd, r0.min, r0.max), (100.0, Some(0.0), 100.0, 100.0));
        let r45 = &sp.rows[1].recall_at[&1];
        assert_eq!(r45.values, [25.0, 50.0, 100.0]);
        // Hand-computed: mean 175/3; deviations -33.33, -8.33, 41.67; sd = sqrt(2916.67 / 2).
        assert!((r45.mean - 58.333_333).abs() < 1e-5, "{r45:?}");
        assert!((r45.sd.unwrap_or(0.0) - 38.188_130).abs() < 1e-5, "{r45:?}");
        assert_eq!((r45.min, r45.max), (25.0, 100.0));
        let mean = &sp.rows[2].recall_at[&1];
        assert_eq!(mean.values, [62.5, 75.0, 100.0]);
        assert_eq!(sp.rows[2].queries, 8);
        assert!(sp.same_features.is_empty());
        let md = markdown(&sp);
        assert!(md.contains("| 45 | 4 | 58.3 | 38.2 | 25.0-100.0 | 25.0 | 50.0 | 100.0 |"), "{md}");
        assert!(md.contains("| mean (0, 45) | 8 | 79.2 |"), "{md}");
    }

    #[test]
    fn runs_with_other_angles_share_only_the_common_ones_in_the_mean() {
        let a = run(&[0.0, 45.0, 90.0], 2, "a", |yaw, _| yaw != 45.0);
        let b = run(&[0.0, 45.0], 2, "b", |_, _| true);
        let sp = spread(&[vec![a], vec![b]]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sp.mean_over, ["0", "45"]);
        let r90 = sp.rows.iter().find(|r| r.label == "90").unwrap_or_else(|| panic!("no 90 row"));
        assert_eq!((r90.runs.as_slice(), r90.recall_at[&1].sd), (&[0usize][..], None));
        let mean = sp.rows.last().unwrap_or_else(|| panic!("no rows"));
        assert_eq!(mean.recall_at[&1].values, [50.0, 100.0]);
        assert!(markdown(&sp).contains("| 90 | 2 | 100.0 | - | 100.0-100.0 | 100.0 | - |"), "{}", markdown(&sp));
    }

    #[test]
    fn a_run_in_parts_counts_each_retrieval_once() {
        // Seed 1 evaluated at 0 and 45 degrees, then at 45 again and 90 (the same features):
        // one run of three angles, the repeated 45 counted once.
        let p1 = run(&[0.0, 45.0], 2, "s1", |yaw, q| yaw == 0.0 || q == 0);
        let p2 = run(&[45.0, 90.0], 2, "s1", |yaw, q| yaw == 90.0 || q == 0);
        let s2 = run(&[0.0, 45.0, 90.0], 2, "s2", |_, _| true);
        let sp = spread(&[vec![p1.clone(), p2], vec![s2.clone()]]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sp.mean_over, ["0", "45", "90"]);
        let r45 = sp.rows.iter().find(|r| r.label == "45").unwrap_or_else(|| panic!("no 45 row"));
        assert_eq!((r45.queries, r45.recall_at[&1].values.as_slice()), (2, &[50.0, 100.0][..]));
        let mean = sp.rows.last().unwrap_or_else(|| panic!("no rows"));
        assert_eq!((mean.queries, mean.recall_at[&1].values[0]), (6, 500.0 / 6.0));
        // A part that disagrees with another on a shared retrieval, or has other features.
        let wrong = run(&[45.0], 2, "s1", |_, _| true);
        let e = spread(&[vec![p1.clone(), wrong], vec![s2.clone()]]).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("run 1: query 101 at angle 45 is in two of its parts with different retrievals"), "{e}");
        let other = run(&[90.0], 2, "s9", |_, _| true);
        let e = spread(&[vec![p1, other], vec![s2]]).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("run 1: its parts were evaluated with different features"), "{e}");
    }

    #[test]
    fn repeats_of_one_network_are_flagged_and_bad_sets_refused() {
        let a = run(&[0.0], 2, "same", |_, _| true);
        let sp = spread(&[vec![a.clone()], vec![a.clone()]]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sp.same_features, [(0, 1)]);
        assert!(markdown(&sp).contains("Runs 1 and 2 have the same features"));
        // One run is no spread.
        let e = spread(&[vec![a.clone()]]).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("at least two runs, got 1"), "{e}");
        // Another dataset.
        let mut other = a.clone();
        other.dataset = "elsewhere".into();
        let e = spread(&[vec![a.clone()], vec![other]]).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("different datasets") && e.contains("elsewhere"), "{e}");
        // Another query count at one angle.
        let fewer = run(&[0.0], 1, "b", |_, _| true);
        let e = spread(&[vec![a], vec![fewer]]).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("angle 0: run 2 has 1 queries, run 1 has 2"), "{e}");
    }
}
