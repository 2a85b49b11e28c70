//! Studies: a grid of evaluation settings (the cartesian product of the `vary` lists), M-1
//! trained once per training seed and per evader speed of the cells (or stored weights), every
//! method on the same games in every cell, and paired tests. This module plans a study and
//! assembles its results; the job runner and the command line run it.

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};

use super::params::{
    from_json, reject_unknown_keys, EvaluateInput, EvaluateParams, TrainInput, TrainParams, GAME_FIELDS, TRAIN_FIELDS,
};
use super::{EvaluationId, WeightsId};
use crate::engine::dynamics::Outcome;
use crate::engine::params::ParamError;
use crate::engine::policy::{Method, QWeights};
use crate::engine::stats::{MethodStats, Rate, Spread};
use crate::engine::study::{PairedCount, Variant};

/// Most cells one study may have.
pub const MAX_STUDY_CELLS: usize = 1_000;
/// Most M-1 weight vectors one study may train or use (training seeds times evader speeds).
pub const MAX_STUDY_RUNS: usize = 200;
/// Whether a study may vary `field`: any evaluation parameter but methods, episodes, seed,
/// weights and initial conditions, that is every game field and the pursuit law.
pub fn can_vary(field: &str) -> bool {
    GAME_FIELDS.contains(&field) || field == "pursuit"
}

const STUDY_FIELDS: [&str; 8] = ["name", "episodes", "seed", "methods", "game", "vary", "train", "weights_ids"];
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
    pub weights_ids: Option<Vec<WeightsId>>,
}

/// One M-1 weight vector of a study: trained inside it, or stored before it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "source")]
pub enum M1Run {
    /// Trained by the study; used by the cells with this evader speed (all cells when
    /// `for_evader_speed` is null, i.e. the training speed was given).
    Trained { train_seed: u64, for_evader_speed: Option<f64>, params: TrainParams },
    /// A stored weight vector, used by every cell; `evader_speed` is the one it was trained
    /// for (cells of another speed say so: `trained_evader_speed`).
    Stored {
        weights_id: WeightsId,
        w: QWeights,
        train_seed: Option<u64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        evader_speed: Option<f64>,
    },
}

impl M1Run {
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

    fn serves(&self, evader_speed: f64) -> bool {
        match self {
            M1Run::Trained { for_evader_speed, .. } => for_evader_speed.is_none_or(|v| v == evader_speed),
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

/// One cell: the values of the varied parameters and the evaluations that play its games.
#[derive(Clone, Debug)]
pub struct CellPlan {
    pub index: usize,
    /// Varied parameter to its value in this cell.
    pub setting: Map<String, Value>,
    /// The methods without weights (None when the study runs only m1).
    pub base: Option<EvaluateParams>,
    /// Indices into [`StudyParams::m1_runs`] of the weights this cell evaluates.
    pub m1_runs: Vec<usize>,
    /// M-1's evaluation, but for the weights.
    m1_template: Option<EvaluateInput>,
}

impl CellPlan {
    /// The evaluation of M-1 with run `run`'s weights.
    pub fn m1_params(&self, weights_id: WeightsId, w: QWeights) -> Result<EvaluateParams, ParamError> {
        let template = self.m1_template.as_ref().expect("m1 cells have a template");
        EvaluateInput { weights_id: Some(weights_id), ..template.clone() }.resolve(Some(w), u64::MAX)
    }

    /// Evaluations of the cell: the base one (if any) first, then one per M-1 run.
    pub fn evaluation_count(&self) -> usize {
        usize::from(self.base.is_some()) + self.m1_runs.len()
    }

    /// The cell's evaluations in that order, each with its M-1 run (`None` for the base one).
    /// `weights[r]` is run r's vector and its stored id (`None`: trained here, not stored).
    pub fn evaluations(
        &self,
        weights: &[(Option<WeightsId>, QWeights)],
    ) -> Result<Vec<(Option<usize>, EvaluateParams)>, ParamError> {
        let mut planned = Vec::with_capacity(self.evaluation_count());
        if let Some(base) = &self.base {
            planned.push((None, base.clone()));
        }
        for &run in &self.m1_runs {
            let (id, w) = weights[run];
            // An unstored vector is named by no id; the id only labels the evaluation.
            planned.push((Some(run), self.m1_params(id.unwrap_or(WeightsId(0)), w)?));
        }
        Ok(planned)
    }
}

impl StudyParams {
    /// A cell's evaluations as its results show them, from the plan, their stored ids (if
    /// stored) and their statistics.
    pub fn cell_evaluations(
        &self,
        planned: &[(Option<usize>, EvaluateParams)],
        weights: &[(Option<WeightsId>, QWeights)],
        ids: &[Option<EvaluationId>],
        stats: Vec<BTreeMap<Method, MethodStats>>,
    ) -> Vec<CellEvaluation> {
        planned
            .iter()
            .zip(ids)
            .zip(stats)
            .map(|(((m1_run, params), &evaluation_id), stats)| CellEvaluation {
                evaluation_id,
                methods: params.methods.clone(),
                weights_id: m1_run.and_then(|r| weights[r].0),
                train_seed: m1_run.and_then(|r| self.m1_runs[r].train_seed()),
                trained_evader_speed: m1_run
                    .and_then(|r| self.m1_runs[r].trained_for_other_speed(params.game.evader_speed)),
                m1_run: *m1_run,
                stats,
            })
            .collect()
    }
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
                    format!("cannot vary '{key}' (vary takes {} and pursuit)", GAME_FIELDS.join(", ")),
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
        stored: &[(WeightsId, QWeights, Option<u64>)],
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
        if !with_m1 && (given_weights || self.seeds.is_some() || !self.train.is_empty()) {
            let field = if given_weights { "weights_ids" } else { "train" };
            return Err(ParamError::new(field, "only used with method m1"));
        }
        if given_weights && (self.seeds.is_some() || !self.train.is_empty()) {
            return Err(ParamError::new("weights_ids", "give either weights_ids or train, not both"));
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
        let mut speeds = Vec::with_capacity(cells);
        for i in 0..cells {
            let cell = params.cell_input(i).and_then(|input| {
                let input = match input.methods().is_empty() {
                    true => EvaluateInput { methods: Some(vec![Method::Seek]), ..input },
                    false => input,
                };
                input.resolve(None, episode_cap)
            });
            speeds.push(cell.map_err(|e| in_cell(&params, i, e))?.game.evader_speed);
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
                stored
                    .iter()
                    .map(|&(weights_id, w, train_seed)| M1Run::Stored { weights_id, w, train_seed, evader_speed: None })
                    .collect()
            } else {
                self.trainings(&speeds, episode_cap)?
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

    fn trainings(&self, speeds: &[f64], episode_cap: u64) -> Result<Vec<M1Run>, ParamError> {
        let base = TrainInput::from_json(self.train.clone()).map_err(|e| e.within("train"))?;
        let seeds: Vec<u64> = match &self.seeds {
            None => vec![base.seed.unwrap_or(0)],
            Some(SeedsInput::Count(0)) => return Err(ParamError::new("train.seeds", "must be at least 1")),
            Some(SeedsInput::Count(k)) => {
                let first = base.seed.unwrap_or(0);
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
        // The paper trains at the speed it evaluates: once per distinct speed of the cells,
        // unless the training speed is given.
        let mut for_speeds: Vec<Option<f64>> = Vec::new();
        if base.game.evader_speed.is_some() {
            for_speeds.push(None);
        } else {
            for &v in speeds {
                if !for_speeds.contains(&Some(v)) {
                    for_speeds.push(Some(v));
                }
            }
        }
        let mut runs = Vec::new();
        for speed in for_speeds {
            for &train_seed in &seeds {
                let mut input = base.clone();
                input.seed = Some(train_seed);
                if let Some(v) = speed {
                    input.game.evader_speed = Some(v);
                }
                let params = input.resolve(episode_cap).map_err(|e| e.within("train"))?;
                runs.push(M1Run::Trained { train_seed, for_evader_speed: speed, params });
                if runs.len() > MAX_STUDY_RUNS {
                    return Ok(runs);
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

impl StudyParams {
    /// The varied values of cell `index`: the cartesian product in parameter-name order, the
    /// last name varying fastest.
    pub fn setting(&self, index: usize) -> Map<String, Value> {
        let mut rest = index;
        let mut setting = Map::new();
        for (key, values) in self.vary.iter().rev() {
            setting.insert(key.clone(), values[rest % values.len()].clone());
            rest /= values.len();
        }
        setting
    }

    fn cell_input(&self, index: usize) -> Result<EvaluateInput, ParamError> {
        let mut object = self.game.clone();
        object.extend(self.setting(index));
        object.insert("episodes".into(), json!(self.episodes));
        object.insert("seed".into(), json!(self.seed));
        let input = EvaluateInput::from_json(object)?;
        Ok(EvaluateInput {
            methods: Some(self.methods.iter().copied().filter(|m| *m != Method::M1).collect()),
            ..input
        })
    }

    /// Cell `index`, resolved.
    pub fn cell(&self, index: usize) -> Result<CellPlan, ParamError> {
        let input = self.cell_input(index)?;
        let base_methods = input.methods();
        let base = if base_methods.is_empty() { None } else { Some(input.resolve(None, u64::MAX)?) };
        let evader_speed = match &base {
            Some(b) => b.game.evader_speed,
            None => {
                EvaluateInput { methods: Some(vec![Method::Seek]), ..input.clone() }
                    .resolve(None, u64::MAX)?
                    .game
                    .evader_speed
            }
        };
        let m1_runs: Vec<usize> =
            self.m1_runs.iter().enumerate().filter(|(_, r)| r.serves(evader_speed)).map(|(i, _)| i).collect();
        let m1_template =
            (!self.m1_runs.is_empty()).then(|| EvaluateInput { methods: Some(vec![Method::M1]), ..input });
        let plan = CellPlan { index, setting: self.setting(index), base, m1_runs, m1_template };
        if let Some(template) = &plan.m1_template {
            // The weights only matter once trained; any valid vector checks the rest.
            template.resolve(Some(QWeights([1.0; 4])), u64::MAX)?;
        }
        Ok(plan)
    }

    /// Progress units: training episodes (as configured) plus every evaluation's episodes.
    /// Games the study plays at most: every method's episodes in every cell (each M-1 run
    /// its own method) and every training run's episodes up to its `max_episodes`.
    pub fn work(&self) -> u64 {
        let training = self
            .m1_runs
            .iter()
            .map(|r| match r {
                M1Run::Trained { params, .. } => params.max_episodes,
                M1Run::Stored { .. } => 0,
            })
            .fold(0u64, u64::saturating_add);
        (0..self.cells).fold(training, |work, i| {
            let plays = self.cell(i).map_or(0, |c| {
                let methods = c.base.as_ref().map_or(0, |b| b.methods.len()) + c.m1_runs.len();
                self.episodes.saturating_mul(methods as u64)
            });
            work.saturating_add(plays)
        })
    }

    pub fn progress_total(&self) -> u64 {
        let training: u64 = self
            .m1_runs
            .iter()
            .map(|r| match r {
                M1Run::Trained { params, .. } => params.episodes,
                M1Run::Stored { .. } => 0,
            })
            .sum();
        let evaluations: u64 = (0..self.cells).map(|i| self.cell(i).map_or(0, |c| c.evaluation_count() as u64)).sum();
        training + evaluations * self.episodes
    }
}

/// An evaluation of a finished or running cell, as the results show it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellEvaluation {
    pub evaluation_id: Option<EvaluationId>,
    pub methods: Vec<Method>,
    /// For M-1: its weights.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub weights_id: Option<WeightsId>,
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

/// One paired test of a cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedTest {
    pub a: Method,
    pub b: Method,
    pub outcome: Outcome,
    pub a_only: u64,
    pub b_only: u64,
    pub p_value: f64,
    /// The training seed of the M-1 side, when one side is M-1.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub train_seed: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub weights_id: Option<WeightsId>,
}

/// The paired tests of a cell from its runner's counts.
pub fn paired_tests(counts: &[PairedCount], evaluations: &[CellEvaluation]) -> Vec<PairedTest> {
    counts
        .iter()
        .map(|c| {
            let m1_side: Option<Variant> = [c.a, c.b].into_iter().find(|v| v.method == Method::M1);
            let m1_evaluation = m1_side.map(|v| &evaluations[v.evaluation]);
            PairedTest {
                a: c.a.method,
                b: c.b.method,
                outcome: c.outcome,
                a_only: c.a_only,
                b_only: c.b_only,
                p_value: c.p_value(),
                train_seed: m1_evaluation.and_then(|e| e.train_seed),
                weights_id: m1_evaluation.and_then(|e| e.weights_id),
            }
        })
        .collect()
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
}

/// Pool the statistics of several M-1 evaluations of the same games.
fn pooled(stats: &[&MethodStats]) -> MethodStats {
    let episodes: u64 = stats.iter().map(|s| s.episodes).sum();
    let count = |pick: fn(&MethodStats) -> u64| stats.iter().map(|s| pick(s)).sum::<u64>();
    let captured = count(|s| s.captured.count);
    let reached = count(|s| s.reached.count);
    let timeout = count(|s| s.timeout.count);
    let stage_sum: f64 = stats.iter().map(|s| s.mean_stages * s.episodes as f64).sum();
    let time_sum: f64 = stats.iter().map(|s| s.mean_time_to_target.unwrap_or(0.0) * s.reached.count as f64).sum();
    MethodStats {
        episodes,
        captured: Rate::of(captured, episodes),
        reached: Rate::of(reached, episodes),
        timeout: Rate::of(timeout, episodes),
        mean_stages: if episodes == 0 { 0.0 } else { stage_sum / episodes as f64 },
        mean_time_to_target: (reached > 0).then(|| time_sum / reached as f64),
    }
}

/// The `methods` object of a cell from its evaluations' statistics.
pub fn cell_methods(evaluations: &[CellEvaluation]) -> Map<String, Value> {
    let mut methods = Map::new();
    let mut m1: Vec<&CellEvaluation> = Vec::new();
    for e in evaluations {
        for (method, stats) in &e.stats {
            if *method == Method::M1 {
                m1.push(e);
            } else {
                methods.insert(method.as_str().into(), serde_json::to_value(stats).expect("stats serialize"));
            }
        }
    }
    if !m1.is_empty() {
        let stats: Vec<&MethodStats> = m1.iter().map(|e| &e.stats[&Method::M1]).collect();
        let mut value = serde_json::to_value(pooled(&stats)).expect("stats serialize");
        let per_seed: Vec<Value> = m1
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
        methods.insert("m1".into(), value);
    }
    methods
}

/// Quote a CSV field when it needs it (RFC 4180).
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

fn csv_value(value: &Value) -> String {
    match value {
        Value::String(s) => csv_field(s),
        Value::Null => String::new(),
        other => csv_field(&other.to_string()),
    }
}

/// One row per cell and method (and training seed for M-1): the setting as columns, then
/// counts, rates and 95% interval bounds. Loads in pandas as is.
pub fn cells_csv(vary: &BTreeMap<String, Vec<Value>>, cells: &[CellResult]) -> String {
    let mut out = String::from("cell");
    for key in vary.keys() {
        let _ = write!(out, ",{}", csv_field(key));
    }
    out.push_str(",method,train_seed,weights_id,evaluation_id,episodes");
    for outcome in Outcome::ALL {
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
                    ",{method},{},{},{},{}",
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

#[cfg(test)]
mod tests {
    use super::*;

    fn input(value: Value) -> Result<StudyInput, ParamError> {
        StudyInput::from_json(value.as_object().unwrap().clone())
    }

    #[test]
    fn the_issue_example_plans_eight_cells_and_ten_trainings() {
        let study =
            input(json!({"name": "readings", "episodes": 1000, "seed": 7, "methods": ["m1", "m2", "m3", "seek"],
            "game": {"grid": 10}, "vary": {"pursuers": [4, 5], "evader_speed": [0.9, 1.0],
            "pursuit": ["relay", "relay_intercept"]}, "train": {"seeds": 5}}))
            .unwrap();
        let params = study.resolve(&[], u64::MAX).unwrap();
        assert_eq!(params.cells, 8);
        // Five seeds at each of the two evader speeds.
        assert_eq!(params.m1_runs.len(), 10);
        let cell = params.cell(5).unwrap();
        // Name order, the last fastest: evader_speed, pursuers, pursuit.
        assert_eq!(
            Value::Object(cell.setting.clone()),
            json!({"evader_speed": 1.0, "pursuers": 4, "pursuit": "relay_intercept"})
        );
        let base = cell.base.as_ref().unwrap();
        assert_eq!(base.methods, vec![Method::M2, Method::M3, Method::Seek]);
        assert_eq!((base.game.pursuers, base.game.evader_speed, base.game.grid), (4, 1.0, 10.0));
        assert_eq!(base.game.max_time, Some(crate::engine::params::default_max_time(10.0, 1.0)));
        assert_eq!((base.episodes, base.seed), (1000, 7));
        assert_eq!(cell.m1_runs, vec![5, 6, 7, 8, 9]);
        for &r in &cell.m1_runs {
            match &params.m1_runs[r] {
                M1Run::Trained { params, for_evader_speed, .. } => {
                    assert_eq!(params.game.evader_speed, 1.0);
                    assert_eq!(*for_evader_speed, Some(1.0));
                    assert_eq!((params.game.pursuers, params.game.grid, params.episodes), (3, 1.0, 2000));
                }
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(params.progress_total(), 10 * 2000 + 8 * 6 * 1000);
        // The stored form round-trips.
        let json = serde_json::to_value(&params).unwrap();
        assert_eq!(serde_json::from_value::<StudyParams>(json).unwrap(), params);
    }

    #[test]
    fn bad_studies_name_the_field() {
        let cases = [
            (json!({"vary": {"methods": [["m2"]]}}), "vary.methods"),
            (json!({"vary": {"pursuers": []}}), "vary.pursuers"),
            (json!({"vary": {"pursuers": [3, 0]}, "methods": ["m2"]}), "vary.pursuers"),
            (json!({"game": {"gird": 3}}), "game.gird"),
            (json!({"train": {"gama": 0.5}}), "train.gama"),
            (json!({"train": {"seeds": 0}}), "train.seeds"),
            (json!({"train": {"gamma": 2}}), "train.gamma"),
            (json!({"methods": ["m2"], "train": {"seeds": 2}}), "train"),
            (json!({"weights_ids": [1], "train": {"seeds": 2}}), "weights_ids"),
            (json!({"vary": {"grid": (1..=40).collect::<Vec<_>>(), "pursuers": (1..=30).collect::<Vec<_>>()}}), "vary"),
            (json!({"colour": 1}), "colour"),
        ];
        for (value, field) in cases {
            let err = input(value.clone()).and_then(|s| s.resolve(&[], u64::MAX)).unwrap_err();
            assert_eq!(err.field, field, "{value}: {err}");
        }
    }

    #[test]
    fn studies_the_store_or_the_results_cannot_hold_are_refused() {
        let cases = [
            (json!({"vary": {"pursuers": [3, null]}, "methods": ["m2"]}), "vary.pursuers"),
            (json!({"vary": {"grid": [4, 5, 4]}, "methods": ["m2"]}), "vary.grid"),
            (json!({"vary": {"pursuit": ["relay", "relay"]}, "methods": ["m2"]}), "vary.pursuit"),
            (json!({"name": "a\u{0}b", "methods": ["m2"]}), "name"),
            (json!({"name": "line\nbreak", "methods": ["m2"]}), "name"),
        ];
        for (value, field) in cases {
            let err = input(value.clone()).and_then(|s| s.resolve(&[], u64::MAX)).unwrap_err();
            assert_eq!(err.field, field, "{value}: {err}");
        }
        let twice = input(json!({"methods": ["m1", "m2"], "weights_ids": [3, 3], "episodes": 10})).unwrap();
        let stored = [(WeightsId(3), QWeights([1.0; 4]), Some(0)), (WeightsId(3), QWeights([1.0; 4]), Some(0))];
        assert_eq!(twice.resolve(&stored, u64::MAX).unwrap_err().field, "weights_ids");
        // M-1 alone is a study too.
        let alone = input(json!({"methods": ["m1"], "episodes": 10, "train": {"seeds": 2}})).unwrap();
        let params = alone.resolve(&[], u64::MAX).unwrap();
        assert_eq!((params.methods.clone(), params.m1_runs.len()), (vec![Method::M1], 2));
        assert!(params.cell(0).unwrap().base.is_none());
    }

    #[test]
    fn stored_weights_serve_every_cell_and_csv_quotes_lists() {
        let study = input(json!({"methods": ["m1", "m2"], "weights_ids": [3, 4], "episodes": 10,
            "vary": {"pursuer_speeds": [[1.0, 1.2], [1.1, 1.1]], "pursuers": [2]}}))
        .unwrap();
        let stored = [(WeightsId(3), QWeights([1.0; 4]), Some(0)), (WeightsId(4), QWeights([2.0; 4]), Some(1))];
        let params = study.resolve(&stored, u64::MAX).unwrap();
        assert_eq!(params.cell(1).unwrap().m1_runs, vec![0, 1]);
        let stats = crate::engine::stats::StatsAccumulator::default().stats();
        let evaluations = vec![CellEvaluation {
            evaluation_id: Some(EvaluationId(9)),
            methods: vec![Method::M2],
            weights_id: None,
            train_seed: None,
            trained_evader_speed: None,
            m1_run: None,
            stats: [(Method::M2, stats)].into_iter().collect(),
        }];
        let cell = CellResult {
            index: 1,
            setting: params.setting(1),
            finished: true,
            methods: cell_methods(&evaluations),
            evaluations,
            target_dominated: None,
            paired: vec![],
        };
        let csv = cells_csv(&params.vary, &[cell]);
        let lines: Vec<&str> = csv.lines().collect();
        assert!(lines[0].starts_with("cell,pursuer_speeds,pursuers,method,"), "{}", lines[0]);
        assert!(lines[1].starts_with("1,\"[1.1,1.1]\",2,m2,,,9,0,"), "{}", lines[1]);
        assert_eq!(lines[0].split(',').count(), lines[1].replace("\"[1.1,1.1]\"", "x").split(',').count());
    }
}
