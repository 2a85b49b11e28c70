//! Pursuer group strategies: relay pursuit (p1) and all-pursue (p2).

use serde::{Deserialize, Serialize};

use super::geometry::{unit_or_zero, Vec2};
use super::params::Game;
use super::time_metrics::phi_c;

/// The pursuer group's action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PursuitPolicy {
    /// p1: only the pursuer with the least min-max time to capture moves, straight at the
    /// evader; the others stand still.
    #[default]
    Relay,
    /// p2: every pursuer heads straight at the evader.
    AllPursue,
}

impl PursuitPolicy {
    /// The two actions in row order of the 2 x 4 games (p1, p2).
    pub const ACTIONS: [PursuitPolicy; 2] = [PursuitPolicy::Relay, PursuitPolicy::AllPursue];

    pub fn as_str(self) -> &'static str {
        match self {
            PursuitPolicy::Relay => "relay",
            PursuitPolicy::AllPursue => "all_pursue",
        }
    }
}

impl std::str::FromStr for PursuitPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "relay" | "p1" => Ok(PursuitPolicy::Relay),
            "all_pursue" | "all-pursue" | "all" | "p2" => Ok(PursuitPolicy::AllPursue),
            _ => Err(format!("unknown pursuit policy '{s}' (expected relay or all_pursue)")),
        }
    }
}

/// Index of the relay's active pursuer: least phi_c (clamped to T_f); among pursuers whose
/// clamped times tie (typically all of them at T_f when no pursuer is faster than the evader)
/// the nearest one, then the lowest index.
pub fn active_pursuer(game: &Game, evader: Vec2, pursuers: &[Vec2]) -> usize {
    let mut best = 0;
    let mut best_key = (f64::INFINITY, f64::INFINITY);
    for (i, (&p, &speed)) in pursuers.iter().zip(game.pursuer_speeds()).enumerate() {
        let t = phi_c(evader, p, game.evader_speed(), speed, game.capture_radius()).clamped(game.max_time());
        let key = (t, (evader - p).norm_squared());
        if key < best_key {
            best_key = key;
            best = i;
        }
    }
    best
}

/// Unit input of a pursuer heading straight at the evader.
#[inline]
pub fn heading_at(evader: Vec2, pursuer: Vec2) -> Vec2 {
    unit_or_zero(evader - pursuer)
}

/// Fill `inputs` with every pursuer's input under `policy`.
pub fn pursuer_inputs(game: &Game, policy: PursuitPolicy, evader: Vec2, pursuers: &[Vec2], inputs: &mut Vec<Vec2>) {
    inputs.clear();
    match policy {
        PursuitPolicy::Relay => {
            let active = active_pursuer(game, evader, pursuers);
            inputs.extend(pursuers.iter().enumerate().map(|(i, &p)| {
                if i == active {
                    heading_at(evader, p)
                } else {
                    Vec2::zeros()
                }
            }));
        }
        PursuitPolicy::AllPursue => inputs.extend(pursuers.iter().map(|&p| heading_at(evader, p))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::params::GameSpec;

    #[test]
    fn relay_moves_only_the_quickest_pursuer() {
        let game = GameSpec { pursuers: 3, ..GameSpec::paper_training() }.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let pursuers = [Vec2::new(0.9, 0.5), Vec2::new(0.5, 0.6), Vec2::new(0.0, 0.0)];
        let mut inputs = Vec::new();
        pursuer_inputs(&game, PursuitPolicy::Relay, evader, &pursuers, &mut inputs);
        assert_eq!(inputs[0], Vec2::zeros());
        assert!((inputs[1] - Vec2::new(0.0, -1.0)).norm() < 1e-15);
        assert_eq!(inputs[2], Vec2::zeros());
        pursuer_inputs(&game, PursuitPolicy::AllPursue, evader, &pursuers, &mut inputs);
        assert!(inputs.iter().all(|u| (u.norm() - 1.0).abs() < 1e-15));
        assert!((inputs[0] - Vec2::new(-1.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn relay_accounts_for_speed() {
        // Equal-speed pursuers never catch a fleeing evader (phi_c = T_f); a faster one does.
        let spec = GameSpec { pursuers: 2, pursuer_speeds: Some(vec![1.0, 2.0]), ..GameSpec::paper_training() };
        let game = spec.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let pursuers = [Vec2::new(0.6, 0.5), Vec2::new(0.0, 0.5)];
        assert_eq!(active_pursuer(&game, evader, &pursuers), 1);
    }

    #[test]
    fn relay_breaks_ties_at_the_time_bound_by_distance() {
        // Equal speeds: no pursuer can catch a fleeing evader, so phi_c ties at T_f for all.
        let game = GameSpec { pursuers: 3, ..GameSpec::paper_training() }.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let pursuers = [Vec2::new(0.0, 0.0), Vec2::new(0.9, 0.9), Vec2::new(0.5, 0.3)];
        assert_eq!(active_pursuer(&game, evader, &pursuers), 2);
    }

    #[test]
    fn policy_names_parse() {
        assert_eq!("relay".parse::<PursuitPolicy>().unwrap(), PursuitPolicy::Relay);
        assert_eq!("all_pursue".parse::<PursuitPolicy>().unwrap(), PursuitPolicy::AllPursue);
        assert!("swarm".parse::<PursuitPolicy>().is_err());
    }
}
