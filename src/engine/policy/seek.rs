//! A baseline without any game: the evader heads straight for the target at every stage.
//! Useful as the control of a paired comparison ("how much does evasion buy?").

use super::{Decision, EvaderPolicy, Method};
use crate::engine::actions::EvaderAction;
use crate::engine::dynamics::GameState;
use crate::engine::geometry::unit_or_zero;
use crate::engine::params::Game;
use crate::engine::rng::EngineRng;

#[derive(Debug, Default)]
pub struct SeekPolicy;

impl EvaderPolicy for SeekPolicy {
    fn method(&self) -> Method {
        Method::Seek
    }

    fn decide(&mut self, _game: &Game, state: &GameState, _rng: &mut EngineRng) -> Decision {
        Decision { direction: unit_or_zero(state.target - state.evader), action: EvaderAction::Seek.index() }
    }
}
