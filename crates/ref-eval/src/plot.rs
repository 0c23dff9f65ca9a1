//! The recall-versus-angle figure: Recall@1 of one or several methods per yaw angle with its
//! 95 % interval as a bar (each method's points shifted a little sideways so the bars of
//! several methods do not cover each other), the mean of each method in its legend entry;
//! SVG, PNG and PDF from `ref_figures`.

use std::path::{Path, PathBuf};

use ref_figures::Figure;
use ref_figures::chart::{LineChart, PALETTE, Series};

use crate::EvalError;
use crate::run::EvalResult;

/// Sideways shift of method `m` of `count`, as a fraction of the x range.
fn dodge(m: usize, count: usize) -> f64 {
    (m as f64 - (count.saturating_sub(1)) as f64 / 2.0) * 0.006
}

/// Recall@1 against yaw for each result, with 95 % intervals where the results have them.
/// `title` names what is plotted and on what; `subtitle` the conditions (may be empty).
pub fn recall_figure(results: &[EvalResult], title: &str, subtitle: &str) -> Result<Figure, EvalError> {
    let mut angles: Vec<f64> =
        results.iter().flat_map(|r| r.rows.iter().filter_map(|x| x.label.parse::<f64>().ok())).collect();
    angles.sort_by(f64::total_cmp);
    angles.dedup();
    let (Some(&lo), Some(&hi)) = (angles.first(), angles.last()) else {
        return Err(EvalError::Config("no per-angle results to plot (pooled protocol?)".into()));
    };
    let pad = ((hi - lo) * 0.05).max(5.0);
    let (x0, x1) = (lo - pad, hi + pad);
    let with_intervals = results.iter().any(|r| r.rows.iter().any(|x| x.recall_at_ci95.contains_key(&1)));
    let mut series = Vec::new();
    for (m, r) in results.iter().enumerate() {
        let shift = dodge(m, results.len()) * (x1 - x0);
        let mut s = Series::line(PALETTE[m % PALETTE.len()], Vec::new());
        s.markers = true;
        s.width = 3;
        for row in &r.rows {
            let (Ok(a), Some(&v)) = (row.label.parse::<f64>(), row.recall_at.get(&1)) else { continue };
            s.points.push((a + shift, v));
            if let Some(ci) = row.recall_at_ci95.get(&1) {
                s.bars.push((a + shift, ci.lo, ci.hi));
            }
        }
        let mean = r.rows.iter().find(|x| x.label == "mean").and_then(|x| x.recall_at.get(&1));
        s.label = match mean {
            Some(v) => format!("{} (mean {v:.1})", r.method),
            None => r.method.clone(),
        };
        series.push(s);
    }
    let chart = LineChart {
        title: title.to_owned(),
        subtitle: subtitle.to_owned(),
        x_label: "yaw offset of the reference camera (degrees)".into(),
        y_label: if with_intervals { "Recall@1 (%), bars: 95 % interval".into() } else { "Recall@1 (%)".into() },
        x: (x0, x1),
        y: (0.0, 100.0),
        x_ticks: angles,
        y_ticks: vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0],
        width: 1000,
        height: 620,
        series,
    };
    chart.figure().map_err(|e| EvalError::Config(e.to_string()))
}

/// Writes the figure of `results` as `<stem>.svg`, `<stem>.png` and `<stem>.pdf`; returns the
/// paths.
pub fn write_recall_figure(
    stem: &Path,
    results: &[EvalResult],
    title: &str,
    subtitle: &str,
) -> Result<Vec<PathBuf>, EvalError> {
    write_figure(stem, &recall_figure(results, title, subtitle)?)
}

/// Writes a figure's SVG, PNG and PDF beside `stem` (each atomically).
pub fn write_figure(stem: &Path, figure: &Figure) -> Result<Vec<PathBuf>, EvalError> {
    let mut out = Vec::new();
    for (ext, bytes) in figure.files().map_err(|e| EvalError::Config(e.to_string()))? {
        let path = stem.with_extension(ext);
        crate::report::write_atomic(&path, &bytes)?;
        out.push(path);
    }
    Ok(out)
}
