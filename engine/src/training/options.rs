//! How M-1's Q-function is learned beyond the paper's linear, online Algorithm 2: the family
//! of the Q-function, the optimizer, a target network, experience replay, the loss, reward
//! clipping and input scaling. Every default is the paper's, and a spec at its defaults is
//! stored exactly as before these options existed.

use serde::{Deserialize, Serialize};

use super::TrainingSpec;
use crate::params::ParamError;
use crate::q::mlp::check_hidden;
use crate::q::Activation;

/// The family of M-1's Q-function.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum QFamily {
    /// Q = w . zeta (the paper's).
    #[default]
    Linear,
    /// A multilayer perceptron over zeta.
    Mlp,
}

crate::named_enum!(QFamily, "Q-function family", { Linear => "linear", Mlp => "mlp" });

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Optimizer {
    /// theta += alpha delta grad Q (the paper's update).
    #[default]
    Sgd,
    /// Adam (Kingma and Ba) with beta1 0.9, beta2 0.999, epsilon 1e-8, at learning rate alpha.
    Adam,
}

/// The loss of a TD error delta: its gradient step uses delta itself (squared, the paper's) or
/// delta clipped to [-1, 1] (Huber with threshold 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    #[default]
    Squared,
    Huber,
}

impl Loss {
    /// The loss of TD error `delta`.
    pub fn of(self, delta: f64) -> f64 {
        match self {
            Loss::Squared => 0.5 * delta * delta,
            Loss::Huber if delta.abs() <= 1.0 => 0.5 * delta * delta,
            Loss::Huber => delta.abs() - 0.5,
        }
    }

    /// What multiplies grad Q in the update (minus the loss's derivative in Q).
    pub fn step(self, delta: f64) -> f64 {
        match self {
            Loss::Squared => delta,
            Loss::Huber => delta.clamp(-1.0, 1.0),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum InputScaling {
    #[default]
    None,
    /// Standardize each feature by the running mean and variance of those seen in training,
    /// frozen with the weights.
    Standardize,
}

/// Experience replay: learn from `batch` transitions drawn uniformly from the last `capacity`
/// at every stage (instead of from the stage just played).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Replay {
    pub capacity: usize,
    pub batch: usize,
}

/// Most transitions a replay buffer may hold.
pub const MAX_REPLAY_CAPACITY: usize = 1_000_000;
/// Most transitions one update may learn from.
pub const MAX_REPLAY_BATCH: usize = 1024;
/// Most stages between two copies into the target network.
pub const MAX_TARGET_SYNC: u64 = 1_000_000_000;
/// Hidden layers of a network that does not say.
pub const DEFAULT_HIDDEN: [usize; 2] = [32, 32];

pub(super) fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

impl TrainingSpec {
    /// Whether this is the paper's learner (linear, online SGD on the squared TD error, no
    /// target network, no clipping or scaling, the matrix game at every stage), which trains
    /// by the paper's update exactly.
    pub fn is_papers_learner(&self) -> bool {
        self.q == QFamily::Linear
            && self.optimizer == Optimizer::Sgd
            && self.target_sync == 0
            && self.replay.is_none()
            && self.loss == Loss::Squared
            && self.reward_clip.is_none()
            && self.input_scaling == InputScaling::None
            && !self.pursuers_in_env
    }

    /// Check the learner's options; the resolved spec names the network's layers and
    /// activation.
    pub(super) fn checked_learner(&self) -> Result<(Option<Vec<usize>>, Option<Activation>), ParamError> {
        let network = match self.q {
            QFamily::Linear => {
                if self.hidden.is_some() {
                    return Err(ParamError::new("hidden", "only a network has hidden layers (q is linear)"));
                }
                if self.activation.is_some() {
                    return Err(ParamError::new("activation", "only a network has an activation (q is linear)"));
                }
                (None, None)
            }
            QFamily::Mlp => {
                let hidden = self.hidden.clone().unwrap_or_else(|| DEFAULT_HIDDEN.to_vec());
                check_hidden(&hidden)?;
                (Some(hidden), Some(self.activation.unwrap_or_default()))
            }
        };
        if self.target_sync > MAX_TARGET_SYNC {
            return Err(ParamError::new(
                "target_sync",
                format!("must be at most {MAX_TARGET_SYNC} stages (0: no target network), got {}", self.target_sync),
            ));
        }
        if let Some(r) = &self.replay {
            if !(1..=MAX_REPLAY_CAPACITY).contains(&r.capacity) {
                return Err(ParamError::new(
                    "replay",
                    format!("capacity must be from 1 to {MAX_REPLAY_CAPACITY}, got {}", r.capacity),
                ));
            }
            if !(1..=MAX_REPLAY_BATCH.min(r.capacity)).contains(&r.batch) {
                return Err(ParamError::new(
                    "replay",
                    format!(
                        "batch must be from 1 to {} (and at most the capacity), got {}",
                        MAX_REPLAY_BATCH.min(r.capacity),
                        r.batch
                    ),
                ));
            }
        }
        if let Some(c) = self.reward_clip {
            if !(c.is_finite() && c > 0.0) {
                return Err(ParamError::new(
                    "reward_clip",
                    format!("must be a positive number, got {}", crate::params::shown(c)),
                ));
            }
        }
        Ok(network)
    }
}
