//! Algorithm 2's stage reward and the value of a stage game under the evader's equilibrium
//! strategy: what the learner's update and the trainer's log both read.

use crate::dynamics::Outcome;

/// The terminal part g of the reward: +1 on reaching the target, -1 on capture, decided in
/// position space.
pub fn terminal_reward(outcome: Option<Outcome>) -> f64 {
    match outcome {
        Some(Outcome::Reached) => 1.0,
        Some(Outcome::Captured) => -1.0,
        // An invalid game has no outcome in position space.
        Some(Outcome::Timeout | Outcome::Invalid) | None => 0.0,
    }
}

/// R = H(e) + (psi'_3 - psi_3) + g.
pub fn reward(heading: f64, next_psi_s: f64, psi_s: f64, outcome: Option<Outcome>) -> f64 {
    heading + (next_psi_s - psi_s) + terminal_reward(outcome)
}

/// V(psi) = min_i row_i(M) pi_e: the value the evader's equilibrium strategy guarantees.
pub(crate) fn stage_value(m: &[[f64; 4]; 2], pi_e: &[f64; 4]) -> f64 {
    let row = |r: &[f64; 4]| r.iter().zip(pi_e).map(|(a, b)| a * b).sum::<f64>();
    row(&m[0]).min(row(&m[1]))
}
