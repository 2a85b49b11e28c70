//! The evader's feature-based actions e1..e4 and their physical directions.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use super::geometry::{unit_or_zero, Vec2};

/// Two angular gaps closer than this (radians) are treated as equal for e2's tie rule.
pub const GAP_TIE_TOLERANCE: f64 = 1e-12;

/// The evader's discrete actions, in column order of the 2 x 4 games.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvaderAction {
    /// e1: pure evasion, straight away from the nearest pursuer.
    Flee,
    /// e2: collective evasion, along the bisector of the largest angular gap between the
    /// lines of sight to the pursuers.
    Gap,
    /// e3: straight at the target.
    Seek,
    /// e4: normal to e1, on the side with the larger component toward the target.
    Sidestep,
}

impl EvaderAction {
    pub const ALL: [EvaderAction; 4] =
        [EvaderAction::Flee, EvaderAction::Gap, EvaderAction::Seek, EvaderAction::Sidestep];

    pub fn index(self) -> usize {
        self as usize
    }
}

/// One line of sight from the evader, as e2 and the learning state use it.
#[derive(Clone, Copy, Debug)]
pub struct Sight {
    /// A key increasing with the polar angle over (-pi, pi] (a "diamond angle": no atan2).
    key: f64,
    unit: Vec2,
    pub distance_squared: f64,
    pub distance: f64,
    /// Index of the pursuer.
    pub pursuer: usize,
}

/// Reusable buffer for the angular sort of e2 (so that deciding allocates nothing per stage).
#[derive(Clone, Debug, Default)]
pub struct GapScratch {
    sights: Vec<Sight>,
}

impl GapScratch {
    /// The lines of sight of the last [`gap_direction`] call, in angular order.
    pub fn sights(&self) -> &[Sight] {
        &self.sights
    }
}

/// A key that increases with atan2(y, x) over (-pi, pi], from a division instead of an atan2.
#[inline]
fn angular_key(x: f64, y: f64) -> f64 {
    if y.is_sign_negative() {
        // (-pi, 0]: atan2(-0, x < 0) is -pi, the smallest angle.
        if x < 0.0 {
            2.0 - y / (-x - y) - 4.0
        } else {
            3.0 + x / (x - y) - 4.0
        }
    } else if x >= 0.0 {
        y / (x + y)
    } else {
        1.0 - x / (-x + y)
    }
}

/// e2: the unit bisector of the largest angular gap between the lines of sight from the
/// evader to the pursuers (see docs/paper-notes.md for why this is the lines of sight
/// x_i - x_e and not the paper's x_e - x_i). Equal gaps go to the one bounded by the longer
/// line of sight; with one pursuer the gap is the full turn and e2 is pure evasion.
///
/// Gaps are compared by 1 - cos (below a half turn) or 3 + cos (above), which is monotone in
/// the angle, so the common case needs no trigonometry; exact angles are computed only for the
/// gaps that tie with the widest under that coarse key.
pub fn gap_direction(evader: Vec2, pursuers: &[Vec2], scratch: &mut GapScratch) -> Vec2 {
    let sights = &mut scratch.sights;
    sights.clear();
    sights.extend(pursuers.iter().enumerate().map(|(pursuer, p)| {
        let v = p - evader;
        let distance_squared = v.norm_squared();
        let distance = distance_squared.sqrt();
        // A coincident pursuer has no direction; atan2(0, 0) = 0 puts it due east.
        let unit = if distance > 0.0 { v / distance } else { Vec2::new(1.0, 0.0) };
        let key = if distance > 0.0 { angular_key(v.x, v.y) } else { 0.0 };
        Sight { key, unit, distance_squared, distance, pursuer }
    }));
    match sights.len() {
        0 => return Vec2::zeros(),
        1 => return -sights[0].unit,
        _ => {}
    }
    // The pursuer index settles exact ties, so the order is fully determined.
    sights.sort_unstable_by(|a, b| {
        a.key.total_cmp(&b.key).then(a.distance_squared.total_cmp(&b.distance_squared)).then(a.pursuer.cmp(&b.pursuer))
    });
    let n = sights.len();
    let gap = |k: usize| {
        let (a, b) = (&sights[k], &sights[(k + 1) % n]);
        // Key distance: 2 is exactly a half turn (opposite directions differ by 2).
        let spread = if k + 1 < n { b.key - a.key } else { b.key + 4.0 - a.key };
        let cos = a.unit.dot(&b.unit);
        let coarse = if spread <= 2.0 { 1.0 - cos } else { 3.0 + cos };
        (coarse, spread, cos, a.unit.x * b.unit.y - a.unit.y * b.unit.x)
    };
    let (mut widest, mut widest_at, mut runner_up) = (f64::NEG_INFINITY, 0, f64::NEG_INFINITY);
    for k in 0..n {
        let coarse = gap(k).0;
        if coarse > widest {
            (runner_up, widest, widest_at) = (widest, coarse, k);
        } else if coarse > runner_up {
            runner_up = coarse;
        }
    }
    // The coarse key loses resolution near a half turn, so gaps within a generous margin of
    // the widest are compared by exact angle (and then by reach); usually there is just one.
    const COARSE_MARGIN: f64 = 1e-6;
    let mut best: Option<(usize, f64, f64)> = None;
    if runner_up < widest - COARSE_MARGIN {
        let (_, spread, _, _) = gap(widest_at);
        best = Some((widest_at, if spread <= 2.0 { 0.0 } else { TAU }, 0.0));
    } else {
        for k in 0..n {
            let (coarse, spread, cos, sin) = gap(k);
            if coarse < widest - COARSE_MARGIN {
                continue;
            }
            let mut angle = sin.atan2(cos);
            if angle < 0.0 || (angle == 0.0 && spread > 2.0) {
                angle += TAU;
            }
            let reach = sights[k].distance_squared.max(sights[(k + 1) % n].distance_squared);
            let better = match best {
                None => true,
                Some((_, best_angle, best_reach)) => {
                    angle > best_angle + GAP_TIE_TOLERANCE
                        || ((angle - best_angle).abs() <= GAP_TIE_TOLERANCE && reach > best_reach)
                }
            };
            if better {
                best = Some((k, angle, reach));
            }
        }
    }
    // `angle` is exact when candidates were compared, and otherwise only says which side of a
    // half turn the gap is on, which is all the bisector below needs.
    let (k, angle, _) = best.expect("the widest gap is a candidate");
    bisector(sights[k].unit, sights[(k + 1) % n].unit, angle)
}

/// The unit bisector of the gap from `a` counter-clockwise to `b`, which spans `angle`
/// (exactly, or only on the right side of a half turn), from whichever of a + b and b - a is
/// better conditioned.
#[inline]
fn bisector(a: Vec2, b: Vec2, angle: f64) -> Vec2 {
    let sum = a + b;
    let diff = b - a;
    if diff.norm_squared() >= sum.norm_squared() {
        // Rotating b - a clockwise by a right angle gives 2 sin(angle / 2) times the bisector.
        Vec2::new(diff.y, -diff.x).normalize()
    } else if angle < std::f64::consts::PI {
        sum.normalize()
    } else {
        -sum.normalize()
    }
}

/// Index of the pursuer nearest the evader (lowest index on ties).
pub fn nearest_pursuer(evader: Vec2, pursuers: &[Vec2]) -> usize {
    let mut best = 0;
    let mut best_d2 = f64::INFINITY;
    for (i, p) in pursuers.iter().enumerate() {
        let d2 = (p - evader).norm_squared();
        if d2 < best_d2 {
            best_d2 = d2;
            best = i;
        }
    }
    best
}

/// Unit directions of e1..e4 at one configuration, indexed by [`EvaderAction::index`].
pub fn action_directions(evader: Vec2, pursuers: &[Vec2], target: Vec2, scratch: &mut GapScratch) -> [Vec2; 4] {
    let gap = gap_direction(evader, pursuers, scratch);
    action_directions_with_gap(evader, pursuers, target, gap)
}

/// [`action_directions`] given e2 (`gap_direction` at the same positions), for a caller that
/// has it already.
pub fn action_directions_with_gap(evader: Vec2, pursuers: &[Vec2], target: Vec2, gap: Vec2) -> [Vec2; 4] {
    let nearest = pursuers[nearest_pursuer(evader, pursuers)];
    let flee = unit_or_zero(evader - nearest);
    let to_target = target - evader;
    let seek = unit_or_zero(to_target);
    let left = Vec2::new(-flee.y, flee.x);
    // Ties (the target straight ahead or behind) go to the counter-clockwise normal.
    let sidestep = if left.dot(&to_target) >= 0.0 { left } else { -left };
    [flee, gap, seek, sidestep]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: Vec2, b: Vec2) -> bool {
        (a - b).norm() < 1e-12
    }

    #[test]
    fn e2_matches_the_polar_angle_reference() {
        use crate::reference;
        let mut rng = crate::rng::stream(3, 0, crate::rng::Stream::Actions);
        let mut scratch = GapScratch::default();
        let mut coord = || rand::Rng::random::<f64>(&mut rng) * 10.0;
        for trial in 0..20_000 {
            let n = 1 + trial % 12;
            let evader = Vec2::new(coord(), coord());
            let mut pursuers: Vec<Vec2> = (0..n).map(|_| Vec2::new(coord(), coord())).collect();
            if trial % 7 == 0 {
                // Symmetric and collinear placements: exact ties and half turns.
                let r = 0.5 + coord() / 10.0;
                pursuers = (0..n)
                    .map(|k| {
                        let a = std::f64::consts::TAU * k as f64 / n as f64;
                        evader + Vec2::new(a.cos(), a.sin()) * r * (1.0 + (k % 2) as f64)
                    })
                    .collect();
            }
            let fast = gap_direction(evader, &pursuers, &mut scratch);
            let slow = reference::gap_direction(evader, &pursuers);
            assert!((fast - slow).norm() < 1e-9, "{pursuers:?} from {evader:?}: {fast:?} vs {slow:?}");
        }
    }

    #[test]
    fn e2_points_west_when_all_pursuers_are_east() {
        let evader = Vec2::new(0.0, 0.0);
        let pursuers = [Vec2::new(1.0, 0.2), Vec2::new(1.0, -0.2), Vec2::new(2.0, 0.0)];
        let u = gap_direction(evader, &pursuers, &mut GapScratch::default());
        assert!(close(u, Vec2::new(-1.0, 0.0)), "{u:?}");
    }

    #[test]
    fn e2_with_one_pursuer_is_pure_evasion() {
        let evader = Vec2::new(1.0, 1.0);
        let pursuers = [Vec2::new(1.0, 2.0)];
        let u = gap_direction(evader, &pursuers, &mut GapScratch::default());
        assert!(close(u, Vec2::new(0.0, -1.0)), "{u:?}");
    }

    #[test]
    fn e2_inside_the_hull_picks_the_widest_gap() {
        // Pursuers at 0, 90 and 180 degrees: the widest gap (180 degrees) is to the south.
        let evader = Vec2::zeros();
        let pursuers = [Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0), Vec2::new(-1.0, 0.0)];
        let u = gap_direction(evader, &pursuers, &mut GapScratch::default());
        assert!(close(u, Vec2::new(0.0, -1.0)), "{u:?}");
    }

    #[test]
    fn e2_equal_gaps_go_to_the_longer_line_of_sight() {
        // Four pursuers at the compass points; the north one is far, so one of the two gaps
        // it bounds wins, and the first of those in angular order (east-north) is chosen.
        let evader = Vec2::zeros();
        let pursuers = [Vec2::new(1.0, 0.0), Vec2::new(0.0, 3.0), Vec2::new(-1.0, 0.0), Vec2::new(0.0, -1.0)];
        let u = gap_direction(evader, &pursuers, &mut GapScratch::default());
        let expected = Vec2::new(1.0, 1.0).normalize();
        assert!(close(u, expected), "{u:?}");
        // Move the long sight to the south: the winning gap follows it (south-east comes first
        // in angular order from -pi).
        let pursuers = [Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0), Vec2::new(-1.0, 0.0), Vec2::new(0.0, -3.0)];
        let u = gap_direction(evader, &pursuers, &mut GapScratch::default());
        let expected = Vec2::new(1.0, -1.0).normalize();
        assert!(close(u, expected), "{u:?}");
    }

    #[test]
    fn e1_flees_the_nearest_and_e4_is_normal_toward_the_target() {
        let evader = Vec2::new(0.0, 0.0);
        let pursuers = [Vec2::new(5.0, 0.0), Vec2::new(1.0, 0.0)];
        let target = Vec2::new(0.0, -4.0);
        let [flee, _gap, seek, sidestep] = action_directions(evader, &pursuers, target, &mut GapScratch::default());
        assert!(close(flee, Vec2::new(-1.0, 0.0)));
        assert!(close(seek, Vec2::new(0.0, -1.0)));
        assert!(close(sidestep, Vec2::new(0.0, -1.0)), "{sidestep:?}");
        assert!(flee.dot(&sidestep).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn directions_are_unit_and_e4_perpendicular_to_e1(
            coords in proptest::collection::vec(-10.0f64..10.0, 2..22),
            ex in -10.0f64..10.0, ey in -10.0f64..10.0, tx in -10.0f64..10.0, ty in -10.0f64..10.0,
        ) {
            let pursuers: Vec<Vec2> = coords.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect();
            let evader = Vec2::new(ex, ey);
            let target = Vec2::new(tx, ty);
            let dirs = action_directions(evader, &pursuers, target, &mut GapScratch::default());
            for d in dirs {
                prop_assert!((d.norm() - 1.0).abs() < 1e-12);
            }
            prop_assert!(dirs[0].dot(&dirs[3]).abs() < 1e-12);
            prop_assert!(dirs[3].dot(&(target - evader)) >= -1e-12);
            // e2 points into a gap: no line of sight lies strictly inside the chosen half-gap
            // cone, i.e. e2 is at least as far (in angle) from every pursuer as half the gap.
            let min_sep = pursuers.iter().map(|p| {
                let d = (p - evader).normalize();
                d.dot(&dirs[1]).clamp(-1.0, 1.0).acos()
            }).fold(f64::INFINITY, f64::min);
            let mut angles: Vec<f64> = pursuers.iter().map(|p| { let d = p - evader; d.y.atan2(d.x) }).collect();
            angles.sort_by(f64::total_cmp);
            let mut widest: f64 = angles[0] + TAU - angles[angles.len() - 1];
            for w in angles.windows(2) { widest = widest.max(w[1] - w[0]); }
            prop_assert!((min_sep - widest / 2.0).abs() < 1e-6, "{min_sep} vs {}", widest / 2.0);
        }
    }
}
