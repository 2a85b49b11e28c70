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
        "Outcome of games: N = {}, v_e = {}, v_p = {vp}, {} arena {}, T_f = {:.3}, {episodes} episodes, seed {seed}, {} pursuit",
        game.pursuers(),
        game.evader_speed(),
        game.arena(),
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
    let _ = write!(out, "{:LABEL$}", "Decision (us/stage)");
    for method in report.methods.keys() {
        let us = report.decision_time_us.get(method).copied().unwrap_or(0.0);
        let _ = write!(out, "{:>COLUMN$}", format!("{us:.2}"));
    }
    out.push('\n');
    out
}

/// The end-of-run summary of `pegq train`.
pub fn training_summary(
    result: &crate::engine::training::TrainingResult,
    summary: &crate::engine::training::TrainingSummary,
) -> String {
    use crate::engine::q::QFunction;
    let mut out = String::new();
    let w = match result.q.as_ref().map(|m| &m.q) {
        Some(QFunction::Mlp(_)) => {
            let _ = writeln!(out, "network q = {}", result.q.as_ref().expect("a network").describe());
            None
        }
        Some(QFunction::Linear(w)) => Some(w.0),
        None => Some(result.w.0),
    };
    if let Some(w) = w {
        let _ = writeln!(
            out,
            "weights w = [{:.6}, {:.6}, {:.6}, {:.6}]  (heading, psi'_1, psi'_2, psi'_3)",
            w[0], w[1], w[2], w[3]
        );
    }
    let _ = writeln!(
        out,
        "{} after {} episodes, last |delta w| = {:.3e} (tol {:.1e})",
        if result.converged { "converged" } else { "NOT converged" },
        result.episodes,
        result.last_delta_w,
        result.params.tol
    );
    if let Some(n) = result.step_size_vanished_at {
        let _ = writeln!(
            out,
            "learning rate below {:.0e} from episode {n}: |delta w| after it reflects the vanished step, not convergence",
            crate::engine::training::STEP_SIZE_FLOOR
        );
    }
    let _ = writeln!(
        out,
        "training games: {} captured, {} reached, {} timeout; mean stages {:.1}; mean return {:.3} (last 100: {:.3})",
        summary.captured,
        summary.reached,
        summary.timeout,
        summary.mean_stages,
        summary.mean_return,
        summary.mean_return_last_100
    );
    out
}

/// Selects one of the outcome rates of a method's statistics.
type RatePicker = fn(&crate::engine::stats::MethodStats) -> &Rate;

/// A reproduced paper table: our rates with 95% intervals beside the paper's.
pub fn reproduced_table(
    result: &crate::lab::experiments::TableResult,
    spec: &crate::lab::experiments::ReproduceSpec,
) -> String {
    use crate::engine::policy::Method;
    let table = &result.table;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} ({} arena {}, {} episodes, seed {}; M-1 trained {} time(s) for {} episodes at v_e = {})",
        table.name,
        spec.arena,
        table.evaluation.grid,
        spec.episodes,
        spec.seed,
        spec.train_seeds,
        spec.training_episodes,
        table.training_evader_speed
    );
    const LABEL: usize = 18;
    const COLUMN: usize = 26;
    let _ = writeln!(
        out,
        "{:LABEL$}{:>COLUMN$}{:>COLUMN$}{:>COLUMN$}{:>10}{:>10}{:>10}",
        "", "M-1", "M-2", "M-3", "paper M-1", "paper M-2", "paper M-3"
    );
    let paper = |m: Method, captured: bool| {
        table
            .paper
            .iter()
            .find(|p| p.0 == m)
            .map_or("-".to_string(), |p| format!("{:.2}%", if captured { p.1 } else { p.2 }))
    };
    let m1 = |spread: &crate::engine::stats::Spread, rate: &dyn Fn(&crate::engine::stats::MethodStats) -> &Rate| {
        if result.m1_runs.len() == 1 {
            percent(rate(&result.m1_runs[0].stats))
        } else {
            seeds_text(spread)
        }
    };
    let rows: [(&str, &crate::engine::stats::Spread, RatePicker, Option<bool>); 3] = [
        ("Evader captured", &result.m1_captured, |s| &s.captured, Some(true)),
        ("Target reached", &result.m1_reached, |s| &s.reached, Some(false)),
        ("Timeout", &result.m1_timeout, |s| &s.timeout, None),
    ];
    for (label, spread, rate, paper_col) in rows {
        let _ = write!(out, "{label:LABEL$}{:>COLUMN$}", m1(spread, &rate));
        for m in [Method::M2, Method::M3] {
            let _ = write!(out, "{:>COLUMN$}", percent(rate(&result.baselines[&m])));
        }
        for m in [Method::M1, Method::M2, Method::M3] {
            let _ = write!(out, "{:>10}", paper_col.map_or("-".to_string(), |c| paper(m, c)));
        }
        out.push('\n');
    }
    for run in &result.m1_runs {
        let q = match &run.q {
            Some(model) => model.describe(),
            None => format!("w = [{:.4}, {:.4}, {:.4}, {:.4}]", run.w[0], run.w[1], run.w[2], run.w[3]),
        };
        let ending = match (run.step_size_vanished_at, run.converged) {
            (Some(k), _) => format!("{} episodes; the step size vanished at episode {k}", run.training_episodes),
            (None, true) => format!("converged after {} episodes", run.training_episodes),
            (None, false) => format!("not converged after {} episodes", run.training_episodes),
        };
        let _ = writeln!(out, "  M-1 training seed {}: {q}, {ending}", run.training_seed);
    }
    out
}

/// `pegq study`: one table per cell (rates with 95% intervals; M-1 pooled over its training
/// seeds with their spread), then the cell's paired tests.
pub fn study_tables(params: &crate::domain::study::StudyParams, cells: &[crate::domain::study::CellResult]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Study '{}': {} cells, {} episodes each, seed {}, methods {}",
        params.name,
        params.cells,
        params.episodes,
        params.seed,
        params.methods.iter().map(|m| m.as_str()).collect::<Vec<_>>().join(", ")
    );
    for cell in cells {
        let setting: Vec<String> = cell.setting.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        let _ = writeln!(
            out,
            "\nCell {}: {}",
            cell.index,
            if setting.is_empty() { "-".into() } else { setting.join(", ") }
        );
        if let Some(d) = &cell.target_dominated {
            let _ = writeln!(out, "  target-dominated games: {}", percent(d));
        }
        let _ = writeln!(out, "  {:<8}{:>28}{:>28}{:>28}", "method", "captured", "reached", "timeout");
        for (method, stats) in &cell.methods {
            let rate = |key: &str| -> String {
                serde_json::from_value::<Rate>(stats[key].clone()).map(|r| percent(&r)).unwrap_or_default()
            };
            let _ =
                writeln!(out, "  {:<8}{:>28}{:>28}{:>28}", method, rate("captured"), rate("reached"), rate("timeout"));
            if let Some(spread) = stats.get("spread") {
                let s = |key: &str| -> String {
                    serde_json::from_value::<crate::engine::stats::Spread>(spread[key].clone())
                        .map(|s| seeds_text(&s))
                        .unwrap_or_default()
                };
                let _ =
                    writeln!(out, "  {:<8}{:>28}{:>28}{:>28}", "  seeds", s("captured"), s("reached"), s("timeout"));
            }
        }
        if !cell.paired.is_empty() {
            let _ = writeln!(out, "  paired tests (exact McNemar, same games):");
            for t in &cell.paired {
                let seed = t.train_seed.map_or(String::new(), |s| format!(" (M-1 seed {s})"));
                let _ = writeln!(
                    out,
                    "    {} vs {} {}{}: {} only {}, {} only {}, p = {:.3e}",
                    t.a, t.b, t.outcome, seed, t.a, t.a_only, t.b, t.b_only, t.p_value
                );
            }
        }
        seed_test_lines(&mut out, &cell.seed_tests);
    }
    if cells.iter().any(|c| c.methods.values().any(|m| m.get("spread").is_some())) {
        let _ = writeln!(
            out,
            "
{SEEDS_NOTE}"
        );
    }
    out
}

/// What a learner's two rows say.
const SEEDS_NOTE: &str = "A learner's first row pools its seeds' games: its Wilson interval is conditional on the \
weights those seeds trained. Its `seeds` row is the mean over seeds with the 95% t-interval over them and their sd: \
the learner's own precision.";

/// A rate over training seeds: the mean, its 95% t-interval over the seeds, and their sd.
fn seeds_text(spread: &crate::engine::stats::Spread) -> String {
    match spread.ci95 {
        Some([lo, hi]) => {
            format!("{:.2}% [{:.2}, {:.2}] sd {:.2}", 100.0 * spread.mean, 100.0 * lo, 100.0 * hi, 100.0 * spread.sd)
        }
        None => format!("{:.2}%", 100.0 * spread.mean),
    }
}

/// A cell's tests over training seeds, one line each.
fn seed_test_lines(out: &mut String, tests: &[crate::domain::study::SeedTest]) {
    if tests.is_empty() {
        return;
    }
    let _ = writeln!(out, "  tests over training seeds (per-seed differences, exact sign and signed-rank tests):");
    for t in tests {
        let c = &t.comparison;
        let _ = writeln!(
            out,
            "    {} vs {} {} over {} seeds: mean difference {:+.2} points, {} higher on {}, {} on {}, tied {}; \
             sign p = {:.4}, Wilcoxon p = {:.4} (smallest attainable {:.4})",
            t.a,
            t.b,
            t.outcome,
            c.seeds,
            100.0 * c.mean_difference,
            t.a,
            c.a_higher,
            t.b,
            c.b_higher,
            c.ties,
            c.sign_p,
            c.wilcoxon_p,
            c.smallest_p
        );
    }
}

/// `pegq reproduce --readings`: for each table, one row per pursuit law with every method's
/// captured and reached rates (M-1: mean over its training seeds), the target-dominated share,
/// and the paper's figures; then M-1 against M-2 by the paired test.
pub fn readings_table(readings: &crate::lab::experiments::ReadingsTable) -> String {
    use crate::engine::policy::Method;
    let table = &readings.table;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} ({} arena {}, {} episodes, seed {}; M-1 trained {} time(s) at v_e = {})",
        table.name,
        study_arena(&readings.spec),
        table.evaluation.grid,
        readings.spec.episodes,
        readings.spec.seed,
        readings.spec.m1_runs.len(),
        table.training_evader_speed
    );
    let paper: Vec<String> = table.paper.iter().map(|(m, c, r)| format!("{} {c:.2}% / {r:.2}%", m.label())).collect();
    let _ = writeln!(out, "  paper, captured / reached: {}", paper.join(", "));
    let methods = [Method::M1, Method::M2, Method::M3, Method::Seek];
    for (outcome, key) in [("captured", "captured"), ("reached", "reached")] {
        let _ = write!(out, "  {:<17}", outcome);
        for m in methods {
            let _ = write!(out, "{:>24}", m.label());
        }
        let _ = writeln!(out, "{:>24}", "target-dominated");
        for cell in &readings.cells {
            let law = cell.setting.get("pursuit").and_then(|v| v.as_str()).unwrap_or("-");
            let _ = write!(out, "  {law:<17}");
            for m in methods {
                let stats = &cell.methods[m.as_str()];
                let text = if m == Method::M1 {
                    let s = &stats["spread"][key];
                    format!(
                        "{:.2}% sd {:.2}",
                        100.0 * s["mean"].as_f64().unwrap_or(0.0),
                        100.0 * s["sd"].as_f64().unwrap_or(0.0)
                    )
                } else {
                    serde_json::from_value::<Rate>(stats[key].clone()).map(|r| percent(&r)).unwrap_or_default()
                };
                let _ = write!(out, "{text:>24}");
            }
            let dominated = cell.target_dominated.as_ref().map_or("-".to_string(), percent);
            let _ = writeln!(out, "{dominated:>24}");
        }
    }
    let _ = writeln!(out, "  M-1 against M-2 on the same games, each training seed by the exact McNemar test:");
    for cell in &readings.cells {
        let law = cell.setting.get("pursuit").and_then(|v| v.as_str()).unwrap_or("-");
        for outcome in ["captured", "reached"] {
            let tests: Vec<_> = cell
                .paired
                .iter()
                .filter(|t| {
                    t.outcome.as_str() == outcome && matches!((t.a.as_str(), t.b.as_str()), ("m1", "m2") | ("m2", "m1"))
                })
                .collect();
            // (M-1 only, M-2 only) of each training seed.
            let counts: Vec<(u64, u64, f64)> = tests
                .iter()
                .map(|t| if t.a == "m1" { (t.a_only, t.b_only, t.p_value) } else { (t.b_only, t.a_only, t.p_value) })
                .collect();
            // Capture is bad for the evader, reaching the target good.
            let m1_better = |m1: u64, m2: u64| if outcome == "captured" { m1 < m2 } else { m1 > m2 };
            let better = counts.iter().filter(|&&(m1, m2, p)| p < 0.05 && m1_better(m1, m2)).count();
            let worse = counts.iter().filter(|&&(m1, m2, p)| p < 0.05 && m1_better(m2, m1)).count();
            let largest_p = counts.iter().map(|c| c.2).fold(0.0, f64::max);
            let _ = writeln!(
                out,
                "    {law:<17} {outcome:<9} M-1 better on {better}, worse on {worse} of {} seeds (p < 0.05; largest p {largest_p:.2e})",
                counts.len()
            );
        }
    }
    out
}

/// `pegq reproduce --learners`: for each table, the paper's figures, then M-2, M-3 and every
/// learner's M-1 (pooled over its training seeds, with the spread over seeds and the training
/// cost), then every pair of learners by the paired test, seed by seed.
pub fn learners_table(readings: &crate::lab::experiments::ReadingsTable) -> String {
    use crate::domain::study::display_label;
    let table = &readings.table;
    let mut out = String::new();
    let Some(cell) = readings.cells.first() else { return out };
    let seeds = readings.spec.m1_runs.iter().filter_map(|r| r.train_seed()).collect::<std::collections::BTreeSet<_>>();
    let _ = writeln!(
        out,
        "{} ({} arena {}, {} episodes, seed {}; each learner trained with {} seed(s) at v_e = {})",
        table.name,
        study_arena(&readings.spec),
        table.evaluation.grid,
        readings.spec.episodes,
        readings.spec.seed,
        seeds.len(),
        table.training_evader_speed
    );
    let paper: Vec<String> = table.paper.iter().map(|(m, c, r)| format!("{} {c:.2}% / {r:.2}%", m.label())).collect();
    let _ = writeln!(out, "  paper, captured / reached: {}", paper.join(", "));
    let _ = writeln!(
        out,
        "  {:<20}{:>26}{:>26}{:>24}  training",
        "method", "captured [95% CI]", "reached [95% CI]", "per seed: sd capt/reach"
    );
    for (label, stats) in &cell.methods {
        let rate =
            |key: &str| serde_json::from_value::<Rate>(stats[key].clone()).map(|r| percent(&r)).unwrap_or_default();
        let spread = |key: &str| stats["spread"][key]["sd"].as_f64().map(|sd| format!("{:.2}", 100.0 * sd));
        let per_seed = match (spread("captured"), spread("reached")) {
            (Some(c), Some(r)) => format!("{c} / {r}"),
            _ => "-".into(),
        };
        let runs: Vec<_> = cell.training.iter().filter(|t| &t.method == label).collect();
        let training = if runs.is_empty() {
            String::new()
        } else {
            let episodes: u64 = runs.iter().map(|t| t.episodes).sum();
            let seconds: f64 = runs.iter().filter_map(|t| t.seconds).sum();
            let converged = runs.iter().filter(|t| t.converged).count();
            format!(
                "{} episodes/run, {seconds:.1} s in all, {converged}/{} converged",
                episodes / runs.len() as u64,
                runs.len()
            )
        };
        let _ = writeln!(
            out,
            "  {:<20}{:>26}{:>26}{per_seed:>24}  {training}",
            display_label(label),
            rate("captured"),
            rate("reached")
        );
    }
    let learners: Vec<&String> = cell.methods.keys().filter(|k| k.starts_with("m1:")).collect();
    if learners.len() > 1 {
        let _ = writeln!(out, "  learner against learner on the same games, seed by seed (exact McNemar, p < 0.05):");
    }
    for (i, a) in learners.iter().enumerate() {
        for b in &learners[i + 1..] {
            for outcome in ["captured", "reached"] {
                let tests: Vec<_> =
                    cell.paired.iter().filter(|t| &&t.a == a && &&t.b == b && t.outcome.as_str() == outcome).collect();
                let more = tests.iter().filter(|t| t.p_value < 0.05 && t.a_only > t.b_only).count();
                let fewer = tests.iter().filter(|t| t.p_value < 0.05 && t.a_only < t.b_only).count();
                let (a_only, b_only) = tests.iter().fold((0, 0), |(x, y), t| (x + t.a_only, y + t.b_only));
                let _ = writeln!(
                    out,
                    "    {} vs {} {outcome}: {} more often in {more} of {} seeds, less often in {fewer}; games {} only {a_only}, {} only {b_only}",
                    display_label(a),
                    display_label(b),
                    display_label(a),
                    tests.len(),
                    display_label(a),
                    display_label(b),
                );
            }
        }
    }
    out
}

/// The arena a study's games are played in, by name.
fn study_arena(spec: &crate::domain::study::StudyParams) -> &str {
    spec.game.get("arena").and_then(serde_json::Value::as_str).unwrap_or(crate::engine::params::Arena::Open.as_str())
}
