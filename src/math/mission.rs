//! Cluster missions as references: the desired cluster state C_des(t) and rate
//! C_dot_des(t) the controller tracks, for a cluster of any [`ClusterKind`].

use super::cluster_kind::{ClusterKind, ClusterVector};
use super::planner::{PlannedPath, PlannerParams};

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
    /// Reach `goal` along a path planned through the obstacles the cluster knows
    /// ([`super::plan_cluster_path`]), at the goal's speed. Until the controller has a
    /// plan, its schedule is the straight leg to the goal.
    Goal {
        /// The desired state at t = 0.
        start: ClusterVector,
        /// The goal; its speed is the cruise speed.
        goal: Waypoint,
        /// The planner's lattice and search.
        planner: PlannerParams,
    },
}

impl Mission {
    /// The desired state and rate of a `kind` cluster at time `t_s`. Each call times every
    /// leg again; a caller that asks every tick keeps the [`Mission::schedule`] instead.
    pub fn reference(&self, kind: &ClusterKind, t_s: f64) -> (ClusterVector, ClusterVector) {
        self.schedule(kind).reference(t_s)
    }

    /// The mission's own speed, m/s: a velocity regulation's centroid speed, the fastest
    /// waypoint leg's speed (`None` without waypoints), a goal's cruise speed.
    pub fn cruise_speed_m_s(&self) -> Option<f64> {
        match self {
            Mission::VelocityRegulation {
                centroid_velocity_m_s: [vx, vy],
                ..
            } => Some(vx.hypot(*vy)),
            Mission::Waypoints { waypoints, .. } => {
                waypoints.iter().map(|w| w.speed_m_s).reduce(f64::max)
            }
            Mission::Goal { goal, .. } => Some(goal.speed_m_s),
        }
    }

    /// The mission timed for a `kind` cluster: each leg's start, end, state and rate.
    pub fn schedule(&self, kind: &ClusterKind) -> MissionSchedule {
        let n = kind.dimension();
        match self {
            Mission::VelocityRegulation {
                start,
                centroid_velocity_m_s,
            } => MissionSchedule::Velocity {
                start: start.clone(),
                centroid_velocity_m_s: *centroid_velocity_m_s,
            },
            Mission::Goal { start, goal, .. } => Mission::Waypoints {
                start: start.clone(),
                waypoints: vec![goal.clone()],
            }
            .schedule(kind),
            Mission::Waypoints { start, waypoints } => {
                let mut from = start.clone();
                let mut t0 = 0.0;
                let mut legs = Vec::with_capacity(waypoints.len());
                for w in waypoints {
                    let delta = kind.difference(&w.pose, &from);
                    let weights_from = kind.robot_speed_per_unit_rate(&from);
                    let weights_to = kind.robot_speed_per_unit_rate(&w.pose);
                    let path = (2..n)
                        .map(|k| weights_from[k].max(weights_to[k]) * delta[k].abs())
                        .fold(delta[0].hypot(delta[1]), f64::max);
                    let duration = path / w.speed_m_s;
                    if duration > 0.0 {
                        legs.push(Leg {
                            start_s: t0,
                            end_s: t0 + duration,
                            rate: delta.scaled(1.0 / duration),
                            from,
                        });
                    }
                    t0 += duration;
                    from = w.pose.clone();
                }
                MissionSchedule::Legs { legs, end: from }
            }
        }
    }
}

/// One timed leg of a waypoint mission.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct Leg {
    /// When it starts, s from the mission's start.
    pub start_s: f64,
    /// When it ends, s.
    pub end_s: f64,
    /// The state it starts from.
    pub from: ClusterVector,
    /// Its constant rate.
    pub rate: ClusterVector,
}

/// A [`Mission`] timed for one cluster kind ([`Mission::schedule`]), so that finding the
/// reference at a time is a binary search over the legs instead of timing each again.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub enum MissionSchedule {
    /// Velocity regulation from `start`.
    Velocity {
        /// The desired state at t = 0.
        start: ClusterVector,
        /// Centroid velocity, world frame, m/s.
        centroid_velocity_m_s: [f64; 2],
    },
    /// Waypoint legs (those that take time), then `end` held.
    Legs {
        /// The legs, in order.
        legs: Vec<Leg>,
        /// The last waypoint's state.
        end: ClusterVector,
    },
}

impl MissionSchedule {
    /// The legs along a planned `path` at `speed_m_s`, starting `start_s` after the
    /// mission's start (the reference holds the path's first state until then).
    pub fn along_path(
        kind: &ClusterKind,
        path: &PlannedPath,
        speed_m_s: f64,
        start_s: f64,
    ) -> Self {
        let Some((first, rest)) = path.poses.split_first() else {
            return MissionSchedule::Legs {
                legs: Vec::new(),
                end: ClusterVector::zeros(kind.dimension()),
            };
        };
        let planned = Mission::Waypoints {
            start: first.clone(),
            waypoints: rest
                .iter()
                .map(|pose| Waypoint {
                    pose: pose.clone(),
                    speed_m_s,
                })
                .collect(),
        }
        .schedule(kind);
        match planned {
            MissionSchedule::Legs { legs, end } => MissionSchedule::Legs {
                legs: legs
                    .into_iter()
                    .map(|leg| Leg {
                        start_s: leg.start_s + start_s,
                        end_s: leg.end_s + start_s,
                        ..leg
                    })
                    .collect(),
                end,
            },
            velocity => velocity,
        }
    }

    /// The desired state and rate at time `t_s` from the mission's start.
    pub fn reference(&self, t_s: f64) -> (ClusterVector, ClusterVector) {
        match self {
            MissionSchedule::Velocity {
                start,
                centroid_velocity_m_s: [vx, vy],
            } => {
                let mut pose = start.clone();
                pose[0] += vx * t_s;
                pose[1] += vy * t_s;
                let mut rate = ClusterVector::zeros(start.0.len());
                rate[0] = *vx;
                rate[1] = *vy;
                (pose, rate)
            }
            MissionSchedule::Legs { legs, end } => {
                // The first leg that has not ended by t_s (the legs' ends only grow).
                let k = legs.partition_point(|leg| leg.end_s <= t_s);
                match legs.get(k) {
                    Some(leg) if t_s < leg.start_s => {
                        (leg.from.clone(), ClusterVector::zeros(end.0.len()))
                    }
                    Some(leg) => (
                        leg.from.plus(&leg.rate.scaled(t_s - leg.start_s)),
                        leg.rate.clone(),
                    ),
                    None => (end.clone(), ClusterVector::zeros(end.0.len())),
                }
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
        let start = ClusterVector::from(vec![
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

    #[test]
    fn the_schedule_finds_each_leg_of_a_long_tour_as_walking_the_legs_does() {
        // A square toured 50 times: 200 legs of 20 s each at 0.1 m/s, with a zero-length
        // leg (a repeated corner) every lap.
        let kind = ClusterKind::Pair;
        let corners = [(2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0), (0.0, 0.0)];
        let waypoints: Vec<Waypoint> = (0..50)
            .flat_map(|_| corners)
            .map(|(x, y)| Waypoint {
                pose: pose(x, y, 0.25, 0.0),
                speed_m_s: 0.1,
            })
            .collect();
        let mission = Mission::Waypoints {
            start: pose(0.0, 0.0, 0.25, 0.0),
            waypoints,
        };
        let schedule = mission.schedule(&kind);
        let MissionSchedule::Legs { legs, .. } = &schedule else {
            panic!("a waypoint mission has legs");
        };
        assert_eq!(
            legs.len(),
            200,
            "zero-length legs take no time and are left out"
        );
        for t in [
            0.0, 0.05, 19.99, 20.0, 20.01, 1234.5, 3999.9, 4000.0, 5000.0,
        ] {
            let (p, v) = schedule.reference(t);
            // Walk the legs: leg k runs from 20 k s to 20 (k + 1) s.
            let k = (t / 20.0).floor() as usize;
            if k >= 200 {
                assert_eq!(
                    (p[0], p[1], v[0], v[1]),
                    (0.0, 0.0, 0.0, 0.0),
                    "held at {t}"
                );
                continue;
            }
            // Leg k goes from corner k - 1 (the origin for the first of a lap) to corner k.
            let start = if k.is_multiple_of(4) {
                (0.0, 0.0)
            } else {
                corners[k % 4 - 1]
            };
            let target = corners[k % 4];
            let u = (t - 20.0 * k as f64) / 20.0;
            let expected = (
                start.0 + u * (target.0 - start.0),
                start.1 + u * (target.1 - start.1),
            );
            assert!(
                (p[0] - expected.0).abs() < 1e-9 && (p[1] - expected.1).abs() < 1e-9,
                "at {t} s: {:?} against {expected:?}",
                (p[0], p[1])
            );
            assert!((v[0].hypot(v[1]) - 0.1).abs() < 1e-12);
            let (direct, _) = mission.reference(&kind, t);
            assert_eq!(direct, p);
        }
    }
}
