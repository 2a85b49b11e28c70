//! Min-max Q-learning of the M-1 weights (paper Algorithm 2).
//!
//! Training is sequential. Episode n draws its initial conditions and its actions from streams
//! named by (seed, n), and the learning-rate and exploration schedules are stored in the
//! trainer's state, so a run is reproducible from its seed and can be resumed from any episode
//! boundary with bit-identical results.
//!
//! This module holds what a run is (its spec, schedules, per-episode log and summary);
//! `trainer` the learning rule and the run itself.

mod learner;
pub mod options;
mod reward;
#[cfg(test)]
mod tests;
mod trainer;

pub use learner::{LearnerState, TRANSITION_BYTES};
pub use options::{InputScaling, Loss, Optimizer, QFamily, Replay};
pub use reward::{reward, terminal_reward};
pub use trainer::{train, Trainer};

use serde::{Deserialize, Serialize};

use super::dynamics::Outcome;
use super::params::{shown, unit_interval, Game, GameSpec, ParamError};
use super::q::QWeights;
use super::q::{Activation, QModel};
use options::is_default;

/// Most training episodes one run may take (including the convergence extension).
pub const MAX_TRAINING_EPISODES: u64 = 10_000_000;
/// Largest convergence tolerance on |delta w| (larger would stop every run at once).
pub const TOL_LIMIT: f64 = 1e6;

/// A training run as a user specifies it; defaults are the paper's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSpec {
    pub game: GameSpec,
    /// N_tr: episodes to train before convergence is checked.
    pub episodes: u64,
    /// Hard cap for a run that never meets `tol` (default: twice `episodes`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episodes: Option<u64>,
    pub seed: u64,
    /// Discount factor gamma.
    pub gamma: f64,
    /// Initial learning rate alpha.
    pub alpha: f64,
    /// alpha is multiplied by this after every episode (the paper's delta-alpha).
    pub alpha_decay: f64,
    /// Initial exploration probability beta.
    pub beta: f64,
    /// beta falls linearly to this value over `episodes`.
    pub beta_final: f64,
    /// Convergence tolerance on |delta w| over one episode.
    pub tol: f64,
    /// The family of the Q-function (see [`options`]; every option below defaults to the
    /// paper's learner and is then left out of the stored spec).
    #[serde(default, skip_serializing_if = "is_default")]
    pub q: QFamily,
    /// Widths of a network's hidden layers (default [32, 32]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    /// A network's hidden nonlinearity (default relu).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation: Option<Activation>,
    #[serde(default, skip_serializing_if = "is_default")]
    pub optimizer: Optimizer,
    /// Stages between copies of the online Q-function into the target one that computes
    /// V(psi(k+1)); 0: no target network (V from the online one, as in the paper).
    #[serde(default, skip_serializing_if = "is_default")]
    pub target_sync: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<Replay>,
    #[serde(default, skip_serializing_if = "is_default")]
    pub loss: Loss,
    /// Clip each reward to [-c, c].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_clip: Option<f64>,
    #[serde(default, skip_serializing_if = "is_default")]
    pub input_scaling: InputScaling,
    /// Learn Q over the evader's 4 actions against the relay pursuers as they move (a max over
    /// one row instead of the 2 x 4 matrix game).
    #[serde(default, skip_serializing_if = "is_default")]
    pub pursuers_in_env: bool,
}

impl TrainingSpec {
    /// The paper's training setting: N = 3, unit speeds and arena, gamma 0.9, alpha 0.1 with
    /// decay 0.9, beta 0.9 -> 0.01, 2000 episodes.
    pub fn paper() -> Self {
        Self {
            game: GameSpec::paper_training(),
            episodes: 2000,
            max_episodes: None,
            seed: 0,
            gamma: 0.9,
            alpha: 0.1,
            alpha_decay: 0.9,
            beta: 0.9,
            beta_final: 0.01,
            tol: 1e-6,
            q: QFamily::Linear,
            hidden: None,
            activation: None,
            optimizer: Optimizer::Sgd,
            target_sync: 0,
            replay: None,
            loss: Loss::Squared,
            reward_clip: None,
            input_scaling: InputScaling::None,
            pursuers_in_env: false,
        }
    }

    /// Check every parameter and resolve the defaults, once: what comes back holds no option
    /// left to assume.
    pub fn checked(&self) -> Result<CheckedTraining, ParamError> {
        let game = self.game.build()?;
        unit_interval("gamma", self.gamma)?;
        unit_interval("alpha", self.alpha)?;
        unit_interval("alpha_decay", self.alpha_decay)?;
        unit_interval("beta", self.beta)?;
        unit_interval("beta_final", self.beta_final)?;
        if self.beta_final > self.beta {
            return Err(ParamError::new(
                "beta_final",
                format!("must not exceed beta ({}), got {}", shown(self.beta), shown(self.beta_final)),
            ));
        }
        if !(0.0..=TOL_LIMIT).contains(&self.tol) {
            return Err(ParamError::new(
                "tol",
                format!("must be a number in [0, {TOL_LIMIT:e}], got {}", shown(self.tol)),
            ));
        }
        if self.episodes == 0 || self.episodes > MAX_TRAINING_EPISODES {
            return Err(ParamError::new(
                "episodes",
                format!("must be between 1 and {MAX_TRAINING_EPISODES}, got {}", self.episodes),
            ));
        }
        // An explicit cap is checked like `episodes`; the default (twice the episodes) is cut
        // to the limit.
        let max_episodes = match self.max_episodes {
            Some(m) if m > MAX_TRAINING_EPISODES => {
                return Err(ParamError::new(
                    "max_episodes",
                    format!("must be at most {MAX_TRAINING_EPISODES}, got {m}"),
                ))
            }
            Some(m) => m,
            None => (2 * self.episodes).min(MAX_TRAINING_EPISODES),
        };
        if max_episodes < self.episodes {
            return Err(ParamError::new(
                "max_episodes",
                format!("must be at least episodes ({}), got {max_episodes}", self.episodes),
            ));
        }
        let (hidden, activation) = self.checked_learner()?;
        let shape = match (self.q, &hidden, activation) {
            (QFamily::Mlp, Some(hidden), Some(activation)) => QShape::Mlp { hidden: hidden.clone(), activation },
            _ => QShape::Linear,
        };
        let spec = TrainingSpec {
            game: game.spec().clone(),
            max_episodes: Some(max_episodes),
            hidden,
            activation,
            ..self.clone()
        };
        Ok(CheckedTraining { spec, game, max_episodes, shape })
    }
}

/// Why a training episode did not finish. Either way the run stands as it was after its last
/// finished episode, so nothing of the cut episode is kept.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EpisodeCut {
    /// The stop flag ([`crate::interrupt`]) was seen inside the episode: a cancel or a
    /// shutdown.
    #[error("stopped")]
    Stopped,
    #[error(transparent)]
    Diverged(#[from] Diverged),
}

/// A run whose numbers left the finite range, or the weights' documented range
/// ([`crate::params::WEIGHT_LIMIT`]): it cannot go on, and nothing of the episode that diverged is kept.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("diverged at episode {episode}: {what}")]
pub struct Diverged {
    /// The 0-based episode that diverged (the run holds the episodes before it).
    pub episode: u64,
    pub what: String,
}

/// Why [`train`] could not train.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrainingError {
    #[error(transparent)]
    Params(#[from] ParamError),
    #[error(transparent)]
    Diverged(#[from] Diverged),
    /// A stop flag its caller watched ([`crate::interrupt`]) was set.
    #[error("stopped before the run finished")]
    Stopped,
}

/// The shape of the Q-function a run learns.
#[derive(Clone, Debug, PartialEq)]
pub enum QShape {
    /// The paper's w . zeta.
    Linear,
    /// A network over the same features.
    Mlp { hidden: Vec<usize>, activation: Activation },
}

/// A training run checked once ([`TrainingSpec::checked`]): its spec with every default
/// resolved (the form that is stored and reruns exactly), the game it plays, its episode cap
/// and its Q-function's shape.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckedTraining {
    spec: TrainingSpec,
    game: Game,
    max_episodes: u64,
    shape: QShape,
}

impl CheckedTraining {
    /// The resolved spec: `max_episodes`, and a network's `hidden` and `activation`, are set.
    pub fn spec(&self) -> &TrainingSpec {
        &self.spec
    }

    pub fn game(&self) -> &Game {
        &self.game
    }

    /// The most episodes the run may take.
    pub fn max_episodes(&self) -> u64 {
        self.max_episodes
    }

    pub fn shape(&self) -> &QShape {
        &self.shape
    }

    /// What one training episode costs, in games of the paper's learner (the unit of a job's
    /// work): 1 for the paper's, and for a network 1 plus its parameter evaluations per stage
    /// (the stage matrix, and per learned transition the next stage's matrix and a gradient)
    /// over [`PARAMETER_EVALUATIONS_PER_GAME_STAGE`].
    pub fn episode_work(&self) -> u64 {
        let parameters = self.shape.parameters() as u64;
        let batch = self.spec.replay.map_or(1, |r| r.batch as u64);
        // 8 entries of the stage's matrix; per transition 8 of the next one's and a forward
        // and backward pass (about 3 forward).
        let evaluations = 8 + batch * (8 + 3);
        1 + parameters.saturating_mul(evaluations) / PARAMETER_EVALUATIONS_PER_GAME_STAGE
    }
}

/// A stage of the paper's learner (features, the 2 x 4 LP, the update) costs about as much as
/// this many evaluations of one network parameter. From `pegq bench` (docs/performance.md): a
/// [32, 32] ReLU network's training takes 6.2 times the paper's, evaluating 1,249 parameters
/// 19 times a stage, so 1 + 1,249 x 19 / 4,500 = 6.3.
pub const PARAMETER_EVALUATIONS_PER_GAME_STAGE: u64 = 4_500;

impl QShape {
    /// Every weight and bias of the Q-function (over the 4 features, to one value).
    pub fn parameters(&self) -> usize {
        match self {
            QShape::Linear => 4,
            QShape::Mlp { hidden, .. } => {
                let widths: Vec<usize> = std::iter::once(4).chain(hidden.iter().copied()).chain([1]).collect();
                widths.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
            }
        }
    }
}

/// One training episode, as logged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLog {
    /// 0-based episode number.
    pub episode: u64,
    pub outcome: Outcome,
    pub stages: u32,
    /// Undiscounted sum of the rewards of the episode.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// Euclidean norm of the weight change over the episode.
    pub delta_w: f64,
    /// The linear weights after the episode (absent for a network, and from logs stored
    /// before they were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<[f64; 4]>,
    /// Mean loss of the episode's updates (recorded for every learner but the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
}

/// The learning rate and exploration probability of each episode of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub alpha: f64,
    pub alpha_decay: f64,
    pub beta: f64,
    pub beta_final: f64,
    pub episodes: u64,
}

/// The learning rate below which a run has stopped learning in effect: from then on a small
/// |delta w| says only that the step size vanished, not that the weights converged.
pub const STEP_SIZE_FLOOR: f64 = 1e-6;

impl Schedule {
    /// The first of the `episodes` whose learning rate is below `floor`, by the trainer's own
    /// recurrence (alpha multiplied by alpha_decay after each episode); None if none is.
    pub fn first_below(&self, floor: f64, episodes: u64) -> Option<u64> {
        let mut alpha = self.alpha;
        for n in 0..episodes {
            if alpha < floor {
                return Some(n);
            }
            alpha *= self.alpha_decay;
        }
        None
    }

    /// Learning rate of episode n: alpha times alpha_decay^n (the trainer multiplies once per
    /// episode, so this equals its value up to rounding).
    pub fn alpha(&self, n: u64) -> f64 {
        self.alpha * self.alpha_decay.powf(n as f64)
    }

    /// Exploration probability of episode n: linear from beta to beta_final over `episodes`.
    pub fn beta(&self, n: u64) -> f64 {
        if self.episodes <= 1 {
            return self.beta_final;
        }
        let step = (self.beta - self.beta_final) / (self.episodes - 1) as f64;
        (self.beta - step * n as f64).max(self.beta_final)
    }
}

impl TrainingSpec {
    pub fn schedule(&self) -> Schedule {
        Schedule {
            alpha: self.alpha,
            alpha_decay: self.alpha_decay,
            beta: self.beta,
            beta_final: self.beta_final,
            episodes: self.episodes,
        }
    }
}

/// Everything needed to continue a run at an episode boundary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerState {
    /// The linear weights (the paper's learner; zero for a network, whose parameters are in
    /// `learner`).
    pub weights: [f64; 4],
    /// Learning rate of the next episode.
    pub alpha: f64,
    /// Episodes completed.
    pub episodes_done: u64,
    /// |delta w| of the last completed episode (`None` before the first).
    pub last_delta_w: Option<f64>,
    /// Everything else a learner other than the paper's carries from episode to episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner: Option<LearnerState>,
}

/// The result of a finished run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingResult {
    /// The learned weights w (the linear ones; zero for a network, see `q`).
    pub w: QWeights,
    /// The learned Q-function, for every learner but the paper's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<QModel>,
    /// The training parameters with defaults resolved.
    pub params: TrainingSpec,
    /// Whether the run stopped because |delta w| <= tol (not at the episode cap).
    pub converged: bool,
    /// The first episode whose learning rate was below [`STEP_SIZE_FLOOR`] (None: it never
    /// was): with the paper's decay of 0.9 per episode this comes long before `converged`.
    #[serde(default)]
    pub step_size_vanished_at: Option<u64>,
    pub episodes: u64,
    pub last_delta_w: f64,
    pub log: Vec<EpisodeLog>,
}

impl TrainingResult {
    /// The linear weights, when the Q-function is linear (a network has none).
    pub fn linear_weights(&self) -> Option<QWeights> {
        match self.q.as_ref().map(|m| &m.q) {
            None => Some(self.w),
            Some(super::q::QFunction::Linear(w)) => Some(*w),
            Some(super::q::QFunction::Mlp(_)) => None,
        }
    }
}

/// Outcome counts and returns of a training log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    pub episodes: u64,
    pub captured: u64,
    pub reached: u64,
    pub timeout: u64,
    pub mean_stages: f64,
    pub mean_return: f64,
    /// Mean return over the last (up to) 100 episodes.
    pub mean_return_last_100: f64,
}

impl TrainingSummary {
    pub fn of(log: &[EpisodeLog]) -> Self {
        let count = |o| log.iter().filter(|e| e.outcome == o).count() as u64;
        let mean = |xs: &mut dyn Iterator<Item = f64>, n: usize| if n == 0 { 0.0 } else { xs.sum::<f64>() / n as f64 };
        let tail = &log[log.len().saturating_sub(100)..];
        Self {
            episodes: log.len() as u64,
            captured: count(Outcome::Captured),
            reached: count(Outcome::Reached),
            timeout: count(Outcome::Timeout),
            mean_stages: mean(&mut log.iter().map(|e| f64::from(e.stages)), log.len()),
            mean_return: mean(&mut log.iter().map(|e| e.episode_return), log.len()),
            mean_return_last_100: mean(&mut tail.iter().map(|e| e.episode_return), tail.len()),
        }
    }
}
