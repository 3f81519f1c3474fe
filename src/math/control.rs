//! The proportional cluster-space control law: `C_dot_cmd = C_dot_des + Kp (C_des - C)`,
//! for a cluster of any [`ClusterKind`].

use super::cluster_kind::{ClusterKind, ClusterVector};
use super::error::{MathError, MathResult, positive};

/// A proportional controller in cluster space with per-variable saturation, its gains
/// and limits in the order of its cluster kind's variables ([`ClusterKind::variables`]).
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct ClusterController {
    /// Proportional gain per cluster variable, 1/s.
    pub gains_per_s: Vec<f64>,
    /// Largest commanded magnitude per variable (m/s for lengths, rad/s for angles, 1/s
    /// for a scale); `f64::INFINITY` for none.
    pub rate_limits: Vec<f64>,
}

impl ClusterController {
    /// The same gain, 1/s, on every variable of `kind`, and no saturation.
    pub fn uniform(kind: &ClusterKind, gain_per_s: f64) -> Self {
        Self {
            gains_per_s: vec![gain_per_s; kind.dimension()],
            rate_limits: vec![f64::INFINITY; kind.dimension()],
        }
    }

    /// The largest gain, 1/s (0 with none): the fastest rate at which the law closes an
    /// error.
    pub fn largest_gain_per_s(&self) -> f64 {
        self.gains_per_s.iter().copied().fold(0.0, f64::max)
    }

    /// Checks there is a gain and a limit for each variable of `kind`, gains finite and
    /// >= 0, limits > 0 (infinity allowed), naming the first one out of range.
    pub fn validate(&self, kind: &ClusterKind) -> MathResult<()> {
        for (what, len) in [
            ("controller gains", self.gains_per_s.len()),
            ("controller rate limits", self.rate_limits.len()),
        ] {
            if len != kind.dimension() {
                return Err(MathError::WrongSize {
                    quantity: what,
                    kind: kind.name(),
                    found: len,
                    expected: kind.dimension(),
                });
            }
        }
        for gain in &self.gains_per_s {
            positive("proportional gain Kp (1/s)", *gain, true)?;
        }
        for limit in &self.rate_limits {
            if *limit != f64::INFINITY {
                positive("controller rate limit", *limit, false)?;
            }
        }
        Ok(())
    }

    /// The cluster-space velocity command for `measured` tracking `desired` moving at
    /// `desired_rate`. Angle errors (theta_c, phi_i, beta) take the short way round; each
    /// component is then clamped to its limit.
    pub fn command(
        &self,
        kind: &ClusterKind,
        desired: &ClusterVector,
        desired_rate: &ClusterVector,
        measured: &ClusterVector,
    ) -> MathResult<ClusterVector> {
        self.validate(kind)?;
        for (what, v) in [
            ("desired cluster state", desired),
            ("desired cluster rate", desired_rate),
            ("measured cluster state", measured),
        ] {
            if v.0.len() != kind.dimension() {
                return Err(MathError::WrongSize {
                    quantity: what,
                    kind: kind.name(),
                    found: v.0.len(),
                    expected: kind.dimension(),
                });
            }
            if !v.is_finite() {
                return Err(MathError::NonFinite {
                    quantity: what,
                    value: v
                        .0
                        .iter()
                        .copied()
                        .find(|x| !x.is_finite())
                        .unwrap_or(f64::NAN),
                });
            }
        }
        let error = kind.difference(desired, measured);
        Ok(ClusterVector(
            (0..kind.dimension())
                .map(|i| {
                    let limit = self.rate_limits[i];
                    (desired_rate[i] + self.gains_per_s[i] * error[i]).clamp(-limit, limit)
                })
                .collect(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::ClusterSpacePose;
    use std::f64::consts::PI;

    fn pair(xc: f64, d: f64, theta_c: f64, phi1: f64) -> ClusterVector {
        ClusterSpacePose {
            xc,
            d,
            theta_c,
            phi1,
            ..Default::default()
        }
        .into()
    }

    #[test]
    fn command_is_feedforward_plus_proportional_error() {
        let kind = ClusterKind::Pair;
        let mut rate = ClusterVector::zeros(6);
        rate[0] = 0.1;
        let cmd = ClusterController::uniform(&kind, 0.5)
            .command(
                &kind,
                &pair(2.0, 1.5, 0.0, 0.0),
                &rate,
                &pair(1.0, 1.0, 0.0, 0.0),
            )
            .unwrap();
        assert!((cmd[0] - 0.6).abs() < 1e-15, "{cmd:?}");
        assert!((cmd[2] - 0.25).abs() < 1e-15, "{cmd:?}");
        assert_eq!(cmd[1], 0.0);
    }

    #[test]
    fn angle_errors_take_the_short_way_round() {
        let kind = ClusterKind::Pair;
        let cmd = ClusterController::uniform(&kind, 1.0)
            .command(
                &kind,
                &pair(0.0, 1.0, PI - 0.1, -PI + 0.05),
                &ClusterVector::zeros(6),
                &pair(0.0, 1.0, -PI + 0.1, PI - 0.05),
            )
            .unwrap();
        assert!((cmd[3] + 0.2).abs() < 1e-12, "{cmd:?}");
        assert!((cmd[4] - 0.1).abs() < 1e-12, "{cmd:?}");
        // A triangle's beta is an angle too.
        let tri = ClusterKind::Triangle;
        let mut desired = ClusterVector::zeros(9);
        let mut measured = ClusterVector::zeros(9);
        desired[8] = PI - 0.1;
        measured[8] = -PI + 0.1;
        let cmd = ClusterController::uniform(&tri, 1.0)
            .command(&tri, &desired, &ClusterVector::zeros(9), &measured)
            .unwrap();
        assert!((cmd[8] + 0.2).abs() < 1e-12, "{cmd:?}");
    }

    #[test]
    fn each_variable_saturates_at_its_own_limit() {
        let kind = ClusterKind::Pair;
        let mut c = ClusterController::uniform(&kind, 10.0);
        c.rate_limits[0] = 0.3;
        c.rate_limits[3] = 0.2;
        let mut desired = pair(-5.0, 0.0, 1.0, 0.0);
        desired[1] = 1.0;
        let cmd = c
            .command(
                &kind,
                &desired,
                &ClusterVector::zeros(6),
                &ClusterVector::zeros(6),
            )
            .unwrap();
        assert_eq!((cmd[0], cmd[3], cmd[1]), (-0.3, 0.2, 10.0));
    }

    #[test]
    fn bad_gains_limits_and_sizes_are_errors() {
        let kind = ClusterKind::Pair;
        let mut c = ClusterController::uniform(&kind, 1.0);
        c.gains_per_s[2] = -1.0;
        let message = c.validate(&kind).unwrap_err().to_string();
        assert!(message.contains("Kp"), "{message}");
        let mut c = ClusterController::uniform(&kind, 1.0);
        c.rate_limits[5] = 0.0;
        assert!(c.validate(&kind).is_err());
        let c = ClusterController::uniform(&kind, 1.0);
        let message = c.validate(&ClusterKind::Triangle).unwrap_err().to_string();
        assert!(message.contains("must have 9"), "{message}");
        let mut nan = ClusterVector::zeros(6);
        nan[1] = f64::NAN;
        assert!(
            c.command(&kind, &nan, &ClusterVector::zeros(6), &nan)
                .is_err()
        );
    }
}
