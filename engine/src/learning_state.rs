//! The learning state psi (paper section "Learning state space") and the one-step features of
//! every (pursuer action, evader action) pair, shared by M-3 and M-1.
//!
//! psi = [S(psi_c/psi_T), S(psi_a/psi_T), S(psi_s/psi_T), psi_T] where psi_c, psi_a, psi_s are
//! the least (over pursuers) capture times with the evader fleeing, moving along e2, and heading
//! to the target; every capture time is clamped to T_f.

use super::actions::{action_directions, gap_direction, GapScratch, Sight};
use super::geometry::{cos_to, Vec2};
use super::params::Game;
use super::pursuit::{active_pursuer, heading_at, PursuitPolicy};
use super::time_metrics::{capture_time_lower_bound, phi_c_at_distance, phi_t, time_to_capture};

/// The squashing function S with S(0) = 0 and S -> 1 as the ratio grows: `tanh`.
///
/// The paper asks for "a sigmoid S: R -> [0, 1]" and says the ratios should be comparable in
/// range to the heading reward; tanh on the non-negative ratios is exactly that (the logistic
/// function would give 1/2 for an imminent capture). See docs/paper-notes.md.
#[inline]
pub fn squash(ratio: f64) -> f64 {
    // tanh(x) = (1 - e^-2x) / (1 + e^-2x): one exp, accurate to an ulp or two once 1 - e^-2x
    // no longer cancels; near zero the library tanh (built on expm1) keeps full precision.
    if ratio < 0.5 {
        ratio.tanh()
    } else {
        let t = (-2.0 * ratio).exp();
        (1.0 - t) / (1.0 + t)
    }
}

/// S(time / psi_T), with an evader on the target (psi_T = 0) counted as perfectly safe unless
/// the time is zero (captured).
#[inline]
pub(crate) fn ratio_feature(time: f64, time_to_target: f64) -> f64 {
    if time <= 0.0 {
        0.0
    } else if time_to_target <= 0.0 {
        1.0
    } else {
        squash(time / time_to_target)
    }
}

/// The 4-dimensional learning state.
pub type LearningState = [f64; 4];

/// A pursuer whose capture-time lower bound is at least this fraction of the current least
/// time cannot lower it; the margin absorbs rounding so that pruning never changes a bit.
const PRUNE_MARGIN: f64 = 1.0 - 1e-12;

/// psi at the given positions (with `pursuers` possibly hypothetical positions).
///
/// psi_a and psi_s need the general root of eq. (toc) per pursuer; a pursuer too far away to
/// beat the least time found so far (by the bound (d - ell)/(ve + vp)) is skipped, nearest
/// pursuer first, which leaves the minima unchanged.
pub fn learning_state(
    game: &Game,
    evader: Vec2,
    pursuers: &[Vec2],
    target: Vec2,
    scratch: &mut GapScratch,
) -> LearningState {
    learning_state_and_gap(game, evader, pursuers, target, scratch).0
}

/// psi and the direction e2 it was computed along (`gap_direction` at the same positions).
pub fn learning_state_and_gap(
    game: &Game,
    evader: Vec2,
    pursuers: &[Vec2],
    target: Vec2,
    scratch: &mut GapScratch,
) -> (LearningState, Vec2) {
    let ve = game.evader_speed();
    let ell = game.capture_radius();
    let tf = game.max_time();
    let speeds = game.pursuer_speeds();
    let gap = gap_direction(evader, pursuers, scratch);
    let seek = super::geometry::unit_or_zero(target - evader);
    let sights = scratch.sights();
    let mut psi_c = tf;
    let mut nearest = 0;
    for (k, s) in sights.iter().enumerate() {
        psi_c = psi_c.min(phi_c_at_distance(s.distance, ve, speeds[s.pursuer], ell).clamped(tf));
        if s.distance < sights[nearest].distance {
            nearest = k;
        }
    }
    let (mut psi_a, mut psi_s) = (tf, tf);
    let mut visit = |s: &Sight| {
        let vp = speeds[s.pursuer];
        let bound = capture_time_lower_bound(s.distance, ve, vp, ell).min(tf) * PRUNE_MARGIN;
        if bound < psi_a || bound < psi_s {
            let r = evader - pursuers[s.pursuer];
            if bound < psi_a {
                psi_a = psi_a.min(time_to_capture(r, gap, ve, vp, ell).clamped(tf));
            }
            if bound < psi_s {
                psi_s = psi_s.min(time_to_capture(r, seek, ve, vp, ell).clamped(tf));
            }
        }
    };
    visit(&sights[nearest]);
    for (k, s) in sights.iter().enumerate() {
        if k != nearest {
            visit(s);
        }
    }
    let psi_t = phi_t(evader, target, ve);
    ([ratio_feature(psi_c, psi_t), ratio_feature(psi_a, psi_t), ratio_feature(psi_s, psi_t), psi_t], gap)
}

/// Everything M-1, M-3 and training need about one stage: the physical directions of e1..e4,
/// their heading rewards H(e_j), and the learning state psi' after one simulated step under
/// each pair (p_i, e_j).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageFeatures {
    /// Unit directions of e1..e4.
    pub directions: [Vec2; 4],
    /// H(e_j) = -d(phi_T)/dt along e_j = cosine to the target direction.
    pub heading: [f64; 4],
    /// `next[i][j]` = psi after one step with the pursuers playing p_i and the evader e_j.
    pub next: [[LearningState; 4]; 2],
}

impl StageFeatures {
    /// The feature vector zeta(psi, p_i, e_j) = [H(e_j), psi'_1, psi'_2, psi'_3] of the Q-function.
    #[inline]
    pub fn zeta(&self, pursuit: usize, action: usize) -> [f64; 4] {
        let n = &self.next[pursuit][action];
        [self.heading[action], n[0], n[1], n[2]]
    }
}

/// Reusable buffers for [`stage_features`].
#[derive(Clone, Debug, Default)]
pub struct FeatureScratch {
    gap: GapScratch,
    moved: Vec<Vec2>,
}

/// Compute the features of all eight action pairs at one configuration.
///
/// The pursuers' step depends only on p_i and the evader's only on e_j, so each hypothetical
/// configuration is assembled from two precomputed halves.
pub fn stage_features(
    game: &Game,
    evader: Vec2,
    pursuers: &[Vec2],
    target: Vec2,
    scratch: &mut FeatureScratch,
) -> StageFeatures {
    let directions = action_directions(evader, pursuers, target, &mut scratch.gap);
    let to_target = target - evader;
    let heading = directions.map(|u| cos_to(u, to_target));
    let evader_step = game.evader_speed() * game.dt();
    let active = active_pursuer(game, evader, pursuers);
    let mut next = [[[0.0; 4]; 4]; 2];
    for (i, policy) in PursuitPolicy::ACTIONS.into_iter().enumerate() {
        scratch.moved.clear();
        scratch.moved.extend(pursuers.iter().zip(game.pursuer_speeds()).enumerate().map(|(k, (&p, &vp))| {
            let moves = policy == PursuitPolicy::AllPursue || k == active;
            if moves {
                p + heading_at(evader, p) * (vp * game.dt())
            } else {
                p
            }
        }));
        for (j, u) in directions.iter().enumerate() {
            next[i][j] = learning_state(game, evader + u * evader_step, &scratch.moved, target, &mut scratch.gap);
        }
    }
    StageFeatures { directions, heading, next }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::GameSpec;

    #[test]
    fn squash_is_tanh() {
        for k in 0..10_000 {
            let x = k as f64 * 1e-3;
            assert!((squash(x) - x.tanh()).abs() <= 4.0 * f64::EPSILON, "{x}");
        }
    }

    #[test]
    fn squash_is_zero_at_zero_and_saturates() {
        assert_eq!(squash(0.0), 0.0);
        assert!(squash(10.0) > 0.999_999);
        assert!(squash(0.5) > 0.0 && squash(0.5) < 1.0);
    }

    #[test]
    fn features_are_in_range_and_capture_zeroes_them() {
        let game = GameSpec { pursuers: 2, ..GameSpec::paper_training() }.build().unwrap();
        let pursuers = [Vec2::new(0.2, 0.2), Vec2::new(0.8, 0.3)];
        let psi =
            learning_state(&game, Vec2::new(0.5, 0.5), &pursuers, Vec2::new(0.9, 0.9), &mut GapScratch::default());
        for v in &psi[..3] {
            assert!((0.0..=1.0).contains(v));
        }
        assert!((psi[3] - (0.4f64.hypot(0.4))).abs() < 1e-12);
        let psi =
            learning_state(&game, Vec2::new(0.2, 0.205), &pursuers, Vec2::new(0.9, 0.9), &mut GapScratch::default());
        assert_eq!(&psi[..3], &[0.0, 0.0, 0.0]);
    }

    #[test]
    fn optimised_features_match_the_reference_on_real_and_random_states() {
        use crate::reference;
        use rand::Rng;
        let mut rng = crate::rng::stream(8, 0, crate::rng::Stream::Actions);
        let mut scratch = FeatureScratch::default();
        for trial in 0..3000 {
            let n = 1 + trial % 9;
            let spec = GameSpec {
                pursuers: n,
                evader_speed: [0.9, 1.0, 1.3][trial % 3],
                pursuer_speeds: (trial % 4 == 0).then(|| (0..n).map(|k| 0.8 + 0.1 * k as f64).collect()),
                grid: 10.0,
                ..GameSpec::paper_training()
            };
            let game = spec.build().unwrap();
            let mut point = || Vec2::new(rng.random::<f64>() * 10.0, rng.random::<f64>() * 10.0);
            let evader = point();
            let pursuers: Vec<Vec2> = (0..n).map(|_| point()).collect();
            let target = point();
            let fast = stage_features(&game, evader, &pursuers, target, &mut scratch);
            let slow = reference::stage_features(&game, evader, &pursuers, target);
            for j in 0..4 {
                assert!((fast.directions[j] - slow.directions[j]).norm() < 1e-9);
                assert!((fast.heading[j] - slow.heading[j]).abs() < 1e-9);
                for i in 0..2 {
                    for c in 0..4 {
                        let (a, b) = (fast.next[i][j][c], slow.next[i][j][c]);
                        assert!((a - b).abs() < 1e-9, "trial {trial}: ({i},{j})[{c}] {a} vs {b}");
                    }
                }
            }
        }
    }

    #[test]
    fn stage_features_match_a_direct_simulation() {
        let game = GameSpec { pursuers: 3, evader_speed: 0.9, ..GameSpec::paper_training() }.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let pursuers = [Vec2::new(0.1, 0.2), Vec2::new(0.7, 0.4), Vec2::new(0.45, 0.9)];
        let target = Vec2::new(0.9, 0.1);
        let f = stage_features(&game, evader, &pursuers, target, &mut FeatureScratch::default());
        let mut gap = GapScratch::default();
        let active = active_pursuer(&game, evader, &pursuers);
        for (i, policy) in PursuitPolicy::ACTIONS.into_iter().enumerate() {
            for j in 0..4 {
                let mut state = crate::dynamics::GameState { evader, pursuers: pursuers.to_vec(), target, stage: 0 };
                let mut inputs = Vec::new();
                crate::pursuit::pursuer_inputs(&game, policy, evader, Vec2::zeros(), &pursuers, &mut inputs);
                assert_eq!(inputs.iter().filter(|u| u.norm() > 0.0).count(), if i == 0 { 1 } else { 3 });
                assert!(inputs[active].norm() > 0.0);
                state.step(&game, f.directions[j], &inputs);
                let direct = learning_state(&game, state.evader, &state.pursuers, target, &mut gap);
                assert_eq!(f.next[i][j], direct);
            }
        }
        assert!((f.heading[2] - 1.0).abs() < 1e-12, "e3 heads straight at the target");
        assert_eq!(f.zeta(1, 2), [f.heading[2], f.next[1][2][0], f.next[1][2][1], f.next[1][2][2]]);
    }
}
