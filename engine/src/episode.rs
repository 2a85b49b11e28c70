//! One game from initial conditions to capture, target or time bound.

use quanta::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::dynamics::{GameState, Outcome};
use super::geometry::Vec2;
use super::params::{Game, ParamError, COORDINATE_LIMIT};
use super::play::Play;
use super::policy::EvaderPolicy;
use super::pursuit::{active_pursuer, PursuitPolicy};
use super::rng::{stream, EngineRng, Stream};

/// Draws after which initial conditions are given up on (the arena is too small for the radii).
pub const MAX_INITIAL_DRAWS: u32 = 10_000;

/// Positions at stage 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConditions {
    pub evader: [f64; 2],
    pub pursuers: Vec<[f64; 2]>,
    pub target: [f64; 2],
}

impl InitialConditions {
    /// Episode `index`'s initial conditions under `seed`: every player and the target uniform
    /// in [0, grid]^2, redrawn while the game would start already decided. A function of
    /// (seed, index) and the game alone, so every method plays the same games.
    pub fn draw(game: &Game, seed: u64, index: u64) -> Self {
        Self::draw_with(game, &mut stream(seed, index, Stream::InitialConditions))
    }

    /// Draw from a caller's stream (training draws its episodes from one sequential stream).
    pub fn draw_with(game: &Game, rng: &mut EngineRng) -> Self {
        let g = game.grid();
        let point = |rng: &mut EngineRng| [rng.random::<f64>() * g, rng.random::<f64>() * g];
        let mut last = None;
        for _ in 0..MAX_INITIAL_DRAWS {
            let evader = point(rng);
            let target = point(rng);
            let pursuers = (0..game.pursuers()).map(|_| point(rng)).collect();
            let init = InitialConditions { evader, pursuers, target };
            if init.to_state().outcome(game).is_none() {
                return init;
            }
            last = Some(init);
        }
        // Only reachable when the radii cover most of the arena; the episode then ends at once.
        last.expect("MAX_INITIAL_DRAWS > 0")
    }

    /// Check these conditions fit `game` (pursuer count, finite coordinates).
    pub fn validate(&self, game: &Game) -> Result<(), ParamError> {
        if self.pursuers.len() != game.pursuers() {
            return Err(ParamError::new(
                "pursuers",
                format!(
                    "initial conditions place {} pursuers but the game has {}",
                    self.pursuers.len(),
                    game.pursuers()
                ),
            ));
        }
        let bounded = |p: &[f64; 2]| p.iter().all(|v| v.abs() <= COORDINATE_LIMIT);
        if !bounded(&self.evader) || !bounded(&self.target) || !self.pursuers.iter().all(bounded) {
            return Err(ParamError::new(
                "initial_conditions",
                format!("every coordinate must be a number in [-{COORDINATE_LIMIT:e}, {COORDINATE_LIMIT:e}]"),
            ));
        }
        Ok(())
    }

    pub fn to_state(&self) -> GameState {
        let v = |p: &[f64; 2]| Vec2::new(p[0], p[1]);
        GameState {
            evader: v(&self.evader),
            pursuers: self.pursuers.iter().map(v).collect(),
            target: v(&self.target),
            stage: 0,
        }
    }
}

/// Positions of every player at the recorded stages (every `stride`-th and the last), and the
/// evader's sampled actions at them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub dt: f64,
    pub target: [f64; 2],
    /// Every `stride`-th stage is recorded, and the last (1: every stage).
    #[serde(default = "one")]
    pub stride: u32,
    /// Evader position at the recorded stages (0, stride, 2 stride, ..., K).
    pub evader: Vec<[f64; 2]>,
    /// `pursuers[j][i]`: pursuer i at the j-th recorded stage.
    pub pursuers: Vec<Vec<[f64; 2]>>,
    /// Index of the evader's pure strategy (column of the stage game) at the recorded stages
    /// before the last.
    pub actions: Vec<usize>,
}

impl Trajectory {
    /// The active pursuer at each recorded frame under `policy`, for the relay laws (one
    /// pursuer moves); `None` under the laws where every pursuer moves.
    pub fn active_pursuers(&self, game: &Game, policy: PursuitPolicy) -> Vec<Option<usize>> {
        match policy {
            PursuitPolicy::Relay | PursuitPolicy::RelayIntercept => self
                .evader
                .iter()
                .zip(&self.pursuers)
                .map(|(e, frame)| {
                    let pursuers: Vec<Vec2> = frame.iter().map(|p| Vec2::new(p[0], p[1])).collect();
                    Some(active_pursuer(game, Vec2::new(e[0], e[1]), &pursuers))
                })
                .collect(),
            PursuitPolicy::AllPursue | PursuitPolicy::AllIntercept => vec![None; self.evader.len()],
        }
    }
}

fn one() -> u32 {
    1
}

impl Default for Trajectory {
    fn default() -> Self {
        Self { dt: 0.0, target: [0.0; 2], stride: 1, evader: Vec::new(), pursuers: Vec::new(), actions: Vec::new() }
    }
}

impl Trajectory {
    /// The positions at the `k`-th recorded stage (stage k with stride 1).
    pub fn state_at(&self, k: usize) -> GameState {
        let v = |p: &[f64; 2]| Vec2::new(p[0], p[1]);
        GameState {
            evader: v(&self.evader[k]),
            pursuers: self.pursuers[k].iter().map(v).collect(),
            target: v(&self.target),
            stage: k as u32,
        }
    }

    fn push(&mut self, state: &GameState) {
        self.evader.push([state.evader.x, state.evader.y]);
        self.pursuers.push(state.pursuers.iter().map(|p| [p.x, p.y]).collect());
    }
}

/// What one episode produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub outcome: Outcome,
    /// Stages played K.
    pub stages: u32,
    /// K dt.
    pub final_time: f64,
    /// Wall-clock nanoseconds spent in the evader's decisions (building and solving the stage
    /// games). The one measured, non-deterministic output of the engine: it never feeds back
    /// into the game.
    #[serde(skip)]
    pub decision_ns: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Trajectory>,
}

/// Play one episode: at every stage the evader's policy decides, the pursuers play `pursuit`,
/// everybody moves, and the termination rule is applied. `record_every` > 0 records the
/// trajectory at every `record_every`-th stage and the last.
pub fn run_episode(
    game: &Game,
    init: &InitialConditions,
    policy: &mut dyn EvaderPolicy,
    pursuit: PursuitPolicy,
    rng: &mut EngineRng,
    record_every: u32,
) -> EpisodeResult {
    let mut play = Play::new(game, init.to_state());
    let mut trajectory = (record_every > 0).then(|| Trajectory {
        dt: game.dt(),
        target: init.target,
        stride: record_every,
        ..Default::default()
    });
    if let Some(t) = trajectory.as_mut() {
        t.push(play.state());
    }
    let mut decision_ns = 0u64;
    let outcome = loop {
        if let Some(outcome) = play.outcome() {
            break outcome;
        }
        if super::interrupt::requested() {
            // Cut short: the caller drops this result (see `interrupt::unless_stopped`).
            break Outcome::Timeout;
        }
        // A calibrated TSC read where the CPU has a constant one (the OS clock otherwise).
        let started = Instant::now();
        let decision = policy.decide(game, play.state(), rng);
        decision_ns += started.elapsed().as_nanos() as u64;
        if !decision.direction.iter().all(|v| v.is_finite()) {
            // A policy that could not decide (an ONNX network's non-finite output) ends the
            // game here, before its non-number reaches the positions.
            break Outcome::Invalid;
        }
        let recorded_stage = play.state().stage;
        let end = play.step(game, decision.direction, pursuit);
        if let Some(t) = trajectory.as_mut() {
            if recorded_stage.is_multiple_of(record_every) {
                t.actions.push(decision.action);
            }
            if play.state().stage.is_multiple_of(record_every) || end.is_some() {
                t.push(play.state());
            }
        }
    };
    let (stages, final_time) = (play.state().stage, play.final_time(game));
    EpisodeResult { outcome, stages, final_time, decision_ns, trajectory }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::GameSpec;
    use crate::policy::Method;

    #[test]
    fn draws_are_reproducible_inside_the_arena_and_undecided() {
        let game = GameSpec::paper_table1().build().unwrap();
        for i in 0..200 {
            let a = InitialConditions::draw(&game, 7, i);
            assert_eq!(a, InitialConditions::draw(&game, 7, i));
            assert_eq!(a.pursuers.len(), 5);
            for p in a.pursuers.iter().chain([&a.evader, &a.target]) {
                assert!(p.iter().all(|&c| (0.0..10.0).contains(&c)));
            }
            assert_eq!(a.to_state().outcome(&game), None);
        }
        assert_ne!(InitialConditions::draw(&game, 7, 0), InitialConditions::draw(&game, 8, 0));
    }

    #[test]
    fn episodes_end_and_trajectories_are_consistent() {
        let game = GameSpec::paper_table1().build().unwrap();
        for method in Method::ALL.into_iter().filter(|m| m.is_built_in()) {
            let mut policy = method.policy(Some(&crate::q::QWeights([1.0, 0.5, 0.5, 0.5]).into())).unwrap();
            for i in 0..5 {
                let init = InitialConditions::draw(&game, 3, i);
                let mut rng = stream(3, i, Stream::Actions);
                let r = run_episode(&game, &init, policy.as_mut(), PursuitPolicy::Relay, &mut rng, 1);
                let t = r.trajectory.as_ref().unwrap();
                assert_eq!(t.evader.len(), r.stages as usize + 1);
                assert_eq!(t.pursuers.len(), r.stages as usize + 1);
                assert_eq!(t.actions.len(), r.stages as usize);
                assert!(r.stages <= game.max_stages());
                let last = t.state_at(r.stages as usize);
                // The game ends where the event happened: on the capture disk or target circle.
                let near =
                    |a: &[f64; 2], b: Vec2, radius: f64| (Vec2::new(a[0], a[1]) - b).norm() <= radius * (1.0 + 1e-9);
                match r.outcome {
                    Outcome::Captured => {
                        assert!(last.pursuers.iter().any(|&p| near(&t.evader[r.stages as usize], p, 0.01)))
                    }
                    Outcome::Reached => assert!(near(&t.evader[r.stages as usize], last.target, 0.01)),
                    Outcome::Timeout => assert_eq!(r.stages, game.max_stages()),
                    Outcome::Invalid => panic!("{method} gave no decision"),
                }
                assert!(r.final_time <= f64::from(r.stages) * game.dt() + 1e-12);
                assert!(r.final_time > f64::from(r.stages - 1) * game.dt());
                // Each whole step moves the evader by exactly ve dt; the last may stop short.
                for (k, w) in t.evader.windows(2).enumerate() {
                    let step = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
                    if k + 1 < t.evader.len() - 1 {
                        assert!((step - 0.9 * 0.01).abs() < 1e-12);
                    } else {
                        assert!(step <= 0.9 * 0.01 + 1e-12);
                    }
                }
                // Without recording, the same episode gives the same result.
                let mut rng = stream(3, i, Stream::Actions);
                let again = run_episode(&game, &init, policy.as_mut(), PursuitPolicy::Relay, &mut rng, 0);
                assert_eq!((again.outcome, again.stages), (r.outcome, r.stages));
            }
        }
    }

    /// Stepping a game from outside with a method's decisions is the game the method plays.
    #[test]
    fn stepping_a_play_with_a_methods_decisions_is_its_episode() {
        let game = GameSpec { pursuers: 3, grid: 3.0, ..GameSpec::paper_table1() }.build().unwrap();
        for pursuit in PursuitPolicy::ALL {
            for method in [Method::M2, Method::M3, Method::Seek] {
                for index in 0..4 {
                    let init = InitialConditions::draw(&game, 5, index);
                    let mut policy = method.policy(None).unwrap();
                    let mut rng = stream(5, index, Stream::Actions);
                    let whole = run_episode(&game, &init, policy.as_mut(), pursuit, &mut rng, 0);
                    let mut rng = stream(5, index, Stream::Actions);
                    let mut play = Play::new(&game, init.to_state());
                    while play.end().is_none() {
                        let decision = policy.decide(&game, play.state(), &mut rng);
                        play.step(&game, decision.direction, pursuit);
                    }
                    let stepped = (play.outcome().unwrap(), play.state().stage, play.final_time(&game));
                    assert_eq!(stepped, (whole.outcome, whole.stages, whole.final_time), "{method} {pursuit} {index}");
                }
            }
        }
    }

    #[test]
    fn a_decided_start_ends_at_stage_zero() {
        let game = GameSpec { pursuers: 1, ..GameSpec::paper_training() }.build().unwrap();
        let init = InitialConditions { evader: [0.5, 0.5], pursuers: vec![[0.5, 0.505]], target: [0.9, 0.9] };
        let mut rng = stream(0, 0, Stream::Actions);
        let r = run_episode(&game, &init, Method::M3.policy(None).unwrap().as_mut(), PursuitPolicy::Relay, &mut rng, 0);
        assert_eq!((r.outcome, r.stages), (Outcome::Captured, 0));
    }

    #[test]
    fn validation_names_the_problem() {
        let game = GameSpec { pursuers: 2, ..GameSpec::paper_training() }.build().unwrap();
        let init = InitialConditions { evader: [0.5, 0.5], pursuers: vec![[0.1, 0.1]], target: [0.9, 0.9] };
        assert_eq!(init.validate(&game).unwrap_err().field, "pursuers");
        let init = InitialConditions { evader: [f64::NAN, 0.5], pursuers: vec![[0.1, 0.1]; 2], target: [0.9, 0.9] };
        assert_eq!(init.validate(&game).unwrap_err().field, "initial_conditions");
    }

    /// Seek, until stage `fails_at`, where it decides nothing (as an ONNX evader whose output
    /// is not finite).
    struct FailsAt {
        fails_at: u32,
    }

    impl EvaderPolicy for FailsAt {
        fn method(&self) -> Method {
            Method::Policy
        }

        fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> crate::policy::Decision {
            let seek = crate::policy::seek::SeekPolicy.decide(game, state, rng);
            let direction = if state.stage == self.fails_at { Vec2::new(f64::NAN, 0.0) } else { seek.direction };
            crate::policy::Decision { direction, ..seek }
        }
    }

    #[test]
    fn a_policy_without_a_decision_ends_its_game_as_invalid_where_it_stood() {
        let game = GameSpec::paper_table1().build().unwrap();
        let init = InitialConditions::draw(&game, 3, 0);
        let r = run_episode(
            &game,
            &init,
            &mut FailsAt { fails_at: 7 },
            PursuitPolicy::Relay,
            &mut stream(3, 0, Stream::Actions),
            1,
        );
        assert_eq!((r.outcome, r.stages), (Outcome::Invalid, 7));
        assert_eq!(r.final_time, 7.0 * game.dt());
        let t = r.trajectory.unwrap();
        assert_eq!((t.evader.len(), t.actions.len()), (8, 7));
        assert!(t.evader.iter().chain(t.pursuers.iter().flatten()).all(|p| p.iter().all(|v| v.is_finite())));
        let first = run_episode(
            &game,
            &init,
            &mut FailsAt { fails_at: 0 },
            PursuitPolicy::Relay,
            &mut stream(3, 0, Stream::Actions),
            0,
        );
        assert_eq!((first.outcome, first.stages, first.final_time), (Outcome::Invalid, 0, 0.0));
    }
}
