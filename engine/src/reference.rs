//! Straightforward reference implementations of the hot paths, kept for tests: the optimised
//! e2 direction, learning state and M-1/M-3 decisions must agree with these.

use std::f64::consts::TAU;

use super::actions::{nearest_pursuer, GAP_TIE_TOLERANCE};
use super::geometry::{cos_to, unit_or_zero, Vec2};
use super::learning_state::{ratio_feature, LearningState, StageFeatures};
use super::params::Game;
use super::pursuit::{active_pursuer, heading_at, PursuitPolicy};
use super::time_metrics::{phi_a, phi_c, phi_t};

/// e2 by polar angles: sort the lines of sight by atan2, take the widest gap, bisect it.
pub fn gap_direction(evader: Vec2, pursuers: &[Vec2]) -> Vec2 {
    let mut sights: Vec<(f64, f64)> = pursuers
        .iter()
        .map(|p| {
            let d = p - evader;
            (d.y.atan2(d.x), d.norm_squared())
        })
        .collect();
    sights.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let n = sights.len();
    let (mut best_start, mut best_gap, mut best_reach) = (0.0, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for k in 0..n {
        let (start, start_d2) = sights[k];
        let (end, end_d2) = if k + 1 < n { sights[k + 1] } else { (sights[0].0 + TAU, sights[0].1) };
        let gap = end - start;
        let reach = start_d2.max(end_d2);
        if gap > best_gap + GAP_TIE_TOLERANCE || ((gap - best_gap).abs() <= GAP_TIE_TOLERANCE && reach > best_reach) {
            (best_gap, best_start, best_reach) = (gap, start, reach);
        }
    }
    let angle = best_start + 0.5 * best_gap;
    Vec2::new(angle.cos(), angle.sin())
}

/// psi by the definitions, one metric at a time.
pub fn learning_state(game: &Game, evader: Vec2, pursuers: &[Vec2], target: Vec2) -> LearningState {
    let (ve, ell, tf) = (game.evader_speed(), game.capture_radius(), game.max_time());
    let gap = gap_direction(evader, pursuers);
    let seek = unit_or_zero(target - evader);
    let speeds = game.pursuer_speeds();
    let min_over =
        |f: &dyn Fn(Vec2, f64) -> f64| pursuers.iter().zip(speeds).map(|(&p, &vp)| f(p, vp)).fold(tf, f64::min);
    let psi_c = min_over(&|p, vp| phi_c(evader, p, ve, vp, ell).clamped(tf));
    let psi_a = min_over(&|p, vp| phi_a(evader, p, gap, ve, vp, ell).clamped(tf));
    let psi_s = min_over(&|p, vp| phi_a(evader, p, seek, ve, vp, ell).clamped(tf));
    let psi_t = phi_t(evader, target, ve);
    [ratio_feature(psi_c, psi_t), ratio_feature(psi_a, psi_t), ratio_feature(psi_s, psi_t), psi_t]
}

/// The features of all eight action pairs, each next state simulated from scratch.
pub fn stage_features(game: &Game, evader: Vec2, pursuers: &[Vec2], target: Vec2) -> StageFeatures {
    let nearest = pursuers[nearest_pursuer(evader, pursuers)];
    let flee = unit_or_zero(evader - nearest);
    let left = Vec2::new(-flee.y, flee.x);
    let to_target = target - evader;
    let sidestep = if left.dot(&to_target) >= 0.0 { left } else { -left };
    let directions = [flee, gap_direction(evader, pursuers), unit_or_zero(to_target), sidestep];
    let heading = directions.map(|u| cos_to(u, to_target));
    let active = active_pursuer(game, evader, pursuers);
    let mut next = [[[0.0; 4]; 4]; 2];
    for (i, policy) in PursuitPolicy::ACTIONS.into_iter().enumerate() {
        let moved: Vec<Vec2> = pursuers
            .iter()
            .zip(game.pursuer_speeds())
            .enumerate()
            .map(|(k, (&p, &vp))| {
                if policy == PursuitPolicy::AllPursue || k == active {
                    p + heading_at(evader, p) * (vp * game.dt())
                } else {
                    p
                }
            })
            .collect();
        for (j, u) in directions.iter().enumerate() {
            next[i][j] = learning_state(game, evader + u * (game.evader_speed() * game.dt()), &moved, target);
        }
    }
    StageFeatures { directions, heading, next }
}
