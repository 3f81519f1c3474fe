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
    Cluster, ClusterCommand, ClusterEscape, ClusterEstimate, ControllerClock, ControllerRate,
    Escape, MeasuredPose, NominalCommand, Obstacle, ObstacleScan, ObstacleSensing, ProportionalLaw,
    SafetyLayer, SeenObstacles, SensedSpace,
};
use crate::math::{
    AngularLaw, AvoidanceParams, BarrierParams, ClusterRepulsion, ClusterVector, ObstaclePoint,
    OrcaParams, ParamError, RobotObstacles, cluster_repulsion,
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

/// How a cluster avoids obstacles and other robots while it has an [`AvoidanceLaw`]: the
/// paper's cluster-level law unless set. A scene file writes, beside its `avoidance`,
/// `method: Orca(time_horizon_s: 2.0)` or `method: Barrier(min_distance_m: 0.05)`, each
/// parameter optional (the variant's parameters as its own fields: RON's
/// `unwrap_variant_newtypes`, which scene files are read with).
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub enum AvoidanceMethod {
    /// The paper's cluster-level law (eqs. 3 to 5): the robots' repulsions summed to a
    /// cluster translation and, with an angular law, rotation, through the inverse
    /// Jacobian.
    #[default]
    ClusterLaw,
    /// Robot-level potential fields: each robot's own repulsion (eqs. 3 and 4) added to
    /// its velocity from the formation controller.
    RobotFields,
    /// ORCA per robot, the formation controller's velocity its preferred one.
    Orca(OrcaParams),
    /// A barrier filter per robot on the formation controller's velocity, with no
    /// repulsion.
    Barrier(BarrierParams),
}

impl AvoidanceMethod {
    /// Whether this is the cluster-level law (left out of written scenes).
    pub fn is_cluster_law(&self) -> bool {
        matches!(self, Self::ClusterLaw)
    }

    /// Every parameter of the method out of range, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        match self {
            Self::ClusterLaw | Self::RobotFields => Vec::new(),
            Self::Orca(orca) => orca.check(),
            Self::Barrier(barrier) => barrier.check(),
        }
    }
}

/// A cluster's avoidance law (eqs. 3 to 5): its gain K, exponent r, angular term,
/// detection radius, speed cap and distance guard. A cluster avoids while it has one, by
/// its [`AvoidanceMethod`]; without one its robots still look for the safety layer
/// ([`super::SafetyLayer`]) and a `Goal` mission's map.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
#[require(AvoidanceMethod)]
#[serde(transparent)]
pub struct AvoidanceLaw(pub AvoidanceParams);

impl Default for AvoidanceLaw {
    /// The law a cluster described in code starts with: r = 2 and K = 0.05 m^2/s
    /// (magnitude K / |P|), points beyond 0.6 m ignored, translational only, no cap.
    fn default() -> Self {
        Self(AvoidanceParams {
            detection_radius_m: Some(0.6),
            ..AvoidanceParams::paper(0.05, 2.0, AngularLaw::Off)
        })
    }
}

impl AvoidanceLaw {
    /// The law new scenes start from: r = 2 (magnitude `gain_m2_s / |P|`, K in m^2/s),
    /// the normalised angular term with k_w = 1, points beyond `detection_radius_m`, m,
    /// ignored.
    pub fn normalised_r2(gain_m2_s: f64, detection_radius_m: f64) -> Self {
        Self(AvoidanceParams {
            detection_radius_m: Some(detection_radius_m),
            ..AvoidanceParams::paper(gain_m2_s, 2.0, AngularLaw::NORMALISED)
        })
    }

    /// Every parameter out of range, at its field ([`AvoidanceParams::check`]).
    pub fn check(&self) -> Vec<ParamError> {
        self.0.check()
    }
}

/// What [`perceive_obstacles`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct PerceptionItem {
    cluster: &'static Cluster,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    sensing: &'static ObstacleSensing,
    law: Option<&'static AvoidanceLaw>,
    safety: Has<SafetyLayer>,
    scan: Option<&'static ObstacleScan>,
    seen: &'static mut SeenObstacles,
    sensed: &'static mut SensedSpace,
    avoidance: &'static mut ClusterAvoidance,
}

/// [`ControlSystems::Avoidance`], first: the obstacle points each robot of a due cluster
/// sees ([`SeenObstacles`]) by the cluster's [`ObstacleSensing`], for its avoidance
/// method, its safety layer, or its map ([`super::ClusterMap`], with what its robots
/// sensed of space, [`SensedSpace`]); a cluster whose sonar has gone quiet sees nothing
/// and is marked [`SeenObstacles::sensing_lost`]. Clears the last update's avoidance.
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn perceive_obstacles(
    time: Res<Time>,
    mut clusters: Query<PerceptionItem>,
    robots: Query<RobotActuatorItem>,
    bodies: Query<RobotBodyItem>,
    obstacles: Query<(&Obstacle, Option<&VisionFix>)>,
) {
    let now_s = state_time_s(&time);
    // What is there to see, by each kind of sensing, computed once a tick when needed.
    let mut truth: Option<SeenWorld> = None;
    let mut vision: Option<SeenWorld> = None;
    for item in &mut clusters {
        let PerceptionItemItem {
            cluster,
            estimate,
            clock,
            sensing,
            law,
            safety,
            scan,
            mut seen,
            mut sensed,
            mut avoidance,
        } = item;
        if !clock.due {
            continue;
        }
        let seen = &mut *seen;
        avoidance.repulsion = None;
        avoidance.robot_velocity_m_s.clear();
        seen.sensing_lost = false;
        let (Some(_), Some(robot_poses)) = (
            &estimate.pose,
            estimate.robots.iter().copied().collect::<Option<Vec<_>>>(),
        ) else {
            continue;
        };
        if law.is_none() && !safety && !keeps_map(cluster) {
            continue;
        }
        let since_s = sensed.restart(now_s);
        let sensing = *sensing;
        if sensing == ObstacleSensing::Sonar && sonar_gone_quiet(cluster, &robots, now_s) {
            seen.sensing_lost = true;
            continue;
        }
        let world = match sensing {
            ObstacleSensing::GroundTruth => Some(&*truth.get_or_insert_with(|| {
                SeenWorld::new(seen_outlines(sensing, &obstacles, &bodies))
            })),
            ObstacleSensing::Vision => Some(&*vision.get_or_insert_with(|| {
                SeenWorld::new(seen_outlines(sensing, &obstacles, &bodies))
            })),
            ObstacleSensing::Sonar => None,
        };
        let look = Look {
            sensing,
            scan,
            world,
            radius_m: law.and_then(|a| a.0.detection_radius_m),
            now_s,
            since_s,
        };
        let partners = partner_poses(cluster, &robot_poses, &robots);
        look_around(
            &look,
            cluster,
            &robot_poses,
            &partners,
            &robots,
            seen,
            &mut sensed,
        );
    }
}

/// What an avoidance method's system reads of each cluster.
#[derive(QueryData)]
pub struct MethodItem {
    cluster: &'static Cluster,
    law: &'static AvoidanceLaw,
    method: &'static AvoidanceMethod,
    proportional: &'static ProportionalLaw,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    nominal: &'static NominalCommand,
    seen: &'static SeenObstacles,
}

impl<'w, 's> MethodItemItem<'w, 's> {
    /// What the method reads of the cluster at this update, if it avoids by `method` and
    /// is due, with an estimate and its sensing working.
    fn inputs(
        &self,
        method: fn(&AvoidanceMethod) -> bool,
        robots: &Query<RobotActuatorItem>,
    ) -> Option<MethodInputs<'w>> {
        if !method(self.method) || !self.clock.due || self.seen.sensing_lost {
            return None;
        }
        let measured = self.estimate.pose.as_ref()?;
        let robot_poses: Vec<MeasuredPose> = self
            .estimate
            .robots
            .iter()
            .copied()
            .collect::<Option<_>>()?;
        let partners = partner_poses(self.cluster, &robot_poses, robots);
        let cluster = self.cluster;
        Some(MethodInputs {
            cluster,
            formation_gain_per_s: self.proportional.formation_gain_per_s,
            estimate: self.estimate,
            measured,
            robot_poses,
            partners,
            points: &self.seen.points,
            nominal: &self.nominal.0,
        })
    }
}

/// [`ControlSystems::Avoidance`], the paper's cluster-level law (eqs. 3 to 5): the
/// robots' repulsions summed to the cluster's translation and, with an angular law,
/// rotation ([`ClusterAvoidance::repulsion`]).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn apply_cluster_law(
    mut clusters: Query<(MethodItem, &mut ClusterAvoidance)>,
    robots: Query<RobotActuatorItem>,
) {
    for (item, mut avoidance) in &mut clusters {
        if let Some(inputs) = item.inputs(AvoidanceMethod::is_cluster_law, &robots) {
            avoidance.repulsion = repulsion(&item.law.0, &inputs);
        }
    }
}

/// [`ControlSystems::Avoidance`], robot-level potential fields: each robot's own
/// repulsion (eqs. 3 and 4) as its velocity beside the formation controller's
/// ([`ClusterAvoidance::robot_velocity_m_s`]).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn apply_robot_fields(
    mut clusters: Query<(MethodItem, &mut ClusterAvoidance)>,
    robots: Query<RobotActuatorItem>,
) {
    let robot_fields = |m: &AvoidanceMethod| *m == AvoidanceMethod::RobotFields;
    for (item, mut avoidance) in &mut clusters {
        if let Some(inputs) = item.inputs(robot_fields, &robots) {
            avoidance.robot_velocity_m_s = repulsion(&item.law.0, &inputs)
                .map(|r| r.robot_repulsion_m_s.iter().map(|v| [v.x, v.y]).collect())
                .unwrap_or_default();
        }
    }
}

/// [`ControlSystems::Avoidance`], ORCA per robot with the formation controller's velocity
/// its preferred one: what each robot adds to it ([`ClusterAvoidance::robot_velocity_m_s`]).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn apply_orca(
    mut clusters: Query<(
        MethodItem,
        &ClusterCommand,
        &ControllerRate,
        &ObstacleSensing,
        &mut ClusterAvoidance,
    )>,
    robots: Query<RobotActuatorItem>,
    bodies: Query<RobotBodyItem>,
    obstacles: Query<(&Obstacle, Option<&VisionFix>)>,
) {
    let orca = |m: &AvoidanceMethod| matches!(m, AvoidanceMethod::Orca(_));
    // The outlines ground truth and vision place, computed once a tick when needed.
    let mut worlds: [Option<SeenWorld>; 2] = [None, None];
    for (item, command, rate, sensing, mut avoidance) in &mut clusters {
        let (AvoidanceMethod::Orca(params), Some(inputs)) =
            (item.method, item.inputs(orca, &robots))
        else {
            continue;
        };
        let sensing = *sensing;
        let seen = match sensing {
            ObstacleSensing::GroundTruth => Some(0),
            ObstacleSensing::Vision => Some(1),
            ObstacleSensing::Sonar => None,
        }
        .map(|k| {
            &*worlds[k]
                .get_or_insert_with(|| SeenWorld::new(seen_outlines(sensing, &obstacles, &bodies)))
        });
        let around = OrcaAround {
            params,
            last: &command.robot_velocity,
            seen,
            radius_m: item.law.0.detection_radius_m,
            time_step_s: 1.0 / rate.rate_hz,
        };
        avoidance.robot_velocity_m_s =
            orca_velocities(&around, &inputs, &robots).unwrap_or_default();
    }
}

/// [`ControlSystems::Avoidance`], a barrier filter per robot on the formation
/// controller's velocity, with no repulsion: what each robot adds to it
/// ([`ClusterAvoidance::robot_velocity_m_s`]).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn apply_barrier(
    mut clusters: Query<(MethodItem, &mut ClusterAvoidance)>,
    robots: Query<RobotActuatorItem>,
) {
    let barrier = |m: &AvoidanceMethod| matches!(m, AvoidanceMethod::Barrier(_));
    for (item, mut avoidance) in &mut clusters {
        let (AvoidanceMethod::Barrier(params), Some(inputs)) =
            (item.method, item.inputs(barrier, &robots))
        else {
            continue;
        };
        avoidance.robot_velocity_m_s = barrier_velocities(params, &inputs).unwrap_or_default();
    }
}

/// [`ControlSystems::Avoidance`], after the cluster-level law: the escape of every cluster
/// that has one ([`Escape`]) and avoids by that law, started when it stalls and ended when
/// it moves on ([`ClusterEscape`]).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn escape_deadlocks(
    time: Res<Time>,
    seed: Option<Res<SensorSeed>>,
    mut clusters: Query<(MethodItem, &Escape, &ClusterAvoidance, &mut ClusterEscape)>,
    robots: Query<RobotActuatorItem>,
) {
    let now_s = state_time_s(&time);
    let seed = seed.map_or(0, |s| s.0);
    for (item, escape, avoidance, mut state) in &mut clusters {
        let Some(inputs) = item.inputs(AvoidanceMethod::is_cluster_law, &robots) else {
            continue;
        };
        let positions: Vec<Point2<f64>> = inputs.robot_poses.iter().map(|p| p.position_m).collect();
        update_escape(
            &escape.0,
            inputs.cluster,
            &positions,
            inputs.measured,
            seed,
            now_s,
            inputs.nominal,
            avoidance.repulsion.as_ref(),
            &mut state,
        );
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
    /// The pull of a formation's robots to their slots, 1/s ([`ProportionalLaw`]).
    formation_gain_per_s: f64,
    estimate: &'a ClusterEstimate,
    /// The measured cluster state C.
    measured: &'a ClusterVector,
    robot_poses: Vec<MeasuredPose>,
    /// Each robot at its measured pose, with its bounding radius, m.
    partners: Vec<(MeasuredPose, f64)>,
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
    let preferred = robot_rates(
        cluster,
        inputs.formation_gain_per_s,
        inputs.estimate,
        inputs.measured,
        inputs.nominal,
    )?;
    let world = OrcaWorld {
        params: around.params,
        partners: &inputs.partners,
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
        inputs.formation_gain_per_s,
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
                let v = barrier_velocity(barrier, i, &inputs.partners, &inputs.points[i], p).0;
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
