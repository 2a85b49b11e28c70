//! The learning rule of Algorithm 2 and a run that advances one episode at a time.

use std::ops::ControlFlow;

use rand::Rng;

use super::learner::Learner;
use super::{EpisodeLog, TrainerState, TrainingResult, TrainingSpec};
use crate::engine::actions::GapScratch;
use crate::engine::dynamics::Outcome;
use crate::engine::episode::InitialConditions;
use crate::engine::geometry::Vec2;
use crate::engine::learning_state::{learning_state, stage_features, FeatureScratch, StageFeatures};
use crate::engine::params::{Game, ParamError};
use crate::engine::policy::m1::q_matrix;
use crate::engine::policy::QWeights;
use crate::engine::pursuit::{pursuer_inputs, PursuitPolicy};
use crate::engine::q::QModel;
use crate::engine::rng::{sample_index, stream, EngineRng, Stream};
use crate::engine::solver::exact::solve_2xn;

/// The terminal part g of the reward: +1 on reaching the target, -1 on capture, decided in
/// position space.
pub fn terminal_reward(outcome: Option<Outcome>) -> f64 {
    match outcome {
        Some(Outcome::Reached) => 1.0,
        Some(Outcome::Captured) => -1.0,
        Some(Outcome::Timeout) | None => 0.0,
    }
}

/// R = H(e) + (psi'_3 - psi_3) + g.
pub fn reward(heading: f64, next_psi_s: f64, psi_s: f64, outcome: Option<Outcome>) -> f64 {
    heading + (next_psi_s - psi_s) + terminal_reward(outcome)
}

/// One TD step: Delta = R + gamma V(psi') - Q; w += alpha Delta zeta. Returns Delta.
pub fn td_update(w: &mut [f64; 4], zeta: &[f64; 4], reward: f64, next_value: f64, alpha: f64, gamma: f64) -> f64 {
    let q = QWeights(*w).q(zeta);
    let delta = reward + gamma * next_value - q;
    for (wi, zi) in w.iter_mut().zip(zeta) {
        *wi += alpha * delta * zi;
    }
    delta
}

/// V(psi) = min_i row_i(M) pi_e: the value the evader's equilibrium strategy guarantees.
pub(super) fn stage_value(m: &[[f64; 4]; 2], pi_e: &[f64; 4]) -> f64 {
    let row = |r: &[f64; 4]| r.iter().zip(pi_e).map(|(a, b)| a * b).sum::<f64>();
    row(&m[0]).min(row(&m[1]))
}

/// A training run that can be advanced one episode at a time.
#[derive(Debug)]
pub struct Trainer {
    spec: TrainingSpec,
    game: Game,
    state: TrainerState,
    scratch: FeatureScratch,
    gap: GapScratch,
    inputs: Vec<Vec2>,
    /// Any learner but the paper's (whose update is the code below, exactly).
    learner: Option<Learner>,
}

impl Trainer {
    /// A new run: weights uniform in (0, 1) from the seed.
    pub fn new(spec: &TrainingSpec) -> Result<Self, ParamError> {
        let (spec, game) = spec.checked()?;
        let mut rng = stream(spec.seed, 0, Stream::Weights);
        // random::<f64>() is in [0, 1); 1 - u is in (0, 1], so redraw the rare exact 0.
        let mut weight = || loop {
            let u: f64 = rng.random();
            if u > 0.0 {
                break u;
            }
        };
        let weights = [weight(), weight(), weight(), weight()];
        let mut state =
            TrainerState { weights, alpha: spec.alpha, episodes_done: 0, last_delta_w: None, learner: None };
        let learner = if spec.is_papers_learner() {
            None
        } else {
            let (learner, learner_state) = Learner::new(&spec, weights)?;
            state.weights = learner.linear_weights().unwrap_or([0.0; 4]);
            state.learner = Some(learner_state);
            Some(learner)
        };
        Ok(Self::with_state(spec, game, state, learner))
    }

    /// A new run through the general learner even for the paper's options (to pin that it
    /// computes the paper's update).
    #[cfg(test)]
    pub(super) fn with_general_learner(spec: &TrainingSpec) -> Result<Self, ParamError> {
        let mut trainer = Trainer::new(spec)?;
        if trainer.learner.is_none() {
            let (learner, learner_state) = Learner::new(&trainer.spec, trainer.state.weights)?;
            trainer.state.learner = Some(learner_state);
            trainer.learner = Some(learner);
        }
        Ok(trainer)
    }

    /// Continue a run from a saved state.
    pub fn resume(spec: &TrainingSpec, state: TrainerState) -> Result<Self, ParamError> {
        let (spec, game) = spec.checked()?;
        QWeights::checked(state.weights)?;
        let learner = match (&state.learner, spec.is_papers_learner()) {
            (None, true) => None,
            (Some(saved), false) => Some(Learner::resume(&spec, saved)?),
            (Some(_), true) => {
                return Err(ParamError::new(
                    "checkpoint",
                    "the saved state is a network's, but the spec is the paper's",
                ))
            }
            (None, false) => return Err(ParamError::new("checkpoint", "the saved state lacks the learner's state")),
        };
        Ok(Self::with_state(spec, game, state, learner))
    }

    fn with_state(spec: TrainingSpec, game: Game, state: TrainerState, learner: Option<Learner>) -> Self {
        Self {
            spec,
            game,
            state,
            scratch: FeatureScratch::default(),
            gap: GapScratch::default(),
            inputs: Vec::new(),
            learner,
        }
    }

    /// The Q-function learned so far, for every learner but the paper's (whose weights are
    /// the state's `weights`).
    pub fn model(&self) -> Option<&QModel> {
        self.learner.as_ref().map(Learner::model)
    }

    pub fn spec(&self) -> &TrainingSpec {
        &self.spec
    }
    pub fn state(&self) -> &TrainerState {
        &self.state
    }
    pub fn max_episodes(&self) -> u64 {
        self.spec.max_episodes.expect("resolved in checked()")
    }

    /// Whether |delta w| of the last episode met the tolerance.
    pub fn converged(&self) -> bool {
        self.state.last_delta_w.is_some_and(|d| d <= self.spec.tol)
    }

    /// Whether the run is over: the configured episodes are done and the weights converged, or
    /// the cap is reached.
    pub fn is_done(&self) -> bool {
        let n = self.state.episodes_done;
        (n >= self.spec.episodes && self.converged()) || n >= self.max_episodes()
    }

    /// Exploration probability of episode n: linear from beta to beta_final over `episodes`.
    pub fn beta(&self, n: u64) -> f64 {
        self.spec.schedule().beta(n)
    }

    /// Play and learn from the next episode.
    pub fn train_episode(&mut self) -> EpisodeLog {
        if let Some(learner) = &mut self.learner {
            let n = self.state.episodes_done;
            let beta = self.spec.schedule().beta(n);
            let saved = self.state.learner.as_mut().expect("a learner keeps its state");
            let log = learner.episode(
                &self.spec,
                saved,
                &self.game,
                n,
                self.state.alpha,
                beta,
                &mut self.scratch,
                &mut self.inputs,
            );
            self.state.weights = learner.linear_weights().unwrap_or([0.0; 4]);
            self.state.alpha *= self.spec.alpha_decay;
            self.state.episodes_done += 1;
            self.state.last_delta_w = Some(log.delta_w);
            return log;
        }
        let n = self.state.episodes_done;
        let (seed, gamma) = (self.spec.seed, self.spec.gamma);
        let alpha = self.state.alpha;
        let beta = self.beta(n);
        let game = &self.game;
        let init = InitialConditions::draw_with(game, &mut stream(seed, n, Stream::TrainingEpisodes));
        let mut rng: EngineRng = stream(seed, n, Stream::TrainingActions);
        let mut state = init.to_state();
        let start_weights = self.state.weights;
        let mut w = start_weights;
        let mut episode_return = 0.0;

        let mut psi = learning_state(game, state.evader, &state.pursuers, state.target, &mut self.gap);
        let mut features: StageFeatures =
            stage_features(game, state.evader, &state.pursuers, state.target, &mut self.scratch);
        // Drawn initial conditions are undecided unless the draws gave up.
        let mut ended = state.outcome(game);
        let outcome = loop {
            if let Some(outcome) = ended {
                break outcome;
            }
            let solution = solve_2xn(&q_matrix(&QWeights(w), &features));
            let evader_action = if rng.random::<f64>() < beta {
                rng.random_range(0..4)
            } else {
                sample_index(&solution.col_strategy, &mut rng)
            };
            let pursuer_action = sample_index(&solution.row_strategy, &mut rng);
            let zeta = features.zeta(pursuer_action, evader_action);
            let next_psi = features.next[pursuer_action][evader_action];

            pursuer_inputs(
                game,
                PursuitPolicy::ACTIONS[pursuer_action],
                state.evader,
                Vec2::zeros(),
                &state.pursuers,
                &mut self.inputs,
            );
            let outcome = state.step(game, features.directions[evader_action], &self.inputs).map(|end| end.outcome);
            let r = reward(features.heading[evader_action], next_psi[2], psi[2], outcome);
            episode_return += r;

            // Capture and reaching the target are absorbing: their value is 0. A timeout only
            // truncates the episode (time is not part of the learning state), so it bootstraps.
            let next_value = match outcome {
                Some(Outcome::Captured | Outcome::Reached) => 0.0,
                Some(Outcome::Timeout) | None => {
                    features = stage_features(game, state.evader, &state.pursuers, state.target, &mut self.scratch);
                    let m = q_matrix(&QWeights(w), &features);
                    stage_value(&m, &solve_2xn(&m).col_strategy)
                }
            };
            td_update(&mut w, &zeta, r, next_value, alpha, gamma);
            psi = next_psi;
            ended = outcome;
        };
        let delta_w = w.iter().zip(&start_weights).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        self.state.weights = w;
        self.state.alpha *= self.spec.alpha_decay;
        self.state.episodes_done += 1;
        self.state.last_delta_w = Some(delta_w);
        EpisodeLog { episode: n, outcome, stages: state.stage, episode_return, delta_w, weights: Some(w), loss: None }
    }

    /// Train until done, handing each episode to `on_episode` (which may stop the run).
    pub fn run(
        &mut self,
        mut on_episode: impl FnMut(&EpisodeLog, &TrainerState) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        while !self.is_done() {
            let log = self.train_episode();
            on_episode(&log, &self.state)?;
        }
        ControlFlow::Continue(())
    }
}

/// Train to completion and collect the log.
pub fn train(spec: &TrainingSpec, mut on_episode: impl FnMut(&EpisodeLog)) -> Result<TrainingResult, ParamError> {
    let mut trainer = Trainer::new(spec)?;
    let mut log = Vec::new();
    let _ = trainer.run(|entry, _| {
        on_episode(entry);
        log.push(entry.clone());
        ControlFlow::Continue(())
    });
    Ok(TrainingResult {
        w: QWeights(trainer.state.weights),
        q: trainer.model().cloned(),
        params: trainer.spec.clone(),
        converged: trainer.converged(),
        step_size_vanished_at: trainer.spec.schedule().first_below(super::STEP_SIZE_FLOOR, trainer.state.episodes_done),
        episodes: trainer.state.episodes_done,
        last_delta_w: trainer.state.last_delta_w.unwrap_or(f64::INFINITY),
        log,
    })
}
