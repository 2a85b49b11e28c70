//! What a learner carries from episode to episode (checkpointed with a run), and the
//! transitions it replays.

use serde::{Deserialize, Serialize};

use crate::params::WEIGHT_LIMIT;
use crate::q::Scaler;
use crate::training::options::Replay;

/// What a learner other than the paper's carries from episode to episode, so that a run
/// resumed at an episode boundary continues bit-identically.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// The online Q-function's parameters.
    pub online: Vec<f64>,
    /// The target network's parameters (with `target_sync` > 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adam: Option<AdamState>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scaler: Option<Scaler>,
    /// The scaler as it stood at the target network's last copy: the target reads its inputs
    /// through it, frozen with its parameters (with a target network and standardized
    /// inputs). Checkpoints stored before it was kept lack it: the live scaler stands in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_scaler: Option<Scaler>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayBuffer>,
    /// Updates made (one per stage played), which times the target network's copies.
    pub updates: u64,
}

impl LearnerState {
    /// The state of the paper's learner, which is its weights alone.
    pub fn papers(weights: [f64; 4]) -> Self {
        LearnerState {
            online: weights.to_vec(),
            target: None,
            adam: None,
            scaler: None,
            target_scaler: None,
            replay: None,
            updates: 0,
        }
    }

    /// The scaler the target network reads through: the one frozen at its last copy (or, in a
    /// checkpoint from before it was kept, the live one).
    pub(super) fn frozen_scaler(&self) -> Option<Scaler> {
        self.target.as_ref()?;
        self.target_scaler.clone().or_else(|| self.scaler.clone())
    }

    /// Everything but the replay buffer (which an episode's undo log restores instead: it may
    /// hold a million transitions).
    pub(in crate::training) fn without_replay(&self) -> Self {
        LearnerState {
            online: self.online.clone(),
            target: self.target.clone(),
            adam: self.adam.clone(),
            scaler: self.scaler.clone(),
            target_scaler: self.target_scaler.clone(),
            replay: None,
            updates: self.updates,
        }
    }

    /// Why these numbers cannot be a learner's state, if they cannot: a parameter outside
    /// [-WEIGHT_LIMIT, WEIGHT_LIMIT], or anything non-finite.
    pub(super) fn unfit(&self) -> Option<String> {
        let in_range = |p: &f64| p.abs() <= WEIGHT_LIMIT;
        if !self.online.iter().chain(self.target.iter().flatten()).all(in_range) {
            return Some(format!("a parameter of the Q-function left [-{WEIGHT_LIMIT:e}, {WEIGHT_LIMIT:e}]"));
        }
        let adam_finite = self.adam.as_ref().is_none_or(|a| a.m.iter().chain(&a.v).all(|x| x.is_finite()));
        let scaler_finite =
            self.scaler.iter().chain(&self.target_scaler).all(|s| s.mean.iter().chain(&s.m2).all(|x| x.is_finite()));
        (!adam_finite || !scaler_finite).then(|| "the optimizer's or the scaler's moments are not finite".into())
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    pub m: Vec<f64>,
    pub v: Vec<f64>,
    pub steps: u64,
}

/// The last `capacity` transitions, oldest overwritten first.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReplayBuffer {
    pub transitions: Vec<Transition>,
    /// Where the next transition goes once the buffer is full.
    pub next: usize,
}

/// Bytes one transition takes in a replay buffer: a buffer of capacity c holds c of them.
pub const TRANSITION_BYTES: usize = std::mem::size_of::<Transition>();

// Here, beside the transition it counts, so that the options need not name the learner.
impl Replay {
    /// The memory its full buffer takes.
    pub fn bytes(&self) -> u64 {
        (self.capacity as u64).saturating_mul(TRANSITION_BYTES as u64)
    }
}

/// One stage as replayed: the features of the pair played, the reward, and the next stage's
/// features of every pair (None when the stage was absorbing: capture or arrival).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub zeta: [f64; 4],
    pub reward: f64,
    pub next: Option<[[f64; 4]; 8]>,
}
