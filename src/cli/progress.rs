//! The progress bar of the one-shot commands.

use std::borrow::Cow;
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A progress bar on stderr when it is a terminal (what is running, episodes done, rate, time
/// left); nothing otherwise or with `--quiet`.
pub struct Progress {
    bar: indicatif::ProgressBar,
    phase: Mutex<Phase>,
}

/// The part of a run the bar shows now (a table, a study's trainings, one of its cells): rate
/// and time left are measured from its start (the update before its first), so neither the
/// time before it nor a jump of the count before it (trainings done at once) skews them.
struct Phase {
    label: String,
    started: Instant,
    done_at_start: u64,
    /// The last update: when, and the count then.
    last: (Instant, u64),
}

impl Progress {
    pub fn new(quiet: bool) -> Self {
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::with_draw_target(Some(0), indicatif::ProgressDrawTarget::stderr())
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {human_pos}/{human_len} episodes, {msg}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        let now = Instant::now();
        let phase = Phase { label: String::new(), started: now, done_at_start: 0, last: (now, 0) };
        Self { bar, phase: Mutex::new(phase) }
    }

    /// Show `done` of `total` in phase `label`.
    pub fn set(&self, done: u64, total: u64, label: impl Into<Cow<'static, str>>) {
        self.set_with(done, total, label, None);
    }

    /// [`Self::set`] with a detail after the rate (e.g. a training's last |delta w|).
    pub fn set_with(&self, done: u64, total: u64, label: impl Into<Cow<'static, str>>, detail: Option<String>) {
        let label = label.into();
        let mut phase = self.phase.lock().unwrap_or_else(|e| e.into_inner());
        let (last_at, last_done) = phase.last;
        if phase.label != label || done < phase.done_at_start {
            let (started, done_at_start) =
                if done >= last_done { (last_at, last_done) } else { (Instant::now(), done) };
            phase.label = label.to_string();
            phase.started = started;
            phase.done_at_start = done_at_start;
        }
        phase.last = (Instant::now(), done);
        let elapsed = phase.started.elapsed().as_secs_f64();
        let counted = done - phase.done_at_start;
        let rate = counted as f64 / elapsed.max(1e-3);
        let left = match counted {
            0 => "time left unknown".to_string(),
            _ => format!("{} left", human(Duration::from_secs_f64(total.saturating_sub(done) as f64 / rate))),
        };
        let detail = detail.map_or_else(String::new, |d| format!(", {d}"));
        self.bar.set_length(total);
        self.bar.set_position(done);
        self.bar.set_prefix(label);
        self.bar.set_message(format!("{rate:.0}/s, {left}{detail}"));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// 42s, 3m 05s, 1h 02m.
fn human(d: Duration) -> String {
    let s = d.as_secs();
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, s % 3600 / 60),
    }
}
