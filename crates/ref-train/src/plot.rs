//! The loss curves of a run (`<out>.train/loss.svg`, `.png` and `.pdf`, rewritten at every
//! checkpoint): the total and the three terms against the step, each as a 25-step moving
//! average over the raw values drawn faintly, and, where the log has them, the reliability
//! term's mean AP and mean confidence (dashed). Drawn by `ref_figures`.

use ref_figures::Figure;
use ref_figures::chart::{LineChart, Series};

use crate::train::LogEntry;

/// A curve: its legend, its colour, whether it is dashed, and the value it plots (`None`: no
/// point).
type Curve = (&'static str, [u8; 3], bool, Box<dyn Fn(&LogEntry) -> Option<f32>>);

fn moving_average(v: &[f64], n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    for i in 0..v.len() {
        sum += v[i];
        if i >= n {
            sum -= v[i - n];
        }
        out.push(sum / (i + 1).min(n) as f64);
    }
    out
}

/// The chart of `log` titled `title`.
pub fn loss_chart(title: &str, log: &[LogEntry]) -> LineChart {
    let curves: [Curve; 6] = [
        ("total", [34, 34, 34], false, Box::new(|e| Some(e.total))),
        ("AP (reliability)", [31, 119, 180], false, Box::new(|e| Some(e.reliability))),
        ("cosim", [44, 160, 44], false, Box::new(|e| Some(e.cosim))),
        ("peaky", [214, 39, 40], false, Box::new(|e| Some(e.peaky))),
        ("mean AP", [148, 103, 189], true, Box::new(|e| e.ap)),
        ("mean reliability", [140, 86, 75], true, Box::new(|e| e.confidence)),
    ];
    let steps = log.last().map_or(1, |e| e.step.max(1)) as f64;
    let ymax = log.iter().map(|e| f64::from(e.total)).fold(0.0f64, f64::max).max(1e-6) * 1.05;
    let mut series = Vec::new();
    for (name, rgb, dashed, get) in &curves {
        let points: Vec<(f64, f64)> =
            log.iter().filter_map(|e| get(e).map(|v| (e.step as f64, f64::from(v)))).collect();
        if points.is_empty() {
            continue;
        }
        let raw: Vec<f64> = points.iter().map(|p| p.1).collect();
        let smooth = moving_average(&raw, 25);
        let mut faint = Series::line(*rgb, points.clone());
        faint.faint = true;
        faint.dashed = *dashed;
        let mut line = Series::line(*rgb, points.iter().zip(&smooth).map(|(p, v)| (p.0, *v)).collect());
        line.dashed = *dashed;
        line.label = format!("{name} {:.3}", smooth.last().copied().unwrap_or(f64::NAN));
        series.push(faint);
        series.push(line);
    }
    LineChart {
        title: title.to_owned(),
        subtitle: "faint: each step; solid: 25-step moving average (its last value in the legend)".into(),
        x_label: "step".into(),
        y_label: "loss".into(),
        x: (0.0, steps),
        y: (0.0, ymax),
        x_ticks: Vec::new(),
        y_ticks: Vec::new(),
        width: 900,
        height: 500,
        series,
    }
}

/// The figure of `log` titled `title`.
pub fn loss_figure(title: &str, log: &[LogEntry]) -> Result<Figure, ref_figures::FigureError> {
    loss_chart(title, log).figure()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(diagnostics_from: Option<usize>) -> Vec<LogEntry> {
        (1..=40)
            .map(|s| LogEntry {
                step: s,
                total: 2.0 - s as f32 * 0.01,
                reliability: 0.7,
                cosim: 0.2,
                peaky: 0.9,
                seconds: s as f64,
                ap: diagnostics_from.is_some_and(|d| s > d).then_some(0.25),
                confidence: diagnostics_from.is_some_and(|d| s > d).then_some(0.125),
                rotation_range_deg: None,
            })
            .collect()
    }

    #[test]
    fn plots_every_series_and_escapes_the_title() {
        let c = loss_chart("a <b>", &log(None));
        assert_eq!(c.series.len(), 8, "a faint and a smoothed line per term");
        let f = c.figure().unwrap_or_else(|e| panic!("{e}"));
        assert!(f.svg.starts_with("<svg") && f.svg.contains("a &lt;b&gt;"));
        assert!(!f.svg.contains("mean AP"), "a log without diagnostics draws none");
        assert!(f.svg.contains("total 1.72"), "the legend shows the smoothed last value");
        assert!(f.png(1.0).unwrap_or_default().starts_with(b"\x89PNG"));
    }

    #[test]
    fn draws_the_diagnostics_where_the_log_has_them() {
        // A resumed run: the first 20 steps were logged before the diagnostics existed.
        let c = loss_chart("run", &log(Some(20)));
        assert_eq!(c.series.len(), 12, "six terms");
        let dashed: Vec<&Series> = c.series.iter().filter(|s| s.dashed).collect();
        assert_eq!(dashed.len(), 4, "the diagnostics are dashed");
        // Their lines start at step 21, not at step 1.
        assert!(dashed.iter().all(|s| s.points.first().map(|p| p.0) == Some(21.0)));
        let svg = c.figure().unwrap_or_else(|e| panic!("{e}")).svg;
        assert!(svg.contains("mean AP 0.250") && svg.contains("mean reliability 0.125"));
    }
}
