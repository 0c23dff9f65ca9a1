//! The loss curves of a run as a self-contained SVG (`<out>.train/loss.svg`, rewritten at
//! every checkpoint): the total and the three terms against the step, each as a 25-step moving
//! average over the raw values drawn faintly, and, where the log has them, the reliability
//! term's mean AP and mean confidence (dashed).

use crate::train::LogEntry;

/// A curve: its legend, its colour, its dash pattern and the value it plots (`None`: no point).
type Series = (&'static str, &'static str, &'static str, Box<dyn Fn(&LogEntry) -> Option<f32>>);

const W: f64 = 720.0;
const H: f64 = 400.0;
const LEFT: f64 = 56.0;
const RIGHT: f64 = 150.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 40.0;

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

/// The SVG of `log` titled `title`.
pub fn loss_svg(title: &str, log: &[LogEntry]) -> String {
    let series: [Series; 6] = [
        ("total", "#222222", "", Box::new(|e| Some(e.total))),
        ("AP (reliability)", "#1f77b4", "", Box::new(|e| Some(e.reliability))),
        ("cosim", "#2ca02c", "", Box::new(|e| Some(e.cosim))),
        ("peaky", "#d62728", "", Box::new(|e| Some(e.peaky))),
        ("mean AP", "#9467bd", "6 3", Box::new(|e| e.ap)),
        ("mean reliability", "#8c564b", "6 3", Box::new(|e| e.confidence)),
    ];
    let steps = log.last().map_or(1, |e| e.step.max(1)) as f64;
    let ymax = log.iter().map(|e| f64::from(e.total)).fold(0.0f64, f64::max).max(1e-6) * 1.05;
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let px = |s: f64| LEFT + pw * s / steps;
    let py = |v: f64| TOP + ph * (1.0 - (v / ymax).clamp(0.0, 1.0));
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" \
         font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{LEFT}\" y=\"18\" font-size=\"14\">{}</text>\n",
        escape(title)
    );
    // Axes and ticks.
    svg.push_str(&format!("<path d=\"M{LEFT} {TOP} V{} H{}\" stroke=\"black\" fill=\"none\"/>\n", TOP + ph, LEFT + pw));
    for k in 0..=5 {
        let v = ymax * f64::from(k) / 5.0;
        svg.push_str(&format!(
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{v:.2}</text><path d=\"M{LEFT} {:.1} h{pw}\" stroke=\"#dddddd\"/>\n",
            LEFT - 6.0,
            py(v) + 4.0,
            py(v)
        ));
        let s = steps * f64::from(k) / 5.0;
        svg.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{:.0}</text>\n",
            px(s),
            TOP + ph + 16.0,
            s
        ));
    }
    svg.push_str(&format!("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">step</text>\n", LEFT + pw / 2.0, H - 6.0));
    let mut drawn = 0;
    for (name, colour, dash, get) in &series {
        let points: Vec<(usize, f64)> = log.iter().filter_map(|e| get(e).map(|v| (e.step, f64::from(v)))).collect();
        if points.is_empty() {
            continue;
        }
        let raw: Vec<f64> = points.iter().map(|p| p.1).collect();
        let smooth = moving_average(&raw, 25);
        let dashes = if dash.is_empty() { String::new() } else { format!(" stroke-dasharray=\"{dash}\"") };
        for (vals, width, opacity) in [(&raw, 0.6, 0.25), (&smooth, 1.8, 1.0)] {
            let mut d = String::new();
            for ((step, _), v) in points.iter().zip(vals.iter()) {
                d.push_str(&format!("{}{:.1} {:.1}", if d.is_empty() { "M" } else { " L" }, px(*step as f64), py(*v)));
            }
            svg.push_str(&format!(
                "<path d=\"{d}\" stroke=\"{colour}\" stroke-width=\"{width}\" stroke-opacity=\"{opacity}\"{dashes} fill=\"none\"/>\n"
            ));
        }
        let y = TOP + 14.0 + 18.0 * f64::from(drawn);
        drawn += 1;
        svg.push_str(&format!(
            "<path d=\"M{} {y:.1} h18\" stroke=\"{colour}\" stroke-width=\"2\"{dashes}/><text x=\"{}\" y=\"{:.1}\">{name} {:.3}</text>\n",
            W - RIGHT + 10.0,
            W - RIGHT + 32.0,
            y + 4.0,
            smooth.last().copied().unwrap_or(f64::NAN)
        ));
    }
    svg.push_str("</svg>\n");
    svg
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_every_series_and_escapes_the_title() {
        let log: Vec<LogEntry> = (1..=40)
            .map(|s| LogEntry {
                step: s,
                total: 2.0 - s as f32 * 0.01,
                reliability: 0.7,
                cosim: 0.2,
                peaky: 0.9,
                seconds: s as f64,
                ap: None,
                confidence: None,
                rotation_range_deg: None,
            })
            .collect();
        let svg = loss_svg("a <b>", &log);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<path d=\"M").count() - 1 - 6 - 4, 8, "two lines per series");
        assert!(!svg.contains("mean AP"), "a log without diagnostics draws none");
        assert!(svg.contains("a &lt;b&gt;"));
        assert!(svg.contains("total 1.72"), "the legend shows the smoothed last value");
    }

    #[test]
    fn draws_the_diagnostics_where_the_log_has_them() {
        // A resumed run: the first 20 steps were logged before the diagnostics existed.
        let log: Vec<LogEntry> = (1..=40)
            .map(|s| LogEntry {
                step: s,
                total: 1.5,
                reliability: 0.5,
                cosim: 0.1,
                peaky: 0.4,
                seconds: s as f64,
                ap: (s > 20).then_some(0.25),
                confidence: (s > 20).then_some(0.125),
                rotation_range_deg: None,
            })
            .collect();
        let svg = loss_svg("run", &log);
        assert_eq!(svg.matches("<path d=\"M").count() - 1 - 6 - 6, 12, "two lines per series, six series");
        assert!(svg.contains("mean AP 0.250") && svg.contains("mean reliability 0.125"));
        assert_eq!(svg.matches("stroke-dasharray").count(), 6, "the diagnostics are dashed");
        // Their lines start at step 21, not at step 1.
        let first_dashed = svg.split('\n').find(|l| l.contains("stroke-dasharray")).unwrap_or_default();
        let x0: f64 = first_dashed
            .split("d=\"M")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|x| x.parse().ok())
            .unwrap_or(f64::NAN);
        let pw = W - LEFT - RIGHT;
        assert!((x0 - (LEFT + pw * 21.0 / 40.0)).abs() < 0.1, "{first_dashed}");
    }
}
