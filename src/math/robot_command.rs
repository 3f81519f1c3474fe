//! From the inverse Jacobian's robot-space velocities to each chassis's body-frame
//! command.
//!
//! - Omniwheel robots take the world velocity and yaw rate directly, rotated into the
//!   body frame.
//! - Differential-drive robots cannot follow an arbitrary planar velocity. They use the
//!   point-offset mapping (feedback linearisation): the point P a distance l ahead of the
//!   axle moves with `P_dot = v e + l omega e_perp`, so asking P to move with the desired
//!   velocity u gives `v = u . e`, `omega = (u . e_perp) / l`, with e the heading. The
//!   heading then follows the motion: the cluster controls (xc, yc, d, theta_c) only, and
//!   phi1, phi2 are left free, as in the paper's IV.A.

use nalgebra::Vector2;

use super::wheels::BodyVelocity;

/// A world-frame vector in the frame of a body heading `heading_rad` (x forward, y left).
pub fn world_to_body(v: Vector2<f64>, heading_rad: f64) -> Vector2<f64> {
    let (s, c) = heading_rad.sin_cos();
    Vector2::new(c * v.x + s * v.y, -s * v.x + c * v.y)
}

/// Body-frame command for a holonomic robot heading `heading_rad` asked to move with
/// world velocity `velocity_m_s` and turn at `yaw_rate_rad_s`.
pub fn holonomic_command(
    velocity_m_s: Vector2<f64>,
    yaw_rate_rad_s: f64,
    heading_rad: f64,
) -> BodyVelocity {
    let body = world_to_body(velocity_m_s, heading_rad);
    BodyVelocity {
        forward_m_s: body.x,
        lateral_m_s: body.y,
        yaw_rate_rad_s,
    }
}

/// Body-frame command for a differential drive heading `heading_rad` whose point
/// `offset_m` ahead is to move with world velocity `velocity_m_s` (point-offset mapping).
pub fn point_offset_command(
    velocity_m_s: Vector2<f64>,
    heading_rad: f64,
    offset_m: f64,
) -> BodyVelocity {
    let body = world_to_body(velocity_m_s, heading_rad);
    BodyVelocity {
        forward_m_s: body.x,
        lateral_m_s: 0.0,
        yaw_rate_rad_s: body.y / offset_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holonomic_command_rotates_into_the_body_frame() {
        let cmd = holonomic_command(Vector2::new(0.0, 1.0), 0.3, std::f64::consts::FRAC_PI_2);
        assert!((cmd.forward_m_s - 1.0).abs() < 1e-12 && cmd.lateral_m_s.abs() < 1e-12);
        assert_eq!(cmd.yaw_rate_rad_s, 0.3);
    }

    #[test]
    fn point_offset_drives_ahead_and_turns_towards_a_sideways_demand() {
        let ahead = point_offset_command(Vector2::new(0.5, 0.0), 0.0, 0.2);
        assert_eq!((ahead.forward_m_s, ahead.yaw_rate_rad_s), (0.5, 0.0));
        let left = point_offset_command(Vector2::new(0.0, 0.1), 0.0, 0.2);
        assert_eq!(left.forward_m_s, 0.0);
        assert!(
            (left.yaw_rate_rad_s - 0.5).abs() < 1e-12,
            "turns left: {left:?}"
        );
        // The offset point's velocity is exactly the demand.
        let heading = 0.7f64;
        let u = Vector2::new(0.3, -0.2);
        let cmd = point_offset_command(u, heading, 0.25);
        let e = Vector2::new(heading.cos(), heading.sin());
        let e_perp = Vector2::new(-heading.sin(), heading.cos());
        let p_dot = e * cmd.forward_m_s + e_perp * (0.25 * cmd.yaw_rate_rad_s);
        assert!((p_dot - u).norm() < 1e-12);
    }
}
