//! The proportional cluster-space control law: `C_dot_cmd = C_dot_des + Kp (C_des - C)`.

use super::error::{MathResult, positive};
use super::pose::{ClusterSpacePose, ClusterSpaceVelocity};

/// Proportional gains per cluster variable, 1/s, in the order of [`ClusterSpacePose`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct ProportionalGains {
    /// Gain on the centroid x error, 1/s.
    pub xc: f64,
    /// Gain on the centroid y error, 1/s.
    pub yc: f64,
    /// Gain on the half-separation error, 1/s.
    pub d: f64,
    /// Gain on the cluster heading error, 1/s.
    pub theta_c: f64,
    /// Gain on robot 1's relative yaw error, 1/s.
    pub phi1: f64,
    /// Gain on robot 2's relative yaw error, 1/s.
    pub phi2: f64,
}

impl ProportionalGains {
    /// The same gain, 1/s, on every cluster variable.
    pub fn uniform(gain_per_s: f64) -> Self {
        Self {
            xc: gain_per_s,
            yc: gain_per_s,
            d: gain_per_s,
            theta_c: gain_per_s,
            phi1: gain_per_s,
            phi2: gain_per_s,
        }
    }

    fn as_array(&self) -> [f64; 6] {
        [self.xc, self.yc, self.d, self.theta_c, self.phi1, self.phi2]
    }
}

/// Largest commanded magnitude per cluster variable (m/s or rad/s); `f64::INFINITY` for none.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct RateLimits(pub ClusterSpaceVelocity);

impl RateLimits {
    /// No saturation on any variable.
    pub fn none() -> Self {
        Self(ClusterSpaceVelocity::from_vector(
            &nalgebra::Vector6::repeat(f64::INFINITY),
        ))
    }
}

const GAIN_NAMES: [&str; 6] = [
    "proportional gain Kp for xc (1/s)",
    "proportional gain Kp for yc (1/s)",
    "proportional gain Kp for d (1/s)",
    "proportional gain Kp for theta_c (1/s)",
    "proportional gain Kp for phi1 (1/s)",
    "proportional gain Kp for phi2 (1/s)",
];

const LIMIT_NAMES: [&str; 6] = [
    "rate limit for xc (m/s)",
    "rate limit for yc (m/s)",
    "rate limit for d (m/s)",
    "rate limit for theta_c (rad/s)",
    "rate limit for phi1 (rad/s)",
    "rate limit for phi2 (rad/s)",
];

/// A proportional controller in cluster space with per-variable saturation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct ClusterController {
    /// Proportional gains, 1/s.
    pub gains: ProportionalGains,
    /// Saturation applied to each component of the command.
    pub limits: RateLimits,
}

impl ClusterController {
    /// Checks the gains (finite, >= 0) and limits (> 0, infinity allowed), naming the first
    /// one out of range.
    pub fn validate(&self) -> MathResult<()> {
        for (gain, name) in self.gains.as_array().into_iter().zip(GAIN_NAMES) {
            positive(name, gain, true)?;
        }
        for (limit, name) in self.limits.0.to_vector().iter().zip(LIMIT_NAMES) {
            if *limit != f64::INFINITY {
                positive(name, *limit, false)?;
            }
        }
        Ok(())
    }

    /// The cluster-space velocity command for `measured` tracking `desired` moving at
    /// `desired_rate`. Angle errors (theta_c, phi1, phi2) take the short way round; each
    /// component is then clamped to its limit.
    pub fn command(
        &self,
        desired: &ClusterSpacePose,
        desired_rate: &ClusterSpaceVelocity,
        measured: &ClusterSpacePose,
    ) -> MathResult<ClusterSpaceVelocity> {
        self.validate()?;
        desired.check_finite()?;
        desired_rate.check_finite()?;
        measured.check_finite()?;
        let error = desired.difference(measured);
        let rate = desired_rate.to_vector();
        let limits = self.limits.0.to_vector();
        let gains = self.gains.as_array();
        let command = nalgebra::Vector6::from_fn(|i, _| {
            (rate[i] + gains[i] * error[i]).clamp(-limits[i], limits[i])
        });
        Ok(command.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn controller(gain: f64) -> ClusterController {
        ClusterController {
            gains: ProportionalGains::uniform(gain),
            limits: RateLimits::none(),
        }
    }

    #[test]
    fn command_is_feedforward_plus_proportional_error() {
        let desired = ClusterSpacePose {
            xc: 2.0,
            d: 1.5,
            ..Default::default()
        };
        let measured = ClusterSpacePose {
            xc: 1.0,
            d: 1.0,
            ..Default::default()
        };
        let rate = ClusterSpaceVelocity {
            xc_dot: 0.1,
            ..Default::default()
        };
        let cmd = controller(0.5).command(&desired, &rate, &measured).unwrap();
        assert!((cmd.xc_dot - 0.6).abs() < 1e-15, "{cmd:?}");
        assert!((cmd.d_dot - 0.25).abs() < 1e-15, "{cmd:?}");
        assert_eq!(cmd.yc_dot, 0.0);
    }

    #[test]
    fn angle_errors_take_the_short_way_round() {
        let desired = ClusterSpacePose {
            theta_c: PI - 0.1,
            phi1: -PI + 0.05,
            ..Default::default()
        };
        let measured = ClusterSpacePose {
            theta_c: -PI + 0.1,
            phi1: PI - 0.05,
            ..Default::default()
        };
        let cmd = controller(1.0)
            .command(&desired, &ClusterSpaceVelocity::default(), &measured)
            .unwrap();
        assert!((cmd.theta_c_dot + 0.2).abs() < 1e-12, "{cmd:?}");
        assert!((cmd.phi1_dot - 0.1).abs() < 1e-12, "{cmd:?}");
    }

    #[test]
    fn each_variable_saturates_at_its_own_limit() {
        let mut c = controller(10.0);
        c.limits.0.xc_dot = 0.3;
        c.limits.0.theta_c_dot = 0.2;
        let desired = ClusterSpacePose {
            xc: -5.0,
            yc: 1.0,
            theta_c: 1.0,
            ..Default::default()
        };
        let cmd = c
            .command(
                &desired,
                &ClusterSpaceVelocity::default(),
                &ClusterSpacePose::default(),
            )
            .unwrap();
        assert_eq!(cmd.xc_dot, -0.3);
        assert_eq!(cmd.theta_c_dot, 0.2);
        assert_eq!(cmd.yc_dot, 10.0, "yc has no limit");
    }

    #[test]
    fn bad_gains_and_limits_are_errors() {
        let mut c = controller(1.0);
        c.gains.d = -1.0;
        let message = c.validate().unwrap_err().to_string();
        assert!(message.contains("Kp for d"), "{message}");
        let mut c = controller(1.0);
        c.limits.0.phi2_dot = 0.0;
        let message = c.validate().unwrap_err().to_string();
        assert!(message.contains("phi2"), "{message}");
        let nan_pose = ClusterSpacePose {
            yc: f64::NAN,
            ..Default::default()
        };
        assert!(
            controller(1.0)
                .command(&nan_pose, &ClusterSpaceVelocity::default(), &nan_pose)
                .is_err()
        );
    }
}
