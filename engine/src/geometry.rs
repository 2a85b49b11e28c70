//! Plane geometry shared by the whole engine.

/// A point or a direction in the plane.
pub type Vec2 = nalgebra::Vector2<f64>;

/// The unit vector along `v`, or the zero vector when `v` has no direction.
///
/// Zero is the paper's "no input" control, so a degenerate direction (coincident players)
/// becomes "stand still" instead of a NaN.
#[inline]
pub fn unit_or_zero(v: Vec2) -> Vec2 {
    let norm = v.norm();
    if norm > 0.0 && norm.is_finite() {
        v / norm
    } else {
        Vec2::zeros()
    }
}

/// Cosine of the angle between a unit direction `u` and the vector `v` (0 when `v` is zero).
#[inline]
pub fn cos_to(u: Vec2, v: Vec2) -> f64 {
    let norm = v.norm();
    if norm > 0.0 {
        u.dot(&v) / norm
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_or_zero_normalises_and_handles_zero() {
        let u = unit_or_zero(Vec2::new(3.0, 4.0));
        assert!((u.norm() - 1.0).abs() < 1e-15);
        assert_eq!(unit_or_zero(Vec2::zeros()), Vec2::zeros());
    }

    #[test]
    fn cos_to_is_the_cosine() {
        assert!((cos_to(Vec2::new(1.0, 0.0), Vec2::new(2.0, 2.0)) - 0.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(cos_to(Vec2::new(1.0, 0.0), Vec2::zeros()), 0.0);
    }
}
