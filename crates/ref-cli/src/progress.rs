//! Progress bars: one bar type that reports both the capture's and the evaluation's progress.

use indicatif::{ProgressBar, ProgressStyle};

/// A terminal progress bar.
pub struct Bar(pub ProgressBar);

impl Bar {
    /// A bar with `template` (indicatif's syntax).
    pub fn new(template: &str) -> Bar {
        Bar(ProgressBar::new(0).with_style(
            ProgressStyle::with_template(template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        ))
    }
}

impl ref_capture::dataset::Progress for Bar {
    fn start(&self, total: u64, skipped: u64, message: &str) {
        self.0.set_length(total);
        self.0.set_position(skipped);
        self.0.reset_eta();
        self.0.set_message(message.to_owned());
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
        self.0.set_length(total);
        self.0.set_message(stage.to_string());
    }
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}
