//! Discrete-time single-integrator dynamics and the termination rule (paper section II).

use serde::{Deserialize, Serialize};

use super::geometry::Vec2;
use super::params::Game;

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// A pursuer came within the capture radius (this wins a tie with reaching the target).
    Captured,
    /// The evader came within the target radius uncaptured.
    Reached,
    /// Neither happened before the time bound.
    Timeout,
}

impl Outcome {
    pub const ALL: [Outcome; 3] = [Outcome::Captured, Outcome::Reached, Outcome::Timeout];

    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Captured => "captured",
            Outcome::Reached => "reached",
            Outcome::Timeout => "timeout",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Outcome {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Outcome::ALL
            .into_iter()
            .find(|o| o.as_str() == s)
            .ok_or_else(|| format!("unknown outcome '{s}' (expected captured, reached or timeout)"))
    }
}

/// Positions of all players at one stage.
#[derive(Clone, Debug, PartialEq)]
pub struct GameState {
    pub evader: Vec2,
    pub pursuers: Vec<Vec2>,
    pub target: Vec2,
    /// Stage k; the time is `k * dt`.
    pub stage: u32,
}

impl GameState {
    /// The current time `k * dt` (computed from the stage, so it does not drift).
    pub fn time(&self, game: &Game) -> f64 {
        self.stage as f64 * game.dt()
    }

    /// Whether any pursuer is within the capture radius.
    pub fn is_captured(&self, game: &Game) -> bool {
        let ell2 = game.capture_radius() * game.capture_radius();
        self.pursuers.iter().any(|p| (p - self.evader).norm_squared() <= ell2)
    }

    /// Whether the evader is within the target radius.
    pub fn is_at_target(&self, game: &Game) -> bool {
        (self.target - self.evader).norm() <= game.target_radius()
    }

    /// The terminal outcome, if this state ends the episode.
    pub fn outcome(&self, game: &Game) -> Option<Outcome> {
        if self.is_captured(game) {
            Some(Outcome::Captured)
        } else if self.is_at_target(game) {
            Some(Outcome::Reached)
        } else if self.stage >= game.max_stages() {
            Some(Outcome::Timeout)
        } else {
            None
        }
    }

    /// One step of x(k+1) = x(k) + v dt u(k). Inputs are unit or zero vectors.
    pub fn step(&mut self, game: &Game, evader_input: Vec2, pursuer_inputs: &[Vec2]) {
        debug_assert_eq!(pursuer_inputs.len(), self.pursuers.len());
        let dt = game.dt();
        self.evader += evader_input * (game.evader_speed() * dt);
        for ((p, u), &speed) in self.pursuers.iter_mut().zip(pursuer_inputs).zip(game.pursuer_speeds()) {
            *p += u * (speed * dt);
        }
        self.stage += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::params::GameSpec;

    fn state(evader: (f64, f64), pursuers: &[(f64, f64)], target: (f64, f64)) -> GameState {
        GameState {
            evader: Vec2::new(evader.0, evader.1),
            pursuers: pursuers.iter().map(|&(x, y)| Vec2::new(x, y)).collect(),
            target: Vec2::new(target.0, target.1),
            stage: 0,
        }
    }

    #[test]
    fn capture_wins_a_tie_with_the_target() {
        let game = GameSpec { pursuers: 1, ..GameSpec::paper_training() }.build().unwrap();
        let s = state((0.5, 0.5), &[(0.505, 0.5)], (0.5, 0.505));
        assert_eq!(s.outcome(&game), Some(Outcome::Captured));
        let s = state((0.5, 0.5), &[(0.9, 0.5)], (0.5, 0.505));
        assert_eq!(s.outcome(&game), Some(Outcome::Reached));
        let s = state((0.5, 0.5), &[(0.9, 0.5)], (0.1, 0.1));
        assert_eq!(s.outcome(&game), None);
    }

    #[test]
    fn step_moves_by_speed_times_dt_and_times_out() {
        let spec = GameSpec { pursuers: 1, evader_speed: 0.5, max_time: Some(0.03), ..GameSpec::paper_training() };
        let game = spec.build().unwrap();
        let mut s = state((0.0, 0.0), &[(1.0, 0.0)], (5.0, 5.0));
        for _ in 0..3 {
            assert_eq!(s.outcome(&game), None);
            s.step(&game, Vec2::new(0.0, 1.0), &[Vec2::new(-1.0, 0.0)]);
        }
        assert!((s.evader - Vec2::new(0.0, 0.015)).norm() < 1e-15);
        assert!((s.pursuers[0] - Vec2::new(0.97, 0.0)).norm() < 1e-15);
        assert_eq!(s.outcome(&game), Some(Outcome::Timeout));
        assert!((s.time(&game) - 0.03).abs() < 1e-15);
    }

    #[test]
    fn outcome_parses() {
        for o in Outcome::ALL {
            assert_eq!(o.as_str().parse::<Outcome>().unwrap(), o);
        }
        assert!("won".parse::<Outcome>().is_err());
    }
}
