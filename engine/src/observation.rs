//! The observation an agent outside the engine sees of a game, laid out once: the Python
//! environments write it, and a policy trained on it (an ONNX network, say) reads it in this
//! order. Everything is relative to the evader, so the vector does not change when the whole
//! game is translated.
//!
//! For N pursuers the vector has `3 N + 8` numbers:
//!
//! | index | name | meaning |
//! | --- | --- | --- |
//! | 0, 1 | `target_dx`, `target_dy` | target minus evader |
//! | 2 + 2i, 3 + 2i | `pursuer_i_dx`, `pursuer_i_dy` | pursuer i minus evader, for i = 0..N-1 in the game's order (the order never changes during a game) |
//! | 2N + 2 | `evader_speed` | v_e |
//! | 2N + 3 + i | `pursuer_i_speed` | v_i |
//! | 3N + 3 | `time_left` | T_f minus the current time k dt (the time bound is a part of the state) |
//! | 3N + 4 .. 3N + 7 | `psi_c`, `psi_a`, `psi_s`, `psi_t` | the paper's learning state psi |

use super::actions::GapScratch;
use super::dynamics::GameState;
use super::geometry::Vec2;
use super::learning_state::learning_state_and_gap;
use super::params::Game;

/// Numbers before the pursuers' positions (the target's relative position).
const TARGET: usize = 2;
/// Numbers after the speeds: the time left and psi.
const TAIL: usize = 1 + 4;

/// The observation's length for `pursuers` pursuers.
pub const fn observation_len(pursuers: usize) -> usize {
    TARGET + 2 * pursuers + 1 + pursuers + TAIL
}

/// Where psi starts in an observation of `pursuers` pursuers.
pub const fn psi_offset(pursuers: usize) -> usize {
    observation_len(pursuers) - 4
}

/// The name of every number of the observation, in order.
pub fn observation_fields(pursuers: usize) -> Vec<String> {
    let mut names = vec!["target_dx".to_string(), "target_dy".to_string()];
    for i in 0..pursuers {
        names.push(format!("pursuer_{i}_dx"));
        names.push(format!("pursuer_{i}_dy"));
    }
    names.push("evader_speed".into());
    names.extend((0..pursuers).map(|i| format!("pursuer_{i}_speed")));
    names.push("time_left".into());
    names.extend(["psi_c", "psi_a", "psi_s", "psi_t"].map(String::from));
    names
}

/// What writing an observation computed on the way that its caller may need again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observed {
    /// psi, which the paper's reward reads too.
    pub psi: [f64; 4],
    /// e2 at these positions (for `action_directions_with_gap`).
    pub gap: Vec2,
}

/// Write the observation of `state` into `out` (of [`observation_len`] numbers).
pub fn write_observation(game: &Game, state: &GameState, scratch: &mut GapScratch, out: &mut [f64]) -> Observed {
    let n = state.pursuers.len();
    assert_eq!(out.len(), observation_len(n), "an observation of {n} pursuers");
    let to_target = state.target - state.evader;
    out[0] = to_target.x;
    out[1] = to_target.y;
    for (i, p) in state.pursuers.iter().enumerate() {
        out[TARGET + 2 * i] = p.x - state.evader.x;
        out[TARGET + 2 * i + 1] = p.y - state.evader.y;
    }
    let speeds = TARGET + 2 * n;
    out[speeds] = game.evader_speed();
    out[speeds + 1..speeds + 1 + n].copy_from_slice(game.pursuer_speeds());
    out[speeds + 1 + n] = game.max_time() - state.time(game);
    let (psi, gap) = learning_state_and_gap(game, state.evader, &state.pursuers, state.target, scratch);
    out[psi_offset(n)..].copy_from_slice(&psi);
    Observed { psi, gap }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::InitialConditions;
    use crate::params::GameSpec;

    #[test]
    fn the_layout_names_every_number_and_holds_the_state() {
        let game = GameSpec { pursuers: 3, pursuer_speeds: Some(vec![1.0, 1.5, 2.0]), ..GameSpec::paper_table1() }
            .build()
            .unwrap();
        let init = InitialConditions::draw(&game, 3, 0);
        let mut state = init.to_state();
        state.stage = 10;
        let mut out = vec![f64::NAN; observation_len(3)];
        let Observed { psi, gap } = write_observation(&game, &state, &mut GapScratch::default(), &mut out);
        let mut scratch = GapScratch::default();
        assert_eq!(gap, crate::actions::gap_direction(state.evader, &state.pursuers, &mut scratch));
        let fields = observation_fields(3);
        assert_eq!((fields.len(), out.len()), (17, 17));
        let at = |name: &str| out[fields.iter().position(|f| f == name).unwrap()];
        assert_eq!(at("target_dx"), init.target[0] - init.evader[0]);
        assert_eq!(at("pursuer_2_dy"), init.pursuers[2][1] - init.evader[1]);
        assert_eq!((at("evader_speed"), at("pursuer_1_speed")), (0.9, 1.5));
        assert_eq!(at("time_left"), game.max_time() - 0.1);
        assert_eq!(&out[psi_offset(3)..], &psi);
        assert_eq!(at("psi_t"), psi[3]);
        assert!(out.iter().all(|v| v.is_finite()));
    }
}
