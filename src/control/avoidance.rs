//! [`super::ControlSystems::Avoidance`]: each cluster's avoidance by its method, the
//! paper's cluster-level law (eqs. 3 to 5), robot-level potential fields, ORCA or the
//! barrier filter, with the escape from a deadlock.

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use nalgebra::{Point2, Vector2};

use super::barrier::barrier_velocity;
use super::escape::update_escape;
use super::mapping::keeps_map;
use super::orca::OrcaWorld;
use super::perception::{RobotBodyItem, RobotView, SeenWorld, seen_outlines};
use super::robots::{RobotActuatorItem, partner_poses, robot_rates};
use super::{
    AvoidanceMethod, Cluster, ClusterCommand, ClusterEscape, ClusterEstimate, ControllerClock,
    MeasuredPose, NominalCommand, Obstacle, ObstacleScan, ObstacleSensing, SeenObstacles,
    SensedSpace,
};
use crate::math::{ClusterRepulsion, ObstaclePoint, RobotObstacles, cluster_repulsion};
use crate::sensors::{SensorSeed, SonarReadings, SonarRing, VisionFix};
use crate::sim::state_time_s;

/// What the avoidance added at a cluster's last controller update: the paper's cluster
/// repulsion, or a robot-level method's velocity per robot ([`AvoidanceMethod`]).
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ClusterAvoidance {
    /// The cluster-level law's repulsion (eqs. 3 to 5), when it is on.
    pub repulsion: Option<ClusterRepulsion>,
    /// What a robot-level method adds to each robot's velocity from the inverse Jacobian,
    /// (x, y) m/s (empty for the cluster law).
    pub robot_velocity_m_s: Vec<[f64; 2]>,
}

/// What [`compute_cluster_avoidance`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct AvoidanceItem {
    cluster: &'static Cluster,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    nominal: &'static NominalCommand,
    command: &'static ClusterCommand,
    scan: Option<&'static ObstacleScan>,
    seen: &'static mut SeenObstacles,
    sensed: &'static mut SensedSpace,
    avoidance: &'static mut ClusterAvoidance,
    escape: &'static mut ClusterEscape,
}

/// [`ControlSystems::Avoidance`]: the obstacle points each robot of a due cluster sees
/// ([`SeenObstacles`]), and what its avoidance method makes of them
/// ([`ClusterAvoidance`]): the cluster's repulsion (eqs. 3 to 5), with the escape when it
/// is deadlocked ([`ClusterEscape`]), or a robot-level baseline's velocity for each robot.
/// A cluster with only the safety layer gathers the points for it, and one that keeps a
/// map ([`super::ClusterMap`]) what its robots sensed of space ([`SensedSpace`]).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn compute_cluster_avoidance(
    time: Res<Time>,
    seed: Option<Res<SensorSeed>>,
    mut clusters: Query<AvoidanceItem>,
    robots: Query<RobotActuatorItem>,
    bodies: Query<RobotBodyItem>,
    obstacles: Query<(&Obstacle, Option<&VisionFix>)>,
) {
    let now_s = state_time_s(&time);
    let seed = seed.map_or(0, |s| s.0);
    // What is there to see, by each kind of sensing, computed once a tick when needed.
    let mut truth: Option<SeenWorld> = None;
    let mut vision: Option<SeenWorld> = None;
    for item in &mut clusters {
        let AvoidanceItemItem {
            cluster,
            estimate,
            clock,
            nominal,
            command,
            scan,
            mut seen,
            mut sensed,
            mut avoidance,
            mut escape,
        } = item;
        if !clock.due {
            continue;
        }
        let (seen, avoidance) = (&mut *seen, &mut *avoidance);
        avoidance.repulsion = None;
        avoidance.robot_velocity_m_s.clear();
        seen.sensing_lost = false;
        let config = &cluster.controller;
        let (Some(measured), Some(robot_poses)) = (
            &estimate.pose,
            estimate.robots.iter().copied().collect::<Option<Vec<_>>>(),
        ) else {
            continue;
        };
        let mapping = keeps_map(cluster);
        if config.avoidance.is_none() && config.safety.is_none() && !mapping {
            continue;
        }
        let since_s = sensed.restart(now_s);
        let sensing = config.obstacle_sensing;
        if sensing == ObstacleSensing::Sonar
            && cluster.robots.iter().any(|r| {
                robots.get(*r).is_ok_and(|(_, ring, readings, _)| {
                    !sonar_heard_within_cycle(ring, readings, now_s)
                })
            })
        {
            seen.sensing_lost = true;
            continue;
        }
        let world: Option<&SeenWorld> = match sensing {
            ObstacleSensing::GroundTruth => Some(truth.get_or_insert_with(|| {
                SeenWorld::new(seen_outlines(sensing, &obstacles, &bodies))
            })),
            ObstacleSensing::Vision => Some(vision.get_or_insert_with(|| {
                SeenWorld::new(seen_outlines(sensing, &obstacles, &bodies))
            })),
            ObstacleSensing::Sonar => None,
        };
        let partners = partner_poses(cluster, &robot_poses, &robots);
        let radius_m = config.avoidance.and_then(|a| a.detection_radius_m);
        let n = cluster.robots.len();
        seen.points.resize_with(n, Vec::new);
        for (i, (robot, pose)) in cluster.robots.iter().zip(&robot_poses).enumerate() {
            let sonar = robots
                .get(*robot)
                .ok()
                .and_then(|(_, ring, readings, _)| ring.zip(readings));
            let others: Vec<(MeasuredPose, f64)> = partners
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != i)
                .map(|(_, p)| *p)
                .collect();
            let view = RobotView {
                sensing,
                scan,
                me: (*robot, *pose),
                own: &cluster.robots,
                partners: &others,
                sonar,
                seen: world,
                radius_m,
                now_s,
                since_s,
            };
            view.look(&mut seen.points[i], &mut sensed);
        }
        let Some(params) = &config.avoidance else {
            continue;
        };
        // Eqs. (3) to (5), for the methods that use the repulsion.
        let repulsion = |points: &[Vec<ObstaclePoint>]| {
            let robots_seen: Vec<RobotObstacles> = (0..n)
                .map(|i| RobotObstacles {
                    position: robot_poses[i].position_m,
                    obstacles: &points[i],
                })
                .collect();
            cluster_repulsion(params, measured.centroid(), &robots_seen).ok()
        };
        match config.method {
            AvoidanceMethod::ClusterLaw => {
                avoidance.repulsion = repulsion(&seen.points);
                if let Some(params) = &config.escape {
                    let positions: Vec<Point2<f64>> =
                        robot_poses.iter().map(|p| p.position_m).collect();
                    update_escape(
                        params,
                        cluster,
                        &positions,
                        measured,
                        seed,
                        now_s,
                        &nominal.0,
                        avoidance.repulsion.as_ref(),
                        &mut escape,
                    );
                }
            }
            AvoidanceMethod::RobotFields => {
                avoidance.robot_velocity_m_s = repulsion(&seen.points)
                    .map(|r| r.robot_repulsion_m_s.iter().map(|v| [v.x, v.y]).collect())
                    .unwrap_or_default();
            }
            AvoidanceMethod::Orca(orca) => {
                let Some(preferred) = robot_rates(cluster, estimate, measured, &nominal.0) else {
                    continue;
                };
                let world = OrcaWorld {
                    params: &orca,
                    partners: &partners,
                    preferred: &preferred,
                    last: &command.robot_velocity,
                    seen: world,
                    radius_m,
                    time_step_s: 1.0 / config.rate_hz,
                };
                avoidance.robot_velocity_m_s = (0..n)
                    .map(|i| {
                        let top_speed = robots
                            .get(cluster.robots[i])
                            .map_or(f64::INFINITY, |(c, ..)| c.0.top_speed_m_s());
                        let v = world.velocity(i, &cluster.robots, &seen.points[i], top_speed);
                        let p = preferred[i].velocity_m_s;
                        [v.x - p[0], v.y - p[1]]
                    })
                    .collect();
            }
            AvoidanceMethod::Barrier(barrier) => {
                let Some(preferred) = robot_rates(cluster, estimate, measured, &nominal.0) else {
                    continue;
                };
                avoidance.robot_velocity_m_s = (0..n)
                    .map(|i| {
                        let p = Vector2::from(preferred[i].velocity_m_s);
                        let v = barrier_velocity(&barrier, i, &partners, &seen.points[i], p).0;
                        [v.x - p.x, v.y - p.y]
                    })
                    .collect();
            }
        }
    }
}

/// Whether a robot's sonar ring has pinged within its last cycle (every transducer once):
/// a ring that has not is blind, or missing.
pub(super) fn sonar_heard_within_cycle(
    ring: Option<&SonarRing>,
    readings: Option<&SonarReadings>,
    now_s: f64,
) -> bool {
    let (Some(ring), Some(readings)) = (ring, readings) else {
        return false;
    };
    let cycle_s = ring.firing_interval_s * ring.transducers.len() as f64;
    readings
        .latest
        .iter()
        .flatten()
        .any(|r| r.time_s >= now_s - cycle_s - 1e-9)
}
