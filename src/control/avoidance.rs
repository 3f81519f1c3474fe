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
use super::robots::{RobotActuatorItem, RobotRate, partner_poses, robot_rates};
use super::{
    AvoidanceMethod, Cluster, ClusterCommand, ClusterEscape, ClusterEstimate, ControllerClock,
    MeasuredPose, NominalCommand, Obstacle, ObstacleScan, ObstacleSensing, SeenObstacles,
    SensedSpace,
};
use crate::math::{
    AvoidanceParams, BarrierParams, ClusterRepulsion, ClusterVector, EscapeParams, ObstaclePoint,
    OrcaParams, RobotObstacles, cluster_repulsion,
};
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
        if sensing == ObstacleSensing::Sonar && sonar_gone_quiet(cluster, &robots, now_s) {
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
        let look = Look {
            sensing,
            scan,
            world,
            radius_m: config.avoidance.and_then(|a| a.detection_radius_m),
            now_s,
            since_s,
        };
        look_around(
            &look,
            cluster,
            &robot_poses,
            &partners,
            &robots,
            seen,
            &mut sensed,
        );
        let Some(params) = &config.avoidance else {
            continue;
        };
        let inputs = MethodInputs {
            cluster,
            estimate,
            measured,
            robot_poses: &robot_poses,
            partners: &partners,
            points: &seen.points,
            nominal: &nominal.0,
        };
        match config.method {
            AvoidanceMethod::ClusterLaw => {
                avoidance.repulsion = repulsion(params, &inputs);
                if let Some(escape_params) = &config.escape {
                    let repulsion = avoidance.repulsion.as_ref();
                    escape_if_stalled(escape_params, &inputs, seed, now_s, repulsion, &mut escape);
                }
            }
            AvoidanceMethod::RobotFields => {
                avoidance.robot_velocity_m_s = repulsion(params, &inputs)
                    .map(|r| r.robot_repulsion_m_s.iter().map(|v| [v.x, v.y]).collect())
                    .unwrap_or_default();
            }
            AvoidanceMethod::Orca(orca) => {
                let around = OrcaAround {
                    params: &orca,
                    last: &command.robot_velocity,
                    seen: look.world,
                    radius_m: look.radius_m,
                    time_step_s: 1.0 / config.rate_hz,
                };
                avoidance.robot_velocity_m_s =
                    orca_velocities(&around, &inputs, &robots).unwrap_or_default();
            }
            AvoidanceMethod::Barrier(barrier) => {
                avoidance.robot_velocity_m_s =
                    barrier_velocities(&barrier, &inputs).unwrap_or_default();
            }
        }
    }
}

/// Whether some robot of `cluster` has a sonar ring that has not pinged for a cycle.
fn sonar_gone_quiet(cluster: &Cluster, robots: &Query<RobotActuatorItem>, now_s: f64) -> bool {
    cluster.robots.iter().any(|r| {
        robots
            .get(*r)
            .is_ok_and(|robot| !sonar_heard_within_cycle(robot.ring, robot.readings, now_s))
    })
}

/// The cluster law's escape ([`update_escape`]) from the method's inputs.
fn escape_if_stalled(
    params: &EscapeParams,
    inputs: &MethodInputs,
    seed: u64,
    now_s: f64,
    repulsion: Option<&ClusterRepulsion>,
    escape: &mut ClusterEscape,
) {
    let positions: Vec<Point2<f64>> = inputs.robot_poses.iter().map(|p| p.position_m).collect();
    update_escape(
        params,
        inputs.cluster,
        &positions,
        inputs.measured,
        seed,
        now_s,
        inputs.nominal,
        repulsion,
        escape,
    );
}

/// How a cluster's robots look, this update.
struct Look<'a> {
    sensing: ObstacleSensing,
    scan: Option<&'a ObstacleScan>,
    /// The outlines ground truth or vision places.
    world: Option<&'a SeenWorld>,
    radius_m: Option<f64>,
    now_s: f64,
    /// The cluster's update before, state time, s.
    since_s: Option<f64>,
}

/// Each robot of `cluster` looks ([`RobotView::look`]): its obstacle points into `seen`,
/// what it sensed of space into `sensed`.
fn look_around(
    look: &Look,
    cluster: &Cluster,
    robot_poses: &[MeasuredPose],
    partners: &[(MeasuredPose, f64)],
    robots: &Query<RobotActuatorItem>,
    seen: &mut SeenObstacles,
    sensed: &mut SensedSpace,
) {
    seen.points.resize_with(cluster.robots.len(), Vec::new);
    for (i, (robot, pose)) in cluster.robots.iter().zip(robot_poses).enumerate() {
        let sonar = robots
            .get(*robot)
            .ok()
            .and_then(|robot| robot.ring.zip(robot.readings));
        let others: Vec<(MeasuredPose, f64)> = partners
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(_, p)| *p)
            .collect();
        let view = RobotView {
            sensing: look.sensing,
            scan: look.scan,
            me: (*robot, *pose),
            own: &cluster.robots,
            partners: &others,
            sonar,
            seen: look.world,
            radius_m: look.radius_m,
            now_s: look.now_s,
            since_s: look.since_s,
        };
        view.look(&mut seen.points[i], sensed);
    }
}

/// What an avoidance method reads of a due cluster once its robots have looked.
struct MethodInputs<'a> {
    cluster: &'a Cluster,
    estimate: &'a ClusterEstimate,
    /// The measured cluster state C.
    measured: &'a ClusterVector,
    robot_poses: &'a [MeasuredPose],
    /// Each robot at its measured pose, with its bounding radius, m.
    partners: &'a [(MeasuredPose, f64)],
    /// Each robot's obstacle points.
    points: &'a [Vec<ObstaclePoint>],
    /// The nominal law's command.
    nominal: &'a ClusterVector,
}

/// Eqs. (3) to (5) over the robots' points, for the methods that use the repulsion.
fn repulsion(params: &AvoidanceParams, inputs: &MethodInputs) -> Option<ClusterRepulsion> {
    let robots_seen: Vec<RobotObstacles> = inputs
        .robot_poses
        .iter()
        .zip(inputs.points)
        .map(|(pose, points)| RobotObstacles {
            position: pose.position_m,
            obstacles: points,
        })
        .collect();
    cluster_repulsion(params, inputs.measured.centroid(), &robots_seen).ok()
}

/// What ORCA needs beyond the method's inputs: its parameters, the robots' last
/// commanded velocities, the outlines placed and the detection radius, and its time step.
struct OrcaAround<'a> {
    params: &'a OrcaParams,
    last: &'a [RobotRate],
    seen: Option<&'a SeenWorld>,
    radius_m: Option<f64>,
    time_step_s: f64,
}

/// ORCA per robot, with the nominal command's robot velocities as the preferred ones:
/// what each adds to its preferred velocity (`None` at a singular configuration).
fn orca_velocities(
    around: &OrcaAround,
    inputs: &MethodInputs,
    robots: &Query<RobotActuatorItem>,
) -> Option<Vec<[f64; 2]>> {
    let cluster = inputs.cluster;
    let preferred = robot_rates(cluster, inputs.estimate, inputs.measured, inputs.nominal)?;
    let world = OrcaWorld {
        params: around.params,
        partners: inputs.partners,
        preferred: &preferred,
        last: around.last,
        seen: around.seen,
        radius_m: around.radius_m,
        time_step_s: around.time_step_s,
    };
    Some(
        (0..cluster.robots.len())
            .map(|i| {
                let top_speed = robots
                    .get(cluster.robots[i])
                    .map_or(f64::INFINITY, |robot| robot.chassis.0.top_speed_m_s());
                let v = world.velocity(i, &cluster.robots, &inputs.points[i], top_speed);
                let p = preferred[i].velocity_m_s;
                [v.x - p[0], v.y - p[1]]
            })
            .collect(),
    )
}

/// A barrier filter per robot on the nominal command's robot velocities: what each adds
/// to its velocity (`None` at a singular configuration).
fn barrier_velocities(barrier: &BarrierParams, inputs: &MethodInputs) -> Option<Vec<[f64; 2]>> {
    let preferred = robot_rates(
        inputs.cluster,
        inputs.estimate,
        inputs.measured,
        inputs.nominal,
    )?;
    Some(
        preferred
            .iter()
            .enumerate()
            .map(|(i, rate)| {
                let p = Vector2::from(rate.velocity_m_s);
                let v = barrier_velocity(barrier, i, inputs.partners, &inputs.points[i], p).0;
                [v.x - p.x, v.y - p.y]
            })
            .collect(),
    )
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
