//! M-3: the fixed 2 x 4 game without learning. Entry (p_i, e_j) = H(e_j) + the least of the
//! first three learning-state coordinates one step ahead under (p_i, e_j).

use super::{Decision, EvaderPolicy, Method};
use crate::dynamics::GameState;
use crate::learning_state::{stage_features, FeatureScratch, StageFeatures};
use crate::params::Game;
use crate::rng::{sample_index, EngineRng};
use crate::solver::exact::solve_2xn;

/// The M-3 payoff matrix of a stage.
pub fn m3_matrix(features: &StageFeatures) -> [[f64; 4]; 2] {
    let mut m = [[0.0; 4]; 2];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, entry) in row.iter_mut().enumerate() {
            let next = &features.next[i][j];
            *entry = features.heading[j] + next[0].min(next[1]).min(next[2]);
        }
    }
    m
}

#[derive(Debug, Default)]
pub struct M3Policy {
    scratch: FeatureScratch,
}

impl EvaderPolicy for M3Policy {
    fn method(&self) -> Method {
        Method::M3
    }

    fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Decision {
        let features = stage_features(game, state.evader, &state.pursuers, state.target, &mut self.scratch);
        let solution = solve_2xn(&m3_matrix(&features));
        let action = sample_index(&solution.col_strategy, rng);
        Decision { direction: features.directions[action], action }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;
    use crate::params::GameSpec;
    use crate::rng::{stream, Stream};

    #[test]
    fn a_clear_path_to_the_target_is_taken() {
        // One pursuer straight behind the evader, the target straight ahead: fleeing, the gap
        // and seeking all point east, and the sidestep (north or south) is dominated.
        let game = GameSpec { pursuers: 1, ..GameSpec::paper_training() }.build().unwrap();
        let state = GameState {
            evader: Vec2::new(0.5, 0.5),
            pursuers: vec![Vec2::new(0.0, 0.5)],
            target: Vec2::new(0.9, 0.5),
            stage: 0,
        };
        let mut policy = M3Policy::default();
        let mut rng = stream(0, 0, Stream::Actions);
        let d = policy.decide(&game, &state, &mut rng);
        assert_ne!(d.action, 3);
        assert!((d.direction - Vec2::new(1.0, 0.0)).norm() < 1e-12);
    }
}
