//! What a run did, from ground truth: recorded in [`TickSystems::Record`], after Rapier's
//! step, every tick.
//!
//! | quantity | meaning |
//! |---|---|
//! | collisions | contact starts between a robot and an obstacle or another robot, by kind: robot-obstacle, within a cluster, between clusters; bodies in contact are closer than [`CONTACT_DISTANCE_M`] (Rapier's own contact events start 2 cm apart, its prediction distance) |
//! | clearance | smallest distance between a robot's body and any obstacle (parry) |
//! | robot clearance | smallest distance between the bodies of robots of different clusters, or of a cluster's robot and a robot in no cluster (parked or driving a path) |
//! | theta_c error | true theta_c minus the reference's, the short way round |
//! | separation error | a pair's true 2d minus the reference's 2d |
//! | shape variable errors | each shape variable of the cluster's kind (d; p, q, beta; scale) against the reference |
//! | shape error | the largest distance from a robot to where the reference's shape, placed at the true centroid and heading, puts it, m (any kind) |
//! | path length | length of the centroid's path |
//! | saturated fraction | share of controller updates whose command was scaled to the wheels' limits |
//! | progress, efficacy | the centroid's displacement along the nominal law's centroid command while that command asks for a meaningful share of the mission's speed, and its ratio to the distance so commanded (`math::ProgressMonitor`) |
//! | deadlock time | time the cluster was deadlocked: progress below [`DEFAULT_STALL_FRACTION`] of the commanded distance over the last [`DEFAULT_DEADLOCK_WINDOW_S`], counted from when the stall began |
//! | estimation | each filtered robot's position and heading error against the raw readings', and its filter's NEES ([`RobotEstimationMetrics`]) |
//! | time to goal | a waypoint mission's: the first time, once the reference has reached the last waypoint, that the centroid is within [`goal_tolerance_m`] of it |
//!
//! The reference is the mission's C_des at the current time (the pilot's integrated pose
//! for piloted runs). [`RunSeries`] keeps a time series at `series_rate_hz` for CSV files
//! and plots.
//!
//! [`TickSystems::Record`]: crate::sim::TickSystems::Record
//! [`DEFAULT_STALL_FRACTION`]: crate::math::DEFAULT_STALL_FRACTION
//! [`DEFAULT_DEADLOCK_WINDOW_S`]: crate::math::DEFAULT_DEADLOCK_WINDOW_S

mod clearance;
mod cluster;
mod collisions;
mod estimation;
mod run;
mod series;

pub use clearance::*;
pub use cluster::*;
pub use collisions::*;
pub use estimation::*;
pub use run::*;
pub use series::*;

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use crate::chassis::Chassis;
use crate::control::{Cluster, ClusterRead, ClusterReference};
use crate::math::{ClusterKind, ClusterVector, RobotPoses};
use crate::sim::{ResetSimulation, SampleClock, TickSystems, robot_pose, tick_schedule};

/// How close a waypoint mission's centroid must come to its last waypoint to have reached
/// it, m: a tenth of the farthest robot's distance from the centroid there, and at least
/// 2 cm.
pub fn goal_tolerance_m(kind: &ClusterKind, goal: &ClusterVector) -> f64 {
    let arm = kind.robot_speed_per_unit_rate(goal)[kind.theta_c_index()];
    (0.1 * arm).max(0.02)
}

/// Records [`RunMetrics`] and [`RunSeries`] for the robots ([`Chassis`]), obstacles and
/// clusters in the world, however they were spawned.
#[derive(Debug, Default, Clone, Copy)]
pub struct MetricsPlugin;

impl Plugin for MetricsPlugin {
    fn build(&self, app: &mut App) {
        let schedule = tick_schedule(app);
        app.register_type::<RunMetrics>()
            .register_type::<RunSeries>()
            .init_resource::<RunMetrics>()
            .init_resource::<RunSeries>()
            .add_observer(register_cluster)
            .add_systems(ResetSimulation, reset_metrics)
            .add_systems(
                schedule,
                (count_collisions, record_run, record_estimation)
                    .chain()
                    .in_set(TickSystems::Record),
            );
    }
}

/// Starts the metrics and the series afresh.
fn reset_metrics(mut commands: Commands) {
    commands.insert_resource(RunMetrics::default());
    commands.insert_resource(RunSeries::default());
}

/// Gives a new cluster its entries in [`RunMetrics`] and [`RunSeries`], so that clusters
/// are reported in the order they were spawned.
pub fn register_cluster(
    added: On<Add, Cluster>,
    names: Query<&Name>,
    mut metrics: ResMut<RunMetrics>,
    mut series: ResMut<RunSeries>,
) {
    let cluster = added.entity;
    let name = cluster_name(cluster, names.get(cluster).ok());
    metrics.entry(cluster, &name);
    series.entry(cluster, &name);
}

/// A cluster's name: its `Name`, or `cluster<index>`.
fn cluster_name(cluster: Entity, name: Option<&Name>) -> String {
    name.map_or_else(
        || format!("cluster{}", cluster.index_u32()),
        |n| n.to_string(),
    )
}

/// Updates the metrics with the tick's ground truth, and samples the series, for every
/// cluster.
#[allow(clippy::too_many_arguments)]
pub fn record_run(
    time: Res<Time>,
    clusters: Query<ClusterRead>,
    bodies: Query<(&Transform, &Collider), With<Chassis>>,
    robot_poses: Query<&Transform, With<Chassis>>,
    mut obstacles: ObstacleClearance,
    mut robots: RobotClearance,
    mut metrics: ResMut<RunMetrics>,
    mut series: ResMut<RunSeries>,
) {
    let now_s = time.elapsed_secs_f64();
    let clearance = obstacles.tick_clearance_m(&bodies);
    let robot_clearance = robots.tick_clearance_m();
    let m = &mut *metrics;
    m.steps += 1;
    m.sim_time_s = now_s;
    m.min_clearance_m = m.min_clearance_m.min(clearance);
    m.min_robot_clearance_m = m.min_robot_clearance_m.min(robot_clearance);
    let rate = series.series_rate_hz;
    let sample = series
        .clock
        .get_or_insert_with(|| SampleClock::new(rate, now_s))
        .due(now_s)
        && series.recording;
    for c in &clusters {
        let (entity, name, cluster) = (c.entity, c.name, c.cluster);
        let kind = &cluster.kind;
        let Some(true_robots) = cluster
            .robots
            .iter()
            .map(|r| robot_poses.get(*r).ok().map(robot_pose))
            .collect::<Option<RobotPoses>>()
        else {
            continue;
        };
        let Ok(true_cluster) = kind.forward_kinematics(&true_robots) else {
            continue;
        };
        let n = kind.dimension();
        let desired = match (&cluster.reference, c.clock.started_at_s) {
            (ClusterReference::Mission(mission), Some(started_s)) => match &c.desired.schedule {
                Some(schedule) => schedule.reference(now_s - started_s).0,
                None => mission.reference(kind, now_s - started_s).0,
            },
            _ if c.desired.pose.0.len() == n => c.desired.pose.clone(),
            (ClusterReference::Pilot { start }, _) => start.clone(),
            (ClusterReference::Mission(mission), None) => mission.reference(kind, 0.0).0,
        };
        m.entry_named(entity, || cluster_name(entity, name)).record(
            now_s,
            &c,
            &true_cluster,
            &desired,
        );
        if sample {
            let same = |v: &ClusterVector| {
                if v.0.len() == n {
                    v.clone()
                } else {
                    ClusterVector::zeros(n)
                }
            };
            let entry = series.entry_named(entity, || cluster_name(entity, name));
            entry.kind = kind.clone();
            entry.rows.push(SeriesRow {
                time_s: now_s,
                true_robots: true_robots.to_vec(),
                true_cluster,
                measured_cluster: c.estimate.pose.clone(),
                desired,
                proportional: same(&c.nominal.0),
                avoidance: c
                    .avoidance
                    .repulsion
                    .as_ref()
                    .map_or(ClusterVector::zeros(n), |a| a.to_cluster_vector(kind)),
                command: same(&c.command.total),
                command_scale: c.command.scale,
                clearance_m: clearance,
            });
        }
    }
}
