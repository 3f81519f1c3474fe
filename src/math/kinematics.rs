//! Position and velocity kinematics of the two-robot cluster (paper appendix), in the
//! conventions of `docs/conventions.md`: theta_c, theta_i and phi_i all grow clockwise, so
//! `phi_i = theta_i - theta_c` is robot i's yaw in the cluster frame and a rigid rotation
//! of the pair leaves it unchanged.

use nalgebra::Matrix6;

use super::angle::wrap_angle;
use super::error::{MathError, MathResult};
use super::pose::{ClusterSpacePose, ClusterSpaceVelocity, RobotSpacePose, RobotSpaceVelocity};

/// Smallest half-separation, m, at which the forward Jacobian is evaluated; below it the
/// robots are taken to coincide and [`MathError::SingularSeparation`] is returned.
pub const MIN_HALF_SEPARATION_M: f64 = 1e-9;

/// Forward position kinematics: C from R, as in the appendix.
///
/// `theta_c = atan2(x1 - x2, y1 - y2)` (from +y, clockwise positive) and
/// `phi_i = theta_i - theta_c` (the paper's clockwise yaws: `-(psi_i + theta_c)` for a
/// heading psi_i counter-clockwise from +x); angles are wrapped to (-pi, pi]. At d = 0 the position kinematics stay defined (theta_c = 0 by atan2's
/// convention) but the Jacobian does not: see [`forward_jacobian`].
///
/// ```
/// use clusterspace::math::{forward_kinematics, RobotSpacePose};
/// // Robot 1 at (1, 0), robot 2 at (-1, 0): theta_c = +90 deg, d = 1 m.
/// let r = RobotSpacePose { x1: 1.0, x2: -1.0, ..Default::default() };
/// let c = forward_kinematics(&r).unwrap();
/// assert!((c.theta_c - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
/// assert_eq!(c.d, 1.0);
/// ```
pub fn forward_kinematics(r: &RobotSpacePose) -> MathResult<ClusterSpacePose> {
    r.check_finite()?;
    let dx = r.x1 - r.x2;
    let dy = r.y1 - r.y2;
    let theta_c = wrap_angle(dx.atan2(dy));
    Ok(ClusterSpacePose {
        xc: 0.5 * (r.x1 + r.x2),
        yc: 0.5 * (r.y1 + r.y2),
        d: 0.5 * dx.hypot(dy),
        theta_c,
        phi1: wrap_angle(r.theta1 - theta_c),
        phi2: wrap_angle(r.theta2 - theta_c),
    })
}

/// Inverse position kinematics: R from C.
///
/// `x1 = xc + d sin(theta_c)`, `y1 = yc + d cos(theta_c)`, robot 2 mirrored through the
/// centroid, `theta_i = phi_i + theta_c` wrapped to (-pi, pi].
pub fn inverse_kinematics(c: &ClusterSpacePose) -> MathResult<RobotSpacePose> {
    c.check_finite()?;
    let (sin_c, cos_c) = c.theta_c.sin_cos();
    Ok(RobotSpacePose {
        x1: c.xc + c.d * sin_c,
        x2: c.xc - c.d * sin_c,
        y1: c.yc + c.d * cos_c,
        y2: c.yc - c.d * cos_c,
        theta1: wrap_angle(c.phi1 + c.theta_c),
        theta2: wrap_angle(c.phi2 + c.theta_c),
    })
}

/// The inverse Jacobian of the appendix: `R_dot = J^-1(C) C_dot`.
///
/// Defined everywhere, d = 0 included.
pub fn inverse_jacobian(c: &ClusterSpacePose) -> MathResult<Matrix6<f64>> {
    c.check_finite()?;
    let (s, k) = c.theta_c.sin_cos();
    let d = c.d;
    #[rustfmt::skip]
    let j_inv = Matrix6::new(
        1.0, 0.0,  s,  d * k, 0.0, 0.0,
        1.0, 0.0, -s, -d * k, 0.0, 0.0,
        0.0, 1.0,  k, -d * s, 0.0, 0.0,
        0.0, 1.0, -k,  d * s, 0.0, 0.0,
        0.0, 0.0, 0.0,   1.0, 1.0, 0.0,
        0.0, 0.0, 0.0,   1.0, 0.0, 1.0,
    );
    Ok(j_inv)
}

/// The forward Jacobian: `C_dot = J(C) R_dot`, the exact inverse of [`inverse_jacobian`].
///
/// Singular at d = 0 (theta_c_dot divides by 2d): returns
/// [`MathError::SingularSeparation`] when `|d| <= MIN_HALF_SEPARATION_M`.
pub fn forward_jacobian(c: &ClusterSpacePose) -> MathResult<Matrix6<f64>> {
    c.check_finite()?;
    if c.d.abs() <= MIN_HALF_SEPARATION_M {
        return Err(MathError::SingularSeparation {
            d_m: c.d,
            min_m: MIN_HALF_SEPARATION_M,
        });
    }
    let (s, k) = c.theta_c.sin_cos();
    let (hs, hk) = (0.5 * s, 0.5 * k);
    let (ak, as_) = (k / (2.0 * c.d), s / (2.0 * c.d));
    #[rustfmt::skip]
    let j = Matrix6::new(
        0.5, 0.5, 0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.5, 0.5, 0.0, 0.0,
         hs, -hs,  hk, -hk, 0.0, 0.0,
         ak, -ak, -as_, as_, 0.0, 0.0,
        -ak,  ak,  as_, -as_, 1.0, 0.0,
        -ak,  ak,  as_, -as_, 0.0, 1.0,
    );
    Ok(j)
}

/// Robot velocities from cluster velocities at pose `c`, through [`inverse_jacobian`].
pub fn robot_space_velocity(
    c: &ClusterSpacePose,
    c_dot: &ClusterSpaceVelocity,
) -> MathResult<RobotSpaceVelocity> {
    c_dot.check_finite()?;
    Ok((inverse_jacobian(c)? * c_dot.to_vector()).into())
}

/// Cluster velocities from robot velocities at pose `c`, through [`forward_jacobian`].
pub fn cluster_space_velocity(
    c: &ClusterSpacePose,
    r_dot: &RobotSpaceVelocity,
) -> MathResult<ClusterSpaceVelocity> {
    r_dot.check_finite()?;
    Ok((forward_jacobian(c)? * r_dot.to_vector()).into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn theta_c_is_measured_from_plus_y_and_grows_clockwise() {
        // Robot 1 straight above robot 2: theta_c = 0.
        let above = RobotSpacePose {
            y1: 1.0,
            y2: -1.0,
            ..Default::default()
        };
        assert_eq!(forward_kinematics(&above).unwrap().theta_c, 0.0);
        // Robot 1 to the right (clockwise from +y by 90 deg): theta_c = +pi/2.
        let right = RobotSpacePose {
            x1: 1.0,
            x2: -1.0,
            ..Default::default()
        };
        assert!((forward_kinematics(&right).unwrap().theta_c - FRAC_PI_2).abs() < 1e-15);
        // Robot 1 below: theta_c = pi, not -pi.
        let below = RobotSpacePose {
            y1: -1.0,
            y2: 1.0,
            ..Default::default()
        };
        assert_eq!(forward_kinematics(&below).unwrap().theta_c, PI);
    }

    #[test]
    fn d_is_half_the_separation() {
        let r = RobotSpacePose {
            x1: 3.0,
            y1: 4.0,
            ..Default::default()
        };
        let c = forward_kinematics(&r).unwrap();
        assert_eq!(c.d, 2.5);
        assert_eq!((c.xc, c.yc), (1.5, 2.0));
    }

    #[test]
    fn phi_is_the_robots_yaw_in_the_cluster_frame() {
        // Robot 1 right of robot 2: theta_c = +90 deg. phi = 0 faces the cluster's
        // "forward", 90 deg clockwise of the line from robot 2 to robot 1: here -y.
        let positions = [
            nalgebra::Point2::new(1.0, 0.0),
            nalgebra::Point2::new(-1.0, 0.0),
        ];
        let facing_down = RobotSpacePose::from_headings(positions, [-FRAC_PI_2, -FRAC_PI_2]);
        let c = forward_kinematics(&facing_down).unwrap();
        assert!(c.phi1.abs() < 1e-15 && c.phi2.abs() < 1e-15, "{c:?}");
        // Facing +x (along robot 2 -> robot 1) is a quarter turn counter-clockwise of that:
        // phi = -90 deg in the paper's clockwise sense; facing -x is +90 deg.
        let apart = RobotSpacePose::from_headings(positions, [0.0, PI]);
        let c = forward_kinematics(&apart).unwrap();
        assert!((c.phi1 + FRAC_PI_2).abs() < 1e-15, "{c:?}");
        assert!((c.phi2 - FRAC_PI_2).abs() < 1e-15, "{c:?}");
        let back = inverse_kinematics(&c).unwrap().headings_rad();
        assert!(
            back[0].abs() < 1e-15 && (back[1] - PI).abs() < 1e-15,
            "{back:?}"
        );
    }

    #[test]
    fn forward_jacobian_refuses_coincident_robots() {
        let c = ClusterSpacePose::default();
        match forward_jacobian(&c) {
            Err(MathError::SingularSeparation { d_m, .. }) => assert_eq!(d_m, 0.0),
            other => panic!("expected SingularSeparation, got {other:?}"),
        }
        let near = ClusterSpacePose {
            d: 1e-10,
            ..Default::default()
        };
        assert!(forward_jacobian(&near).is_err());
        let message = cluster_space_velocity(&near, &RobotSpaceVelocity::default())
            .unwrap_err()
            .to_string();
        assert!(message.contains("singular"), "{message}");
    }

    #[test]
    fn nan_inputs_are_errors_not_panics() {
        let r = RobotSpacePose {
            y2: f64::NAN,
            ..Default::default()
        };
        let message = forward_kinematics(&r).unwrap_err().to_string();
        assert!(message.contains("robot-space pose field y2"), "{message}");
        let c = ClusterSpacePose {
            theta_c: f64::INFINITY,
            d: 1.0,
            ..Default::default()
        };
        assert!(inverse_kinematics(&c).is_err());
        assert!(inverse_jacobian(&c).is_err());
        assert!(forward_jacobian(&c).is_err());
        let good = ClusterSpacePose {
            d: 1.0,
            ..Default::default()
        };
        let bad_rate = ClusterSpaceVelocity {
            phi2_dot: f64::NAN,
            ..Default::default()
        };
        assert!(robot_space_velocity(&good, &bad_rate).is_err());
    }
}
