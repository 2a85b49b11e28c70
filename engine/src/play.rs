//! One game played a stage at a time by a caller that decides outside the engine (the Python
//! environments, a learning agent): the stage of [`crate::episode::run_episode`], which is
//! built on it, so a game stepped from outside with a method's decisions is, bit for bit, the
//! game that method plays in an evaluation.

use super::dynamics::{GameState, Outcome, StepEnd};
use super::geometry::Vec2;
use super::params::Game;
use super::pursuit::{pursuer_inputs, PursuitPolicy};

/// The positions of a game in progress, how it ended (once it has), and what the pursuers
/// observe of the evader (the direction of its last step, which the intercepting laws read).
#[derive(Clone, Debug, PartialEq)]
pub struct Play {
    state: GameState,
    evader_heading: Vec2,
    end: Option<StepEnd>,
    inputs: Vec<Vec2>,
}

impl Play {
    /// The game from `state` (the initial conditions' state at stage 0); a state can start
    /// it decided (given initial conditions, or draws that gave up), and then it has ended
    /// before any step.
    pub fn new(game: &Game, state: GameState) -> Self {
        let end = state.outcome(game).map(|outcome| StepEnd { outcome, fraction: 0.0 });
        Self { state, evader_heading: Vec2::zeros(), end, inputs: Vec::with_capacity(game.pursuers()) }
    }

    pub fn state(&self) -> &GameState {
        &self.state
    }

    /// How and when within its last step the game ended; `None` while it goes on.
    pub fn end(&self) -> Option<StepEnd> {
        self.end
    }

    pub fn outcome(&self) -> Option<Outcome> {
        self.end.map(|end| end.outcome)
    }

    /// The unit direction of the evader's last step (zero before the first).
    pub fn evader_heading(&self) -> Vec2 {
        self.evader_heading
    }

    /// The pursuers' inputs of the last step (unit or zero vectors; empty before the first).
    pub fn last_pursuer_inputs(&self) -> &[Vec2] {
        &self.inputs
    }

    /// One stage: the evader moves along `direction` (a unit or zero vector), the pursuers
    /// play `pursuit`. A game that has ended stays as it is.
    pub fn step(&mut self, game: &Game, direction: Vec2, pursuit: PursuitPolicy) -> Option<StepEnd> {
        if self.end.is_some() {
            return self.end;
        }
        let mut inputs = std::mem::take(&mut self.inputs);
        pursuer_inputs(game, pursuit, self.state.evader, self.evader_heading, &self.state.pursuers, &mut inputs);
        self.advance(game, direction, inputs)
    }

    /// One stage with the pursuers' inputs given (each a unit or zero vector, one per pursuer),
    /// for pursuers that are agents themselves.
    pub fn step_with_pursuers(&mut self, game: &Game, direction: Vec2, pursuer_inputs: &[Vec2]) -> Option<StepEnd> {
        assert_eq!(pursuer_inputs.len(), self.state.pursuers.len(), "one input per pursuer");
        if self.end.is_some() {
            return self.end;
        }
        let mut inputs = std::mem::take(&mut self.inputs);
        inputs.clear();
        inputs.extend_from_slice(pursuer_inputs);
        self.advance(game, direction, inputs)
    }

    fn advance(&mut self, game: &Game, direction: Vec2, inputs: Vec<Vec2>) -> Option<StepEnd> {
        self.end = self.state.step(game, direction, &inputs);
        self.inputs = inputs;
        self.evader_heading = direction;
        self.end
    }

    /// The time of the game's event within its last step (the step's end for the sampled check
    /// and timeouts); the current time while it goes on.
    pub fn final_time(&self, game: &Game) -> f64 {
        match self.end {
            _ if self.state.stage == 0 => 0.0,
            Some(end) => (f64::from(self.state.stage - 1) + end.fraction) * game.dt(),
            None => self.state.time(game),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::GameSpec;

    fn state(evader: [f64; 2], pursuers: &[[f64; 2]], target: [f64; 2]) -> GameState {
        let v = |p: [f64; 2]| Vec2::new(p[0], p[1]);
        GameState { evader: v(evader), pursuers: pursuers.iter().map(|&p| v(p)).collect(), target: v(target), stage: 0 }
    }

    #[test]
    fn an_ended_game_stays_and_given_inputs_move_the_pursuers() {
        let game = GameSpec { pursuers: 2, ..GameSpec::paper_training() }.build().unwrap();
        let mut play = Play::new(&game, state([0.5, 0.5], &[[0.1, 0.1], [0.9, 0.1]], [0.9, 0.9]));
        assert_eq!((play.end(), play.final_time(&game)), (None, 0.0));
        play.step_with_pursuers(&game, Vec2::new(0.0, 1.0), &[Vec2::new(1.0, 0.0), Vec2::zeros()]);
        let now = play.state();
        assert_eq!((now.stage, now.pursuers[1]), (1, Vec2::new(0.9, 0.1)));
        assert!((now.pursuers[0] - Vec2::new(0.11, 0.1)).norm() < 1e-15);
        assert!((play.final_time(&game) - 0.01).abs() < 1e-15);
        assert_eq!(play.evader_heading(), Vec2::new(0.0, 1.0));
        let mut play = Play::new(&game, state([0.5, 0.5], &[[0.5, 0.505], [0.9, 0.1]], [0.9, 0.9]));
        assert_eq!(play.outcome(), Some(Outcome::Captured));
        let before = play.clone();
        play.step(&game, Vec2::new(1.0, 0.0), PursuitPolicy::Relay);
        assert_eq!(play, before);
    }
}
