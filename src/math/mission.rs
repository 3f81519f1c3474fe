//! Cluster missions as references: the desired cluster state C_des(t) and rate
//! C_dot_des(t) the controller tracks, for a cluster of any [`ClusterKind`].

use super::cluster_kind::{ClusterKind, ClusterVector};

/// A cluster waypoint: a pose and shape to reach, and the speed to go there at.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct Waypoint {
    /// The cluster state at the waypoint, in its kind's order.
    pub pose: ClusterVector,
    /// Speed of the leg to this waypoint, m/s (see [`Mission::Waypoints`]).
    pub speed_m_s: f64,
}

/// What the cluster is asked to do.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub enum Mission {
    /// Move the centroid at a constant velocity from `start`, holding everything else:
    /// `C_des(t) = start + (v t, 0, ...)`.
    VelocityRegulation {
        /// The desired state at t = 0.
        start: ClusterVector,
        /// Centroid velocity, world frame, m/s.
        centroid_velocity_m_s: [f64; 2],
    },
    /// Straight legs from `start` through each waypoint, every variable interpolated
    /// linearly (angles the short way). A leg lasts the longest of the centroid's
    /// distance and, for each other variable, its change times how fast a unit rate of it
    /// moves the robots ([`ClusterKind::robot_speed_per_unit_rate`]: 1 for d, p and q,
    /// the largest arm for theta_c), over `speed`: `speed` bounds how fast any robot
    /// moves because of the leg. The last state is then held.
    Waypoints {
        /// The desired state at t = 0.
        start: ClusterVector,
        /// The waypoints, in order.
        waypoints: Vec<Waypoint>,
    },
}

impl Mission {
    /// The desired state and rate of a `kind` cluster at time `t_s`.
    pub fn reference(&self, kind: &ClusterKind, t_s: f64) -> (ClusterVector, ClusterVector) {
        let n = kind.dimension();
        match self {
            Mission::VelocityRegulation {
                start,
                centroid_velocity_m_s: [vx, vy],
            } => {
                let mut pose = start.clone();
                pose[0] += vx * t_s;
                pose[1] += vy * t_s;
                let mut rate = ClusterVector::zeros(n);
                rate[0] = *vx;
                rate[1] = *vy;
                (pose, rate)
            }
            Mission::Waypoints { start, waypoints } => {
                let mut from = start.clone();
                let mut t0 = 0.0;
                for w in waypoints {
                    let delta = kind.difference(&w.pose, &from);
                    let weights_from = kind.robot_speed_per_unit_rate(&from);
                    let weights_to = kind.robot_speed_per_unit_rate(&w.pose);
                    let path = (2..n)
                        .map(|k| weights_from[k].max(weights_to[k]) * delta[k].abs())
                        .fold(delta[0].hypot(delta[1]), f64::max);
                    let duration = path / w.speed_m_s;
                    if duration > 0.0 && t_s < t0 + duration {
                        let rate = delta.scaled(1.0 / duration);
                        let pose = from.plus(&rate.scaled(t_s - t0));
                        return (pose, rate);
                    }
                    t0 += duration;
                    from = w.pose.clone();
                }
                (from, ClusterVector::zeros(n))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::ClusterSpacePose;

    fn pose(xc: f64, yc: f64, d: f64, theta_c: f64) -> ClusterVector {
        ClusterSpacePose {
            xc,
            yc,
            d,
            theta_c,
            ..Default::default()
        }
        .into()
    }

    #[test]
    fn velocity_regulation_moves_the_centroid_and_holds_the_shape() {
        let mission = Mission::VelocityRegulation {
            start: pose(1.0, 2.0, 6.0, 0.1),
            centroid_velocity_m_s: [0.0, 0.5],
        };
        let (p, v) = mission.reference(&ClusterKind::Pair, 10.0);
        assert_eq!((p[0], p[1], p[2], p[3]), (1.0, 7.0, 6.0, 0.1));
        assert_eq!((v[0], v[1], v[2]), (0.0, 0.5, 0.0));
    }

    #[test]
    fn waypoints_are_followed_leg_by_leg_then_held() {
        let kind = ClusterKind::Pair;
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
        let (p, v) = mission.reference(&kind, 1.0);
        assert!((p[0] - 2.0).abs() < 1e-12 && (v[0] - 2.0).abs() < 1e-12);
        // Second leg: a pure rotation of 1 rad at d = 1 m and 0.5 m/s lasts 2 s.
        let (p, v) = mission.reference(&kind, 3.0);
        assert!((p[3] - 0.5).abs() < 1e-12 && (v[3] - 0.5).abs() < 1e-12);
        let (p, v) = mission.reference(&kind, 10.0);
        assert_eq!((p[0], p[3], v[3]), (4.0, 1.0, 0.0));
    }

    #[test]
    fn a_triangle_leg_is_timed_by_its_longest_robot_path() {
        let kind = ClusterKind::Triangle;
        // An equilateral triangle of side 1: the arm to each robot is 1/sqrt(3) m.
        let start = ClusterVector(vec![
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            1.0,
            60f64.to_radians(),
        ]);
        let mut turned = start.clone();
        turned[2] = 1.0;
        let mission = Mission::Waypoints {
            start,
            waypoints: vec![Waypoint {
                pose: turned,
                speed_m_s: 0.1,
            }],
        };
        let (_, v) = mission.reference(&kind, 0.0);
        let arm = 1.0 / 3f64.sqrt();
        assert!((v[2] - 0.1 / arm).abs() < 1e-9, "{v:?}");
    }
}
