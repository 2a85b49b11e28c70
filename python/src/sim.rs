//! One environment's game: the engine's [`Play`] with the evaluation's random streams, the
//! observation of the engine's layout, the env's action and reward conventions. Pure Rust (no
//! Python types), so the vector env steps many of them on rayon with the GIL released.

use pegq_engine::actions::{action_directions_with_gap, GapScratch};
use pegq_engine::dynamics::Outcome;
use pegq_engine::episode::InitialConditions;
use pegq_engine::geometry::{cos_to, Vec2};
use pegq_engine::observation::{observation_len, write_observation};
use pegq_engine::params::Game;
use pegq_engine::play::Play;
use pegq_engine::policy::{Decision, EvaderPolicy};
use pegq_engine::pursuit::{active_pursuer, PursuitPolicy};
use pegq_engine::rng::{stream, EngineRng, Stream};
use pegq_engine::training::{reward, terminal_reward};

/// How the evader's action is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionMode {
    /// One of the paper's e1..e4 (0..3), the directions M-1 and M-3 choose from.
    Paper,
    /// A heading angle in radians.
    Heading,
}

/// What the evader is paid per step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RewardMode {
    /// +1 on reaching the target, -1 on capture, 0 otherwise.
    Outcome,
    /// Algorithm 2's stage reward R = H(e) + (psi'_s - psi_s) + g, on the real next state.
    Paper,
}

/// One evader action, as given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    Paper(usize),
    Heading(f64),
}

/// What a step reports besides the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

/// A decision of a built-in method kept with the angle it was handed out as, so that the
/// step given that angle moves along the method's exact direction (an angle's cosine and sine
/// differ from the direction in the last bits).
#[derive(Clone, Copy, Debug)]
struct Pending {
    stage: u32,
    angle: f32,
    direction: Vec2,
}

#[derive(Clone, Debug)]
pub struct Sim {
    game: Game,
    pursuit: PursuitPolicy,
    pub action: ActionMode,
    reward: RewardMode,
    seed: u64,
    episode: u64,
    play: Play,
    rng: EngineRng,
    scratch: GapScratch,
    psi: [f64; 4],
    /// e2 at the current state, from the observation's psi.
    gap: Vec2,
    /// e1..e4 at the current state, once asked for.
    paper: Option<[Vec2; 4]>,
    observation: Vec<f64>,
    pending: Option<Pending>,
}

impl Sim {
    /// An environment at game (0, 0) until it is reset.
    pub fn new(game: Game, pursuit: PursuitPolicy, action: ActionMode, reward: RewardMode) -> Self {
        let play = Play::new(&game, InitialConditions::draw(&game, 0, 0).to_state());
        let observation = vec![0.0; observation_len(game.pursuers())];
        let mut sim = Sim {
            game,
            pursuit,
            action,
            reward,
            seed: 0,
            episode: 0,
            play,
            rng: stream(0, 0, Stream::Actions),
            scratch: GapScratch::default(),
            psi: [0.0; 4],
            gap: Vec2::zeros(),
            paper: None,
            observation,
            pending: None,
        };
        sim.start(0, 0);
        sim
    }

    pub fn play(&self) -> &Play {
        &self.play
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn episode(&self) -> u64 {
        self.episode
    }
    pub fn observation(&self) -> &[f64] {
        &self.observation
    }

    /// Start game (seed, episode): the initial conditions and the random stream of that
    /// episode of an evaluation with that seed.
    pub fn start(&mut self, seed: u64, episode: u64) {
        let init = InitialConditions::draw(&self.game, seed, episode);
        self.play = Play::new(&self.game, init.to_state());
        self.rng = stream(seed, episode, Stream::Actions);
        (self.seed, self.episode, self.pending) = (seed, episode, None);
        self.observe();
    }

    fn observe(&mut self) {
        let observed = write_observation(&self.game, self.play.state(), &mut self.scratch, &mut self.observation);
        (self.psi, self.gap, self.paper) = (observed.psi, observed.gap, None);
    }

    /// e1..e4 at the current state: `action_directions` from the e2 psi was computed with.
    fn paper_directions(&mut self) -> [Vec2; 4] {
        let state = self.play.state();
        let gap = self.gap;
        *self.paper.get_or_insert_with(|| action_directions_with_gap(state.evader, &state.pursuers, state.target, gap))
    }

    /// The direction of `action` at the current state.
    pub fn direction(&mut self, action: Action) -> Vec2 {
        let state = self.play.state();
        match action {
            Action::Paper(j) => self.paper_directions()[j],
            Action::Heading(angle) => match self.pending {
                Some(p) if p.stage == state.stage && f64::from(p.angle) == angle => p.direction,
                _ => Vec2::new(angle.cos(), angle.sin()),
            },
        }
    }

    /// A built-in method's decision at the current state, drawn from this game's stream of
    /// actions (as the evaluation draws it), as an action of this env's kind; the decision
    /// itself where its direction is none of e1..e4 (M-2 in an env of the paper's actions).
    pub fn decide(&mut self, policy: &mut dyn EvaderPolicy) -> Result<Action, Decision> {
        let decision = policy.decide(&self.game, self.play.state(), &mut self.rng);
        match self.action {
            ActionMode::Paper => {
                let paper = self.paper_directions();
                paper.iter().position(|&e| e == decision.direction).map(Action::Paper).ok_or(decision)
            }
            ActionMode::Heading => {
                let angle = decision.direction.y.atan2(decision.direction.x) as f32;
                let stage = self.play.state().stage;
                self.pending = Some(Pending { stage, angle, direction: decision.direction });
                Ok(Action::Heading(f64::from(angle)))
            }
        }
    }

    /// One step; `pursuers` are the pursuers' unit inputs when they are agents, else they play
    /// the env's law. A game that has ended reports zero and stays.
    pub fn step(&mut self, direction: Vec2, pursuers: Option<&[Vec2]>) -> StepReport {
        if self.play.end().is_some() {
            return StepReport { reward: 0.0, terminated: false, truncated: false };
        }
        let state = self.play.state();
        let heading = cos_to(direction, state.target - state.evader);
        let psi_s = self.psi[2];
        let end = match pursuers {
            Some(inputs) => self.play.step_with_pursuers(&self.game, direction, inputs),
            None => self.play.step(&self.game, direction, self.pursuit),
        };
        self.pending = None;
        self.observe();
        let outcome = end.map(|e| e.outcome);
        let reward = match self.reward {
            RewardMode::Outcome => terminal_reward(outcome),
            RewardMode::Paper => reward(heading, self.psi[2], psi_s, outcome),
        };
        let terminated = matches!(outcome, Some(Outcome::Captured | Outcome::Reached));
        StepReport { reward, terminated, truncated: outcome == Some(Outcome::Timeout) }
    }

    /// The pursuer relay pursuit moves next (the least time to capture).
    pub fn active_pursuer(&self) -> usize {
        let state = self.play.state();
        active_pursuer(&self.game, state.evader, &state.pursuers)
    }

    pub fn final_time(&self) -> f64 {
        self.play.final_time(&self.game)
    }
}

impl Sim {
    /// A built-in method's exact direction at the current state, from this game's stream of
    /// actions (the evader that the two-sided environment plays for itself).
    pub fn decide_direction(&mut self, policy: &mut dyn EvaderPolicy) -> Vec2 {
        policy.decide(&self.game, self.play.state(), &mut self.rng).direction
    }
}
