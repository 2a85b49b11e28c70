//! Evaluation on paired games from Python: built-in methods through the engine's own
//! `Evaluator` (so the numbers are the server's), the statistics of games a Python policy
//! played, and the server's exact paired test.

use std::collections::BTreeMap;
use std::ops::ControlFlow;

use pegq_engine::dynamics::Outcome;
use pegq_engine::evaluation::{EvaluationSpec, Evaluator};
use pegq_engine::policy::Method;
use pegq_engine::stats::{mcnemar_exact, StatsAccumulator};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::Serialize;

use crate::game::{setup, value_error};
use crate::policy::BuiltinPolicy;

/// Every game of one method, in index order.
#[derive(Default, Serialize)]
struct Games {
    outcome: Vec<Outcome>,
    stages: Vec<u32>,
    final_time: Vec<f64>,
}

/// The statistics of one method and its games, as JSON text (parsed on the Python side).
#[derive(Serialize)]
struct MethodResult {
    #[serde(flatten)]
    stats: pegq_engine::stats::MethodStats,
    games: Games,
}

/// Play built-in `policies` on games (seed, 0..episodes) of the game `kwargs`; returns, as
/// JSON text, `{"methods": {name: {statistics, "games": ...}}, "target_dominated": rate}`.
#[pyfunction]
#[pyo3(signature = (policies, episodes, seed, **game))]
pub fn evaluate_builtin(
    py: Python<'_>,
    policies: Vec<PyRef<'_, BuiltinPolicy>>,
    episodes: u64,
    seed: u64,
    game: Option<&Bound<'_, PyDict>>,
) -> PyResult<String> {
    let setup = setup(game)?;
    let models: Vec<_> = policies.iter().filter_map(|p| p.model.clone()).collect();
    if models.len() > 1 {
        return Err(PyValueError::new_err(
            "policies: one M-1 per call (each plays the same games, so call once per model)",
        ));
    }
    let spec = EvaluationSpec {
        game: setup.game.spec().clone(),
        methods: policies.iter().map(|p| p.method).collect(),
        episodes,
        seed,
        pursuit: setup.pursuit,
        weights: models.into_iter().next(),
        initial_conditions: None,
    };
    let evaluator = Evaluator::new(&spec).map_err(value_error)?;
    let json = py.detach(|| {
        // The evaluator's own run: its statistics are the server's, and the games are kept
        // beside them batch by batch.
        let mut games: BTreeMap<Method, Games> = BTreeMap::new();
        let report = evaluator.run(|batch| {
            for r in batch {
                let g = games.entry(r.method).or_default();
                g.outcome.push(r.outcome);
                g.stages.push(r.stages);
                g.final_time.push(r.final_time);
            }
            ControlFlow::Continue(())
        });
        let methods: BTreeMap<&str, MethodResult> = report
            .methods
            .into_iter()
            .map(|(m, stats)| (m.as_str(), MethodResult { stats, games: games.remove(&m).unwrap_or_default() }))
            .collect();
        serde_json::json!({ "methods": methods, "target_dominated": report.target_dominated }).to_string()
    });
    Ok(json)
}

/// The server's statistics of games a policy played, as JSON text: outcomes by name, with
/// their stages and final times, in game order.
#[pyfunction]
pub fn summarize(outcomes: Vec<String>, stages: Vec<u32>, final_times: Vec<f64>) -> PyResult<String> {
    if outcomes.len() != stages.len() || outcomes.len() != final_times.len() {
        return Err(PyValueError::new_err("outcomes, stages and final_times must have one entry per game"));
    }
    let mut acc = StatsAccumulator::default();
    for ((o, &s), &t) in outcomes.iter().zip(&stages).zip(&final_times) {
        let outcome = o.parse::<Outcome>().map_err(|e| PyValueError::new_err(format!("outcomes: {e}")))?;
        if !t.is_finite() {
            return Err(PyValueError::new_err(format!("final_times: must be finite, got {t}")));
        }
        acc.add(outcome, s, t);
    }
    serde_json::to_string(&acc.stats()).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The exact two-sided McNemar p-value of the discordant counts.
#[pyfunction]
pub fn mcnemar(a_only: u64, b_only: u64) -> f64 {
    mcnemar_exact(a_only, b_only)
}
