//! A study as it is submitted ([`StudyInput`]) and its resolution into [`StudyParams`]: every
//! cell checked, M-1's training runs laid out (learner, training setting, evader speed, seed).

use std::collections::BTreeMap;
use std::sync::LazyLock;

use serde::Deserialize;
use serde_json::{Map, Value};

use super::{can_vary, M1Run, StudyParams, MAX_STUDY_CELLS, MAX_STUDY_LEARNERS, MAX_STUDY_RUNS, TRAIN_PREFIX};
use crate::domain::json::{from_json, reject_unknown_keys, serde_fields};
use crate::domain::params::{EvaluateInput, TrainInput, GAME_FIELDS, TRAIN_FIELDS};
use crate::domain::{PolicyId, WeightsId};
use crate::engine::params::ParamError;
use crate::engine::policy::Method;
use crate::engine::q::QModel;

/// A cell's evader speed and its values of the varied training parameters: what decides which
/// of M-1's runs play in it.
type CellTraining = (f64, Map<String, Value>);

const DEFAULT_METHODS: [Method; 3] = [Method::M1, Method::M2, Method::M3];

/// A study's `params` as they are written: the scalar fields typed, the objects kept whole so
/// that each is checked with errors naming the path into it (`vary.pursuers`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyJson {
    name: Option<String>,
    episodes: Option<u64>,
    seed: Option<u64>,
    methods: Option<Vec<Method>>,
    weights_ids: Option<Vec<WeightsId>>,
    policies: Option<Vec<PolicyId>>,
    game: Option<Value>,
    vary: Option<Value>,
    train: Option<Value>,
    learners: Option<Value>,
}

/// The names of a study's fields, read off [`StudyJson`].
static STUDY_FIELDS: LazyLock<&'static [&'static str]> = LazyLock::new(serde_fields::<StudyJson>);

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
    /// Stored ONNX evaders to play in every cell of their number of pursuers (the caller
    /// looks them up and gives them to [`StudyParams::play_policies`]).
    pub policies: Option<Vec<PolicyId>>,
}

/// An object field (absent or null: empty).
fn object(field: &'static str, value: Option<Value>) -> Result<Map<String, Value>, ParamError> {
    match value {
        None => Ok(Map::new()),
        Some(Value::Object(m)) => Ok(m),
        Some(_) => Err(ParamError::new(field, "must be an object")),
    }
}

/// `vary`: parameters a study may vary, each to a non-empty list of distinct values.
fn parse_vary(vary: Map<String, Value>) -> Result<BTreeMap<String, Vec<Value>>, ParamError> {
    let mut parsed = BTreeMap::new();
    for (key, values) in vary {
        let field = format!("vary.{key}");
        if !can_vary(&key) {
            let message = format!(
                "cannot vary '{key}' (vary takes {}, pursuit, and train.NAME for a training parameter)",
                GAME_FIELDS.join(", ")
            );
            return Err(ParamError::new(field, message));
        }
        let Value::Array(list) = values else {
            return Err(ParamError::new(field, "must be a non-empty list of values"));
        };
        if list.is_empty() {
            return Err(ParamError::new(field, "must be a non-empty list of values"));
        }
        // A null would mean "the default" in one cell and be shown as null; a value twice would
        // make two identical cells.
        if list.iter().any(Value::is_null) {
            return Err(ParamError::new(field, "values must not be null"));
        }
        if let Some(twice) = list.iter().enumerate().find_map(|(i, v)| list[..i].contains(v).then_some(v)) {
            return Err(ParamError::new(field, format!("{twice} is listed more than once")));
        }
        parsed.insert(key, list);
    }
    Ok(parsed)
}

/// `learners`: names (they label methods `m1:NAME`) to training options over `train`.
fn parse_learners(learners: Map<String, Value>) -> Result<BTreeMap<String, Map<String, Value>>, ParamError> {
    let mut parsed = BTreeMap::new();
    for (name, value) in learners {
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
        parsed.insert(name, options);
    }
    if parsed.len() > MAX_STUDY_LEARNERS {
        return Err(ParamError::new("learners", format!("at most {MAX_STUDY_LEARNERS} learners")));
    }
    Ok(parsed)
}

/// `train`: training parameters, and the seeds taken out of them.
fn parse_train(mut train: Map<String, Value>) -> Result<(Map<String, Value>, Option<SeedsInput>), ParamError> {
    let seeds = match train.remove("seeds") {
        None => None,
        Some(v) => Some(
            from_json::<SeedsInput>(v)
                .map_err(|_| ParamError::new("train.seeds", "must be a count (at least 1) or a list of seeds"))?,
        ),
    };
    reject_unknown_keys(&train, &[*GAME_FIELDS, *TRAIN_FIELDS]).map_err(|e| e.within("train"))?;
    Ok((train, seeds))
}

/// A study's name: shown in pages, pictures (XML has no place for control characters) and CSV
/// files, and stored on both backends (PostgreSQL's text refuses NUL).
fn checked_name(name: Option<&str>) -> Result<String, ParamError> {
    let name = name.unwrap_or("study").to_string();
    if name.len() > 200 {
        return Err(ParamError::new("name", "must be at most 200 bytes"));
    }
    if let Some(c) = name.chars().find(|c| c.is_control()) {
        return Err(ParamError::new("name", format!("must not hold control characters (found U+{:04X})", c as u32)));
    }
    Ok(name)
}

impl StudyInput {
    /// Parse a study's `params` object; errors name the field by its path (`vary.pursuers`).
    pub fn from_json(params: Map<String, Value>) -> Result<Self, ParamError> {
        reject_unknown_keys(&params, &[*STUDY_FIELDS])?;
        // A null is not a default: `"weights_ids": null` must not read as "train instead".
        if let Some((field, _)) = params.iter().find(|(_, v)| v.is_null()) {
            return Err(ParamError::new(field.clone(), "must not be null; leave it out for its default"));
        }
        let json: StudyJson = from_json(Value::Object(params))?;
        let game = object("game", json.game)?;
        reject_unknown_keys(&game, &[*GAME_FIELDS, &["pursuit"]]).map_err(|e| e.within("game"))?;
        let vary = parse_vary(object("vary", json.vary)?)?;
        let learners = parse_learners(object("learners", json.learners)?)?;
        let (train, seeds) = parse_train(object("train", json.train)?)?;
        Ok(StudyInput {
            name: json.name,
            episodes: json.episodes,
            seed: json.seed,
            methods: json.methods,
            game,
            vary,
            train,
            seeds,
            learners,
            weights_ids: json.weights_ids,
            policies: json.policies,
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
        let name = checked_name(self.name.as_deref())?;
        let cells = self.vary.values().try_fold(1usize, |n, v| n.checked_mul(v.len())).unwrap_or(usize::MAX);
        if cells > MAX_STUDY_CELLS {
            return Err(ParamError::new(
                "vary",
                format!("{cells} cells exceed the limit of {MAX_STUDY_CELLS}; vary fewer values"),
            ));
        }
        let with_m1 = methods.contains(&Method::M1);
        self.check_m1_options(with_m1)?;
        let mut params = StudyParams {
            name,
            episodes: self.episodes.unwrap_or(crate::domain::params::DEFAULT_EVALUATION_EPISODES),
            seed: self.seed.unwrap_or(0),
            methods,
            game: self.game.clone(),
            vary: self.vary.clone(),
            m1_runs: Vec::new(),
            policies: Vec::new(),
            cells,
        };
        let cell_trainings = cell_trainings(&params, episode_cap)?;
        if with_m1 {
            params.m1_runs = self.m1_runs(stored, &cell_trainings, episode_cap)?;
        }
        // Check every cell's M-1 evaluation too.
        for i in 0..cells {
            params.cell(i).map_err(|e| in_cell(&params, i, e))?;
        }
        Ok(params)
    }

    /// Stored weights, training options, learners and varied training parameters are M-1's,
    /// and stored weights are not trained.
    fn check_m1_options(&self, with_m1: bool) -> Result<(), ParamError> {
        let given_weights = self.weights_ids.is_some();
        let varies_training = self.vary.keys().any(|k| k.starts_with(TRAIN_PREFIX));
        let trains = self.seeds.is_some() || !self.train.is_empty();
        if !with_m1 && (given_weights || trains || !self.learners.is_empty() || varies_training) {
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
        if given_weights && trains {
            return Err(ParamError::new("weights_ids", "give either weights_ids or train, not both"));
        }
        if given_weights && (!self.learners.is_empty() || varies_training) {
            return Err(ParamError::new(
                "weights_ids",
                "stored weights are not trained: learners and train.* need training",
            ));
        }
        Ok(())
    }

    /// M-1's weight vectors: the stored ones, or the study's training runs.
    fn m1_runs(
        &self,
        stored: &[(WeightsId, QModel, Option<u64>)],
        cells: &[CellTraining],
        episode_cap: u64,
    ) -> Result<Vec<M1Run>, ParamError> {
        let runs = if self.weights_ids.is_some() {
            let ids = self.weights_ids();
            if ids.is_empty() {
                return Err(ParamError::new("weights_ids", "name at least one weight vector"));
            }
            if let Some(twice) = ids.iter().enumerate().find_map(|(i, id)| ids[..i].contains(id).then_some(id)) {
                // Pooled twice, it would count its games twice in M-1's pooled rates.
                return Err(ParamError::new("weights_ids", format!("{twice} is listed more than once")));
            }
            stored.iter().map(|(weights_id, q, train_seed)| M1Run::stored(*weights_id, q, *train_seed)).collect()
        } else {
            self.trainings(cells, episode_cap)?
        };
        if runs.len() > MAX_STUDY_RUNS {
            return Err(ParamError::new(
                "weights_ids",
                format!("{} weight vectors exceed the limit of {MAX_STUDY_RUNS}", runs.len()),
            ));
        }
        Ok(runs)
    }

    /// The training seeds: `train.seed` alone, `train.seed` + 0..K, or the listed ones.
    fn training_seeds(&self, first: u64) -> Result<Vec<u64>, ParamError> {
        Ok(match &self.seeds {
            None => vec![first],
            Some(SeedsInput::Count(0)) => return Err(ParamError::new("train.seeds", "must be at least 1")),
            Some(SeedsInput::Count(k)) => {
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
        })
    }

    /// The study's training runs: for each learner, each setting of the varied training
    /// parameters, each evader speed it serves and each seed, in that order (the seed
    /// fastest). `cells` holds each cell's evader speed and training setting.
    fn trainings(&self, cells: &[CellTraining], episode_cap: u64) -> Result<Vec<M1Run>, ParamError> {
        let seed_base = TrainInput::from_json(self.train.clone()).map_err(|e| e.within("train"))?;
        let seeds = self.training_seeds(seed_base.seed.unwrap_or(0))?;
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
        // Counted before any is built: the count names every factor it is the product of.
        let seed_count = match &self.seeds {
            Some(SeedsInput::Count(k)) => *k,
            _ => seeds.len() as u64,
        };
        let (mut count, mut most_speeds) = (0u64, 0);
        for (learner, options) in &learners {
            for &setting in &settings {
                let base = LearnerSetting { learner: learner.map(String::as_str), options, setting };
                let speeds = base.speeds(self, cells)?.len();
                most_speeds = most_speeds.max(speeds);
                count = count.saturating_add((speeds as u64).saturating_mul(seed_count));
            }
        }
        if count > MAX_STUDY_RUNS as u64 {
            let factors = format!(
                "{} learner(s) x {} setting(s) of the varied train.* values x {}{} evader speed(s) x {seed_count} \
                 training seed(s)",
                learners.len(),
                settings.len(),
                if most_speeds > 1 { "up to " } else { "" },
                most_speeds
            );
            return Err(ParamError::new(
                "train.seeds",
                format!("{count} weight vectors ({factors}) exceed the limit of {MAX_STUDY_RUNS}"),
            ));
        }
        let mut runs = Vec::new();
        for (learner, options) in &learners {
            for &setting in &settings {
                let base = LearnerSetting { learner: learner.map(String::as_str), options, setting };
                base.runs(self, cells, &seeds, episode_cap, &mut runs)?;
            }
        }
        Ok(runs)
    }
}

/// One learner at one setting of the varied training parameters.
struct LearnerSetting<'a> {
    learner: Option<&'a str>,
    options: &'a Map<String, Value>,
    setting: &'a Map<String, Value>,
}

impl LearnerSetting<'_> {
    /// An error of the training parameters, named where they were given.
    fn within(&self, e: ParamError) -> ParamError {
        match self.learner {
            Some(name) if self.options.contains_key(e.field.as_ref()) => e.within(&format!("learners.{name}")),
            _ if self.setting.contains_key(&format!("{TRAIN_PREFIX}{}", e.field)) => {
                ParamError::new(format!("vary.{TRAIN_PREFIX}{}", e.field), e.message)
            }
            _ => e.within("train"),
        }
    }

    /// Its training input: the learner's options over `train`, and the varied values over both.
    fn base(&self, study: &StudyInput) -> Result<TrainInput, ParamError> {
        let mut object = study.train.clone();
        object.extend(self.options.clone());
        for (key, value) in self.setting {
            object.insert(key[TRAIN_PREFIX.len()..].to_string(), value.clone());
        }
        TrainInput::from_json(object).map_err(|e| self.within(e))
    }

    /// The evader speeds it trains for. The paper trains at the speed it evaluates: once per
    /// distinct speed of the cells, unless the training speed is given (None: that one).
    fn speeds(&self, study: &StudyInput, cells: &[CellTraining]) -> Result<Vec<Option<f64>>, ParamError> {
        if self.base(study)?.game.evader_speed.is_some() {
            return Ok(vec![None]);
        }
        let mut speeds = Vec::new();
        for (v, _) in cells.iter().filter(|(_, s)| s == self.setting) {
            if !speeds.contains(&Some(*v)) {
                speeds.push(Some(*v));
            }
        }
        Ok(speeds)
    }

    /// Append its runs: each evader speed it serves, each seed.
    fn runs(
        &self,
        study: &StudyInput,
        cells: &[CellTraining],
        seeds: &[u64],
        episode_cap: u64,
        runs: &mut Vec<M1Run>,
    ) -> Result<(), ParamError> {
        let base = self.base(study)?;
        for speed in self.speeds(study, cells)? {
            for &train_seed in seeds {
                let mut input = base.clone();
                input.seed = Some(train_seed);
                if let Some(v) = speed {
                    input.game.evader_speed = Some(v);
                }
                let params = input.resolve(episode_cap).map_err(|e| self.within(e))?;
                runs.push(M1Run::Trained {
                    train_seed,
                    for_evader_speed: speed,
                    learner: self.learner.map(str::to_string),
                    train_setting: self.setting.clone(),
                    params: Box::new(params),
                });
            }
        }
        Ok(())
    }
}

/// The cells' evaluations, checked once without M-1 to learn their evader speeds (a study of
/// M-1 alone checks its games with a method that needs no weights): each cell's evader speed
/// and training setting.
fn cell_trainings(params: &StudyParams, episode_cap: u64) -> Result<Vec<CellTraining>, ParamError> {
    (0..params.cells)
        .map(|i| {
            let cell = params.cell_input(i).and_then(|input| {
                let input = match input.methods().is_empty() {
                    true => EvaluateInput { methods: Some(vec![Method::Seek]), ..input },
                    false => input,
                };
                input.resolve(None, episode_cap)
            });
            let speed = cell.map_err(|e| in_cell(params, i, e))?.game.evader_speed;
            Ok((speed, params.train_setting(i)))
        })
        .collect()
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
