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

/// Reusable buffer for the angular sort of e2 (so that deciding allocates nothing per stage).
#[derive(Clone, Debug, Default)]
pub struct GapScratch {
    sights: Vec<(f64, f64)>,
}

/// e2: the unit bisector of the largest angular gap between the lines of sight from the
/// evader to the pursuers (see docs/paper-notes.md for why this is the lines of sight
/// x_i - x_e and not the paper's x_e - x_i). Equal gaps go to the one bounded by the longer
/// line of sight; with one pursuer the gap is the full turn and e2 is pure evasion.
pub fn gap_direction(evader: Vec2, pursuers: &[Vec2], scratch: &mut GapScratch) -> Vec2 {
    let sights = &mut scratch.sights;
    sights.clear();
    sights.extend(pursuers.iter().map(|p| {
        let d = p - evader;
        (d.y.atan2(d.x), d.norm_squared())
    }));
    if sights.is_empty() {
        return Vec2::zeros();
    }
    sights.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let n = sights.len();
    let mut best_start = 0.0;
    let mut best_gap = f64::NEG_INFINITY;
    let mut best_reach = f64::NEG_INFINITY;
    for k in 0..n {
        let (start, start_d2) = sights[k];
        let (end, end_d2) = if k + 1 < n { sights[k + 1] } else { (sights[0].0 + TAU, sights[0].1) };
        let gap = end - start;
        let reach = start_d2.max(end_d2);
        let wider = gap > best_gap + GAP_TIE_TOLERANCE;
        let tied = (gap - best_gap).abs() <= GAP_TIE_TOLERANCE;
        if wider || (tied && reach > best_reach) {
            best_gap = gap;
            best_start = start;
            best_reach = reach;
        }
    }
    let angle = best_start + 0.5 * best_gap;
    Vec2::new(angle.cos(), angle.sin())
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
    let nearest = pursuers[nearest_pursuer(evader, pursuers)];
    let flee = unit_or_zero(evader - nearest);
    let gap = gap_direction(evader, pursuers, scratch);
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
