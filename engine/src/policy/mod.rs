//! Evader policies behind one interface: each method builds its stage game, solves it and
//! samples the evader's action from its equilibrium strategy.

pub mod m1;
pub mod m2;
pub mod m3;
pub mod seek;

use serde::{Deserialize, Serialize};

use super::dynamics::GameState;
use super::geometry::Vec2;
use super::params::{Game, ParamError};
use super::q::QModel;
use super::rng::EngineRng;

/// A named evader method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Fixed 2 x 4 game of a learned Q-function (min-max Q-learning, Algorithm 2).
    M1,
    /// N x (N+1) game of time to capture and target heading (Algorithm 1).
    M2,
    /// Fixed 2 x 4 game of heading reward plus the least next-state learning variable.
    M3,
    /// Baseline: straight to the target, no game.
    Seek,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::M1, Method::M2, Method::M3, Method::Seek];

    pub fn as_str(self) -> &'static str {
        match self {
            Method::M1 => "m1",
            Method::M2 => "m2",
            Method::M3 => "m3",
            Method::Seek => "seek",
        }
    }

    /// The paper's label, "M-2" etc.
    pub fn label(self) -> &'static str {
        match self {
            Method::M1 => "M-1",
            Method::M2 => "M-2",
            Method::M3 => "M-3",
            Method::Seek => "Seek",
        }
    }

    /// Whether the method needs learned weights.
    pub fn needs_weights(self) -> bool {
        self == Method::M1
    }

    /// A fresh policy for this method (policies hold only scratch buffers, no game state).
    /// M-1 needs `weights`; the other methods ignore them.
    pub fn policy(self, weights: Option<&QModel>) -> Result<Box<dyn EvaderPolicy>, ParamError> {
        Ok(match self {
            Method::M1 => {
                let model =
                    weights.ok_or_else(|| ParamError::new("weights", "method m1 needs a trained weight vector"))?;
                Box::new(m1::M1Policy::with_model(model.clone().checked()?))
            }
            Method::M2 => Box::new(m2::M2Policy::default()),
            Method::M3 => Box::new(m3::M3Policy::default()),
            Method::Seek => Box::new(seek::SeekPolicy),
        })
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase().replace('-', "");
        Method::ALL.into_iter().find(|m| m.as_str() == lower).ok_or_else(|| {
            format!("unknown method '{s}' (expected one of: {})", Method::ALL.map(Method::as_str).join(", "))
        })
    }
}

/// What an evader policy decided at one stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Unit input of the evader.
    pub direction: Vec2,
    /// The pure strategy (column of the stage game) that was sampled.
    pub action: usize,
}

/// An evader policy. Implementations keep scratch buffers between calls, so one instance is
/// used by one thread at a time, but hold no state of the episode: the decision is a function
/// of the game, the positions and the random stream.
pub trait EvaderPolicy: Send {
    fn method(&self) -> Method;

    /// Decide the evader's input at `state` (which is not terminal).
    fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Decision;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_parse_in_either_spelling() {
        assert_eq!("m2".parse::<Method>().unwrap(), Method::M2);
        assert_eq!("M-3".parse::<Method>().unwrap(), Method::M3);
        let err = "m9".parse::<Method>().unwrap_err();
        assert!(err.contains("m9") && err.contains("m2"), "{err}");
    }
}

#[cfg(test)]
mod reference_tests {
    use super::*;
    use crate::evaluation::{EvaluationSpec, Evaluator};
    use crate::params::GameSpec;
    use crate::pursuit::PursuitPolicy;
    use crate::q::QWeights;
    use crate::reference;
    use crate::rng::{sample_index, stream, Stream};
    use crate::solver::exact::solve_2xn;

    /// The optimised M-1 and M-3 decisions pick the same actions as the reference features
    /// fed through the same payoff, solver and random stream, on states of real games.
    #[test]
    fn m1_and_m3_decide_like_the_reference() {
        let linear = QWeights([1.05, 4.1, 3.25, 1.47]);
        let weights: QModel = linear.into();
        for pursuers in [1, 3, 5, 12] {
            let spec = EvaluationSpec {
                game: GameSpec { pursuers, ..GameSpec::paper_table1() },
                methods: vec![Method::M3],
                episodes: 6,
                seed: 21,
                pursuit: PursuitPolicy::Relay,
                weights: None,
                initial_conditions: None,
            };
            let evaluator = Evaluator::new(&spec).unwrap();
            let game = evaluator.game();
            let mut checked = 0;
            for index in 0..6 {
                let t = evaluator.play(Method::M3, index, true).trajectory.unwrap();
                for k in (0..t.actions.len()).step_by(3) {
                    let state = t.state_at(k);
                    let f = reference::stage_features(game, state.evader, &state.pursuers, state.target);
                    for method in [Method::M1, Method::M3] {
                        let m = match method {
                            Method::M1 => crate::q::q_matrix(&linear, &f),
                            _ => m3::m3_matrix(&f),
                        };
                        let expected =
                            sample_index(&solve_2xn(&m).col_strategy, &mut stream(5, k as u64, Stream::Actions));
                        let mut policy = method.policy(Some(&weights)).unwrap();
                        let got = policy.decide(game, &state, &mut stream(5, k as u64, Stream::Actions));
                        assert_eq!(got.action, expected, "{method} at stage {k} of episode {index}, N = {pursuers}");
                        assert!((got.direction - f.directions[expected]).norm() < 1e-9);
                        checked += 1;
                    }
                }
            }
            assert!(checked > 100);
        }
    }
}
