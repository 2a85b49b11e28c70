//! Studies: a grid of evaluation settings (the cartesian product of the `vary` lists), M-1
//! trained once per learner, training seed, training setting (`train.*` in `vary`) and evader
//! speed of the cells (or stored weights), every method on the same games in every cell, and
//! paired tests. This module takes and resolves a
//! study; `plan` cuts it into cells and their evaluations, and `results` assembles what they
//! found (cell statistics, paired tests, CSV). The job runner and the command line run it.

mod plan;
mod results;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

pub use plan::CellPlan;
pub use results::{
    adjust_holm, cells_csv, display_label, method_label, paired_csv, CellEvaluation, CellResult, FinishedCell,
    PairedTest, RunCost, TrainingCost,
};

use super::json::{from_json, reject_unknown_keys};
use super::params::{EvaluateInput, TrainInput, TrainParams, GAME_FIELDS, TRAIN_FIELDS};
use super::WeightsId;
use crate::engine::params::ParamError;
use crate::engine::policy::Method;
use crate::engine::q::QModel;
use crate::engine::q::QWeights;
/// What one M-1 run plays: its Q-function, and the id of its stored weights (None: trained
/// here and not stored, as `pegq study` trains).
pub type RunModel = (Option<WeightsId>, QModel);

/// Most cells one study may have.
pub const MAX_STUDY_CELLS: usize = 1_000;
/// Most M-1 weight vectors one study may train or use (training seeds times evader speeds).
pub const MAX_STUDY_RUNS: usize = 200;
/// Most learners one study may compare.
pub const MAX_STUDY_LEARNERS: usize = 16;
/// The prefix of a varied training parameter (`train.capture_radius`).
pub const TRAIN_PREFIX: &str = "train.";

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

const STUDY_FIELDS: [&str; 9] =
    ["name", "episodes", "seed", "methods", "game", "vary", "train", "learners", "weights_ids"];
const DEFAULT_METHODS: [Method; 3] = [Method::M1, Method::M2, Method::M3];

/// The training seeds of a study: a count (seeds `train.seed` + 0..K) or the seeds themselves.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum SeedsInput {
    Count(u64),
    List(Vec<u64>),
}

/// `POST /v1/jobs {"kind": "study", "params": ...}` and `pegq study --spec`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StudyInput {
    pub name: Option<String>,
    pub episodes: Option<u64>,
    pub seed: Option<u64>,
    pub methods: Option<Vec<Method>>,
    /// Evaluation parameters shared by every cell (game fields and `pursuit`).
    pub game: Map<String, Value>,
    /// Parameter name to the values it takes; cells are the cartesian product.
    pub vary: BTreeMap<String, Vec<Value>>,
    /// Training parameters for M-1 (any of `pegq train`'s), without `seeds`.
    pub train: Map<String, Value>,
    pub seeds: Option<SeedsInput>,
    /// Named learners, each training parameters over `train` (the learner `NAME` plays as
    /// method `m1:NAME`); none: the single learner `train` describes, method `m1`.
    pub learners: BTreeMap<String, Map<String, Value>>,
    pub weights_ids: Option<Vec<WeightsId>>,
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

impl StudyInput {
    /// Parse a study's `params` object; errors name the field by its path (`vary.pursuers`).
    pub fn from_json(mut params: Map<String, Value>) -> Result<Self, ParamError> {
        reject_unknown_keys(&params, &[&STUDY_FIELDS])?;
        let object = |params: &mut Map<String, Value>, key: &'static str| match params.remove(key) {
            None | Some(Value::Null) => Ok(Map::new()),
            Some(Value::Object(m)) => Ok(m),
            Some(_) => Err(ParamError::new(key, "must be an object")),
        };
        let game = object(&mut params, "game")?;
        reject_unknown_keys(&game, &[*GAME_FIELDS, &["pursuit"]]).map_err(|e| e.within("game"))?;
        let mut vary = BTreeMap::new();
        for (key, values) in object(&mut params, "vary")? {
            if !can_vary(&key) {
                return Err(ParamError::new(
                    format!("vary.{key}"),
                    format!(
                        "cannot vary '{key}' (vary takes {}, pursuit, and train.NAME for a training parameter)",
                        GAME_FIELDS.join(", ")
                    ),
                ));
            }
            match values {
                Value::Array(list) if !list.is_empty() => {
                    // A null would mean "the default" in one cell and be shown as null; a value
                    // twice would make two identical cells.
                    if list.iter().any(Value::is_null) {
                        return Err(ParamError::new(format!("vary.{key}"), "values must not be null"));
                    }
                    if let Some(twice) = list.iter().enumerate().find_map(|(i, v)| list[..i].contains(v).then_some(v)) {
                        return Err(ParamError::new(
                            format!("vary.{key}"),
                            format!("{twice} is listed more than once"),
                        ));
                    }
                    vary.insert(key, list);
                }
                _ => return Err(ParamError::new(format!("vary.{key}"), "must be a non-empty list of values")),
            }
        }
        let mut learners = BTreeMap::new();
        for (name, value) in object(&mut params, "learners")? {
            let field = format!("learners.{name}");
            let valid = !name.is_empty()
                && name.len() <= 40
                && name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
            if !valid {
                return Err(ParamError::new(
                    field,
                    "a learner's name is 1 to 40 letters, digits, '_', '-' or '.' (it names method m1:NAME)",
                ));
            }
            let Value::Object(options) = value else {
                return Err(ParamError::new(field, "must be an object of training parameters"));
            };
            if options.contains_key("seed") || options.contains_key("seeds") {
                return Err(ParamError::new(field, "every learner trains with the study's seeds (train.seeds)"));
            }
            reject_unknown_keys(&options, &[*GAME_FIELDS, *TRAIN_FIELDS]).map_err(|e| e.within(&field))?;
            learners.insert(name, options);
        }
        if learners.len() > MAX_STUDY_LEARNERS {
            return Err(ParamError::new("learners", format!("at most {MAX_STUDY_LEARNERS} learners")));
        }
        let mut train = object(&mut params, "train")?;
        let seeds = match train.remove("seeds") {
            None | Some(Value::Null) => None,
            Some(v) => Some(
                from_json::<SeedsInput>(v)
                    .map_err(|_| ParamError::new("train.seeds", "must be a count (at least 1) or a list of seeds"))?,
            ),
        };
        reject_unknown_keys(&train, &[*GAME_FIELDS, *TRAIN_FIELDS]).map_err(|e| e.within("train"))?;
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Rest {
            name: Option<String>,
            episodes: Option<u64>,
            seed: Option<u64>,
            methods: Option<Vec<Method>>,
            weights_ids: Option<Vec<WeightsId>>,
        }
        let rest: Rest = from_json(Value::Object(params))?;
        Ok(StudyInput {
            name: rest.name,
            episodes: rest.episodes,
            seed: rest.seed,
            methods: rest.methods,
            game,
            vary,
            train,
            seeds,
            learners,
            weights_ids: rest.weights_ids,
        })
    }

    /// Whether the study needs stored weights (the caller looks them up for [`Self::resolve`]).
    pub fn weights_ids(&self) -> &[WeightsId] {
        self.weights_ids.as_deref().unwrap_or_default()
    }

    /// Resolve and check everything, every cell included. `stored` holds the vectors of
    /// `weights_ids` (with their training seeds), in order. `episode_cap` bounds the episodes
    /// of each evaluation and training.
    pub fn resolve(
        &self,
        stored: &[(WeightsId, QModel, Option<u64>)],
        episode_cap: u64,
    ) -> Result<StudyParams, ParamError> {
        let mut methods = self.methods.clone().unwrap_or_else(|| DEFAULT_METHODS.to_vec());
        methods.sort();
        methods.dedup();
        if methods.is_empty() {
            return Err(ParamError::new("methods", "name at least one method"));
        }
        let with_m1 = methods.contains(&Method::M1);
        let name = self.name.clone().unwrap_or_else(|| "study".to_string());
        if name.len() > 200 {
            return Err(ParamError::new("name", "must be at most 200 bytes"));
        }
        // Names are shown in pages, pictures (XML has no place for control characters) and
        // CSV files, and stored on both backends (PostgreSQL's text refuses NUL).
        if let Some(c) = name.chars().find(|c| c.is_control()) {
            return Err(ParamError::new(
                "name",
                format!("must not hold control characters (found U+{:04X})", c as u32),
            ));
        }
        let cells = self.vary.values().try_fold(1usize, |n, v| n.checked_mul(v.len())).unwrap_or(usize::MAX);
        if cells > MAX_STUDY_CELLS {
            return Err(ParamError::new(
                "vary",
                format!("{cells} cells exceed the limit of {MAX_STUDY_CELLS}; vary fewer values"),
            ));
        }
        let given_weights = self.weights_ids.is_some();
        let varies_training = self.vary.keys().any(|k| k.starts_with(TRAIN_PREFIX));
        if !with_m1
            && (given_weights
                || self.seeds.is_some()
                || !self.train.is_empty()
                || !self.learners.is_empty()
                || varies_training)
        {
            let field = if given_weights {
                "weights_ids"
            } else if !self.learners.is_empty() {
                "learners"
            } else if varies_training {
                "vary"
            } else {
                "train"
            };
            return Err(ParamError::new(field, "only used with method m1"));
        }
        if given_weights && (self.seeds.is_some() || !self.train.is_empty()) {
            return Err(ParamError::new("weights_ids", "give either weights_ids or train, not both"));
        }
        if given_weights && (!self.learners.is_empty() || varies_training) {
            return Err(ParamError::new(
                "weights_ids",
                "stored weights are not trained: learners and train.* need training",
            ));
        }
        let mut params = StudyParams {
            name,
            episodes: self.episodes.unwrap_or(super::params::DEFAULT_EVALUATION_EPISODES),
            seed: self.seed.unwrap_or(0),
            methods,
            game: self.game.clone(),
            vary: self.vary.clone(),
            m1_runs: Vec::new(),
            cells,
        };
        // The cells' evaluations, checked once without M-1 to learn their evader speeds (a
        // study of M-1 alone checks its games with a method that needs no weights).
        let mut cell_trainings = Vec::with_capacity(cells);
        for i in 0..cells {
            let cell = params.cell_input(i).and_then(|input| {
                let input = match input.methods().is_empty() {
                    true => EvaluateInput { methods: Some(vec![Method::Seek]), ..input },
                    false => input,
                };
                input.resolve(None, episode_cap)
            });
            let speed = cell.map_err(|e| in_cell(&params, i, e))?.game.evader_speed;
            cell_trainings.push((speed, params.train_setting(i)));
        }
        if with_m1 {
            params.m1_runs = if given_weights {
                if self.weights_ids().is_empty() {
                    return Err(ParamError::new("weights_ids", "name at least one weight vector"));
                }
                let ids = self.weights_ids();
                if let Some(twice) = ids.iter().enumerate().find_map(|(i, id)| ids[..i].contains(id).then_some(id)) {
                    // Pooled twice, it would count its games twice in M-1's pooled rates.
                    return Err(ParamError::new("weights_ids", format!("{twice} is listed more than once")));
                }
                stored.iter().map(|(weights_id, q, train_seed)| M1Run::stored(*weights_id, q, *train_seed)).collect()
            } else {
                self.trainings(&cell_trainings, episode_cap)?
            };
            if params.m1_runs.len() > MAX_STUDY_RUNS {
                return Err(ParamError::new(
                    "train.seeds",
                    format!(
                        "{} weight vectors (training seeds x evader speeds) exceed the limit of {MAX_STUDY_RUNS}",
                        params.m1_runs.len()
                    ),
                ));
            }
        }
        // Check every cell's M-1 evaluation too.
        for i in 0..cells {
            params.cell(i).map_err(|e| in_cell(&params, i, e))?;
        }
        Ok(params)
    }

    /// The study's training runs: for each learner, each setting of the varied training
    /// parameters, each evader speed it serves and each seed, in that order (the seed
    /// fastest). `cells` holds each cell's evader speed and training setting.
    fn trainings(&self, cells: &[(f64, Map<String, Value>)], episode_cap: u64) -> Result<Vec<M1Run>, ParamError> {
        let seed_base = TrainInput::from_json(self.train.clone()).map_err(|e| e.within("train"))?;
        let seeds: Vec<u64> = match &self.seeds {
            None => vec![seed_base.seed.unwrap_or(0)],
            Some(SeedsInput::Count(0)) => return Err(ParamError::new("train.seeds", "must be at least 1")),
            Some(SeedsInput::Count(k)) => {
                let first = seed_base.seed.unwrap_or(0);
                (0..(*k).min(MAX_STUDY_RUNS as u64 + 1)).map(|i| first.wrapping_add(i)).collect()
            }
            Some(SeedsInput::List(list)) => {
                if list.is_empty() {
                    return Err(ParamError::new("train.seeds", "name at least one seed"));
                }
                let mut sorted = list.clone();
                sorted.sort_unstable();
                sorted.dedup();
                if sorted.len() != list.len() {
                    return Err(ParamError::new("train.seeds", "seeds must be distinct"));
                }
                list.clone()
            }
        };
        let mut settings: Vec<&Map<String, Value>> = Vec::new();
        for (_, setting) in cells {
            if !settings.contains(&setting) {
                settings.push(setting);
            }
        }
        let learners: Vec<(Option<&String>, Map<String, Value>)> = if self.learners.is_empty() {
            vec![(None, Map::new())]
        } else {
            self.learners.iter().map(|(name, options)| (Some(name), options.clone())).collect()
        };
        let mut runs = Vec::new();
        for (learner, options) in &learners {
            for &setting in &settings {
                // The learner's options over `train`, and the varied values over both.
                let mut object = self.train.clone();
                object.extend(options.clone());
                for (key, value) in setting {
                    object.insert(key[TRAIN_PREFIX.len()..].to_string(), value.clone());
                }
                let within = |e: ParamError| match learner {
                    Some(name) if options.contains_key(e.field.as_ref()) => e.within(&format!("learners.{name}")),
                    _ if setting.contains_key(&format!("{TRAIN_PREFIX}{}", e.field)) => {
                        ParamError::new(format!("vary.{TRAIN_PREFIX}{}", e.field), e.message)
                    }
                    _ => e.within("train"),
                };
                let base = TrainInput::from_json(object).map_err(within)?;
                // The paper trains at the speed it evaluates: once per distinct speed of the
                // cells, unless the training speed is given.
                let mut for_speeds: Vec<Option<f64>> = Vec::new();
                if base.game.evader_speed.is_some() {
                    for_speeds.push(None);
                } else {
                    for (v, _) in cells.iter().filter(|(_, s)| s == setting) {
                        if !for_speeds.contains(&Some(*v)) {
                            for_speeds.push(Some(*v));
                        }
                    }
                }
                for speed in for_speeds {
                    for &train_seed in &seeds {
                        let mut input = base.clone();
                        input.seed = Some(train_seed);
                        if let Some(v) = speed {
                            input.game.evader_speed = Some(v);
                        }
                        let params = input.resolve(episode_cap).map_err(within)?;
                        runs.push(M1Run::Trained {
                            train_seed,
                            for_evader_speed: speed,
                            learner: learner.cloned(),
                            train_setting: setting.clone(),
                            params: Box::new(params),
                        });
                        if runs.len() > MAX_STUDY_RUNS {
                            return Ok(runs);
                        }
                    }
                }
            }
        }
        Ok(runs)
    }
}

fn in_cell(params: &StudyParams, index: usize, e: ParamError) -> ParamError {
    let setting = params.setting(index);
    let message =
        if setting.is_empty() { e.message } else { format!("{} (in the cell {})", e.message, Value::Object(setting)) };
    let field = if params.vary.contains_key(e.field.as_ref()) {
        format!("vary.{}", e.field)
    } else if GAME_FIELDS.contains(&e.field.as_ref()) || e.field == "pursuit" {
        format!("game.{}", e.field)
    } else {
        e.field.into_owned()
    };
    ParamError::new(field, message)
}
