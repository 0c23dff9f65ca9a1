//! Writing results: `recall.json` (everything, deterministic), `recall.csv` (one row per angle),
//! `recall.md` (a table like the paper's) and `run.json` (timings and cache use).

use std::fmt::Write as _;
use std::path::Path;

use crate::EvalError;
use crate::interval::Interval;
use crate::run::{EvalResult, RunInfo};

/// Writes a file atomically (`ref_dataset_format::write_atomic`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    Ok(ref_dataset_format::write_atomic(path, bytes)?)
}

/// `recall.csv`: `angle_deg,queries,recall_at_N...,top1_overlap_ge_t...` (the columns of
/// format 2, in the same places), then the 95 % interval of each (`recall_at_N_ci95_lo`,
/// `recall_at_N_ci95_hi`, ..., `top1_overlap_ge_t_ci95_lo`, ...), then recall within each
/// ground distance `d` at each N with its interval (`within_d_m_at_N`, `within_d_m_at_N_ci95_lo`,
/// `within_d_m_at_N_ci95_hi`). A row read from a file without intervals leaves those cells
/// empty.
pub fn csv(r: &EvalResult) -> String {
    let first = r.rows.first();
    let ns: Vec<usize> = first.map(|row| row.recall_at.keys().copied().collect()).unwrap_or_default();
    let ts: Vec<String> = first.map(|row| row.recall_overlap.keys().cloned().collect()).unwrap_or_default();
    let ds: Vec<(String, Vec<usize>)> = first
        .map(|row| row.recall_within_m.iter().map(|(d, by_n)| (d.clone(), by_n.keys().copied().collect())).collect())
        .unwrap_or_default();
    let mut s = String::from("angle_deg,queries");
    for n in &ns {
        let _ = write!(s, ",recall_at_{n}");
    }
    for t in &ts {
        let _ = write!(s, ",top1_overlap_ge_{t}");
    }
    for n in &ns {
        let _ = write!(s, ",recall_at_{n}_ci95_lo,recall_at_{n}_ci95_hi");
    }
    for t in &ts {
        let _ = write!(s, ",top1_overlap_ge_{t}_ci95_lo,top1_overlap_ge_{t}_ci95_hi");
    }
    for (d, by_n) in &ds {
        for n in by_n {
            let _ = write!(s, ",within_{d}_m_at_{n},within_{d}_m_at_{n}_ci95_lo,within_{d}_m_at_{n}_ci95_hi");
        }
    }
    s.push('\n');
    let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.2}"));
    let ci = |c: Option<&Interval>| match c {
        Some(c) => format!("{:.2},{:.2}", c.lo, c.hi),
        None => ",".into(),
    };
    for row in &r.rows {
        let _ = write!(s, "{},{}", row.label, row.queries);
        for n in &ns {
            let _ = write!(s, ",{}", num(row.recall_at.get(n).copied()));
        }
        for t in &ts {
            let _ = write!(s, ",{}", num(row.recall_overlap.get(t).copied()));
        }
        for n in &ns {
            let _ = write!(s, ",{}", ci(row.recall_at_ci95.get(n)));
        }
        for t in &ts {
            let _ = write!(s, ",{}", ci(row.recall_overlap_ci95.get(t)));
        }
        for (d, by_n) in &ds {
            for n in by_n {
                let v = row.recall_within_m.get(d).and_then(|m| m.get(n)).copied();
                let c = row.recall_within_m_ci95.get(d).and_then(|m| m.get(n));
                let _ = write!(s, ",{},{}", num(v), ci(c));
            }
        }
        s.push('\n');
    }
    s
}

/// A table cell: the recall and, when known, its 95 % interval in brackets.
fn cell(v: Option<&f64>, ci: Option<&Interval>) -> String {
    match (v, ci) {
        (Some(v), Some(c)) => format!("{v:.2} [{:.1}, {:.1}]", c.lo, c.hi),
        (Some(v), None) => format!("{v:.2}"),
        (None, _) => "-".to_string(),
    }
}

/// `recall.md`: Recall@1 per angle and the mean, as in the paper's table, then Recall@N,
/// overlap and ground distance rows, each cell with its 95 % interval, and the settings.
pub fn markdown(r: &EvalResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Recall@1 (%) of `{}` on `{}`: {} queries of `{}` against `{}`, correct within +-{} image indices.\n",
        r.method,
        r.dataset,
        r.rows.first().map_or(0, |x| x.queries),
        r.query_trajectory,
        r.reference_trajectory,
        r.config.index_tolerance
    );
    let labels: Vec<String> = r
        .rows
        .iter()
        .map(|x| if x.label == "mean" || x.label == "pooled" { x.label.clone() } else { format!("{}°", x.label) })
        .collect();
    let _ = writeln!(s, "| Method | {} |", labels.join(" | "));
    let _ = writeln!(s, "|---|{}", "---:|".repeat(labels.len()));
    let line = |s: &mut String, name: &str, cells: Vec<String>| {
        let _ = writeln!(s, "| {name} | {} |", cells.join(" | "));
    };
    let at = |n: usize| r.rows.iter().map(|x| cell(x.recall_at.get(&n), x.recall_at_ci95.get(&n))).collect();
    line(&mut s, &r.method, at(1));
    let ns: Vec<usize> =
        r.rows.first().map(|x| x.recall_at.keys().copied().filter(|&n| n != 1).collect()).unwrap_or_default();
    for n in ns {
        line(&mut s, &format!("Recall@{n}"), at(n));
    }
    let ts: Vec<String> = r.rows.first().map(|x| x.recall_overlap.keys().cloned().collect()).unwrap_or_default();
    for t in ts {
        let cells = r.rows.iter().map(|x| cell(x.recall_overlap.get(&t), x.recall_overlap_ci95.get(&t))).collect();
        line(&mut s, &format!("top-1 overlap >= {t}"), cells);
    }
    let ds: Vec<(String, Vec<usize>)> = r
        .rows
        .first()
        .map(|x| x.recall_within_m.iter().map(|(d, by_n)| (d.clone(), by_n.keys().copied().collect())).collect())
        .unwrap_or_default();
    for (d, by_n) in ds {
        for n in by_n {
            let cells = r
                .rows
                .iter()
                .map(|x| {
                    cell(
                        x.recall_within_m.get(&d).and_then(|m| m.get(&n)),
                        x.recall_within_m_ci95.get(&d).and_then(|m| m.get(&n)),
                    )
                })
                .collect();
            line(&mut s, &format!("Recall@{n} within {d} m"), cells);
        }
    }
    if r.rows.iter().any(|x| !x.recall_at_ci95.is_empty()) {
        let mean = if r.rows.iter().any(|x| x.label == "mean") {
            format!(
                "; mean: percentile bootstrap over queries (all of a query's angles resampled together, {} resamples, seed {}), widened to at least the Wilson interval of all query-angle retrievals",
                r.config.bootstrap_resamples, r.config.bootstrap_seed
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "\nIn brackets: 95 % confidence interval (Wilson score interval over the queries{mean}). Within d m: one of the N best references' camera centres is within d metres of the query camera's, measured on the ground (x, z)."
        );
    }
    let ex: Vec<String> = r
        .extractors
        .iter()
        // The fingerprint's hash, as the feature cache names its folder (`<method>/<hash>/`).
        .map(|e| {
            format!("{} (fingerprint {})", e.method, &ref_features::fingerprint_hash(&[e.fingerprint.as_bytes()])[..16])
        })
        .collect();
    let rc = &r.config.ransac;
    let _ = writeln!(
        s,
        "\nExtractors: {}. Matching: mutual nearest neighbours{}{}. Verification: {} {:?}, {} px, confidence {}, at most {} iterations, seed {}{}. Protocol: {:?}; {} pairs scored.",
        ex.join(", "),
        r.config.matching.ratio.map_or(String::new(), |x| format!(", ratio {x}")),
        if r.extractors.len() > 1 {
            format!(", ensemble keeping the {}% most similar pooled matches", r.config.ensemble_keep_fraction * 100.0)
        } else {
            String::new()
        },
        match rc.verifier {
            ref_match::Verifier::LoRansac => "RANSAC",
            ref_match::Verifier::Pydegensac => "pydegensac-equivalent RANSAC (Sampson error, symmetric check, MSAC)",
        },
        rc.model,
        rc.threshold_px,
        rc.confidence,
        rc.max_iterations,
        rc.seed,
        if rc.local_optimisation || rc.verifier == ref_match::Verifier::Pydegensac {
            ", local optimisation"
        } else {
            ""
        },
        r.config.protocol,
        r.pairs_scored
    );
    s
}

/// Writes `recall.json`, `recall.csv`, `recall.md` and `run.json` into `dir`.
pub fn write_results(dir: &Path, r: &EvalResult, info: &RunInfo) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
    let json = serde_json::to_string_pretty(r).map_err(|e| EvalError::io(dir, e))?;
    write_atomic(&dir.join("recall.json"), json.as_bytes())?;
    write_atomic(&dir.join("recall.csv"), csv(r).as_bytes())?;
    write_atomic(&dir.join("recall.md"), markdown(r).as_bytes())?;
    let run = serde_json::to_string_pretty(info).map_err(|e| EvalError::io(dir, e))?;
    write_atomic(&dir.join("run.json"), run.as_bytes())
}

/// The `format` of `recall.json` this build writes (version 2 records the method's
/// configuration; version 3 adds 95 % intervals, recall within ground distances and their
/// settings, each field defaulting to empty when an older file is read).
pub const FORMAT: &str = "ref-eval/3";

/// Every `format` [`read_results`] reads.
pub const READS: [&str; 3] = ["ref-eval/1", "ref-eval/2", FORMAT];

/// Redraws `<out>/recall_vs_angle.{svg,png,pdf}` from every `<out>/*/recall.json` of the
/// per-angle protocol, titled `title` over `subtitle`; returns the figure's paths, empty when
/// there is nothing to draw.
pub fn plot_all(out: &Path, title: &str, subtitle: &str) -> Result<Vec<std::path::PathBuf>, EvalError> {
    let mut results: Vec<EvalResult> = Vec::new();
    let mut dirs: Vec<std::path::PathBuf> =
        std::fs::read_dir(out).map_err(|e| EvalError::io(out, e))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    dirs.sort();
    for d in dirs {
        let p = d.join("recall.json");
        if p.is_file() {
            let r = read_results(&p)?;
            if r.config.protocol == crate::Protocol::PerAngle {
                results.push(r);
            }
        }
    }
    if results.is_empty() {
        return Ok(Vec::new());
    }
    crate::plot::write_recall_figure(&out.join("recall_vs_angle"), &results, title, subtitle)
}

/// Reads a `recall.json`.
pub fn read_results(path: &Path) -> Result<EvalResult, EvalError> {
    let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| EvalError::io(path, e))?;
    let r: EvalResult =
        serde_json::from_str(&text).map_err(|e| EvalError::io(path, format!("not a recall.json: {e}")))?;
    if !READS.contains(&r.format.as_str()) {
        return Err(EvalError::io(path, format!("format `{}`, this build reads {}", r.format, READS.join(", "))));
    }
    Ok(r)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::EvalConfig;
    use crate::metrics::{RecallRow, Retrieval, mean_row, recall_row, retrieval};

    /// A result of 4 queries at 2 angles: candidates 5 m and 20 m away.
    fn result() -> EvalResult {
        let cfg = EvalConfig { angles_deg: vec![0.0, 90.0], ..EvalConfig::default() };
        let mut retrievals = Vec::new();
        for yaw in [0.0, 90.0] {
            for q in 0..4u32 {
                let first = if q == 0 || yaw == 0.0 { 10 * q } else { 10 * q + 5 };
                let c = vec![("c".to_string(), first, 9), ("c".to_string(), 10 * q + 7, 3)];
                let dist = move |_: &str, i: u32| Some(if i == 10 * q { 5.0 } else { 20.0 });
                retrievals.push(retrieval(10 * q, Some(yaw), &c, &cfg, |_, _| 0.3, dist));
            }
        }
        let mut rows: Vec<_> = [0.0, 90.0]
            .iter()
            .map(|&a| {
                let g: Vec<_> = retrievals.iter().filter(|r| r.yaw_deg == Some(a)).collect();
                recall_row(&format!("{a}"), &g, &cfg)
            })
            .collect();
        rows.push(mean_row(&retrievals.iter().collect::<Vec<_>>(), &cfg));
        fixture(cfg, rows, retrievals)
    }

    /// A result of method `m` on dataset `d` (`yellow` against `brown`, 16 pairs scored).
    pub(crate) fn fixture(config: EvalConfig, rows: Vec<RecallRow>, retrievals: Vec<Retrieval>) -> EvalResult {
        EvalResult {
            format: FORMAT.into(),
            method: "m".into(),
            method_config: None,
            dataset: "d".into(),
            query_trajectory: "yellow".into(),
            reference_trajectory: "brown".into(),
            extractors: Vec::new(),
            config,
            rows,
            retrievals,
            pairs_scored: 16,
        }
    }

    #[test]
    fn tables_carry_intervals_and_distance_recalls() {
        let r = result();
        assert_eq!(r.rows[0].recall_at[&1], 100.0);
        assert_eq!(r.rows[1].recall_at[&1], 25.0);
        assert_eq!(r.rows[2].recall_at[&1], 62.5);
        assert_eq!(r.rows[1].recall_within_m["10"][&1], 25.0);
        assert_eq!(r.rows[1].recall_within_m["25"][&1], 100.0);
        let md = markdown(&r);
        assert!(md.contains("4 queries of `yellow`"), "{md}");
        assert!(md.contains("| m | 100.00 [51.0, 100.0] | 25.00 [4.6, 69.9] | 62.50 ["), "{md}");
        assert!(md.contains("| Recall@1 within 10 m | 100.00 [51.0, 100.0] | 25.00 [4.6, 69.9] |"), "{md}");
        assert!(md.contains("| Recall@10 within 25 m |"), "{md}");
        assert!(md.contains("bootstrap over queries") && md.contains("2000 resamples, seed 0"), "{md}");
        let csv = csv(&r);
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
        // The columns of format 2 stay first, in their places.
        assert_eq!(
            header[..8],
            [
                "angle_deg",
                "queries",
                "recall_at_1",
                "recall_at_5",
                "recall_at_10",
                "top1_overlap_ge_0.1",
                "top1_overlap_ge_0.25",
                "top1_overlap_ge_0.5"
            ]
        );
        assert_eq!(header[8..10], ["recall_at_1_ci95_lo", "recall_at_1_ci95_hi"]);
        assert!(header.contains(&"within_25_m_at_5_ci95_hi"));
        let row90: Vec<&str> = lines.nth(1).unwrap_or_default().split(',').collect();
        assert_eq!(row90.len(), header.len());
        let col = |name: &str| header.iter().position(|h| *h == name).map(|k| row90[k]);
        assert_eq!(col("recall_at_1"), Some("25.00"));
        assert_eq!(col("recall_at_1_ci95_lo"), Some("4.56"));
        assert_eq!(col("within_10_m_at_1_ci95_hi"), Some("69.94"));
        let f = crate::plot::recall_figure(&[r], "T", "").unwrap_or_else(|e| panic!("{e}"));
        assert!(f.svg.contains("Recall@1 (%), bars: 95 % interval"));
    }

    #[test]
    fn reads_files_written_before_intervals_and_distances() {
        let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let r = result();
        write_results(tmp.path(), &r, &RunInfo::default()).unwrap_or_else(|e| panic!("{e}"));
        let back = read_results(&tmp.path().join("recall.json")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, r);
        // The same file as format 2 wrote it: none of the new fields.
        let mut v: serde_json::Value = serde_json::to_value(&r).unwrap_or_else(|e| panic!("{e}"));
        v["format"] = "ref-eval/2".into();
        for key in ["distance_thresholds_m", "bootstrap_resamples", "bootstrap_seed"] {
            v["config"].as_object_mut().map(|o| o.remove(key));
        }
        for row in v["rows"].as_array_mut().into_iter().flatten() {
            for key in
                ["ci95_method", "recall_at_ci95", "recall_overlap_ci95", "recall_within_m", "recall_within_m_ci95"]
            {
                row.as_object_mut().map(|o| o.remove(key));
            }
        }
        for x in v["retrievals"].as_array_mut().into_iter().flatten() {
            for key in ["top1_ground_distance_m", "first_within_m_rank"] {
                x.as_object_mut().map(|o| o.remove(key));
            }
        }
        let text = serde_json::to_string_pretty(&v).unwrap_or_else(|e| panic!("{e}"));
        assert!(!text.contains("ci95") && !text.contains("within_m") && !text.contains("bootstrap"));
        let old_path = tmp.path().join("old.json");
        std::fs::write(&old_path, &text).unwrap_or_else(|e| panic!("{e}"));
        let old = read_results(&old_path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(old.rows[1].recall_at, r.rows[1].recall_at);
        assert!(old.rows.iter().all(|x| x.recall_at_ci95.is_empty() && x.recall_within_m.is_empty()));
        assert!(old.retrievals.iter().all(|x| x.top1_ground_distance_m.is_none()));
        // Its tables and plot still come out, without intervals.
        let md = markdown(&old);
        assert!(md.contains("| m | 100.00 | 25.00 | 62.50 |") && !md.contains("In brackets"), "{md}");
        assert!(csv(&old).lines().all(|l| !l.contains("within_")));
        let f = crate::plot::recall_figure(&[old], "T", "").unwrap_or_else(|e| panic!("{e}"));
        assert!(f.svg.contains("Recall@1 (%)") && !f.svg.contains("95 % interval"));
        // An unknown format is refused, naming what this build reads.
        std::fs::write(&old_path, text.replace("ref-eval/2", "ref-eval/9")).unwrap_or_else(|e| panic!("{e}"));
        let e = read_results(&old_path).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("ref-eval/9") && e.contains("ref-eval/1, ref-eval/2, ref-eval/3"), "{e}");
    }
}
