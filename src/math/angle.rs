//! Angle wrapping, used wherever angles are compared or differenced.

use std::f64::consts::{PI, TAU};

/// Wraps an angle to (-pi, pi] rad. NaN stays NaN.
///
/// ```
/// use clusterspace::math::wrap_angle;
/// use std::f64::consts::PI;
/// assert_eq!(wrap_angle(-PI), PI);
/// assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// ```
pub fn wrap_angle(angle_rad: f64) -> f64 {
    // In-range angles are returned exactly: rem_euclid would round a tiny negative to TAU.
    if angle_rad > -PI && angle_rad <= PI {
        return angle_rad;
    }
    let wrapped = angle_rad.rem_euclid(TAU);
    if wrapped > PI { wrapped - TAU } else { wrapped }
}

/// The signed angle from `from_rad` to `to_rad`, wrapped to (-pi, pi] rad.
pub fn angle_difference(to_rad: f64, from_rad: f64) -> f64 {
    wrap_angle(to_rad - from_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_the_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(0.0), 0.0);
        assert_eq!(wrap_angle(-1e-20), -1e-20);
        assert!((wrap_angle(TAU + 0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-TAU - 0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_angle(7.0 * PI) - PI).abs() < 1e-12);
        for k in -50..50 {
            let a = f64::from(k) * 0.77;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "wrap_angle({a}) = {w} left (-pi, pi]");
            assert!(((w - a) / TAU - ((w - a) / TAU).round()).abs() < 1e-9);
        }
    }

    #[test]
    fn wrap_propagates_nan() {
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn difference_takes_the_short_way_round() {
        let d = angle_difference(-PI + 0.1, PI - 0.1);
        assert!((d - 0.2).abs() < 1e-12, "got {d}");
        let d = angle_difference(PI - 0.1, -PI + 0.1);
        assert!((d + 0.2).abs() < 1e-12, "got {d}");
    }
}
