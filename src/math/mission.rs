//! Cluster missions as references: the desired cluster pose C_des(t) and rate
//! C_dot_des(t) the controller tracks.

use super::pose::{ClusterSpacePose, ClusterSpaceVelocity};

/// A cluster waypoint: a pose and shape to reach, and the speed to go there at.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct Waypoint {
    /// The cluster pose and shape at the waypoint.
    pub pose: ClusterSpacePose,
    /// Speed of the leg to this waypoint, m/s (see [`Mission::Waypoints`]).
    pub speed_m_s: f64,
}

/// What the cluster is asked to do.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub enum Mission {
    /// Move the centroid at a constant velocity from `start`, holding its shape
    /// (d, theta_c, phi1, phi2): `C_des(t) = start + (v t, 0, 0, 0, 0)`.
    VelocityRegulation {
        /// The desired pose at t = 0.
        start: ClusterSpacePose,
        /// Centroid velocity, world frame, m/s.
        centroid_velocity_m_s: [f64; 2],
    },
    /// Straight legs from `start` through each waypoint, every variable interpolated
    /// linearly (angles the short way). A leg lasts
    /// `max(centroid distance, abs(delta d), d_max abs(delta theta_c)) / speed`: `speed`
    /// bounds how fast any robot moves because of the leg. The last pose is then held.
    Waypoints {
        /// The desired pose at t = 0.
        start: ClusterSpacePose,
        /// The waypoints, in order.
        waypoints: Vec<Waypoint>,
    },
}

impl Mission {
    /// The desired pose and rate at time `t_s`.
    pub fn reference(&self, t_s: f64) -> (ClusterSpacePose, ClusterSpaceVelocity) {
        match self {
            Mission::VelocityRegulation {
                start,
                centroid_velocity_m_s: [vx, vy],
            } => (
                ClusterSpacePose {
                    xc: start.xc + vx * t_s,
                    yc: start.yc + vy * t_s,
                    ..*start
                },
                ClusterSpaceVelocity {
                    xc_dot: *vx,
                    yc_dot: *vy,
                    ..Default::default()
                },
            ),
            Mission::Waypoints { start, waypoints } => {
                let mut from = *start;
                let mut t0 = 0.0;
                for w in waypoints {
                    let delta = w.pose.difference(&from);
                    let d_max = from.d.max(w.pose.d);
                    let path = delta[0]
                        .hypot(delta[1])
                        .max(delta[2].abs())
                        .max(d_max * delta[3].abs());
                    let duration = path / w.speed_m_s;
                    if duration > 0.0 && t_s < t0 + duration {
                        let rate = delta / duration;
                        let pose = from.to_vector() + rate * (t_s - t0);
                        return (pose.into(), rate.into());
                    }
                    t0 += duration;
                    from = w.pose;
                }
                (from, ClusterSpaceVelocity::default())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(xc: f64, yc: f64, d: f64, theta_c: f64) -> ClusterSpacePose {
        ClusterSpacePose {
            xc,
            yc,
            d,
            theta_c,
            ..Default::default()
        }
    }

    #[test]
    fn velocity_regulation_moves_the_centroid_and_holds_the_shape() {
        let mission = Mission::VelocityRegulation {
            start: pose(1.0, 2.0, 6.0, 0.1),
            centroid_velocity_m_s: [0.0, 0.5],
        };
        let (p, v) = mission.reference(10.0);
        assert_eq!((p.xc, p.yc, p.d, p.theta_c), (1.0, 7.0, 6.0, 0.1));
        assert_eq!((v.xc_dot, v.yc_dot, v.d_dot), (0.0, 0.5, 0.0));
    }

    #[test]
    fn waypoints_are_followed_leg_by_leg_then_held() {
        let mission = Mission::Waypoints {
            start: pose(0.0, 0.0, 1.0, 0.0),
            waypoints: vec![
                Waypoint {
                    pose: pose(4.0, 0.0, 1.0, 0.0),
                    speed_m_s: 2.0,
                },
                Waypoint {
                    pose: pose(4.0, 0.0, 1.0, 1.0),
                    speed_m_s: 0.5,
                },
            ],
        };
        let (p, v) = mission.reference(1.0);
        assert!((p.xc - 2.0).abs() < 1e-12 && (v.xc_dot - 2.0).abs() < 1e-12);
        // Second leg: a pure rotation of 1 rad at d = 1 m and 0.5 m/s lasts 2 s.
        let (p, v) = mission.reference(3.0);
        assert!((p.theta_c - 0.5).abs() < 1e-12 && (v.theta_c_dot - 0.5).abs() < 1e-12);
        let (p, v) = mission.reference(10.0);
        assert_eq!((p.xc, p.theta_c, v.theta_c_dot), (4.0, 1.0, 0.0));
    }
}
