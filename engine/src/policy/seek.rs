//! A baseline without any game: the evader heads straight for the target at every stage.
//! Useful as the control of a paired comparison ("how much does evasion buy?").

use super::{Decision, EvaderPolicy, Method};
use crate::actions::EvaderAction;
use crate::dynamics::GameState;
use crate::geometry::unit_or_zero;
use crate::params::Game;
use crate::rng::EngineRng;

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
