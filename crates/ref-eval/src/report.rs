//! Writing results: `recall.json` (everything, deterministic), `recall.csv` (one row per angle),
//! `recall.md` (a table like the paper's) and `run.json` (timings and cache use).

use std::fmt::Write as _;
use std::path::Path;

use crate::EvalError;
use crate::run::{EvalResult, RunInfo};

/// Writes a file atomically (`ref_dataset_format::write_atomic`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    Ok(ref_dataset_format::write_atomic(path, bytes)?)
}

/// `recall.csv`: `angle_deg,queries,recall@N...,overlap>=t...`.
pub fn csv(r: &EvalResult) -> String {
    let mut s = String::from("angle_deg,queries");
    let first = r.rows.first();
    for n in first.map(|row| row.recall_at.keys().copied().collect::<Vec<_>>()).unwrap_or_default() {
        let _ = write!(s, ",recall_at_{n}");
    }
    for t in first.map(|row| row.recall_overlap.keys().cloned().collect::<Vec<_>>()).unwrap_or_default() {
        let _ = write!(s, ",top1_overlap_ge_{t}");
    }
    s.push('\n');
    for row in &r.rows {
        let _ = write!(s, "{},{}", row.label, row.queries);
        for v in row.recall_at.values().chain(row.recall_overlap.values()) {
            let _ = write!(s, ",{v:.2}");
        }
        s.push('\n');
    }
    s
}

/// `recall.md`: Recall@1 per angle and the mean, as in the paper's table, then Recall@N and
/// overlap rows and the settings.
pub fn markdown(r: &EvalResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Recall@1 (%) of `{}` on `{}`: {} queries of `{}` against `{}`, correct within +-{} image indices.\n",
        r.method,
        r.dataset,
        r.rows.last().map_or(0, |x| x.queries),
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
    let cell = |v: Option<&f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
    let _ = writeln!(
        s,
        "| {} | {} |",
        r.method,
        r.rows.iter().map(|x| cell(x.recall_at.get(&1))).collect::<Vec<_>>().join(" | ")
    );
    let ns: Vec<usize> =
        r.rows.first().map(|x| x.recall_at.keys().copied().filter(|&n| n != 1).collect()).unwrap_or_default();
    for n in ns {
        let _ = writeln!(
            s,
            "| Recall@{n} | {} |",
            r.rows.iter().map(|x| cell(x.recall_at.get(&n))).collect::<Vec<_>>().join(" | ")
        );
    }
    let ts: Vec<String> = r.rows.first().map(|x| x.recall_overlap.keys().cloned().collect()).unwrap_or_default();
    for t in ts {
        let _ = writeln!(
            s,
            "| top-1 overlap >= {t} | {} |",
            r.rows.iter().map(|x| cell(x.recall_overlap.get(&t))).collect::<Vec<_>>().join(" | ")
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
        "\nExtractors: {}. Matching: mutual nearest neighbours{}{}. Verification: RANSAC {:?}, {} px, confidence {}, at most {} iterations, seed {}{}. Protocol: {:?}; {} pairs scored.",
        ex.join(", "),
        r.config.matching.ratio.map_or(String::new(), |x| format!(", ratio {x}")),
        if r.extractors.len() > 1 {
            format!(", ensemble keeping the {}% most similar pooled matches", r.config.ensemble_keep_fraction * 100.0)
        } else {
            String::new()
        },
        rc.model,
        rc.threshold_px,
        rc.confidence,
        rc.max_iterations,
        rc.seed,
        if rc.local_optimisation { ", local optimisation" } else { "" },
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
/// configuration).
pub const FORMAT: &str = "ref-eval/2";

/// Redraws `<out>/recall_vs_angle.png` from every `<out>/*/recall.json` of the per-angle
/// protocol; returns the plot's path, `None` when there is nothing to draw.
pub fn plot_all(out: &Path) -> Result<Option<std::path::PathBuf>, EvalError> {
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
        return Ok(None);
    }
    let title = format!("RECALL@1 ON {}", results[0].dataset);
    let path = out.join("recall_vs_angle.png");
    crate::plot::write_recall_plot(&path, &results, &title)?;
    Ok(Some(path))
}

/// Reads a `recall.json`.
pub fn read_results(path: &Path) -> Result<EvalResult, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    let r: EvalResult =
        serde_json::from_str(&text).map_err(|e| EvalError::io(path, format!("not a recall.json: {e}")))?;
    if r.format != "ref-eval/1" && r.format != FORMAT {
        return Err(EvalError::io(path, format!("format `{}`, this build reads ref-eval/1 and {FORMAT}", r.format)));
    }
    Ok(r)
}
