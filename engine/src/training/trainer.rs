//! A training run that advances one episode at a time, and the reward of Algorithm 2. The
//! stage loop and the update are the learner's (`learner.rs`), for every Q-function.

use std::ops::ControlFlow;

use rand::Rng;

use super::learner::{Learner, LearnerState};
use super::{CheckedTraining, EpisodeCut, EpisodeLog, TrainerState, TrainingError, TrainingResult, TrainingSpec};
use crate::geometry::Vec2;
use crate::learning_state::FeatureScratch;
use crate::params::ParamError;
use crate::q::QModel;
use crate::q::QWeights;
use crate::rng::{stream, Stream};

/// A training run that can be advanced one episode at a time.
#[derive(Debug)]
pub struct Trainer {
    training: CheckedTraining,
    state: TrainerState,
    scratch: FeatureScratch,
    inputs: Vec<Vec2>,
    learner: Learner,
}

impl Trainer {
    /// A new run: weights uniform in (0, 1) from the seed.
    pub fn new(spec: &TrainingSpec) -> Result<Self, ParamError> {
        Self::start(spec.checked()?)
    }

    /// A new run of a checked training.
    pub fn start(training: CheckedTraining) -> Result<Self, ParamError> {
        let spec = training.spec();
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
        let (learner, learner_state) = Learner::new(&training, weights)?;
        state.weights = learner.linear_weights().unwrap_or([0.0; 4]);
        // The paper's learner carries nothing but its weights: its checkpoints stay as they
        // were before other learners existed.
        if !spec.is_papers_learner() {
            state.learner = Some(learner_state);
        }
        Ok(Self::with_state(training, state, learner))
    }

    /// Continue a run from a saved state.
    pub fn resume(spec: &TrainingSpec, state: TrainerState) -> Result<Self, ParamError> {
        Self::resume_checked(spec.checked()?, state)
    }

    /// Continue a checked training from a saved state.
    pub fn resume_checked(training: CheckedTraining, state: TrainerState) -> Result<Self, ParamError> {
        QWeights::checked(state.weights)?;
        let learner = match (&state.learner, training.spec().is_papers_learner()) {
            (None, true) => Learner::resume(&training, &LearnerState::papers(state.weights))?,
            (Some(saved), false) => Learner::resume(&training, saved)?,
            (Some(_), true) => {
                return Err(ParamError::new(
                    "checkpoint",
                    "the saved state is a network's, but the spec is the paper's",
                ))
            }
            (None, false) => return Err(ParamError::new("checkpoint", "the saved state lacks the learner's state")),
        };
        Ok(Self::with_state(training, state, learner))
    }

    fn with_state(training: CheckedTraining, state: TrainerState, learner: Learner) -> Self {
        Self { training, state, scratch: FeatureScratch::default(), inputs: Vec::new(), learner }
    }

    /// The Q-function learned so far, for every learner but the paper's (whose weights are
    /// the state's `weights`).
    pub fn model(&self) -> Option<&QModel> {
        (!self.spec().is_papers_learner()).then(|| self.learner.model())
    }

    pub fn spec(&self) -> &TrainingSpec {
        self.training.spec()
    }
    pub fn state(&self) -> &TrainerState {
        &self.state
    }
    pub fn max_episodes(&self) -> u64 {
        self.training.max_episodes()
    }

    /// Whether |delta w| of the last episode met the tolerance.
    pub fn converged(&self) -> bool {
        self.state.last_delta_w.is_some_and(|d| d <= self.spec().tol)
    }

    /// Whether the run is over: the configured episodes are done and the weights converged, or
    /// the cap is reached.
    pub fn is_done(&self) -> bool {
        let n = self.state.episodes_done;
        (n >= self.spec().episodes && self.converged()) || n >= self.max_episodes()
    }

    /// Exploration probability of episode n: linear from beta to beta_final over `episodes`.
    pub fn beta(&self, n: u64) -> f64 {
        self.spec().schedule().beta(n)
    }

    /// Play and learn from the next episode. Cut by the stop flag ([`crate::interrupt`]) or by
    /// divergence, the run stands exactly as before the episode.
    pub fn train_episode(&mut self) -> Result<EpisodeLog, EpisodeCut> {
        let n = self.state.episodes_done;
        let beta = self.spec().schedule().beta(n);
        let mut papers = None;
        let saved = match self.state.learner.as_mut() {
            Some(saved) => saved,
            None => papers.insert(LearnerState::papers(self.state.weights)),
        };
        let before = saved.without_replay();
        let played = self.learner.episode(
            self.training.spec(),
            saved,
            self.training.game(),
            n,
            self.state.alpha,
            beta,
            &mut self.scratch,
            &mut self.inputs,
        );
        let mut log = match played {
            Ok(log) => log,
            Err(cut) => {
                self.learner.roll_back(saved, before);
                return Err(cut);
            }
        };
        if self.spec().is_papers_learner() {
            // The paper's logs record the weights, not a loss.
            log.loss = None;
        }
        self.state.weights = self.learner.linear_weights().unwrap_or([0.0; 4]);
        self.state.alpha *= self.spec().alpha_decay;
        self.state.episodes_done += 1;
        self.state.last_delta_w = Some(log.delta_w);
        Ok(log)
    }

    /// Train until done, handing each episode to `on_episode` (which may stop the run); an
    /// episode cut short ends it with its reason.
    pub fn run(
        &mut self,
        mut on_episode: impl FnMut(&EpisodeLog, &TrainerState) -> ControlFlow<()>,
    ) -> Result<ControlFlow<()>, EpisodeCut> {
        while !self.is_done() {
            let log = self.train_episode()?;
            if on_episode(&log, &self.state).is_break() {
                return Ok(ControlFlow::Break(()));
            }
        }
        Ok(ControlFlow::Continue(()))
    }
}

/// Train to completion and collect the log; a run that diverges is an error (its episodes so
/// far went to `on_episode`).
pub fn train(spec: &TrainingSpec, mut on_episode: impl FnMut(&EpisodeLog)) -> Result<TrainingResult, TrainingError> {
    let mut trainer = Trainer::new(spec)?;
    let mut log = Vec::new();
    let run = trainer.run(|entry, _| {
        on_episode(entry);
        log.push(entry.clone());
        ControlFlow::Continue(())
    });
    match run {
        Ok(_) => {}
        Err(EpisodeCut::Diverged(diverged)) => return Err(diverged.into()),
        Err(EpisodeCut::Stopped) => return Err(TrainingError::Stopped),
    }
    Ok(TrainingResult {
        w: QWeights(trainer.state.weights),
        q: trainer.model().cloned(),
        params: trainer.spec().clone(),
        converged: trainer.converged(),
        step_size_vanished_at: trainer
            .spec()
            .schedule()
            .first_below(super::STEP_SIZE_FLOOR, trainer.state.episodes_done),
        episodes: trainer.state.episodes_done,
        last_delta_w: trainer.state.last_delta_w.unwrap_or(f64::INFINITY),
        log,
    })
}
