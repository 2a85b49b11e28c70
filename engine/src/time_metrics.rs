//! Time metrics of the reach-avoid game (paper eq. "toc").
//!
//! All capture-type metrics are the least positive root phi of
//!
//! ```text
//! (ve^2 - vp^2) phi^2 + 2 (<r, ve u_e> - ell vp) phi + <r, r> - ell^2 = 0,   r = x_e - x_i,
//! ```
//!
//! i.e. the first time at which a pursuer running straight at the interception point comes
//! within `ell` of an evader that runs along `u_e` at full speed.

use super::geometry::{unit_or_zero, Vec2};

/// When (if ever) a pursuer can capture the evader.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CaptureTime {
    /// The evader is already within the capture radius.
    Captured,
    /// Capture happens after this many time units (> 0).
    At(f64),
    /// No positive root: the pursuer cannot capture an evader that keeps this heading.
    Never,
}

impl CaptureTime {
    /// The paper's bounded reading: capture time in `[0, time_bound]`, `Never` becomes the bound.
    #[inline]
    pub fn clamped(self, time_bound: f64) -> f64 {
        match self {
            CaptureTime::Captured => 0.0,
            CaptureTime::At(t) => t.min(time_bound),
            CaptureTime::Never => time_bound,
        }
    }
}

/// Least positive root of the capture equation for relative position `r = x_e - x_i`, evader
/// speed `ve` along the unit direction `u_e` (or zero: standing still), pursuer speed `vp`,
/// capture radius `ell`.
#[inline]
pub fn time_to_capture(r: Vec2, u_e: Vec2, evader_speed: f64, pursuer_speed: f64, ell: f64) -> CaptureTime {
    let c = r.norm_squared() - ell * ell;
    if c <= 0.0 {
        return CaptureTime::Captured;
    }
    if u_e.x == 0.0 && u_e.y == 0.0 {
        // A zero input means the evader stands still: the pursuer runs the distance.
        return CaptureTime::At((r.norm() - ell) / pursuer_speed);
    }
    let ve = evader_speed;
    let vp = pursuer_speed;
    let along = r.dot(&u_e);
    let across = r.x * u_e.y - r.y * u_e.x;
    // a = ve^2 - vp^2 as a product, exact in sign and accurate when the speeds are close.
    let a = (ve - vp) * (ve + vp);
    // Half the linear coefficient.
    let b = ve * along - ell * vp;
    // The discriminant b^2 - a c, rewritten with |u_e| = 1 as (ve ell - vp <r,u>)^2 - a (r x u)^2:
    // a sum of squares when the pursuer is at least as fast (a <= 0), and a factored
    // difference of squares otherwise, so it never subtracts two large nearly equal numbers.
    let x = ve * ell - vp * along;
    let disc = if a <= 0.0 {
        x * x - a * across * across
    } else {
        let y = a.sqrt() * across.abs();
        (x.abs() - y) * (x.abs() + y)
    };
    if disc < 0.0 {
        return CaptureTime::Never;
    }
    let sqrt_disc = disc.sqrt();
    // Both roots are (-b +- sqrt_disc)/a, with product c/a. Pick the algebraic form of the
    // least positive root that never subtracts nearly equal numbers.
    let t = if b <= 0.0 {
        // -b + sqrt_disc > 0 unless b = 0 and disc = 0 (then a c = 0 with c > 0: a = 0, b = 0,
        // the evader keeps its distance forever).
        let den = sqrt_disc - b;
        if den <= 0.0 {
            return CaptureTime::Never;
        }
        c / den
    } else if a < 0.0 {
        // b > 0: the evader opens the gap, but a faster pursuer still closes it.
        -(b + sqrt_disc) / a
    } else {
        return CaptureTime::Never;
    };
    if t.is_finite() && t > 0.0 {
        CaptureTime::At(t)
    } else {
        CaptureTime::Never
    }
}

/// phi_c: min-max time to capture, the evader fleeing straight away from the pursuer.
///
/// With u_e = r/|r| the capture equation factors: the least positive root is the tail chase
/// (|r| - ell)/(vp - ve), and there is none unless the pursuer is faster.
#[inline]
pub fn phi_c(evader: Vec2, pursuer: Vec2, evader_speed: f64, pursuer_speed: f64, ell: f64) -> CaptureTime {
    phi_c_at_distance((evader - pursuer).norm(), evader_speed, pursuer_speed, ell)
}

/// phi_c of a pursuer at `distance` from the evader.
#[inline]
pub fn phi_c_at_distance(distance: f64, evader_speed: f64, pursuer_speed: f64, ell: f64) -> CaptureTime {
    if distance <= ell {
        CaptureTime::Captured
    } else if pursuer_speed > evader_speed {
        CaptureTime::At((distance - ell) / (pursuer_speed - evader_speed))
    } else {
        CaptureTime::Never
    }
}

/// phi_a: time to capture when the evader holds the fixed heading `u_e`.
#[inline]
pub fn phi_a(evader: Vec2, pursuer: Vec2, u_e: Vec2, evader_speed: f64, pursuer_speed: f64, ell: f64) -> CaptureTime {
    time_to_capture(evader - pursuer, u_e, evader_speed, pursuer_speed, ell)
}

/// A lower bound of every capture time at `distance`: the gap closes at most at ve + vp.
#[inline]
pub fn capture_time_lower_bound(distance: f64, evader_speed: f64, pursuer_speed: f64, ell: f64) -> f64 {
    if distance <= ell {
        0.0
    } else {
        (distance - ell) / (evader_speed + pursuer_speed)
    }
}

/// phi_s: time to intercept when the evader heads straight for the target.
#[inline]
pub fn phi_s(
    evader: Vec2,
    pursuer: Vec2,
    target: Vec2,
    evader_speed: f64,
    pursuer_speed: f64,
    ell: f64,
) -> CaptureTime {
    phi_a(evader, pursuer, unit_or_zero(target - evader), evader_speed, pursuer_speed, ell)
}

/// phi_T: time for the evader to reach the target, ignoring the pursuers.
#[inline]
pub fn phi_t(evader: Vec2, target: Vec2, evader_speed: f64) -> f64 {
    (target - evader).norm() / evader_speed
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const ELL: f64 = 0.01;

    fn at(t: CaptureTime) -> f64 {
        match t {
            CaptureTime::At(t) => t,
            other => panic!("expected a capture time, got {other:?}"),
        }
    }

    #[test]
    fn equal_speeds_running_at_the_pursuer_meet_halfway() {
        // Evader at the origin, pursuer one unit east, evader runs east: closing speed 2,
        // the gap to close is 1 - ell, and the linear equation gives (1 - ell^2) / (2 (1 + ell)).
        let t = at(phi_a(Vec2::zeros(), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0), 1.0, 1.0, ELL));
        assert!((t - 0.9999 / 2.02).abs() < 1e-15, "{t}");
    }

    #[test]
    fn equal_speeds_running_away_is_never_captured() {
        let t = phi_c(Vec2::zeros(), Vec2::new(1.0, 0.0), 1.0, 1.0, ELL);
        assert_eq!(t, CaptureTime::Never);
    }

    #[test]
    fn faster_pursuer_catches_a_fleeing_evader() {
        // Fleeing straight away: gap closes at vp - ve while the radius grows the reach:
        // |r| + ve t = ell + vp t  =>  t = (|r| - ell) / (vp - ve).
        let t = at(phi_c(Vec2::zeros(), Vec2::new(2.0, 0.0), 0.9, 1.0, ELL));
        assert!((t - (2.0 - ELL) / 0.1).abs() < 1e-9, "{t}");
    }

    #[test]
    fn faster_evader_escapes_when_fleeing() {
        assert_eq!(phi_c(Vec2::zeros(), Vec2::new(1.0, 0.0), 1.5, 1.0, ELL), CaptureTime::Never);
    }

    #[test]
    fn faster_evader_running_at_the_pursuer_is_caught() {
        // |r| - ve t = ell + vp t => t = (|r| - ell)/(ve + vp).
        let t = at(phi_a(Vec2::zeros(), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0), 1.5, 1.0, ELL));
        assert!((t - 0.99 / 2.5).abs() < 1e-12, "{t}");
    }

    #[test]
    fn coincident_and_inside_radius_is_captured() {
        assert_eq!(phi_c(Vec2::new(1.0, 1.0), Vec2::new(1.0, 1.0), 1.0, 1.0, ELL), CaptureTime::Captured);
        assert_eq!(phi_c(Vec2::new(1.0, 1.0), Vec2::new(1.005, 1.0), 1.0, 1.0, ELL), CaptureTime::Captured);
    }

    #[test]
    fn a_standing_evader_is_caught_at_distance_over_speed() {
        let t = at(time_to_capture(Vec2::new(3.0, 4.0), Vec2::zeros(), 0.9, 1.0, ELL));
        assert!((t - 4.99).abs() < 1e-12, "{t}");
    }

    #[test]
    fn clamping_bounds_the_time() {
        assert_eq!(CaptureTime::Never.clamped(5.0), 5.0);
        assert_eq!(CaptureTime::Captured.clamped(5.0), 0.0);
        assert_eq!(CaptureTime::At(7.0).clamped(5.0), 5.0);
        assert_eq!(CaptureTime::At(2.0).clamped(5.0), 2.0);
    }

    #[test]
    fn grazing_discriminant_is_accurate() {
        // A faster evader crossing in front of the pursuer so that it only just touches the
        // capture circle: the tangent case, where the discriminant vanishes.
        let ve = 2.0;
        let vp = 1.0;
        let r = Vec2::new(-1.0, 0.0);
        // Sweep the heading; capture must be monotone in "how directly" the evader runs in.
        let mut last = None;
        for k in 0..200 {
            let angle = 0.01 * k as f64;
            let u = Vec2::new(angle.cos(), angle.sin());
            let t = time_to_capture(r, u, ve, vp, ELL);
            if let CaptureTime::At(t) = t {
                assert!(t.is_finite() && t > 0.0);
                if let Some(prev) = last {
                    assert!(t >= prev - 1e-12, "capture time should grow as the heading turns away");
                }
                last = Some(t);
            }
        }
    }

    proptest! {
        /// The closed form of phi_c is the least root of the general equation.
        #[test]
        fn phi_c_closed_form_matches_the_quadratic(
            rx in -10.0f64..10.0, ry in -10.0f64..10.0, ve in 0.1f64..2.0, vp in 0.1f64..2.0,
        ) {
            let (e, p) = (Vec2::new(rx, ry), Vec2::zeros());
            let general = time_to_capture(e - p, unit_or_zero(e - p), ve, vp, ELL);
            match (phi_c(e, p, ve, vp, ELL), general) {
                (CaptureTime::At(a), CaptureTime::At(b)) => prop_assert!((a - b).abs() <= 1e-9 * (1.0 + a), "{a} vs {b}"),
                (a, b) => prop_assert_eq!(a, b),
            }
        }

        /// The returned time really is a root: the pursuer's reach equals the evader's distance.
        #[test]
        fn returned_time_solves_the_interception_geometry(
            rx in -10.0f64..10.0, ry in -10.0f64..10.0, angle in 0.0f64..std::f64::consts::TAU,
            ve in 0.1f64..2.0, vp in 0.1f64..2.0,
        ) {
            let r = Vec2::new(rx, ry);
            let u = Vec2::new(angle.cos(), angle.sin());
            if let CaptureTime::At(t) = time_to_capture(r, u, ve, vp, ELL) {
                let distance = (r + u * (ve * t)).norm();
                let reach = ELL + vp * t;
                prop_assert!((distance - reach).abs() <= 1e-9 * (1.0 + reach), "{distance} vs {reach}");
                // Least root: just before t the evader is still out of reach.
                let before = 0.999 * t;
                prop_assert!((r + u * (ve * before)).norm() >= ELL + vp * before - 1e-9 * (1.0 + reach));
            }
        }

        #[test]
        fn never_means_the_evader_stays_out_of_reach(
            rx in -10.0f64..10.0, ry in -10.0f64..10.0, angle in 0.0f64..std::f64::consts::TAU,
            ve in 0.1f64..2.0, vp in 0.1f64..2.0,
        ) {
            let r = Vec2::new(rx, ry);
            let u = Vec2::new(angle.cos(), angle.sin());
            if time_to_capture(r, u, ve, vp, ELL) == CaptureTime::Never {
                for k in 1..200 {
                    let t = k as f64 * 0.5;
                    prop_assert!((r + u * (ve * t)).norm() > ELL + vp * t - 1e-9 * (1.0 + t));
                }
            }
        }
    }
}
