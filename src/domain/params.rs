//! Job parameters as the API and the command line take them (`*Input`: every field optional)
//! and as jobs store them (`*Params`: flat, named like the CLI flags in snake_case, every
//! default resolved). Defaults live here alone. Conversion to the engine's specs is lossless,
//! so a stored job reruns exactly.

use std::sync::{Arc, LazyLock, OnceLock};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::game::flat_game;
pub use super::game::{split_game_fields, GameInput, GAME_FIELDS};
use super::json::{from_json, reject_unknown_keys, serde_fields};
use super::policy::{check_policy_list, PlayedPolicy, MAX_EVALUATION_POLICIES};
use super::{PolicyId, WeightsId};
use crate::engine::episode::InitialConditions;
use crate::engine::evaluation::{EvaluationSpec, Evaluator, MAX_EPISODES};
use crate::engine::params::{GameSpec, ParamError};
use crate::engine::policy::{ExternalEvader, Method};
use crate::engine::pursuit::PursuitPolicy;
use crate::engine::q::{Activation, QModel};
use crate::engine::training::{CheckedTraining, InputScaling, Loss, Optimizer, QFamily, Replay, TrainingSpec};

/// `POST /v1/jobs` params of a training job, and the flags of `pegq train`.
#[derive(Clone, Debug, Default, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
pub struct TrainInput {
    /// The game fields, deserialized separately (see [`split_game_fields`]).
    #[serde(skip)]
    #[command(flatten)]
    pub game: GameInput,
    /// Training episodes N_tr [2000].
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Hard cap on episodes while |delta w| > tol [twice --episodes].
    #[arg(long)]
    pub max_episodes: Option<u64>,
    /// Seed of the initial weights, the training games and the action samples [0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Discount factor [0.9].
    #[arg(long, allow_negative_numbers = true)]
    pub gamma: Option<f64>,
    /// Initial learning rate [0.1].
    #[arg(long, allow_negative_numbers = true)]
    pub alpha: Option<f64>,
    /// Learning-rate decay per episode [0.9].
    #[arg(long, allow_negative_numbers = true)]
    pub alpha_decay: Option<f64>,
    /// Initial exploration probability [0.9].
    #[arg(long, allow_negative_numbers = true)]
    pub beta: Option<f64>,
    /// Final exploration probability, reached linearly after --episodes [0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub beta_final: Option<f64>,
    /// Convergence tolerance on |delta w| per episode [1e-6].
    #[arg(long, allow_negative_numbers = true)]
    pub tol: Option<f64>,
    /// How M-1's Q-function is learned (deserialized separately, like the game fields).
    #[serde(skip)]
    #[command(flatten)]
    pub learner: LearnerInput,
}

/// How M-1's Q-function is learned (docs/paper-notes.md, "Learners beyond the paper"): every
/// field unset is the paper's learner. Part of [`TrainInput`], and the flags `pegq reproduce`
/// takes to reproduce the tables with another learner.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
pub struct LearnerInput {
    /// The Q-function: linear (the paper's) or mlp [linear].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_enum)]
    pub q: Option<QFamily>,
    /// A network's hidden layer widths, 1 to 4 layers of 1 to 256 units [32,32].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// A network's hidden nonlinearity [relu].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_enum)]
    pub activation: Option<Activation>,
    /// sgd (the paper's update) or adam, at learning rate --alpha [sgd].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_enum)]
    pub optimizer: Option<Optimizer>,
    /// Stages between copies into the target network that computes V(psi(k+1)); 0: none [0].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long)]
    pub target_sync: Option<u64>,
    /// Experience replay as CAPACITY,BATCH (transitions kept, transitions per update)
    /// [none: online updates].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_parser = parse_replay)]
    pub replay: Option<Replay>,
    /// squared (the paper's) or huber [squared].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_enum)]
    pub loss: Option<Loss>,
    /// Clip every reward to [-C, C] [none].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, allow_negative_numbers = true)]
    pub reward_clip: Option<f64>,
    /// none, or standardize the features by their running mean and variance [none].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, value_enum)]
    pub input_scaling: Option<InputScaling>,
    /// Learn against the relay pursuers as they move (a max over the evader's 4 actions)
    /// instead of the 2 x 4 matrix game [false].
    #[serde(skip_serializing_if = "Option::is_none")]
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    pub pursuers_in_env: Option<bool>,
}

/// `--replay CAPACITY,BATCH`.
fn parse_replay(text: &str) -> Result<Replay, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    match parts[..] {
        [capacity, batch] => match (capacity.parse(), batch.parse()) {
            (Ok(capacity), Ok(batch)) => Ok(Replay { capacity, batch }),
            _ => Err(format!("expected CAPACITY,BATCH (two whole numbers), got '{text}'")),
        },
        _ => Err(format!("expected CAPACITY,BATCH, got '{text}'")),
    }
}

/// The fields of [`LearnerInput`]; a stored run of the paper's learner leaves them out, so its
/// params read as they did before other learners existed.
pub static LEARNER_FIELDS: LazyLock<&'static [&'static str]> = LazyLock::new(serde_fields::<LearnerInput>);

/// The names of [`TrainInput`]'s own fields, learner fields included (the game's are in
/// [`GAME_FIELDS`]).
pub static TRAIN_FIELDS: LazyLock<&'static [&'static str]> = LazyLock::new(|| {
    let fields: Vec<&'static str> = serde_fields::<TrainInput>().iter().chain(LEARNER_FIELDS.iter()).copied().collect();
    Box::leak(fields.into_boxed_slice())
});

impl TrainInput {
    /// The `params` object of a training job.
    pub fn from_json(params: Map<String, Value>) -> Result<Self, ParamError> {
        reject_unknown_keys(&params, &[*GAME_FIELDS, *TRAIN_FIELDS])?;
        let (game, rest) = split_game_fields(params);
        let (learner, rest): (Map<String, Value>, Map<String, Value>) =
            rest.into_iter().partition(|(key, _)| LEARNER_FIELDS.contains(&key.as_str()));
        Ok(TrainInput {
            game: from_json(Value::Object(game))?,
            learner: from_json(Value::Object(learner))?,
            ..from_json(Value::Object(rest))?
        })
    }
}

impl LearnerInput {
    /// `spec` with this learner (unset fields keep the paper's).
    pub fn over(&self, spec: TrainingSpec) -> TrainingSpec {
        let paper = TrainingSpec::paper();
        TrainingSpec {
            q: self.q.unwrap_or(paper.q),
            hidden: self.hidden.clone(),
            activation: self.activation,
            optimizer: self.optimizer.unwrap_or(paper.optimizer),
            target_sync: self.target_sync.unwrap_or(paper.target_sync),
            replay: self.replay,
            loss: self.loss.unwrap_or(paper.loss),
            reward_clip: self.reward_clip,
            input_scaling: self.input_scaling.unwrap_or(paper.input_scaling),
            pursuers_in_env: self.pursuers_in_env.unwrap_or(paper.pursuers_in_env),
            ..spec
        }
    }

    /// Whether no field is set (the paper's learner).
    pub fn is_unset(&self) -> bool {
        *self == LearnerInput::default()
    }
}

/// A training job's resolved parameters: the engine's training checked once
/// ([`CheckedTraining`]: every default filled, the game built), stored flat (see
/// [`flat_game`]) as its resolved [`TrainingSpec`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrainParams(CheckedTraining);

impl std::ops::Deref for TrainParams {
    type Target = TrainingSpec;
    fn deref(&self) -> &TrainingSpec {
        self.0.spec()
    }
}

impl Serialize for TrainParams {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        flat_game::serialize(self.0.spec(), serializer)
    }
}

impl<'de> Deserialize<'de> for TrainParams {
    /// A stored spec is checked as it is read: one that no longer checks is corrupt.
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let spec: TrainingSpec = flat_game::deserialize(deserializer)?;
        if spec.max_episodes.is_none() {
            return Err(serde::de::Error::missing_field("max_episodes"));
        }
        spec.checked().map(TrainParams).map_err(serde::de::Error::custom)
    }
}

impl TrainInput {
    /// Fill the paper's defaults and check everything; `episode_cap` bounds the episodes.
    pub fn resolve(&self, episode_cap: u64) -> Result<TrainParams, ParamError> {
        let game = self.game.over(GameSpec::paper_training());
        let paper = TrainingSpec::paper();
        let spec = TrainingSpec {
            game,
            episodes: self.episodes.unwrap_or(paper.episodes),
            max_episodes: self.max_episodes,
            seed: self.seed.unwrap_or(0),
            gamma: self.gamma.unwrap_or(paper.gamma),
            alpha: self.alpha.unwrap_or(paper.alpha),
            alpha_decay: self.alpha_decay.unwrap_or(paper.alpha_decay),
            beta: self.beta.unwrap_or(paper.beta),
            beta_final: self.beta_final.unwrap_or(paper.beta_final),
            tol: self.tol.unwrap_or(paper.tol),
            ..paper
        };
        let spec = self.learner.over(spec);
        let resolved = spec.checked()?;
        let max_episodes = resolved.max_episodes();
        if max_episodes > episode_cap {
            let field = if self.max_episodes.is_some() { "max_episodes" } else { "episodes" };
            return Err(ParamError::new(
                field,
                format!(
                    "this server runs at most {episode_cap} training episodes per job (max_episodes = {max_episodes})"
                ),
            ));
        }
        Ok(TrainParams(resolved))
    }
}

impl TrainParams {
    /// The engine's spec of the run.
    pub fn spec(&self) -> &TrainingSpec {
        self.0.spec()
    }

    /// The run, checked: its game, episode cap and Q-function's shape.
    pub fn training(&self) -> &CheckedTraining {
        &self.0
    }

    /// The most episodes the run may take.
    pub fn max_episodes(&self) -> u64 {
        self.0.max_episodes()
    }
    /// The most work the run may take, in games: its episodes at their learner's cost.
    pub fn max_work(&self) -> u64 {
        self.0.max_episodes().saturating_mul(self.0.episode_work())
    }
}

/// `POST /v1/jobs` params of an evaluation job.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluateInput {
    pub methods: Option<Vec<Method>>,
    pub weights_id: Option<WeightsId>,
    /// Stored ONNX evaders to play beside `methods`, each as `policy:NAME`.
    pub policies: Option<Vec<PolicyId>>,
    /// The game fields, deserialized separately (see [`split_game_fields`]).
    #[serde(skip)]
    pub game: GameInput,
    pub episodes: Option<u64>,
    pub seed: Option<u64>,
    pub pursuit: Option<PursuitPolicy>,
    pub initial_conditions: Option<InitialConditions>,
}

/// The names of [`EvaluateInput`]'s own fields (the game's are in [`GAME_FIELDS`]).
pub static EVALUATE_FIELDS: LazyLock<&'static [&'static str]> = LazyLock::new(serde_fields::<EvaluateInput>);

/// Episodes of an evaluation that does not say: 1000 random games, or one game from given
/// initial conditions (the episodes would differ only in the mixed strategies' samples).
pub const DEFAULT_EVALUATION_EPISODES: u64 = 1000;

impl EvaluateInput {
    /// The `params` object of an evaluation job.
    pub fn from_json(params: Map<String, Value>) -> Result<Self, ParamError> {
        reject_unknown_keys(&params, &[*GAME_FIELDS, *EVALUATE_FIELDS])?;
        let (game, rest) = split_game_fields(params);
        Ok(EvaluateInput { game: from_json(Value::Object(game))?, ..from_json(Value::Object(rest))? })
    }

    /// The methods asked for (default m2 and m3).
    pub fn methods(&self) -> Vec<Method> {
        self.methods.clone().unwrap_or_else(|| vec![Method::M2, Method::M3])
    }
}

/// An evaluation job's resolved parameters: the engine's [`EvaluationSpec`] (with M-1's
/// weights copied in, so the job is self-contained) and the id of the stored weights it
/// names, stored flat (see [`flat_game`]).
#[derive(Clone, Debug)]
pub struct EvaluateParams {
    pub weights_id: Option<WeightsId>,
    /// The stored ONNX evaders it plays beside its methods (each in an evaluation of its own
    /// on the same games); the one it plays as method `policy`, for such an evaluation.
    pub policies: Vec<PlayedPolicy>,
    spec: EvaluationSpec,
    /// The evaluator, made once: at resolution, or on first use of params read back (a
    /// listing reads many and plays none).
    evaluator: OnceLock<Box<Evaluator>>,
}

impl PartialEq for EvaluateParams {
    fn eq(&self, other: &Self) -> bool {
        (self.weights_id, &self.policies, &self.spec) == (other.weights_id, &other.policies, &other.spec)
    }
}

impl std::ops::Deref for EvaluateParams {
    type Target = EvaluationSpec;
    fn deref(&self) -> &EvaluationSpec {
        &self.spec
    }
}

impl Serialize for EvaluateParams {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut object = flat_game::flatten(&self.spec).map_err(serde::ser::Error::custom)?;
        object.insert("weights_id".into(), serde_json::to_value(self.weights_id).map_err(serde::ser::Error::custom)?);
        if !self.policies.is_empty() {
            let policies = serde_json::to_value(&self.policies).map_err(serde::ser::Error::custom)?;
            object.insert("policies".into(), policies);
        }
        object.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for EvaluateParams {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut object = Map::deserialize(deserializer)?;
        let weights_id = match object.remove("weights_id") {
            None | Some(Value::Null) => None,
            Some(id) => Some(serde_json::from_value(id).map_err(serde::de::Error::custom)?),
        };
        let policies = match object.remove("policies") {
            None | Some(Value::Null) => Vec::new(),
            Some(list) => serde_json::from_value(list).map_err(serde::de::Error::custom)?,
        };
        let spec = flat_game::nest(object).map_err(serde::de::Error::custom)?;
        Ok(EvaluateParams { weights_id, policies, spec, evaluator: OnceLock::new() })
    }
}

impl EvaluateInput {
    /// Fill the defaults (Table I's setting, methods m2 and m3, 1000 episodes) and check
    /// everything. `weights` is the stored vector of `weights_id`, looked up by the caller.
    pub fn resolve(&self, weights: Option<QModel>, episode_cap: u64) -> Result<EvaluateParams, ParamError> {
        self.resolve_with(weights, None, episode_cap)
    }

    /// [`EvaluateInput::resolve`], with the evader that method `policy` plays.
    pub fn resolve_with(
        &self,
        weights: Option<QModel>,
        external: Option<Arc<dyn ExternalEvader>>,
        episode_cap: u64,
    ) -> Result<EvaluateParams, ParamError> {
        let methods = self.methods();
        if external.is_none() && methods.contains(&Method::Policy) {
            return Err(ParamError::new(
                "methods",
                "method policy is what an ONNX evader plays: name stored ones in policies (ids of /v1/policies)",
            ));
        }
        let needs_weights = methods.iter().any(|m| m.needs_weights());
        if needs_weights && self.weights_id.is_none() && weights.is_none() {
            return Err(ParamError::new("weights_id", "required when methods include m1"));
        }
        if !needs_weights && self.weights_id.is_some() {
            return Err(ParamError::new("weights_id", "only used with method m1, which methods does not name"));
        }
        let mut game = self.game.over(GameSpec::paper_table1());
        if let (Some(init), None) = (&self.initial_conditions, self.game.pursuers) {
            game.pursuers = init.pursuers.len();
        }
        let default_episodes = if self.initial_conditions.is_some() { 1 } else { DEFAULT_EVALUATION_EPISODES };
        let episodes = self.episodes.unwrap_or(default_episodes);
        let cap = episode_cap.min(MAX_EPISODES);
        if episodes > cap {
            return Err(ParamError::new("episodes", format!("this server runs at most {cap} episodes per evaluation")));
        }
        let spec = EvaluationSpec {
            game,
            methods,
            episodes,
            seed: self.seed.unwrap_or(0),
            pursuit: self.pursuit.unwrap_or_default(),
            weights: if needs_weights { weights } else { None },
            initial_conditions: self.initial_conditions.clone(),
        };
        let evaluator = Evaluator::with_external(&spec, external)?;
        // What the evaluator plays: methods without repeats, the game as checked.
        let spec =
            EvaluationSpec { methods: evaluator.methods().to_vec(), game: evaluator.game().spec().clone(), ..spec };
        let weights_id = if needs_weights { self.weights_id } else { None };
        Ok(EvaluateParams { weights_id, policies: Vec::new(), spec, evaluator: OnceLock::from(Box::new(evaluator)) })
    }
}

impl EvaluateParams {
    /// The engine's spec of the evaluation.
    pub fn spec(&self) -> &EvaluationSpec {
        &self.spec
    }

    /// Play `policies` (stored ONNX evaders) beside the methods: each must play this
    /// evaluation's game, once.
    pub fn play_policies(&mut self, policies: Vec<PlayedPolicy>) -> Result<(), ParamError> {
        check_policy_list(&policies, MAX_EVALUATION_POLICIES)?;
        let pursuers = self.spec.game.pursuers;
        if let Some(policy) = policies.iter().find(|p| p.pursuers != pursuers) {
            return Err(ParamError::new(
                "policies",
                format!(
                    "policy {} ({}) plays games of {} pursuers; this evaluation's have {pursuers}",
                    policy.id, policy.name, policy.pursuers
                ),
            ));
        }
        self.policies = policies;
        Ok(())
    }

    /// The evaluation in which its `index`-th policy plays, as method `policy`, on the same
    /// games (its evaluator needs the model: see `Evaluator::with_external`).
    pub fn of_policy(&self, index: usize) -> EvaluateParams {
        self.for_policy(self.policies[index].clone())
    }

    /// The evaluation in which `policy` plays, as method `policy`, on these games.
    pub fn for_policy(&self, policy: PlayedPolicy) -> EvaluateParams {
        let spec = EvaluationSpec { methods: vec![Method::Policy], weights: None, ..self.spec.clone() };
        EvaluateParams { weights_id: None, policies: vec![policy], spec, evaluator: OnceLock::new() }
    }

    /// The policy an evaluation of [`Self::for_policy`] plays.
    pub fn played_policy(&self) -> Option<&PlayedPolicy> {
        match (self.spec.methods.as_slice(), self.policies.as_slice()) {
            ([Method::Policy], [policy]) => Some(policy),
            _ => None,
        }
    }

    /// Games its work counts: every method's, and every policy's at its cost.
    pub fn work(&self) -> u64 {
        let per_episode =
            self.policies.iter().fold(self.spec.methods.len() as u64, |w, p| w.saturating_add(p.game_cost));
        self.spec.episodes.saturating_mul(per_episode)
    }

    /// The evaluations it stores (itself and one per policy).
    pub fn evaluations(&self) -> u64 {
        1 + self.policies.len() as u64
    }

    /// What plays the evaluation: its game built and its policies checked, once.
    pub fn evaluator(&self) -> Result<&Evaluator, ParamError> {
        if let Some(evaluator) = self.evaluator.get() {
            return Ok(evaluator);
        }
        let evaluator = Box::new(Evaluator::new(&self.spec)?);
        Ok(self.evaluator.get_or_init(|| evaluator))
    }
}

#[cfg(test)]
#[path = "params_tests.rs"]
mod tests;
