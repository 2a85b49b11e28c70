//! The progress bar of the one-shot commands.

use std::borrow::Cow;
use std::io::IsTerminal;
use std::time::Instant;

/// A progress bar on stderr when it is a terminal (episodes done, rate, time left); nothing
/// otherwise or with `--quiet`.
pub struct Progress {
    bar: indicatif::ProgressBar,
    started: Instant,
}

impl Progress {
    pub fn new(quiet: bool) -> Self {
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::with_draw_target(Some(0), indicatif::ProgressDrawTarget::stderr())
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {human_pos}/{human_len} episodes, {msg}, {eta} left",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        Self { bar, started: Instant::now() }
    }

    pub fn set(&self, done: u64, total: u64, label: impl Into<Cow<'static, str>>) {
        let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-3);
        self.bar.set_length(total);
        self.bar.set_position(done);
        self.bar.set_prefix(label);
        self.bar.set_message(format!("{rate:.0}/s"));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
