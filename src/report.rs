//! Plain-text rendering of results for the command line.

use std::fmt::Write;

use crate::engine::evaluation::EvaluationReport;
use crate::engine::params::Game;
use crate::engine::pursuit::PursuitPolicy;
use crate::engine::stats::Rate;

fn percent(rate: &Rate) -> String {
    format!("{:6.2}% [{:5.2}, {:5.2}]", 100.0 * rate.rate, 100.0 * rate.ci95[0], 100.0 * rate.ci95[1])
}

/// A table in the layout of the paper's Tables I and II: one column per method, with 95%
/// Wilson intervals in brackets.
pub fn evaluation_table(
    game: &Game,
    episodes: u64,
    seed: u64,
    pursuit: PursuitPolicy,
    report: &EvaluationReport,
) -> String {
    let speeds = game.pursuer_speeds();
    let vp = if speeds.iter().all(|&s| s == speeds[0]) { format!("{}", speeds[0]) } else { format!("{speeds:?}") };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Outcome of games: N = {}, v_e = {}, v_p = {vp}, arena {}, T_f = {:.3}, {episodes} episodes, seed {seed}, {} pursuit",
        game.pursuers(),
        game.evader_speed(),
        game.grid(),
        game.max_time(),
        pursuit.as_str().replace('_', "-"),
    );
    const LABEL: usize = 22;
    const COLUMN: usize = 26;
    let _ = write!(out, "{:LABEL$}", "Method");
    for method in report.methods.keys() {
        let _ = write!(out, "{:>COLUMN$}", method.label());
    }
    out.push('\n');
    let mut row = |label: &str, cell: &dyn Fn(&crate::engine::stats::MethodStats) -> String| {
        let _ = write!(out, "{label:LABEL$}");
        for stats in report.methods.values() {
            let _ = write!(out, "{:>COLUMN$}", cell(stats));
        }
        out.push('\n');
    };
    row("Evader captured", &|s| percent(&s.captured));
    row("Target reached", &|s| percent(&s.reached));
    row("Timeout", &|s| percent(&s.timeout));
    row("Mean stages", &|s| format!("{:.1}", s.mean_stages));
    row("Mean time to target", &|s| s.mean_time_to_target.map_or("-".to_string(), |t| format!("{t:.3}")));
    out
}
