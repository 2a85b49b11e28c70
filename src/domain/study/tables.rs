//! A study's results as tables: one row per cell and method (`cells.csv`), one per paired
//! test (`paired.csv`).

use std::collections::BTreeMap;
use std::fmt::Write;

use serde_json::Value;

use super::CellResult;
use crate::engine::dynamics::Outcome;
use crate::engine::stats::{MethodStats, Spread};

/// One row per paired test: the cell and its setting, the two methods, the outcome, the
/// discordant counts, the exact McNemar p-value and its Holm adjustment (call
/// [`adjust_holm`] first), and the M-1 side's training seed and weights.
pub fn paired_csv(vary: &BTreeMap<String, Vec<Value>>, cells: &[CellResult]) -> String {
    let mut out = String::from("cell");
    for key in vary.keys() {
        let _ = write!(out, ",{}", crate::domain::csv::field(key));
    }
    out.push_str(",a,b,outcome,a_only,b_only,p_value,p_holm,train_seed,weights_id,b_weights_id\n");
    let opt = |v: Option<String>| v.unwrap_or_default();
    for cell in cells {
        for t in &cell.paired {
            let _ = write!(out, "{}", cell.index);
            for key in vary.keys() {
                let _ = write!(out, ",{}", cell.setting.get(key).map(csv_value).unwrap_or_default());
            }
            let _ = writeln!(
                out,
                ",{},{},{},{},{},{},{},{},{},{}",
                crate::domain::csv::field(&t.a),
                crate::domain::csv::field(&t.b),
                t.outcome,
                t.a_only,
                t.b_only,
                t.p_value,
                opt(t.p_holm.map(|p| p.to_string())),
                opt(t.train_seed.map(|s| s.to_string())),
                opt(t.weights_id.map(|w| w.to_string())),
                opt(t.b_weights_id.map(|w| w.to_string())),
            );
        }
    }
    out
}

/// A varied value as a CSV field: a string as itself, anything else as JSON.
pub fn csv_value(value: &Value) -> String {
    match value {
        Value::String(s) => crate::domain::csv::field(s),
        Value::Null => String::new(),
        other => crate::domain::csv::field(&other.to_string()),
    }
}

/// One row per cell and method (and training seed for M-1): the setting as columns, then
/// counts, rates and 95% interval bounds. A learner of two or more seeds also gets a row of
/// its seeds pooled (`train_seed` empty, `seeds` their number): its Wilson bounds are
/// conditional on the trained weights, and the `*_seeds_*` columns hold the mean rate over the
/// seeds, their sd and the 95% t-interval of that mean. Loads in pandas as is.
pub fn cells_csv(vary: &BTreeMap<String, Vec<Value>>, cells: &[CellResult]) -> String {
    let mut out = String::from("cell");
    for key in vary.keys() {
        let _ = write!(out, ",{}", crate::domain::csv::field(key));
    }
    out.push_str(",method,train_seed,weights_id,evaluation_id,episodes");
    for outcome in Outcome::OF_THE_GAME {
        let o = outcome.as_str();
        let _ = write!(out, ",{o},{o}_rate,{o}_ci_low,{o}_ci_high");
    }
    out.push_str(",mean_stages,mean_time_to_target,target_dominated_rate,seeds");
    for outcome in Outcome::OF_THE_GAME {
        let o = outcome.as_str();
        let _ = write!(out, ",{o}_seeds_mean,{o}_seeds_sd,{o}_seeds_ci_low,{o}_seeds_ci_high");
    }
    out.push('\n');
    let no_seeds = ",".repeat(1 + 4 * Outcome::OF_THE_GAME.len());
    for cell in cells {
        let row = Row { out: &mut out, vary, cell };
        let mut row = row;
        for e in &cell.evaluations {
            for (method, stats) in &e.stats {
                let ids = [e.train_seed.map(|s| s.to_string()), e.weights_id.map(|w| w.to_string())];
                row.write(&e.label(*method), ids, e.evaluation_id.map(|id| id.to_string()), stats);
                row.out.push_str(&no_seeds);
                row.out.push('\n');
            }
        }
        for (label, value) in &cell.methods {
            let (Some(spread), Ok(stats)) = (value.get("spread"), serde_json::from_value::<MethodStats>(value.clone()))
            else {
                continue;
            };
            let seeds = value["per_seed"].as_array().map_or(0, Vec::len);
            row.write(label, [None, None], None, &stats);
            let _ = write!(row.out, ",{seeds}");
            for outcome in Outcome::OF_THE_GAME {
                match serde_json::from_value::<Spread>(spread[outcome.as_str()].clone()) {
                    Ok(s) => {
                        let [lo, hi] = s.ci95.map_or([String::new(), String::new()], |b| b.map(|v| v.to_string()));
                        let _ = write!(row.out, ",{},{},{lo},{hi}", s.mean, s.sd);
                    }
                    Err(_) => row.out.push_str(",,,,"),
                }
            }
            row.out.push('\n');
        }
    }
    out
}

/// The writer of one cell's rows of `cells.csv`.
struct Row<'a> {
    out: &'a mut String,
    vary: &'a BTreeMap<String, Vec<Value>>,
    cell: &'a CellResult,
}

impl Row<'_> {
    /// A row up to its target-dominated share: the cell, its setting, `label`, the training
    /// seed and weights (`ids`), the evaluation, and the statistics.
    fn write(&mut self, label: &str, ids: [Option<String>; 2], evaluation: Option<String>, stats: &MethodStats) {
        let out = &mut *self.out;
        let _ = write!(out, "{}", self.cell.index);
        for key in self.vary.keys() {
            let _ = write!(out, ",{}", self.cell.setting.get(key).map(csv_value).unwrap_or_default());
        }
        let [seed, weights] = ids.map(Option::unwrap_or_default);
        let _ = write!(out, ",{},{seed},{weights},{},{}", label, evaluation.unwrap_or_default(), stats.episodes);
        for rate in [&stats.captured, &stats.reached, &stats.timeout] {
            let _ = write!(out, ",{},{},{},{}", rate.count, rate.rate, rate.ci95[0], rate.ci95[1]);
        }
        let opt = |v: Option<String>| v.unwrap_or_default();
        let _ = write!(
            out,
            ",{},{},{}",
            stats.mean_stages,
            opt(stats.mean_time_to_target.map(|t| t.to_string())),
            opt(self.cell.target_dominated.as_ref().map(|r| r.rate.to_string()))
        );
    }
}
