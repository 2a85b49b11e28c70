//! What a study found: each cell's evaluations and statistics (M-1 pooled over its training
//! seeds), paired tests, and the CSV of it all.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};

use super::cell_evaluation::CellEvaluation;
use super::seeds::SeedTest;
use super::{PolicyModels, RunModel, StudyParams};
use crate::domain::params::EvaluateParams;
use crate::domain::{EvaluationId, WeightsId};
use crate::engine::dynamics::Outcome;
use crate::engine::evaluation::{EvaluationReport, Evaluator};
use crate::engine::params::ParamError;
use crate::engine::policy::Method;
use crate::engine::stats::{MethodStats, Rate, Spread};
use crate::engine::study::{CellRunner, PairedCount, Variant};

impl StudyParams {
    /// The pairs of a cell's planned evaluations whose M-1s are compared with each other: two
    /// learners trained with the same seed (indices into `planned`, the lower first).
    pub fn m1_pairs(&self, planned: &[(Option<usize>, EvaluateParams)]) -> Vec<(usize, usize)> {
        let run = |i: usize| planned[i].0.map(|r| &self.m1_runs[r]);
        let mut pairs = Vec::new();
        for i in 0..planned.len() {
            for j in i + 1..planned.len() {
                if let (Some(a), Some(b)) = (run(i), run(j)) {
                    if a.learner().is_some() && a.learner() != b.learner() && a.train_seed() == b.train_seed() {
                        pairs.push((i, j));
                    }
                }
            }
        }
        pairs
    }

    /// The runner of a cell's planned evaluations, comparing learners seed by seed; a
    /// policy's evaluation plays its model from `models`.
    pub fn cell_runner(
        &self,
        planned: &[(Option<usize>, EvaluateParams)],
        models: &PolicyModels,
    ) -> Result<CellRunner, ParamError> {
        let evaluator = |params: &EvaluateParams| match params.played_policy() {
            None => params.evaluator().cloned(),
            Some(policy) => {
                let model = models.get(&policy.id).ok_or_else(|| {
                    ParamError::new("policies", format!("policy {} ({}) was not read", policy.id, policy.name))
                })?;
                Evaluator::with_external(params.spec(), Some(model.clone()))
            }
        };
        let evaluators = planned.iter().map(|(_, p)| evaluator(p)).collect::<Result<Vec<_>, _>>()?;
        CellRunner::of_evaluators(evaluators, &self.m1_pairs(planned))
    }

    /// A cell's evaluations as its results show them, from the plan, their stored ids (if
    /// stored) and their statistics.
    fn cell_evaluations(
        &self,
        planned: &[(Option<usize>, EvaluateParams)],
        weights: &[RunModel],
        ids: &[Option<EvaluationId>],
        stats: Vec<BTreeMap<Method, MethodStats>>,
    ) -> Vec<CellEvaluation> {
        planned
            .iter()
            .zip(ids)
            .zip(stats)
            .map(|(((m1_run, params), &evaluation_id), stats)| {
                let weights_id = m1_run.and_then(|r| weights[r].0);
                self.cell_evaluation(*m1_run, params, weights_id, evaluation_id, stats)
            })
            .collect()
    }

    /// What a finished cell found, from its runner (every episode folded) and the share of
    /// target-dominated games: each evaluation's report (in `planned` order, as stored), the
    /// evaluations as the results show them (`ids`: their stored ids, if stored), and the
    /// paired tests. The server's runner and `pegq study` both finish a cell here.
    pub fn finish_cell(
        &self,
        cell: &CellRunner,
        target_dominated: &Rate,
        planned: &[(Option<usize>, EvaluateParams)],
        weights: &[RunModel],
        ids: &[Option<EvaluationId>],
    ) -> FinishedCell {
        let reports = cell.reports(target_dominated);
        let stats = reports.iter().map(|r| r.methods.clone()).collect();
        let evaluations = self.cell_evaluations(planned, weights, ids, stats);
        let paired = paired_tests(cell.paired(), &evaluations);
        FinishedCell { reports, evaluations, paired }
    }

    /// One evaluation of a cell as its results show it: `params` are the evaluation's, of M-1
    /// run `m1_run` (None: the methods without weights) with `weights_id`.
    pub fn cell_evaluation(
        &self,
        m1_run: Option<usize>,
        params: &EvaluateParams,
        weights_id: Option<WeightsId>,
        evaluation_id: Option<EvaluationId>,
        stats: BTreeMap<Method, MethodStats>,
    ) -> CellEvaluation {
        let run = m1_run.and_then(|r| self.m1_runs.get(r));
        let policy = params.played_policy();
        CellEvaluation {
            evaluation_id,
            policy_id: policy.map(|p| p.id),
            policy: policy.map(|p| p.name.to_string()),
            methods: params.methods.clone(),
            weights_id,
            learner: run.and_then(|r| r.learner()).map(str::to_string),
            train_seed: run.and_then(|r| r.train_seed()),
            trained_evader_speed: run.and_then(|r| r.trained_for_other_speed(params.game.evader_speed)),
            m1_run,
            stats,
        }
    }
}

/// A finished cell: see [`StudyParams::finish_cell`].
pub struct FinishedCell {
    pub reports: Vec<EvaluationReport>,
    pub evaluations: Vec<CellEvaluation>,
    pub paired: Vec<PairedTest>,
}

/// One paired test of a cell; `a` and `b` are method labels ([`method_label`](super::method_label)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedTest {
    pub a: String,
    pub b: String,
    pub outcome: Outcome,
    pub a_only: u64,
    pub b_only: u64,
    pub p_value: f64,
    /// The training seed of the M-1 side, when one side is M-1 (of both, when both are: two
    /// learners are compared seed by seed).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub train_seed: Option<u64>,
    /// The weights of the M-1 side (of `a`, when both sides are M-1).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub weights_id: Option<WeightsId>,
    /// The weights of `b`, when both sides are M-1.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub b_weights_id: Option<WeightsId>,
    /// `p_value` adjusted by Holm's method over every paired test of the study (of its
    /// finished cells, while it runs): set by [`adjust_holm`] when a study's cells are read,
    /// never stored with a cell.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub p_holm: Option<f64>,
}

/// Set every paired test's `p_holm`: Holm's adjustment over all the tests of `cells`, so that
/// reading hundreds of tests at once does not find differences by the number of looks alone.
pub fn adjust_holm(cells: &mut [CellResult]) {
    let p: Vec<f64> = cells.iter().flat_map(|c| c.paired.iter().map(|t| t.p_value)).collect();
    let mut adjusted = crate::engine::stats::holm_adjusted(&p).into_iter();
    for test in cells.iter_mut().flat_map(|c| c.paired.iter_mut()) {
        test.p_holm = adjusted.next();
    }
    super::seeds::adjust_seed_tests(cells.iter_mut().flat_map(|c| c.seed_tests.iter_mut()));
}

/// The paired tests of a cell from its runner's counts.
fn paired_tests(counts: &[PairedCount], evaluations: &[CellEvaluation]) -> Vec<PairedTest> {
    counts
        .iter()
        .map(|c| {
            let m1_side: Option<Variant> = [c.a, c.b].into_iter().find(|v| v.method == Method::M1);
            let m1_evaluation = m1_side.map(|v| &evaluations[v.evaluation]);
            let both_m1 = c.a.method == Method::M1 && c.b.method == Method::M1;
            PairedTest {
                a: evaluations[c.a.evaluation].label(c.a.method),
                b: evaluations[c.b.evaluation].label(c.b.method),
                outcome: c.outcome,
                a_only: c.a_only,
                b_only: c.b_only,
                p_value: c.p_value(),
                train_seed: m1_evaluation.and_then(|e| e.train_seed),
                weights_id: m1_evaluation.and_then(|e| e.weights_id),
                b_weights_id: if both_m1 { evaluations[c.b.evaluation].weights_id } else { None },
                p_holm: None,
            }
        })
        .collect()
}

/// The paired tests of an evaluation job from its cell's counts: `labels` names each of the
/// cell's evaluations (its own first, whose variants are labelled by method; then one per
/// policy), with Holm's adjustment over all of them.
pub fn evaluation_paired_tests(
    counts: &[crate::engine::study::PairedCount],
    policies: &[crate::domain::policy::PlayedPolicy],
) -> Vec<PairedTest> {
    use crate::engine::policy::MethodLabel;
    let label = |v: &crate::engine::study::Variant| match v.evaluation {
        0 => MethodLabel::Method(v.method).to_string(),
        k => MethodLabel::Policy(policies[k - 1].name.to_string()).to_string(),
    };
    let mut tests: Vec<_> = counts
        .iter()
        .map(|c| PairedTest {
            a: label(&c.a),
            b: label(&c.b),
            outcome: c.outcome,
            a_only: c.a_only,
            b_only: c.b_only,
            p_value: c.p_value(),
            train_seed: None,
            weights_id: None,
            b_weights_id: None,
            p_holm: None,
        })
        .collect();
    let p: Vec<f64> = tests.iter().map(|t| t.p_value).collect();
    for (test, adjusted) in tests.iter_mut().zip(crate::engine::stats::holm_adjusted(&p)) {
        test.p_holm = Some(adjusted);
    }
    tests
}

/// A cell's results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CellResult {
    pub index: usize,
    pub setting: Map<String, Value>,
    /// `done` while every evaluation of the cell has finished.
    pub finished: bool,
    pub evaluations: Vec<CellEvaluation>,
    /// Statistics by method; `m1` pools every training seed and adds `per_seed` and `spread`.
    pub methods: Map<String, Value>,
    pub target_dominated: Option<Rate>,
    pub paired: Vec<PairedTest>,
    /// Tests over training seeds: each learner against the methods without seeds and the
    /// other learners (absent without a learner of two or more seeds).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub seed_tests: Vec<SeedTest>,
    /// What the M-1 trainings the cell plays cost, one per training run.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub training: Vec<TrainingCost>,
}

/// A training run's cost as stored with its weights (or measured by `pegq study`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunCost {
    pub episodes: u64,
    /// None for weights stored before training time was recorded.
    pub seconds: Option<f64>,
    pub converged: bool,
}

/// The cost of one M-1 training a cell plays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingCost {
    /// The method it plays as: `m1`, or `m1:NAME` for a named learner.
    pub method: String,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub train_seed: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub weights_id: Option<WeightsId>,
    pub episodes: u64,
    pub seconds: Option<f64>,
    pub converged: bool,
}

impl CellResult {
    /// The result with the costs of its M-1 trainings; `cost_of(run)` gives run `run`'s cost
    /// (None: not trained yet, or stored weights).
    pub fn with_training(mut self, cost_of: impl Fn(usize) -> Option<RunCost>) -> Self {
        self.training = self
            .evaluations
            .iter()
            .filter_map(|e| {
                let cost = cost_of(e.m1_run?)?;
                Some(TrainingCost {
                    method: e.label(Method::M1),
                    train_seed: e.train_seed,
                    weights_id: e.weights_id,
                    episodes: cost.episodes,
                    seconds: cost.seconds,
                    converged: cost.converged,
                })
            })
            .collect();
        self
    }

    /// A cell's result; its `methods` come from the evaluations' statistics.
    pub fn new(
        index: usize,
        setting: Map<String, Value>,
        finished: bool,
        evaluations: Vec<CellEvaluation>,
        target_dominated: Option<Rate>,
        paired: Vec<PairedTest>,
    ) -> Self {
        CellResult {
            index,
            setting,
            finished,
            methods: cell_methods(&evaluations),
            seed_tests: super::seeds::seed_tests(&evaluations),
            evaluations,
            target_dominated,
            paired,
            training: Vec::new(),
        }
    }
}

/// Pool the statistics of several M-1 evaluations of the same games.
fn pooled(stats: &[&MethodStats]) -> MethodStats {
    let episodes: u64 = stats.iter().map(|s| s.episodes).sum();
    let count = |outcome| stats.iter().map(|s| s.count(outcome)).sum::<u64>();
    let captured = count(Outcome::Captured);
    let reached = count(Outcome::Reached);
    let timeout = count(Outcome::Timeout);
    let invalid = count(Outcome::Invalid);
    let stage_sum: f64 = stats.iter().map(|s| s.mean_stages * s.episodes as f64).sum();
    let time_sum: f64 = stats.iter().map(|s| s.mean_time_to_target.unwrap_or(0.0) * s.reached.count as f64).sum();
    MethodStats {
        episodes,
        captured: Rate::of(captured, episodes),
        reached: Rate::of(reached, episodes),
        timeout: Rate::of(timeout, episodes),
        invalid: (invalid > 0).then(|| Rate::of(invalid, episodes)),
        mean_stages: if episodes == 0 { 0.0 } else { stage_sum / episodes as f64 },
        mean_time_to_target: (reached > 0).then(|| time_sum / reached as f64),
    }
}

/// The `methods` object of a cell from its evaluations' statistics: M-1 of each learner pools
/// its training seeds (`m1`, or `m1:NAME`).
fn cell_methods(evaluations: &[CellEvaluation]) -> Map<String, Value> {
    let mut methods = Map::new();
    let mut m1: BTreeMap<String, Vec<&CellEvaluation>> = BTreeMap::new();
    for e in evaluations {
        for (method, stats) in &e.stats {
            if *method == Method::M1 {
                m1.entry(e.label(Method::M1)).or_default().push(e);
            } else {
                methods.insert(e.label(*method), serde_json::to_value(stats).expect("stats serialize"));
            }
        }
    }
    for (label, runs) in m1 {
        let stats: Vec<&MethodStats> = runs.iter().map(|e| &e.stats[&Method::M1]).collect();
        let mut value = serde_json::to_value(pooled(&stats)).expect("stats serialize");
        let per_seed: Vec<Value> = runs
            .iter()
            .map(|e| {
                let mut v = serde_json::to_value(&e.stats[&Method::M1]).expect("stats serialize");
                v["train_seed"] = json!(e.train_seed);
                v["weights_id"] = json!(e.weights_id);
                v
            })
            .collect();
        let spread = |pick: fn(&MethodStats) -> f64| Spread::of(&stats.iter().map(|s| pick(s)).collect::<Vec<_>>());
        value["per_seed"] = Value::Array(per_seed);
        value["spread"] = json!({
            "captured": spread(|s| s.captured.rate),
            "reached": spread(|s| s.reached.rate),
            "timeout": spread(|s| s.timeout.rate),
        });
        methods.insert(label, value);
    }
    methods
}
