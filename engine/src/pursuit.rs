//! Pursuer group strategies: relay pursuit (p1) and all-pursue (p2), the paper's two pursuer
//! actions, and two intercepting readings of eq. (purstrat) for evaluations.

use super::geometry::{unit_or_zero, Vec2};
use super::params::Game;
use super::time_metrics::{phi_a, phi_c, CaptureTime};

/// The pursuer group's action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum PursuitPolicy {
    /// p1: only the pursuer with the least min-max time to capture moves, straight at the
    /// evader; the others stand still.
    #[default]
    Relay,
    /// p2: every pursuer heads straight at the evader.
    AllPursue,
    /// Relay by the least capture time phi_a for the evader's observed heading (the direction
    /// of its last step); the active pursuer heads for the predicted capture point
    /// x_e + v_e phi_a u_e (one reading of the paper's r_cd). Plain relay at stage 0 and
    /// whenever no pursuer can capture on that heading.
    RelayIntercept,
    /// Every pursuer heads for its own predicted capture point on the evader's observed
    /// heading (straight at the evader when it has none).
    AllIntercept,
}

crate::named_enum!(PursuitPolicy, "pursuit policy", { Relay => "relay" | "p1", AllPursue => "all_pursue" | "all-pursue" | "all" | "p2", RelayIntercept => "relay_intercept" | "relay-intercept", AllIntercept => "all_intercept" | "all-intercept" });

impl PursuitPolicy {
    /// The two actions in row order of the 2 x 4 games (p1, p2).
    pub const ACTIONS: [PursuitPolicy; 2] = [PursuitPolicy::Relay, PursuitPolicy::AllPursue];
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

/// The predicted capture point of pursuer `index` on the evader's heading `u_e`, and when.
fn capture_point(game: &Game, evader: Vec2, pursuer: Vec2, speed: f64, u_e: Vec2) -> Option<(f64, Vec2)> {
    match phi_a(evader, pursuer, u_e, game.evader_speed(), speed, game.capture_radius()) {
        CaptureTime::At(t) => Some((t, evader + u_e * (game.evader_speed() * t))),
        CaptureTime::Captured => Some((0.0, evader)),
        CaptureTime::Never => None,
    }
}

/// Fill `inputs` with every pursuer's input under `policy`. `evader_heading` is the unit
/// direction of the evader's last step (zero at stage 0); only the intercepting laws use it.
pub fn pursuer_inputs(
    game: &Game,
    policy: PursuitPolicy,
    evader: Vec2,
    evader_heading: Vec2,
    pursuers: &[Vec2],
    inputs: &mut Vec<Vec2>,
) {
    inputs.clear();
    let has_heading = evader_heading.x != 0.0 || evader_heading.y != 0.0;
    match policy {
        PursuitPolicy::Relay => relay_inputs(game, evader, pursuers, inputs),
        PursuitPolicy::AllPursue => inputs.extend(pursuers.iter().map(|&p| heading_at(evader, p))),
        PursuitPolicy::RelayIntercept if has_heading => {
            let mut best: Option<(f64, usize, Vec2)> = None;
            for (i, (&p, &speed)) in pursuers.iter().zip(game.pursuer_speeds()).enumerate() {
                if let Some((t, point)) = capture_point(game, evader, p, speed, evader_heading) {
                    if best.is_none_or(|(bt, _, _)| t < bt) {
                        best = Some((t, i, point));
                    }
                }
            }
            match best {
                Some((_, active, point)) => inputs.extend(pursuers.iter().enumerate().map(|(i, &p)| {
                    if i == active {
                        unit_or_zero(point - p)
                    } else {
                        Vec2::zeros()
                    }
                })),
                None => relay_inputs(game, evader, pursuers, inputs),
            }
        }
        PursuitPolicy::RelayIntercept => relay_inputs(game, evader, pursuers, inputs),
        PursuitPolicy::AllIntercept => inputs.extend(pursuers.iter().zip(game.pursuer_speeds()).map(|(&p, &speed)| {
            match capture_point(game, evader, p, speed, evader_heading).filter(|_| has_heading) {
                Some((_, point)) => unit_or_zero(point - p),
                None => heading_at(evader, p),
            }
        })),
    }
}

fn relay_inputs(game: &Game, evader: Vec2, pursuers: &[Vec2], inputs: &mut Vec<Vec2>) {
    let active = active_pursuer(game, evader, pursuers);
    inputs.extend(
        pursuers.iter().enumerate().map(|(i, &p)| if i == active { heading_at(evader, p) } else { Vec2::zeros() }),
    );
}

/// Whether some pursuer reaches the target no later than the evader
/// (|x_T - x_i| / v_i <= |x_T - x_e| / v_e): a pursuer that goes there and waits wins, so such
/// a game is lost against pursuers that play well.
pub fn target_dominated(game: &Game, evader: Vec2, pursuers: &[Vec2], target: Vec2) -> bool {
    let evader_time = (target - evader).norm() / game.evader_speed();
    pursuers.iter().zip(game.pursuer_speeds()).any(|(&p, &speed)| (target - p).norm() / speed <= evader_time)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::GameSpec;

    #[test]
    fn relay_moves_only_the_quickest_pursuer() {
        let game = GameSpec { pursuers: 3, ..GameSpec::paper_training() }.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let pursuers = [Vec2::new(0.9, 0.5), Vec2::new(0.5, 0.6), Vec2::new(0.0, 0.0)];
        let mut inputs = Vec::new();
        pursuer_inputs(&game, PursuitPolicy::Relay, evader, Vec2::zeros(), &pursuers, &mut inputs);
        assert_eq!(inputs[0], Vec2::zeros());
        assert!((inputs[1] - Vec2::new(0.0, -1.0)).norm() < 1e-15);
        assert_eq!(inputs[2], Vec2::zeros());
        pursuer_inputs(&game, PursuitPolicy::AllPursue, evader, Vec2::zeros(), &pursuers, &mut inputs);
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
    fn intercepting_pursuers_lead_the_evader() {
        let game = GameSpec { pursuers: 2, pursuer_speed: 2.0, ..GameSpec::paper_training() }.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let north = Vec2::new(0.0, 1.0);
        // Pursuer 0 is due east, pursuer 1 far to the south-west.
        let pursuers = [Vec2::new(0.8, 0.5), Vec2::new(0.0, 0.0)];
        let mut inputs = Vec::new();
        pursuer_inputs(&game, PursuitPolicy::RelayIntercept, evader, north, &pursuers, &mut inputs);
        assert_eq!(inputs[1], Vec2::zeros());
        // The active pursuer heads north-west, ahead of the evader, not straight west.
        assert!(inputs[0].x < 0.0 && inputs[0].y > 0.0, "{:?}", inputs[0]);
        // The point it aims at is where the capture equation says they meet.
        let t = match phi_a(evader, pursuers[0], north, 1.0, 2.0, 0.01) {
            CaptureTime::At(t) => t,
            other => panic!("{other:?}"),
        };
        let point = evader + north * t;
        assert!((inputs[0] - unit_or_zero(point - pursuers[0])).norm() < 1e-15);
        // At stage 0 (no heading) it is plain relay.
        pursuer_inputs(&game, PursuitPolicy::RelayIntercept, evader, Vec2::zeros(), &pursuers, &mut inputs);
        assert!((inputs[0] - Vec2::new(-1.0, 0.0)).norm() < 1e-15);
        pursuer_inputs(&game, PursuitPolicy::AllIntercept, evader, north, &pursuers, &mut inputs);
        assert!(inputs.iter().all(|u| (u.norm() - 1.0).abs() < 1e-12));
        assert!(inputs[1].y > inputs[1].x, "pursuer 1 leads northwards: {:?}", inputs[1]);
    }

    #[test]
    fn intercept_without_a_capture_falls_back_to_relay() {
        // Equal speeds and the evader running straight away: no capture point exists.
        let game = GameSpec { pursuers: 2, ..GameSpec::paper_training() }.build().unwrap();
        let evader = Vec2::new(0.5, 0.5);
        let pursuers = [Vec2::new(0.4, 0.5), Vec2::new(0.0, 0.0)];
        let east = Vec2::new(1.0, 0.0);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        pursuer_inputs(&game, PursuitPolicy::RelayIntercept, evader, east, &pursuers, &mut a);
        pursuer_inputs(&game, PursuitPolicy::Relay, evader, east, &pursuers, &mut b);
        assert_eq!(a, b);
    }

    #[test]
    fn target_domination_compares_arrival_times() {
        let game = GameSpec { pursuers: 1, evader_speed: 0.5, ..GameSpec::paper_training() }.build().unwrap();
        let target = Vec2::new(1.0, 0.0);
        // Evader 0.5 away at speed 0.5 (1 time unit); pursuer 1.0 away at speed 1: a tie counts.
        assert!(target_dominated(&game, Vec2::new(0.5, 0.0), &[Vec2::new(0.0, 0.0)], target));
        assert!(!target_dominated(&game, Vec2::new(0.6, 0.0), &[Vec2::new(0.0, 0.0)], target));
    }

    #[test]
    fn policy_names_parse() {
        assert_eq!("relay".parse::<PursuitPolicy>().unwrap(), PursuitPolicy::Relay);
        assert_eq!("all_pursue".parse::<PursuitPolicy>().unwrap(), PursuitPolicy::AllPursue);
        for law in PursuitPolicy::ALL {
            assert_eq!(law.as_str().parse::<PursuitPolicy>().unwrap(), law);
            assert_eq!(serde_json::to_value(law).unwrap(), law.as_str());
        }
        assert!("swarm".parse::<PursuitPolicy>().is_err());
    }
}
