//! Min-max Q-learning of the M-1 weights (paper Algorithm 2).
//!
//! Training is sequential. Episode n draws its initial conditions and its actions from streams
//! named by (seed, n), and the learning-rate and exploration schedules are stored in the
//! trainer's state, so a run is reproducible from its seed and can be resumed from any episode
//! boundary with bit-identical results.

use std::ops::ControlFlow;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::actions::GapScratch;
use super::dynamics::Outcome;
use super::episode::InitialConditions;
use super::geometry::Vec2;
use super::learning_state::{learning_state, stage_features, FeatureScratch, StageFeatures};
use super::params::{unit_interval, Game, GameSpec, ParamError};
use super::policy::m1::q_matrix;
use super::policy::QWeights;
use super::pursuit::{pursuer_inputs, PursuitPolicy};
use super::rng::{sample_index, stream, EngineRng, Stream};
use super::solver::exact::solve_2xn;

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
        }
    }

    /// Check every parameter and resolve the defaults.
    pub fn checked(&self) -> Result<(TrainingSpec, Game), ParamError> {
        let game = self.game.build()?;
        unit_interval("gamma", self.gamma)?;
        unit_interval("alpha", self.alpha)?;
        unit_interval("alpha_decay", self.alpha_decay)?;
        unit_interval("beta", self.beta)?;
        unit_interval("beta_final", self.beta_final)?;
        if self.beta_final > self.beta {
            return Err(ParamError::new(
                "beta_final",
                format!("must not exceed beta ({}), got {}", self.beta, self.beta_final),
            ));
        }
        if !(0.0..=TOL_LIMIT).contains(&self.tol) {
            return Err(ParamError::new("tol", format!("must be a number in [0, {TOL_LIMIT:e}], got {}", self.tol)));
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
        let resolved = TrainingSpec { game: game.spec().clone(), max_episodes: Some(max_episodes), ..self.clone() };
        Ok((resolved, game))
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
    /// The weights after the episode (absent from logs stored before they were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<[f64; 4]>,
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

impl Schedule {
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
    pub weights: [f64; 4],
    /// Learning rate of the next episode.
    pub alpha: f64,
    /// Episodes completed.
    pub episodes_done: u64,
    /// |delta w| of the last completed episode (`None` before the first).
    pub last_delta_w: Option<f64>,
}

/// The result of a finished run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingResult {
    /// The learned weights w.
    pub w: QWeights,
    /// The training parameters with defaults resolved.
    pub params: TrainingSpec,
    /// Whether the run stopped because |delta w| <= tol (not at the episode cap).
    pub converged: bool,
    pub episodes: u64,
    pub last_delta_w: f64,
    pub log: Vec<EpisodeLog>,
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
fn stage_value(m: &[[f64; 4]; 2], pi_e: &[f64; 4]) -> f64 {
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
    inputs: Vec<super::geometry::Vec2>,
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
        let state = TrainerState { weights, alpha: spec.alpha, episodes_done: 0, last_delta_w: None };
        Ok(Self::with_state(spec, game, state))
    }

    /// Continue a run from a saved state.
    pub fn resume(spec: &TrainingSpec, state: TrainerState) -> Result<Self, ParamError> {
        let (spec, game) = spec.checked()?;
        QWeights::checked(state.weights)?;
        Ok(Self::with_state(spec, game, state))
    }

    fn with_state(spec: TrainingSpec, game: Game, state: TrainerState) -> Self {
        Self { spec, game, state, scratch: FeatureScratch::default(), gap: GapScratch::default(), inputs: Vec::new() }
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
        EpisodeLog { episode: n, outcome, stages: state.stage, episode_return, delta_w, weights: Some(w) }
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
        params: trainer.spec.clone(),
        converged: trainer.converged(),
        episodes: trainer.state.episodes_done,
        last_delta_w: trainer.state.last_delta_w.unwrap_or(f64::INFINITY),
        log,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(episodes: u64, seed: u64) -> TrainingSpec {
        TrainingSpec { episodes, seed, ..TrainingSpec::paper() }
    }

    #[test]
    fn td_update_on_a_hand_computed_transition() {
        // w = [1, 0.5, 0.25, 2], zeta = [0.8, 0.4, 0.2, 0.6]:
        // Q = 0.8 + 0.2 + 0.05 + 1.2 = 2.25; R = 0.5, V' = 2, gamma = 0.9:
        // Delta = 0.5 + 1.8 - 2.25 = 0.05; with alpha = 0.1, w += 0.005 zeta.
        let mut w = [1.0, 0.5, 0.25, 2.0];
        let zeta = [0.8, 0.4, 0.2, 0.6];
        let delta = td_update(&mut w, &zeta, 0.5, 2.0, 0.1, 0.9);
        assert!((delta - 0.05).abs() < 1e-12);
        let expected = [1.004, 0.502, 0.251, 2.003];
        for (a, b) in w.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{w:?}");
        }
    }

    #[test]
    fn reward_signs() {
        assert_eq!(terminal_reward(Some(Outcome::Reached)), 1.0);
        assert_eq!(terminal_reward(Some(Outcome::Captured)), -1.0);
        assert_eq!(terminal_reward(Some(Outcome::Timeout)), 0.0);
        assert_eq!(terminal_reward(None), 0.0);
        // Heading toward the target and gaining safety are rewarded.
        assert!(reward(1.0, 0.6, 0.5, None) > reward(-1.0, 0.6, 0.5, None));
        assert!((reward(0.0, 0.6, 0.5, None) - 0.1).abs() < 1e-12);
        assert!(reward(0.0, 0.4, 0.5, None) < 0.0);
        assert_eq!(reward(0.5, 0.5, 0.5, Some(Outcome::Captured)), -0.5);
    }

    #[test]
    fn training_is_reproducible_and_seed_dependent() {
        let a = train(&small(60, 3), |_| {}).unwrap();
        let b = train(&small(60, 3), |_| {}).unwrap();
        assert_eq!(a, b);
        let c = train(&small(60, 4), |_| {}).unwrap();
        assert_ne!(a.w, c.w);
        assert!(a.w.0.iter().all(|v| v.is_finite()));
        assert_eq!(a.log.len() as u64, a.episodes);
        assert!(a.episodes >= 60 && a.episodes <= 120);
    }

    #[test]
    fn resuming_at_an_episode_boundary_is_exact() {
        let spec = small(40, 9);
        let whole = train(&spec, |_| {}).unwrap();
        let mut first = Trainer::new(&spec).unwrap();
        for _ in 0..17 {
            first.train_episode();
        }
        let saved = serde_json::to_string(first.state()).unwrap();
        let mut second = Trainer::resume(&spec, serde_json::from_str(&saved).unwrap()).unwrap();
        let _ = second.run(|_, _| ControlFlow::Continue(()));
        assert_eq!(second.state().weights, whole.w.0);
        assert_eq!(second.state().episodes_done, whole.episodes);
    }

    #[test]
    fn stops_at_the_cap_when_it_cannot_converge() {
        // tol = 0 with a learning rate that never decays: |delta w| stays positive.
        let spec = TrainingSpec { tol: 0.0, alpha_decay: 1.0, max_episodes: Some(12), ..small(10, 1) };
        let r = train(&spec, |_| {}).unwrap();
        assert_eq!(r.episodes, 12);
        assert!(!r.converged);
        // A generous tolerance converges as soon as the configured episodes are done.
        let r = train(&TrainingSpec { tol: TOL_LIMIT, ..small(10, 1) }, |_| {}).unwrap();
        assert_eq!(r.episodes, 10);
        assert!(r.converged);
    }

    #[test]
    fn exploration_falls_linearly_to_its_final_value() {
        let t = Trainer::new(&small(11, 0)).unwrap();
        assert_eq!(t.beta(0), 0.9);
        assert!((t.beta(5) - 0.455).abs() < 1e-12);
        assert!((t.beta(10) - 0.01).abs() < 1e-12);
        assert_eq!(t.beta(50), 0.01);
    }

    #[test]
    fn initial_weights_are_in_the_open_unit_interval() {
        for seed in 0..50 {
            let t = Trainer::new(&small(1, seed)).unwrap();
            assert!(t.state().weights.iter().all(|&w| w > 0.0 && w < 1.0));
        }
    }

    #[test]
    fn bad_parameters_name_their_field() {
        let cases = [
            (TrainingSpec { gamma: 1.5, ..TrainingSpec::paper() }, "gamma"),
            (TrainingSpec { alpha: -0.1, ..TrainingSpec::paper() }, "alpha"),
            (TrainingSpec { alpha_decay: f64::NAN, ..TrainingSpec::paper() }, "alpha_decay"),
            (TrainingSpec { beta: 2.0, ..TrainingSpec::paper() }, "beta"),
            (TrainingSpec { beta_final: 0.95, ..TrainingSpec::paper() }, "beta_final"),
            (TrainingSpec { tol: -1.0, ..TrainingSpec::paper() }, "tol"),
            (TrainingSpec { episodes: 0, ..TrainingSpec::paper() }, "episodes"),
            (TrainingSpec { max_episodes: Some(10), ..TrainingSpec::paper() }, "max_episodes"),
            (TrainingSpec { game: GameSpec { dt: 0.0, ..GameSpec::paper_training() }, ..TrainingSpec::paper() }, "dt"),
        ];
        for (spec, field) in cases {
            assert_eq!(Trainer::new(&spec).unwrap_err().field, field);
        }
    }
}
