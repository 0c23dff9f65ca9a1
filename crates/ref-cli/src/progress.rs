//! Progress bars: one bar type that reports both the capture's and the evaluation's progress.
//! A bar stays hidden until its work starts (no empty "0/0" bar) and shows rates rounded to a
//! tenth (`9.8/s`, not `9.7525/s`).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};

/// A rate with two or three significant digits: `12/s`, `9.8/s`, `0.13/s`.
pub fn rate(per_sec: f64) -> String {
    match per_sec {
        r if r >= 10.0 => format!("{r:.0}/s"),
        r if r >= 1.0 => format!("{r:.1}/s"),
        r => format!("{r:.2}/s"),
    }
}

/// The project's bar style for `template`, with the `{rate}` key.
pub fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .with_key("rate", |state: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = w.write_str(&rate(state.per_sec()));
        })
        .progress_chars("=> ")
}

/// A terminal progress bar.
pub struct Bar(pub ProgressBar);

impl Bar {
    /// A bar with `template` (indicatif's syntax; `{rate}` is the rounded rate).
    pub fn new(template: &str) -> Bar {
        Bar(ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden()).with_style(style(template)))
    }

    /// Shows the bar for `total` steps of `message`.
    pub fn begin(&self, total: u64, message: &str) {
        self.0.set_draw_target(ProgressDrawTarget::stderr());
        self.0.set_length(total);
        self.0.set_message(message.to_owned());
    }
}

impl ref_capture::dataset::Progress for Bar {
    fn start(&self, total: u64, skipped: u64, message: &str) {
        self.begin(total, message);
        self.0.set_position(skipped);
        self.0.reset_eta();
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl ref_eval::Progress for Bar {
    fn start(&self, stage: &str, total: u64) {
        self.0.reset();
        self.begin(total, stage);
    }
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}
