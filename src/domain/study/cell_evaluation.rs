//! A cell's evaluation as a study's results show it, and how its methods are named there:
//! what the results and the seed-by-seed tests both read.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::domain::{EvaluationId, PolicyId, WeightsId};
use crate::engine::policy::{Method, MethodLabel};
use crate::engine::stats::MethodStats;

/// How a method is named in a study's results: `m1:NAME` for the M-1 of learner NAME, else
/// the method's name.
pub fn method_label(method: Method, learner: Option<&str>) -> String {
    MethodLabel::of(method, learner).to_string()
}

/// A method label as people read it: `M-1`, `M-1:NAME`, `M-2`, ...
pub fn display_label(label: &str) -> String {
    MethodLabel::parse(label).map_or_else(|| label.to_string(), |l| l.display())
}

/// An evaluation of a finished or running cell, as the results show it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellEvaluation {
    pub evaluation_id: Option<EvaluationId>,
    pub methods: Vec<Method>,
    /// For M-1: its weights.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub weights_id: Option<WeightsId>,
    /// For M-1 of a named learner: its name.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub learner: Option<String>,
    /// For a policy's evaluation: the policy (it plays as `policy:NAME`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub policy_id: Option<PolicyId>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub policy: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub train_seed: Option<u64>,
    /// For stored M-1 weights trained for another evader speed than the cell's: that speed.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub trained_evader_speed: Option<f64>,
    /// Index into the study's M-1 runs (None for the base evaluation).
    #[serde(skip)]
    pub m1_run: Option<usize>,
    #[serde(skip)]
    pub stats: BTreeMap<Method, MethodStats>,
}

impl CellEvaluation {
    /// How `method` of this evaluation is named in the results.
    pub fn label(&self, method: Method) -> String {
        match (method, &self.policy) {
            (Method::Policy, Some(name)) => MethodLabel::Policy(name.clone()).to_string(),
            _ => method_label(method, self.learner.as_deref()),
        }
    }
}
