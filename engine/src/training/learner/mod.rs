//! Min-max Q-learning for any Q-function and options: Algorithm 2's stage loop with the TD
//! target r + gamma V(psi(k+1)) taken from a target network (when `target_sync` > 0), learned
//! online or from replayed transitions, by SGD or Adam on the squared or Huber loss. With
//! the paper's options it is the paper's update, w += alpha delta zeta.

use rand::Rng;

use super::options::{InputScaling, Optimizer};
use super::reward::{reward, stage_value};
use super::{CheckedTraining, Diverged, EpisodeCut, EpisodeLog, QShape, TrainingSpec};
use crate::actions::GapScratch;
use crate::dynamics::Outcome;
use crate::episode::InitialConditions;
use crate::geometry::Vec2;
use crate::learning_state::{learning_state, stage_features, FeatureScratch, StageFeatures};
use crate::params::{Game, ParamError};
use crate::pursuit::{pursuer_inputs, PursuitPolicy};
use crate::q::QWeights;
use crate::q::{best_action, Mlp, MlpScratch, QFunction, QModel, Scaler};
use crate::rng::{sample_index, stream, EngineRng, Stream};
use crate::solver::exact::solve_2xn;

mod state;

pub use state::{AdamState, LearnerState, ReplayBuffer, Transition, TRANSITION_BYTES};

const ADAM_BETA1: f64 = 0.9;
const ADAM_BETA2: f64 = 0.999;
const ADAM_EPSILON: f64 = 1e-8;

/// Why a stage was cut short (the episode's [`EpisodeCut`] without its number).
#[derive(Debug)]
enum Cut {
    Stopped,
    Diverged(&'static str),
}

impl Cut {
    fn in_episode(self, episode: u64) -> EpisodeCut {
        match self {
            Cut::Stopped => EpisodeCut::Stopped,
            Cut::Diverged(what) => EpisodeCut::Diverged(Diverged { episode, what: what.into() }),
        }
    }
}

fn all_zetas(features: &StageFeatures) -> [[f64; 4]; 8] {
    std::array::from_fn(|k| features.zeta(k / 4, k % 4))
}

/// A learner's working parts, rebuilt from the spec and its [`LearnerState`].
#[derive(Debug)]
pub(super) struct Learner {
    model: QModel,
    /// The shape of the Q-function (for the target network), its parameters from the state.
    target: Option<QFunction>,
    /// The scaler the target network reads through (see [`LearnerState::target_scaler`]).
    target_scaler: Option<Scaler>,
    scratch: MlpScratch,
    gradient: Vec<f64>,
    step: Vec<f64>,
    /// What this episode did to the replay buffer, to undo it if the episode is cut: (slot,
    /// the transition it held, None for a slot that was pushed).
    replay_undo: Vec<(usize, Option<Transition>)>,
}

impl Learner {
    /// A new run's learner: linear weights as the paper draws them, or a network from the
    /// same stream.
    pub(super) fn new(training: &CheckedTraining, linear: [f64; 4]) -> Result<(Learner, LearnerState), ParamError> {
        let spec = training.spec();
        let q = match training.shape() {
            QShape::Linear => QFunction::Linear(QWeights(linear)),
            QShape::Mlp { hidden, activation } => {
                QFunction::Mlp(Mlp::new(hidden, *activation, &mut stream(spec.seed, 1, Stream::Weights))?)
            }
        };
        let online = q.params().to_vec();
        let state = LearnerState {
            target: (spec.target_sync > 0).then(|| online.clone()),
            adam: (spec.optimizer == Optimizer::Adam).then(|| AdamState {
                m: vec![0.0; online.len()],
                v: vec![0.0; online.len()],
                steps: 0,
            }),
            scaler: (spec.input_scaling == InputScaling::Standardize).then(Scaler::default),
            target_scaler: (spec.input_scaling == InputScaling::Standardize && spec.target_sync > 0)
                .then(Scaler::default),
            replay: spec.replay.map(|_| ReplayBuffer::default()),
            online,
            updates: 0,
        };
        Ok((Self::resume(training, &state)?, state))
    }

    /// A learner continuing from `state`.
    pub(super) fn resume(training: &CheckedTraining, state: &LearnerState) -> Result<Learner, ParamError> {
        let spec = training.spec();
        let mut q = match training.shape() {
            QShape::Linear => QFunction::Linear(QWeights([0.0; 4])),
            QShape::Mlp { hidden, activation } => {
                QFunction::Mlp(Mlp::new(hidden, *activation, &mut stream(spec.seed, 1, Stream::Weights))?)
            }
        };
        let count = q.params().len();
        let fits = |p: &Vec<f64>| p.len() == count && p.iter().all(|v| v.is_finite());
        if !fits(&state.online) || state.target.as_ref().is_some_and(|t| !fits(t)) {
            return Err(ParamError::new("checkpoint", format!("the saved learner does not fit {count} parameters")));
        }
        // Each part of the state is there exactly when the spec asks for it.
        let parts = [
            ("a target network", state.target.is_some(), spec.target_sync > 0),
            ("Adam's moments", state.adam.is_some(), spec.optimizer == Optimizer::Adam),
            ("a scaler", state.scaler.is_some(), spec.input_scaling == InputScaling::Standardize),
            ("a replay buffer", state.replay.is_some(), spec.replay.is_some()),
        ];
        if let Some((part, saved, _)) = parts.iter().find(|(_, saved, wanted)| saved != wanted) {
            let has = if *saved { "has" } else { "lacks" };
            return Err(ParamError::new("checkpoint", format!("the saved learner {has} {part}, unlike its spec")));
        }
        if state.adam.as_ref().is_some_and(|a| a.m.len() != count || a.v.len() != count) {
            return Err(ParamError::new("checkpoint", format!("the saved Adam moments do not fit {count} parameters")));
        }
        q.params_mut().copy_from_slice(&state.online);
        let target = state.target.as_ref().map(|t| {
            let mut target = q.clone();
            target.params_mut().copy_from_slice(t);
            target
        });
        let model = QModel { q, scaler: state.scaler.clone(), pursuers_in_env: spec.pursuers_in_env };
        Ok(Learner {
            model,
            target_scaler: state.frozen_scaler(),
            target,
            scratch: MlpScratch::default(),
            gradient: vec![0.0; count],
            step: vec![0.0; count],
            replay_undo: Vec::new(),
        })
    }

    /// Put the learner and `st` back as they were before the episode in which `st` was
    /// `before` (everything but the replay buffer, which the episode's undo log restores).
    pub(super) fn roll_back(&mut self, st: &mut LearnerState, before: LearnerState) {
        if let Some(buffer) = &mut st.replay {
            for (slot, old) in self.replay_undo.drain(..).rev() {
                match old {
                    None => {
                        buffer.transitions.pop();
                    }
                    Some(old) => {
                        buffer.transitions[slot] = old;
                        buffer.next = slot;
                    }
                }
            }
        }
        *st = LearnerState { replay: st.replay.take(), ..before };
        self.model.q.params_mut().copy_from_slice(&st.online);
        if let (Some(target), Some(saved)) = (&mut self.target, &st.target) {
            target.params_mut().copy_from_slice(saved);
        }
        self.model.scaler = st.scaler.clone();
        self.target_scaler = st.frozen_scaler();
    }

    /// The model as it plays now (its scaler frozen where it stands).
    pub(super) fn model(&self) -> &QModel {
        &self.model
    }

    /// The linear weights, when the Q-function is linear.
    pub(super) fn linear_weights(&self) -> Option<[f64; 4]> {
        match &self.model.q {
            QFunction::Linear(w) => Some(w.0),
            QFunction::Mlp(_) => None,
        }
    }

    /// The value of the stage whose pairs have features `zetas`, under the target network
    /// (or the online one): the matrix game's value, or the best of the relay row.
    fn next_value(&mut self, zetas: &[[f64; 4]; 8]) -> f64 {
        let (q, scaler) = match &self.target {
            Some(target) => (target, self.target_scaler.as_ref()),
            None => (&self.model.q, self.model.scaler.as_ref()),
        };
        let rows = self.model.rows();
        let mut m = [[0.0; 4]; 2];
        for (i, row) in m.iter_mut().enumerate().take(rows) {
            for (j, entry) in row.iter_mut().enumerate() {
                let x = match scaler {
                    Some(s) => s.scale(&zetas[i * 4 + j]),
                    None => zetas[i * 4 + j],
                };
                *entry = q.value(&x, &mut self.scratch);
            }
        }
        if !m.iter().flatten().all(|v| v.is_finite()) {
            // Not a game to solve: the TD error it feeds reads as diverged.
            f64::NAN
        } else if self.model.pursuers_in_env {
            m[0][best_action(&m[0])]
        } else {
            stage_value(&m, &solve_2xn(&m).col_strategy)
        }
    }

    /// The TD error of a transition and the gradient of Q at it (into `self.gradient`).
    fn td_error(&mut self, zeta: &[f64; 4], reward: f64, next: Option<&[[f64; 4]; 8]>, gamma: f64) -> f64 {
        let next_value = match next {
            Some(zetas) => self.next_value(zetas),
            None => 0.0,
        };
        let x = self.model.input(zeta);
        let q = self.model.q.value_and_gradient(&x, &mut self.scratch, &mut self.gradient);
        reward + gamma * next_value - q
    }

    /// Learn from the transition just played (or from a replayed batch including it), at
    /// learning rate `alpha`. Returns the loss of the update; cut when the stop flag is seen
    /// inside a replayed batch (one may take seconds) or a TD error is not finite.
    fn update(
        &mut self,
        spec: &TrainingSpec,
        st: &mut LearnerState,
        transition: Transition,
        alpha: f64,
        rng: &mut EngineRng,
    ) -> Result<f64, Cut> {
        // Online: the step is `scale` grad Q, applied as alpha scale g (the paper's order of
        // operations); replayed: the mean of the batch's steps.
        let mut online_scale = None;
        self.step.iter_mut().for_each(|s| *s = 0.0);
        let loss = match (spec.replay, st.replay.take()) {
            (Some(replay), Some(mut buffer)) => {
                let loss = self.replayed(spec, replay, &mut buffer, transition, rng);
                st.replay = Some(buffer);
                loss?
            }
            _ => {
                let delta = self.td_error(&transition.zeta, transition.reward, transition.next.as_ref(), spec.gamma);
                if !delta.is_finite() {
                    return Err(Cut::Diverged("a TD error is not finite"));
                }
                let scale = spec.loss.step(delta);
                online_scale = Some(scale);
                for (s, g) in self.step.iter_mut().zip(&self.gradient) {
                    *s = scale * g;
                }
                spec.loss.of(delta)
            }
        };
        self.apply_step(st, alpha, online_scale);
        st.online.copy_from_slice(self.model.q.params());
        st.updates += 1;
        if spec.target_sync > 0 && st.updates.is_multiple_of(spec.target_sync) {
            let target = self.target.as_mut().expect("a target network with target_sync > 0");
            target.params_mut().copy_from_slice(self.model.q.params());
            st.target = Some(st.online.clone());
            self.target_scaler = self.model.scaler.clone();
            st.target_scaler = self.target_scaler.clone();
        }
        if !loss.is_finite() {
            return Err(Cut::Diverged("the loss is not finite"));
        }
        Ok(loss)
    }

    /// Store `transition` in the ring (noting what it replaced, for a rollback) and sum the
    /// step of a batch drawn from it into `self.step`. Returns the batch's mean loss.
    fn replayed(
        &mut self,
        spec: &TrainingSpec,
        replay: super::Replay,
        buffer: &mut ReplayBuffer,
        transition: Transition,
        rng: &mut EngineRng,
    ) -> Result<f64, Cut> {
        if buffer.transitions.len() < replay.capacity {
            self.replay_undo.push((buffer.transitions.len(), None));
            buffer.transitions.push(transition);
        } else {
            let old = std::mem::replace(&mut buffer.transitions[buffer.next], transition);
            self.replay_undo.push((buffer.next, Some(old)));
            buffer.next = (buffer.next + 1) % replay.capacity;
        }
        let batch = replay.batch.min(buffer.transitions.len());
        let mut loss = 0.0;
        for _ in 0..batch {
            if crate::interrupt::requested() {
                return Err(Cut::Stopped);
            }
            let t = &buffer.transitions[rng.random_range(0..buffer.transitions.len())];
            let delta = self.td_error(&t.zeta, t.reward, t.next.as_ref(), spec.gamma);
            if !delta.is_finite() {
                return Err(Cut::Diverged("a TD error is not finite"));
            }
            loss += spec.loss.of(delta) / batch as f64;
            let scale = spec.loss.step(delta) / batch as f64;
            for (s, g) in self.step.iter_mut().zip(&self.gradient) {
                *s += scale * g;
            }
        }
        Ok(loss)
    }

    /// Move the parameters along `self.step` (online: `online_scale` grad Q) at rate `alpha`,
    /// by SGD or Adam.
    fn apply_step(&mut self, st: &mut LearnerState, alpha: f64, online_scale: Option<f64>) {
        let params = self.model.q.params_mut();
        match (&mut st.adam, online_scale) {
            (None, Some(scale)) => {
                for (p, g) in params.iter_mut().zip(&self.gradient) {
                    *p += alpha * scale * g;
                }
            }
            (None, None) => {
                for (p, s) in params.iter_mut().zip(&self.step) {
                    *p += alpha * s;
                }
            }
            (Some(adam), _) => {
                adam.steps += 1;
                let t = adam.steps as i32;
                let (c1, c2) = (1.0 - ADAM_BETA1.powi(t), 1.0 - ADAM_BETA2.powi(t));
                for (k, p) in params.iter_mut().enumerate() {
                    // The step ascends delta grad Q: the loss's gradient is its negative.
                    let g = -self.step[k];
                    adam.m[k] = ADAM_BETA1 * adam.m[k] + (1.0 - ADAM_BETA1) * g;
                    adam.v[k] = ADAM_BETA2 * adam.v[k] + (1.0 - ADAM_BETA2) * g * g;
                    *p -= alpha * (adam.m[k] / c1) / ((adam.v[k] / c2).sqrt() + ADAM_EPSILON);
                }
            }
        }
    }

    /// Let a standardizing scaler see the stage's inputs (the rows the model reads), and
    /// hand its new moments to the model.
    fn observe(&mut self, st: &mut LearnerState, features: &StageFeatures) {
        if let Some(scaler) = &mut st.scaler {
            for zeta in all_zetas(features).iter().take(4 * self.model.rows()) {
                scaler.observe(zeta);
            }
            self.model.scaler = Some(scaler.clone());
        }
    }

    /// The stage's (pursuer, evader) actions: explore with probability `beta` (the evader's
    /// action at random), else play the stage game's equilibrium (or, with the pursuers in
    /// the environment, the evader's best action against the relay row). The draws come in
    /// this order: explore, then the evader's action, then the pursuers'.
    fn choose(&mut self, features: &StageFeatures, beta: f64, rng: &mut EngineRng) -> Result<(usize, usize), Cut> {
        let m = self.model.matrix(features, &mut self.scratch);
        if !m.iter().flatten().all(|v| v.is_finite()) {
            return Err(Cut::Diverged("a Q-value is not finite"));
        }
        let explore = rng.random::<f64>() < beta;
        if self.model.pursuers_in_env {
            let action = if explore { rng.random_range(0..4) } else { best_action(&m[0]) };
            Ok((0, action))
        } else {
            let solution = solve_2xn(&m);
            let action = if explore { rng.random_range(0..4) } else { sample_index(&solution.col_strategy, rng) };
            Ok((sample_index(&solution.row_strategy, rng), action))
        }
    }

    /// Play and learn from training episode `n` at learning rate `alpha` and exploration
    /// probability `beta`. Returns its log entry (|delta theta| as `delta_w`), or why it was cut
    /// (then `st` and the learner are left mid-episode: [`Learner::roll_back`] them).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn episode(
        &mut self,
        spec: &TrainingSpec,
        st: &mut LearnerState,
        game: &Game,
        n: u64,
        alpha: f64,
        beta: f64,
        features_scratch: &mut FeatureScratch,
        inputs: &mut Vec<Vec2>,
    ) -> Result<EpisodeLog, EpisodeCut> {
        self.replay_undo.clear();
        let cut = |cut: Cut| cut.in_episode(n);
        let init = InitialConditions::draw_with(game, &mut stream(spec.seed, n, Stream::TrainingEpisodes));
        let mut rng: EngineRng = stream(spec.seed, n, Stream::TrainingActions);
        let mut replay_rng: EngineRng = stream(spec.seed, n, Stream::TrainingReplay);
        let mut state = init.to_state();
        let start = st.online.clone();
        let (mut episode_return, mut loss_sum, mut updates) = (0.0, 0.0, 0u32);
        let mut psi = learning_state(game, state.evader, &state.pursuers, state.target, &mut GapScratch::default());
        let mut features = stage_features(game, state.evader, &state.pursuers, state.target, features_scratch);
        let mut ended = state.outcome(game);
        let outcome = loop {
            if let Some(outcome) = ended {
                break outcome;
            }
            // Heard once a stage: a network's stage takes milliseconds, a long episode minutes.
            if crate::interrupt::requested() {
                return Err(EpisodeCut::Stopped);
            }
            self.observe(st, &features);
            let (pursuer_action, evader_action) = self.choose(&features, beta, &mut rng).map_err(cut)?;
            let zeta = features.zeta(pursuer_action, evader_action);
            let next_psi = features.next[pursuer_action][evader_action];
            pursuer_inputs(
                game,
                PursuitPolicy::ACTIONS[pursuer_action],
                state.evader,
                Vec2::zeros(),
                &state.pursuers,
                inputs,
            );
            let outcome = state.step(game, features.directions[evader_action], inputs).map(|end| end.outcome);
            let mut r = reward(features.heading[evader_action], next_psi[2], psi[2], outcome);
            episode_return += r;
            if let Some(c) = spec.reward_clip {
                r = r.clamp(-c, c);
            }
            // Capture and arrival are absorbing (value 0); a timeout only truncates. (A game's
            // own step never ends it as invalid; only a policy without a decision does.)
            let next = match outcome {
                Some(Outcome::Captured | Outcome::Reached | Outcome::Invalid) => None,
                Some(Outcome::Timeout) | None => {
                    features = stage_features(game, state.evader, &state.pursuers, state.target, features_scratch);
                    Some(all_zetas(&features))
                }
            };
            loss_sum +=
                self.update(spec, st, Transition { zeta, reward: r, next }, alpha, &mut replay_rng).map_err(cut)?;
            updates += 1;
            psi = next_psi;
            ended = outcome;
        };
        let loss = if updates == 0 { 0.0 } else { loss_sum / f64::from(updates) };
        let log = EpisodeLog {
            episode: n,
            outcome,
            stages: state.stage,
            episode_return,
            delta_w: st.online.iter().zip(&start).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt(),
            weights: self.linear_weights(),
            loss: Some(loss),
        };
        Self::finite(st, log)
    }

    /// The episode's log, if what it leaves is a learner's state and every number it logs is
    /// finite; else the run diverged in it.
    fn finite(st: &LearnerState, log: EpisodeLog) -> Result<EpisodeLog, EpisodeCut> {
        let diverged = |what: String| Err(EpisodeCut::Diverged(Diverged { episode: log.episode, what }));
        if let Some(what) = st.unfit() {
            return diverged(what);
        }
        if ![log.episode_return, log.delta_w, log.loss.unwrap_or(0.0)].iter().all(|x| x.is_finite()) {
            return diverged("the episode's return, |delta w| or mean loss is not finite".into());
        }
        Ok(log)
    }
}

#[cfg(test)]
mod tests;
