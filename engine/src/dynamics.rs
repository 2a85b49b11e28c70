//! Discrete-time single-integrator dynamics and the termination rule (paper section II).

use super::geometry::Vec2;
use super::params::{CaptureCheck, Game};

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    /// A pursuer came within the capture radius (this wins a tie with reaching the target).
    Captured,
    /// The evader came within the target radius uncaptured.
    Reached,
    /// Neither happened before the time bound.
    Timeout,
    /// The evader's policy gave no decision (an ONNX network's output was not finite): the
    /// game ended there, and counts apart from the game's own outcomes.
    Invalid,
}

impl Outcome {
    /// The outcomes of the game itself, which its pictures and paired tests are of.
    pub const OF_THE_GAME: [Outcome; 3] = [Outcome::Captured, Outcome::Reached, Outcome::Timeout];
}

crate::named_enum!(Outcome, "outcome", {
    Captured => "captured", Reached => "reached", Timeout => "timeout", Invalid => "invalid"
});

/// How a step ended the game: the outcome, and when, as a fraction of the step in (0, 1]
/// (1 for the sampled check and for a timeout).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepEnd {
    pub outcome: Outcome,
    pub fraction: f64,
}

/// The first tau in [0, 1] at which |r0 + tau w| <= radius, for a relative position r0 that
/// moves by w over the step; `None` if it stays outside. The root of the quadratic is taken
/// in the form c / (sqrt(D) - b), which never subtracts nearly equal numbers, on lengths
/// scaled to the start distance, so that no square overflows or underflows.
fn first_entry(r0: Vec2, w: Vec2, radius: f64) -> Option<f64> {
    let scale = r0.norm();
    if scale <= radius {
        return Some(0.0);
    }
    let (r0, w, radius) = (r0 / scale, w / scale, radius / scale);
    let r2 = radius * radius;
    let c = r0.norm_squared() - r2;
    if c <= 0.0 {
        return Some(0.0);
    }
    let ends_inside = (r0 + w).norm_squared() <= r2;
    let b = r0.dot(&w);
    let a = w.norm_squared();
    let discriminant = b * b - a * c;
    let root = (b < 0.0 && discriminant >= 0.0).then(|| c / (discriminant.sqrt() - b)).filter(|&t| t <= 1.0);
    // The end point decides when rounding puts the root a hair past the step.
    match (root, ends_inside) {
        (Some(t), _) => Some(t),
        (None, true) => Some(1.0),
        (None, false) => None,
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

    /// One step of x(k+1) = x(k) + v dt u(k) (inputs are unit or zero vectors), and whether
    /// it ended the game. With the continuous check, capture and arrival are found anywhere
    /// along the step (both players move in straight lines), the earlier one wins (capture on
    /// a tie), and the players stop where it happened.
    pub fn step(&mut self, game: &Game, evader_input: Vec2, pursuer_inputs: &[Vec2]) -> Option<StepEnd> {
        debug_assert_eq!(pursuer_inputs.len(), self.pursuers.len());
        let dt = game.dt();
        // In a walled arena a move ends at the wall (the square is convex, so the straight
        // line to the bounded end stays inside, and the continuous check holds along it).
        let evader_move = game.arena_move(self.evader, evader_input * (game.evader_speed() * dt));
        let speeds = game.pursuer_speeds();
        let pursuer_move = |i: usize, p: Vec2| game.arena_move(p, pursuer_inputs[i] * (speeds[i] * dt));
        let end = match game.capture_check() {
            CaptureCheck::Sampled => {
                self.evader += evader_move;
                for (i, p) in self.pursuers.iter_mut().enumerate() {
                    *p += pursuer_move(i, *p);
                }
                self.stage += 1;
                return self.outcome(game).map(|outcome| StepEnd { outcome, fraction: 1.0 });
            }
            CaptureCheck::Continuous => {
                let ell = game.capture_radius();
                let capture = self
                    .pursuers
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &p)| first_entry(self.evader - p, evader_move - pursuer_move(i, p), ell))
                    .reduce(f64::min);
                let arrival = first_entry(self.evader - self.target, evader_move, game.target_radius());
                match (capture, arrival) {
                    (Some(c), Some(a)) if a < c => Some(StepEnd { outcome: Outcome::Reached, fraction: a }),
                    (Some(c), _) => Some(StepEnd { outcome: Outcome::Captured, fraction: c }),
                    (None, Some(a)) => Some(StepEnd { outcome: Outcome::Reached, fraction: a }),
                    (None, None) => None,
                }
            }
        };
        // A whole step moves by exactly v dt u, as the sampled check does.
        let fraction = end.map_or(1.0, |e| e.fraction);
        self.evader += evader_move * fraction;
        for (i, p) in self.pursuers.iter_mut().enumerate() {
            *p += pursuer_move(i, *p) * fraction;
        }
        self.stage += 1;
        end.or_else(|| {
            (self.stage >= game.max_stages()).then_some(StepEnd { outcome: Outcome::Timeout, fraction: 1.0 })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::GameSpec;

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
        for k in 0..3 {
            assert_eq!(s.outcome(&game), None);
            let end = s.step(&game, Vec2::new(0.0, 1.0), &[Vec2::new(-1.0, 0.0)]);
            assert_eq!(end.is_some(), k == 2);
        }
        assert!((s.evader - Vec2::new(0.0, 0.015)).norm() < 1e-15);
        assert!((s.pursuers[0] - Vec2::new(0.97, 0.0)).norm() < 1e-15);
        assert_eq!(s.outcome(&game), Some(Outcome::Timeout));
        assert!((s.time(&game) - 0.03).abs() < 1e-15);
    }

    #[test]
    fn walls_stop_players_at_the_square_and_let_them_slide_along_it() {
        use crate::params::Arena;
        let spec = GameSpec { pursuers: 1, ..GameSpec::paper_training() };
        let walled = GameSpec { arena: Arena::Walled, ..spec.clone() }.build().unwrap();
        let open = spec.build().unwrap();
        let diagonal = Vec2::new(1.0, 1.0).normalize();
        for sampled in [false, true] {
            let check = if sampled { CaptureCheck::Sampled } else { CaptureCheck::Continuous };
            let walled = GameSpec { capture_check: check, ..walled.spec().clone() }.build().unwrap();
            let mut s = state((0.995, 0.5), &[(0.002, 0.3)], (0.2, 0.9));
            assert_eq!(s.step(&walled, diagonal, &[Vec2::new(-1.0, 0.0)]), None);
            // Pushed into the wall x = 1, the evader slides along it; the pursuer stops at x = 0.
            assert_eq!(s.evader.x, 1.0);
            assert!((s.evader.y - (0.5 + 0.01 * diagonal.y)).abs() < 1e-15, "{:?}", s.evader);
            assert_eq!(s.pursuers[0], Vec2::new(0.0, 0.3));
            for _ in 0..300 {
                let end = s.step(&walled, Vec2::new(1.0, 0.0), &[Vec2::new(-1.0, -1.0).normalize()]);
                assert!([s.evader, s.pursuers[0]]
                    .iter()
                    .all(|p| (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y)));
                if end.is_some() {
                    break;
                }
            }
        }
        // The open plane lets them leave, and its moves are the plain v dt u, bit for bit.
        let mut s = state((0.995, 0.5), &[(0.002, 0.3)], (0.2, 0.9));
        s.step(&open, diagonal, &[Vec2::new(-1.0, 0.0)]);
        assert_eq!(s.evader, Vec2::new(0.995, 0.5) + diagonal * 0.01);
        assert!(s.pursuers[0].x < 0.0);
    }

    #[test]
    fn a_fast_pursuer_cannot_step_past_the_evader() {
        // The pursuer moves 1.0 per step straight through an evader 0.5 ahead.
        let spec = GameSpec { pursuers: 1, pursuer_speed: 100.0, evader_speed: 0.1, ..GameSpec::paper_training() };
        let mut s = state((0.5, 0.0), &[(0.0, 0.0)], (5.0, 5.0));
        let sampled = GameSpec { capture_check: CaptureCheck::Sampled, ..spec.clone() }.build().unwrap();
        let mut t = s.clone();
        assert_eq!(t.step(&sampled, Vec2::zeros(), &[Vec2::new(1.0, 0.0)]), None, "sampled: it stepped past");
        let game = spec.build().unwrap();
        let end = s.step(&game, Vec2::zeros(), &[Vec2::new(1.0, 0.0)]).unwrap();
        assert_eq!(end.outcome, Outcome::Captured);
        // It touches the capture disk when it has run 0.5 - ell = 0.49 of its 1.0.
        assert!((end.fraction - 0.49).abs() < 1e-12, "{end:?}");
        assert!(((s.pursuers[0] - s.evader).norm() - 0.01).abs() < 1e-12);
        assert_eq!(s.stage, 1);
    }

    #[test]
    fn arrival_is_found_mid_step_and_the_earlier_event_wins() {
        let spec = GameSpec { pursuers: 1, evader_speed: 50.0, ..GameSpec::paper_training() };
        let game = spec.build().unwrap();
        // The evader crosses the target (0.3 ahead) in its 0.5 step; the pursuer is far.
        let mut s = state((0.0, 0.0), &[(0.0, 3.0)], (0.3, 0.0));
        let end = s.step(&game, Vec2::new(1.0, 0.0), &[Vec2::zeros()]).unwrap();
        assert_eq!(end.outcome, Outcome::Reached);
        assert!((end.fraction - 0.29 / 0.5).abs() < 1e-12, "{end:?}");
        // A pursuer waiting just past the target: the evader reaches the target first.
        let mut s = state((0.0, 0.0), &[(0.35, 0.0)], (0.3, 0.0));
        assert_eq!(s.step(&game, Vec2::new(1.0, 0.0), &[Vec2::zeros()]).unwrap().outcome, Outcome::Reached);
        // One waiting before it: captured first.
        let mut s = state((0.0, 0.0), &[(0.2, 0.0)], (0.3, 0.0));
        assert_eq!(s.step(&game, Vec2::new(1.0, 0.0), &[Vec2::zeros()]).unwrap().outcome, Outcome::Captured);
    }

    #[test]
    fn first_entry_is_exact_and_never_nan() {
        // Head-on at relative speed 1 from distance 1 with radius 0.25: tau = 0.75.
        assert_eq!(first_entry(Vec2::new(1.0, 0.0), Vec2::new(-1.0, 0.0), 0.25), Some(0.75));
        // Moving apart, standing still, or passing wide.
        assert_eq!(first_entry(Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0), 0.25), None);
        assert_eq!(first_entry(Vec2::new(1.0, 0.0), Vec2::zeros(), 0.25), None);
        assert_eq!(first_entry(Vec2::new(1.0, 1.0), Vec2::new(-2.0, 0.0), 0.25), None);
        // Huge and tiny magnitudes stay finite.
        for scale in [1e-150, 1e-8, 1.0, 1e8, 1e150] {
            let t = first_entry(Vec2::new(scale, 0.0), Vec2::new(-2.0 * scale, 0.0), 0.5 * scale).unwrap();
            assert!((t - 0.25).abs() < 1e-12, "{scale}: {t}");
        }
    }

    #[test]
    fn outcome_parses() {
        for o in Outcome::ALL {
            assert_eq!(o.as_str().parse::<Outcome>().unwrap(), o);
        }
        assert!("won".parse::<Outcome>().is_err());
    }
}
