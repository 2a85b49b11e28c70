//! Studies: a grid of evaluation settings (the cartesian product of the `vary` lists), M-1
//! trained once per learner, training seed, training setting (`train.*` in `vary`) and evader
//! speed of the cells (or stored weights), every method on the same games in every cell, and
//! paired tests. This module takes and resolves a
//! study; `plan` cuts it into cells and their evaluations, and `results` assembles what they
//! found (cell statistics, paired tests, CSV). The job runner and the command line run it.

mod cell_evaluation;
mod input;
mod latex;
mod plan;
mod results;
mod seeds;
mod tables;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

pub use cell_evaluation::{display_label, method_label, CellEvaluation};
pub use input::{SeedsInput, StudyInput};
pub use latex::{study_table_tex, LATEX_PACKAGES};
pub use plan::CellPlan;
pub use results::{adjust_holm, evaluation_paired_tests, CellResult, FinishedCell, PairedTest, RunCost, TrainingCost};
pub use seeds::SeedTest;
pub use tables::{cells_csv, csv_value, paired_csv};

use super::params::{TrainParams, GAME_FIELDS, TRAIN_FIELDS};
use super::policy::PlayedPolicy;
use super::{PolicyId, WeightsId};

use crate::engine::policy::onnx::OnnxModel;
use crate::engine::policy::Method;
use crate::engine::q::QModel;
use crate::engine::q::QWeights;

/// What one M-1 run plays: its Q-function, and the id of its stored weights (None: trained
/// here and not stored, as `pegq study` trains).
pub type RunModel = (Option<WeightsId>, QModel);

/// The models of a study's policies, read once per job and shared by its cells.
pub type PolicyModels = BTreeMap<PolicyId, std::sync::Arc<OnnxModel>>;

/// Most cells one study may have.
pub const MAX_STUDY_CELLS: usize = 1_000;
/// Most M-1 weight vectors one study may train or use (training seeds times evader speeds).
pub const MAX_STUDY_RUNS: usize = 200;
/// Most learners one study may compare.
pub const MAX_STUDY_LEARNERS: usize = 16;
/// The prefix of a varied training parameter (`train.capture_radius`).
pub const TRAIN_PREFIX: &str = "train.";

/// A varied value as people read it: strings without their quotes (labels, tables, LaTeX).
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Varied values as people read them: `pursuers = 4, pursuit = relay` (empty for none).
pub fn setting_text<'a>(pairs: impl IntoIterator<Item = (&'a String, &'a Value)>) -> String {
    pairs.into_iter().map(|(k, v)| format!("{k} = {}", value_text(v))).collect::<Vec<_>>().join(", ")
}

/// Whether a study may vary `field`: any evaluation parameter but methods, episodes, seed,
/// weights and initial conditions, that is every game field and the pursuit law; or a training
/// parameter of M-1 as `train.NAME` (any of `pegq train`'s but the seed: seeds are
/// `train.seeds`).
pub fn can_vary(field: &str) -> bool {
    match field.strip_prefix(TRAIN_PREFIX) {
        Some(name) => (GAME_FIELDS.contains(&name) || TRAIN_FIELDS.contains(&name)) && name != "seed",
        None => GAME_FIELDS.contains(&field) || field == "pursuit",
    }
}

/// One M-1 weight vector of a study: trained inside it, or stored before it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "source")]
pub enum M1Run {
    /// Trained by the study; used by the cells with this evader speed (all cells when
    /// `for_evader_speed` is null, i.e. the training speed was given) and these values of the
    /// varied training parameters (`train.*` to its value).
    Trained {
        train_seed: u64,
        for_evader_speed: Option<f64>,
        /// The learner's name (None: the study's single learner).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        learner: Option<String>,
        #[serde(default, skip_serializing_if = "Map::is_empty")]
        train_setting: Map<String, Value>,
        params: Box<TrainParams>,
    },
    /// A stored weight vector, used by every cell; `evader_speed` is the one it was trained
    /// for (cells of another speed say so: `trained_evader_speed`).
    Stored {
        weights_id: WeightsId,
        /// The paper's linear weights (zeros when `q` is set).
        w: QWeights,
        /// Any other learned Q-function.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        q: Option<QModel>,
        train_seed: Option<u64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        evader_speed: Option<f64>,
    },
}

impl M1Run {
    /// A stored Q-function as a run.
    pub fn stored(weights_id: WeightsId, model: &QModel, train_seed: Option<u64>) -> Self {
        let (w, q) = match model.papers_weights() {
            Some(w) => (w, None),
            None => (QWeights([0.0; 4]), Some(model.clone())),
        };
        M1Run::Stored { weights_id, w, q, train_seed, evader_speed: None }
    }

    /// What M-1 plays with stored weights (None for a run trained by the study).
    pub fn stored_model(&self) -> Option<(WeightsId, QModel)> {
        match self {
            M1Run::Stored { weights_id, w, q, .. } => Some((*weights_id, q.clone().unwrap_or_else(|| (*w).into()))),
            M1Run::Trained { .. } => None,
        }
    }

    /// The learner the run trains (None: the study's single learner, or stored weights).
    pub fn learner(&self) -> Option<&str> {
        match self {
            M1Run::Trained { learner, .. } => learner.as_deref(),
            M1Run::Stored { .. } => None,
        }
    }

    pub fn train_seed(&self) -> Option<u64> {
        match self {
            M1Run::Trained { train_seed, .. } => Some(*train_seed),
            M1Run::Stored { train_seed, .. } => *train_seed,
        }
    }

    /// The evader speed stored weights were trained for, when it is not `cell_speed`.
    pub fn trained_for_other_speed(&self, cell_speed: f64) -> Option<f64> {
        match self {
            M1Run::Stored { evader_speed: Some(v), .. } if *v != cell_speed => Some(*v),
            _ => None,
        }
    }

    /// Whether the run plays in a cell of this evader speed and setting.
    fn serves(&self, evader_speed: f64, setting: &Map<String, Value>) -> bool {
        match self {
            M1Run::Trained { for_evader_speed, train_setting, .. } => {
                for_evader_speed.is_none_or(|v| v == evader_speed)
                    && train_setting.iter().all(|(k, v)| setting.get(k) == Some(v))
            }
            M1Run::Stored { .. } => true,
        }
    }
}

/// A study's resolved parameters, as stored with its job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyParams {
    pub name: String,
    pub episodes: u64,
    pub seed: u64,
    pub methods: Vec<Method>,
    pub game: Map<String, Value>,
    pub vary: BTreeMap<String, Vec<Value>>,
    /// M-1's weight vectors, in run order (empty without m1).
    pub m1_runs: Vec<M1Run>,
    /// Stored ONNX evaders, each played in every cell of its number of pursuers.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub policies: Vec<PlayedPolicy>,
    /// The number of cells (the product of the `vary` list lengths).
    pub cells: usize,
}

impl StudyParams {
    /// Record the evader speed each stored weight vector was trained for (`speeds` by id).
    pub fn note_trained_speeds(&mut self, speeds: &[(WeightsId, Option<f64>)]) {
        for run in &mut self.m1_runs {
            if let M1Run::Stored { weights_id, evader_speed, .. } = run {
                *evader_speed = speeds.iter().find(|(id, _)| id == weights_id).and_then(|(_, v)| *v);
            }
        }
    }
}
