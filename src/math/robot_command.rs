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
//! - Near rest that mapping does not bring the robot's position (its body origin) to a
//!   target: the mapping moves P, not the origin, and as the demand shrinks so does the
//!   turn, so the origin stops short of a target beside it; where the origin is off the
//!   axle by b (the AmigoBot's centre of mass, 19.5 mm behind it) it settles on a circle
//!   of radius about sqrt(b l) round the target (6 cm for the AmigoBot at l = 0.2 m),
//!   turning for ever. [`settling_command`] steers the origin itself there: it is a point
//!   off the axle, moving with `v e - b omega e_perp`, so `v = u . e`,
//!   `omega = -(u . e_perp) / b` move it with exactly u; on a chassis whose axle is at the
//!   origin, the heading turns towards the demand at a gain above the controller's.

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

/// Where a differential drive's axle is off its body origin by less than this, m, the
/// origin cannot be steered by turning, and [`settling_command`] turns towards the demand
/// instead.
pub const MIN_STEERABLE_AXLE_OFFSET_M: f64 = 0.005;

/// How a differential drive settles on a target ([`settling_command`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settling {
    /// Below this demanded speed, m/s, the robot steers its body origin itself.
    pub below_speed_m_s: f64,
    /// How far the drive axle is ahead of the body origin, m (negative behind).
    pub axle_ahead_m: f64,
    /// For an axle at the origin, the heading's gain towards the demand, 1/s: above the
    /// controller's gain, so that the heading turns faster than the robot closes on its
    /// target.
    pub heading_gain_per_s: f64,
}

/// Body-frame command for a differential drive heading `heading_rad` whose body origin
/// is to move with world velocity `velocity_m_s`: the point-offset mapping with look-ahead
/// `offset_m` while the demand is at least `settling.below_speed_m_s`, and below it the
/// origin steered exactly (or, with the axle at the origin, the heading turned towards the
/// demand), so that the robot arrives where the controller sends it.
pub fn settling_command(
    velocity_m_s: Vector2<f64>,
    heading_rad: f64,
    offset_m: f64,
    settling: &Settling,
) -> BodyVelocity {
    let body = world_to_body(velocity_m_s, heading_rad);
    let speed = body.norm();
    if speed >= settling.below_speed_m_s {
        return point_offset_command(velocity_m_s, heading_rad, offset_m);
    }
    let yaw_rate_rad_s = if settling.axle_ahead_m.abs() >= MIN_STEERABLE_AXLE_OFFSET_M {
        -body.y / settling.axle_ahead_m
    } else if speed > 0.0 {
        settling.heading_gain_per_s * body.y / speed
    } else {
        0.0
    };
    BodyVelocity {
        forward_m_s: body.x,
        lateral_m_s: 0.0,
        yaw_rate_rad_s,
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

    const AMIGOBOT_LIKE: Settling = Settling {
        below_speed_m_s: 0.05,
        axle_ahead_m: 0.0195,
        heading_gain_per_s: 1.0,
    };

    #[test]
    fn settling_is_the_point_offset_mapping_above_its_speed() {
        let fast = Vector2::new(0.3, -0.2);
        assert_eq!(
            settling_command(fast, 0.7, 0.2, &AMIGOBOT_LIKE),
            point_offset_command(fast, 0.7, 0.2)
        );
    }

    #[test]
    fn settling_moves_an_origin_off_the_axle_with_exactly_the_demand() {
        let (heading, b) = (0.7f64, AMIGOBOT_LIKE.axle_ahead_m);
        let u = Vector2::new(0.01, 0.02);
        let cmd = settling_command(u, heading, 0.2, &AMIGOBOT_LIKE);
        let e = Vector2::new(heading.cos(), heading.sin());
        let e_perp = Vector2::new(-heading.sin(), heading.cos());
        let origin_dot = e * cmd.forward_m_s - e_perp * (b * cmd.yaw_rate_rad_s);
        assert!((origin_dot - u).norm() < 1e-12, "{origin_dot:?}");
    }

    #[test]
    fn settling_turns_an_axle_at_the_origin_towards_the_demand() {
        let on_axle = Settling {
            axle_ahead_m: 0.0,
            ..AMIGOBOT_LIKE
        };
        let beta = 30f64.to_radians();
        let u = 0.01 * Vector2::new(beta.cos(), beta.sin());
        let cmd = settling_command(u, 0.0, 0.2, &on_axle);
        assert!((cmd.yaw_rate_rad_s - beta.sin()).abs() < 1e-12, "{cmd:?}");
        let still = settling_command(Vector2::zeros(), 0.3, 0.2, &on_axle);
        assert_eq!(still, BodyVelocity::default());
    }

    /// A unicycle whose origin, `axle_ahead_m` behind its axle, is driven to the world's
    /// origin by `u = 0.5 (target - origin)` through `command` at 4 Hz, from 8 cm off
    /// with the target to its side: its distance from the target after 300 s.
    fn distance_left_after_regulating(
        axle_ahead_m: f64,
        command: impl Fn(Vector2<f64>, f64) -> BodyVelocity,
    ) -> f64 {
        let dt = 0.01;
        let (mut origin, mut heading) = (Vector2::new(-0.02, -0.08), 0.0f64);
        let mut cmd = BodyVelocity::default();
        for step in 0..30_000 {
            if step % 25 == 0 {
                cmd = command(-0.5 * origin, heading);
            }
            let (e, e_perp) = (
                Vector2::new(heading.cos(), heading.sin()),
                Vector2::new(-heading.sin(), heading.cos()),
            );
            origin += dt * (cmd.forward_m_s * e - axle_ahead_m * cmd.yaw_rate_rad_s * e_perp);
            heading += dt * cmd.yaw_rate_rad_s;
        }
        origin.norm()
    }

    #[test]
    fn an_origin_behind_the_axle_arrives_when_settling_instead_of_circling() {
        let b = AMIGOBOT_LIKE.axle_ahead_m;
        let pure = distance_left_after_regulating(b, |u, h| point_offset_command(u, h, 0.2));
        let settled =
            distance_left_after_regulating(b, |u, h| settling_command(u, h, 0.2, &AMIGOBOT_LIKE));
        assert!(pure > 0.05, "the point-offset mapping circles {pure} m off");
        assert!(settled < 1e-6, "settling arrives: {settled} m off");
    }

    #[test]
    fn an_origin_on_the_axle_arrives_when_settling_instead_of_stopping_short() {
        let on_axle = Settling {
            axle_ahead_m: 0.0,
            ..AMIGOBOT_LIKE
        };
        let pure = distance_left_after_regulating(0.0, |u, h| point_offset_command(u, h, 0.2));
        let settled =
            distance_left_after_regulating(0.0, |u, h| settling_command(u, h, 0.2, &on_axle));
        assert!(pure > 0.01, "the point-offset mapping stops {pure} m short");
        assert!(settled < 1e-6, "settling arrives: {settled} m off");
    }
}
