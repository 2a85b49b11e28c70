//! M-2: the N x (N+1) game of Algorithm 1. Row i: pursuer i is the active pursuer. Column
//! j <= N: the evader runs along r_j/|r_j| (straight away from pursuer j); column N+1: it heads
//! to the target. Entry = min(phi_a, T_f) / (largest such entry) + cos(angle to the target).

use super::{Decision, EvaderPolicy, Method};
use crate::dynamics::GameState;
use crate::geometry::{cos_to, unit_or_zero, Vec2};
use crate::params::Game;
use crate::rng::{sample_index, EngineRng};
use crate::solver::{GameSolver, PayoffMatrix, Solution};
use crate::time_metrics::phi_a;

/// Build the M-2 matrix (row-major, N rows, N+1 columns) and the evader direction of every
/// column.
pub fn m2_matrix(game: &Game, state: &GameState, directions: &mut Vec<Vec2>, entries: &mut Vec<f64>) {
    let n = state.pursuers.len();
    directions.clear();
    directions.extend(state.pursuers.iter().map(|&p| unit_or_zero(state.evader - p)));
    directions.push(unit_or_zero(state.target - state.evader));
    let to_target = state.target - state.evader;
    let (ve, ell, tf) = (game.evader_speed(), game.capture_radius(), game.max_time());
    entries.clear();
    let mut largest: f64 = 0.0;
    for (&p, &vp) in state.pursuers.iter().zip(game.pursuer_speeds()) {
        for &u in directions.iter() {
            let t = phi_a(state.evader, p, u, ve, vp, ell).clamped(tf);
            largest = largest.max(t);
            entries.push(t);
        }
    }
    // Normalising by the largest entry keeps the evasion part in [0, 1] like the heading part;
    // an all-zero evasion part (every pair already captured) stays zero.
    let scale = if largest > 0.0 { 1.0 / largest } else { 0.0 };
    for row in entries.chunks_mut(n + 1) {
        for (entry, &u) in row.iter_mut().zip(directions.iter()) {
            *entry = *entry * scale + cos_to(u, to_target);
        }
    }
}

#[derive(Debug)]
pub struct M2Policy {
    directions: Vec<Vec2>,
    entries: Vec<f64>,
    solver: GameSolver,
    solution: Solution,
}

impl Default for M2Policy {
    fn default() -> Self {
        Self {
            directions: Vec::new(),
            entries: Vec::new(),
            solver: GameSolver::default(),
            solution: Solution { value: 0.0, row_strategy: Vec::new(), col_strategy: Vec::new() },
        }
    }
}

impl EvaderPolicy for M2Policy {
    fn method(&self) -> Method {
        Method::M2
    }

    fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Decision {
        m2_matrix(game, state, &mut self.directions, &mut self.entries);
        let n = state.pursuers.len();
        let matrix = PayoffMatrix::new(n, n + 1, std::mem::take(&mut self.entries))
            .expect("M-2 entries are finite: clamped times and cosines");
        // The LP can only fail on pathological numerics; heading to the target is then the
        // natural fallback of a method whose last column is target seeking.
        let action = match self.solver.solve_into(&matrix, &mut self.solution) {
            Ok(()) => sample_index(&self.solution.col_strategy, rng),
            Err(_) => n,
        };
        self.entries = matrix.into_data();
        Decision { direction: self.directions[action], action }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::GameSpec;

    #[test]
    fn matrix_follows_algorithm_1() {
        let game = GameSpec { pursuers: 2, evader_speed: 0.9, ..GameSpec::paper_training() }.build().unwrap();
        let state = GameState {
            evader: Vec2::new(0.5, 0.5),
            pursuers: vec![Vec2::new(0.2, 0.5), Vec2::new(0.5, 0.9)],
            target: Vec2::new(0.9, 0.5),
            stage: 0,
        };
        let (mut dirs, mut m) = (Vec::new(), Vec::new());
        m2_matrix(&game, &state, &mut dirs, &mut m);
        assert_eq!(m.len(), 6);
        assert!((dirs[0] - Vec2::new(1.0, 0.0)).norm() < 1e-15);
        assert!((dirs[1] - Vec2::new(0.0, -1.0)).norm() < 1e-15);
        assert!((dirs[2] - Vec2::new(1.0, 0.0)).norm() < 1e-15);
        // Recompute entry (row 1, col 0) by hand: pursuer 2 chasing an evader fleeing pursuer 1.
        let mut raw = Vec::new();
        for &p in &state.pursuers {
            for &u in &dirs {
                raw.push(phi_a(state.evader, p, u, 0.9, 1.0, 0.01).clamped(game.max_time()));
            }
        }
        let largest = raw.iter().cloned().fold(0.0, f64::max);
        let expected = raw[3] / largest + 1.0;
        assert!((m[3] - expected).abs() < 1e-12, "{} vs {expected}", m[3]);
        assert!(m.iter().all(|v| v.is_finite() && *v <= 2.0 + 1e-12 && *v >= -1.0 - 1e-12));
    }
}
