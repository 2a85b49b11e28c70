//! A study's results as tables: one row per cell and method (`cells.csv`), one per paired
//! test (`paired.csv`).

use std::collections::BTreeMap;
use std::fmt::Write;

use serde_json::Value;

use super::CellResult;
use crate::engine::dynamics::Outcome;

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

fn csv_value(value: &Value) -> String {
    match value {
        Value::String(s) => crate::domain::csv::field(s),
        Value::Null => String::new(),
        other => crate::domain::csv::field(&other.to_string()),
    }
}

/// One row per cell and method (and training seed for M-1): the setting as columns, then
/// counts, rates and 95% interval bounds. Loads in pandas as is.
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
    out.push_str(",mean_stages,mean_time_to_target,target_dominated_rate\n");
    for cell in cells {
        for e in &cell.evaluations {
            for (method, stats) in &e.stats {
                let _ = write!(out, "{}", cell.index);
                for key in vary.keys() {
                    let _ = write!(out, ",{}", cell.setting.get(key).map(csv_value).unwrap_or_default());
                }
                let opt = |v: Option<String>| v.unwrap_or_default();
                let _ = write!(
                    out,
                    ",{},{},{},{},{}",
                    e.label(*method),
                    opt(e.train_seed.map(|s| s.to_string())),
                    opt(e.weights_id.map(|w| w.to_string())),
                    opt(e.evaluation_id.map(|id| id.to_string())),
                    stats.episodes
                );
                for rate in [&stats.captured, &stats.reached, &stats.timeout] {
                    let _ = write!(out, ",{},{},{},{}", rate.count, rate.rate, rate.ci95[0], rate.ci95[1]);
                }
                let _ = writeln!(
                    out,
                    ",{},{},{}",
                    stats.mean_stages,
                    opt(stats.mean_time_to_target.map(|t| t.to_string())),
                    opt(cell.target_dominated.as_ref().map(|r| r.rate.to_string()))
                );
            }
        }
    }
    out
}
