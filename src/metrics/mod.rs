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

mod estimation;

pub use estimation::*;

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::*;
use rstar::RTree;
use rstar::primitives::{GeomWithData, Rectangle};

use crate::chassis::Chassis;
use crate::control::{
    Cluster, ClusterMember, ClusterRead, ClusterReadItem, ClusterReference, Obstacle,
};
use crate::math::{
    ClusterKind, ClusterKindName, ClusterVector, MissionSchedule, ProgressMonitor, RobotPose,
    RobotPoses,
};

/// How close a waypoint mission's centroid must come to its last waypoint to have reached
/// it, m: a tenth of the farthest robot's distance from the centroid there, and at least
/// 2 cm.
pub fn goal_tolerance_m(kind: &ClusterKind, goal: &ClusterVector) -> f64 {
    let arm = kind.robot_speed_per_unit_rate(goal)[kind.theta_c_index()];
    (0.1 * arm).max(0.02)
}
use crate::sim::{
    ResetSimulation, SampleClock, TickSystems, heading_rad, robot_pose, tick_schedule,
};

/// Running totals of a run's metrics: the world's, and each cluster's.
#[derive(Resource, Debug, Clone, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct RunMetrics {
    /// Ticks recorded.
    pub steps: u64,
    /// Simulated time at the last tick, s.
    pub sim_time_s: f64,
    /// Contact starts between a robot and an obstacle or another robot.
    pub collisions: u32,
    /// The same, by what the robot ran into.
    pub collisions_by_kind: CollisionCounts,
    /// Smallest robot-obstacle distance so far, m (infinite with no obstacles).
    pub min_clearance_m: f64,
    /// Smallest distance so far between the bodies of two robots of different clusters,
    /// or of a cluster's robot and a robot in no cluster (parked or driving a path), m
    /// (infinite while there is no such pair).
    pub min_robot_clearance_m: f64,
    /// Each cluster's metrics, in the order the clusters were spawned.
    pub clusters: Vec<ClusterMetrics>,
    /// Each filtered robot's estimation metrics, in the order they were first recorded.
    pub estimation: Vec<RobotEstimationMetrics>,
    /// Where each robot's entry is in `estimation`.
    #[reflect(ignore)]
    estimation_index: ClusterIndex,
    /// Where each cluster's entry is in `clusters`.
    #[reflect(ignore)]
    index: ClusterIndex,
    /// Pairs of bodies within Rapier's prediction distance that have not touched since
    /// they came within it.
    #[reflect(ignore)]
    near_contacts: Vec<(Entity, Entity)>,
}

impl RunMetrics {
    /// The metrics of `cluster`, added (as `name`) if it has none yet.
    pub fn entry(&mut self, cluster: Entity, name: &str) -> &mut ClusterMetrics {
        self.entry_named(cluster, || name.to_string())
    }

    /// The metrics of `cluster`, added (named by `name`) if it has none yet.
    fn entry_named(
        &mut self,
        cluster: Entity,
        name: impl FnOnce() -> String,
    ) -> &mut ClusterMetrics {
        let k = self.index.find(
            cluster,
            &mut self.clusters,
            |c| c.cluster,
            || ClusterMetrics::new(cluster, name()),
        );
        &mut self.clusters[k]
    }
}

/// Where each cluster's (or robot's) entry is in a per-entity list, so that a tick finds
/// every one in constant time; a list changed behind its back is searched instead.
#[derive(Debug, Clone, Default, PartialEq)]
struct ClusterIndex(bevy::platform::collections::HashMap<Entity, usize>);

impl ClusterIndex {
    /// The position of `cluster`'s entry in `list` (whose entries name their cluster by
    /// `of`), pushing `new()` if it has none.
    fn find<T>(
        &mut self,
        cluster: Entity,
        list: &mut Vec<T>,
        of: impl Fn(&T) -> Entity,
        new: impl FnOnce() -> T,
    ) -> usize {
        if let Some(&k) = self.0.get(&cluster)
            && list.get(k).is_some_and(|entry| of(entry) == cluster)
        {
            return k;
        }
        let k = list
            .iter()
            .position(|entry| of(entry) == cluster)
            .unwrap_or_else(|| {
                list.push(new());
                list.len() - 1
            });
        self.0.insert(cluster, k);
        k
    }
}

impl Default for RunMetrics {
    fn default() -> Self {
        Self {
            steps: 0,
            sim_time_s: 0.0,
            collisions: 0,
            collisions_by_kind: CollisionCounts::default(),
            min_clearance_m: f64::INFINITY,
            min_robot_clearance_m: f64::INFINITY,
            clusters: Vec::new(),
            estimation: Vec::new(),
            estimation_index: ClusterIndex::default(),
            index: ClusterIndex::default(),
            near_contacts: Vec::new(),
        }
    }
}

/// Contact starts by what a robot ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Reflect, serde::Serialize)]
pub struct CollisionCounts {
    /// A robot and an obstacle.
    pub robot_obstacle: u32,
    /// Two robots of one cluster.
    pub within_cluster: u32,
    /// Robots of two clusters, or a robot and one in no cluster.
    pub between_clusters: u32,
}

/// Running statistics of one error over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Reflect)]
pub struct ErrorStats {
    /// Largest |error| so far.
    pub max_abs: f64,
    /// Sum of squared errors.
    sum_sq: f64,
    /// Samples so far.
    samples: u64,
    /// The error at the last sample.
    pub last: f64,
}

impl ErrorStats {
    /// Adds one sample.
    pub fn add(&mut self, error: f64) {
        self.max_abs = self.max_abs.max(error.abs());
        self.sum_sq += error * error;
        self.samples += 1;
        self.last = error;
    }

    /// RMS over the samples (0 before the first).
    pub fn rms(&self) -> f64 {
        (self.sum_sq / self.samples.max(1) as f64).sqrt()
    }
}

/// The error statistics of one shape variable of a cluster's kind.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ShapeVariableMetrics {
    /// The variable's name (`d`, `p`, `q`, `beta`, `scale`).
    pub variable: String,
    /// Its SI unit (`m`, `rad`, `1`).
    pub unit: &'static str,
    /// Its error against the reference.
    pub error: ErrorStats,
}

/// One cluster's running metrics, from ground truth against its reference.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ClusterMetrics {
    /// The cluster's entity.
    pub cluster: Entity,
    /// Its name.
    pub name: String,
    /// Its kind (`None` before the first tick).
    pub kind: Option<ClusterKindName>,
    /// Ticks recorded for it.
    pub steps: u64,
    /// Each shape variable's error, in the kind's order.
    pub shape_variables: Vec<ShapeVariableMetrics>,
    /// The largest distance from a robot to its place in the reference's shape, m.
    pub shape_error_m: ErrorStats,
    /// Largest |theta_c error| so far, rad.
    pub max_abs_theta_c_error_rad: f64,
    /// Sum of squared theta_c errors, rad².
    sum_sq_theta_c_error: f64,
    /// Largest |separation error| so far, m.
    pub max_abs_separation_error_m: f64,
    /// Sum of squared separation errors, m².
    sum_sq_separation_error: f64,
    /// theta_c error at the last tick, rad.
    pub final_theta_c_error_rad: f64,
    /// Separation error at the last tick, m.
    pub final_separation_error_m: f64,
    /// The true centroid at the last tick, m.
    pub final_centroid_m: [f64; 2],
    /// Length of the centroid's path, m.
    pub path_length_m: f64,
    /// Controller updates so far.
    pub controller_updates: u64,
    /// Controller updates whose command was scaled down to the robots' wheel-speed limits.
    pub scaled_updates: u64,
    /// Progress along the mission, from ground truth.
    #[reflect(ignore)]
    pub progress: ProgressMonitor,
    /// Time deadlocked so far, s.
    pub deadlock_s: f64,
    /// When a waypoint mission's goal was reached, mission time, s.
    pub time_to_goal_s: Option<f64>,
    /// Escapes the controller started.
    pub escapes: u64,
    /// Contact starts of this cluster's robots (with an obstacle, with each other, or with
    /// another robot), counted as the run's `collisions` are.
    pub collisions: u32,
    /// Paths a `Goal` mission's planner made, the first included.
    pub plans: u64,
    /// Of those, repairs of its kept search.
    pub repairs: u64,
    /// Lattice states its plans and repairs expanded.
    pub planning_states: u64,
    /// Wall time its planning took, s.
    pub planning_time_s: f64,
    /// The length of a `Goal` mission's first planned path, m.
    pub planned_length_m: Option<f64>,
    /// The mission's own speed, m/s (`math::Mission::cruise_speed_m_s`).
    pub cruise_speed_m_s: Option<f64>,
    /// Robot commands the safety layer changed.
    pub safety_interventions: u64,
}

impl ClusterMetrics {
    /// Nothing recorded yet for `cluster`, called `name`.
    pub fn new(cluster: Entity, name: String) -> Self {
        Self {
            cluster,
            name,
            kind: None,
            steps: 0,
            shape_variables: Vec::new(),
            shape_error_m: ErrorStats::default(),
            max_abs_theta_c_error_rad: 0.0,
            sum_sq_theta_c_error: 0.0,
            max_abs_separation_error_m: 0.0,
            sum_sq_separation_error: 0.0,
            final_theta_c_error_rad: 0.0,
            final_separation_error_m: 0.0,
            final_centroid_m: [0.0, 0.0],
            path_length_m: 0.0,
            controller_updates: 0,
            scaled_updates: 0,
            progress: ProgressMonitor::default(),
            deadlock_s: 0.0,
            time_to_goal_s: None,
            escapes: 0,
            collisions: 0,
            plans: 0,
            repairs: 0,
            planning_states: 0,
            planning_time_s: 0.0,
            planned_length_m: None,
            cruise_speed_m_s: None,
            safety_interventions: 0,
        }
    }

    /// RMS of the theta_c error over the run, rad.
    pub fn rms_theta_c_error_rad(&self) -> f64 {
        (self.sum_sq_theta_c_error / self.steps.max(1) as f64).sqrt()
    }

    /// RMS of the separation error over the run, m.
    pub fn rms_separation_error_m(&self) -> f64 {
        (self.sum_sq_separation_error / self.steps.max(1) as f64).sqrt()
    }

    /// The fraction of controller updates whose command was scaled down so that every
    /// robot's wheels stay within their speed limit (0 before the first update).
    pub fn saturated_fraction(&self) -> f64 {
        self.scaled_updates as f64 / self.controller_updates.max(1) as f64
    }

    /// Adds one tick at `now_s` of `true_cluster` against `desired` of the cluster `c`,
    /// its progress against the nominal command, and the controller's counts.
    fn record(
        &mut self,
        now_s: f64,
        c: &ClusterReadItem,
        true_cluster: &ClusterVector,
        desired: &ClusterVector,
    ) {
        let kind = &c.cluster.kind;
        self.record_progress(now_s, c, true_cluster);
        let error = kind.difference(true_cluster, desired);
        let theta_error = error[kind.theta_c_index()];
        // A pair's separation is 2d: twice its d error.
        let separation_error = match kind {
            ClusterKind::Pair => 2.0 * error[2],
            _ => 0.0,
        };
        if self.kind.is_none() {
            self.kind = Some(kind.kind_name());
            self.shape_variables = kind
                .variables()
                .into_iter()
                .filter(|v| v.role.is_shape())
                .map(|v| ShapeVariableMetrics {
                    variable: v.name,
                    unit: v.role.unit(),
                    error: ErrorStats::default(),
                })
                .collect();
        }
        let shape_indices = (0..kind.dimension()).filter(|k| kind.role(*k).is_shape());
        for (metrics, k) in self.shape_variables.iter_mut().zip(shape_indices) {
            metrics.error.add(error[k]);
        }
        if let Ok(distance) = kind.shape_error_m(true_cluster, desired) {
            self.shape_error_m.add(distance);
        }
        if self.steps > 0 {
            self.path_length_m += (true_cluster.xc() - self.final_centroid_m[0])
                .hypot(true_cluster.yc() - self.final_centroid_m[1]);
        }
        self.steps += 1;
        self.max_abs_theta_c_error_rad = self.max_abs_theta_c_error_rad.max(theta_error.abs());
        self.sum_sq_theta_c_error += theta_error * theta_error;
        self.max_abs_separation_error_m =
            self.max_abs_separation_error_m.max(separation_error.abs());
        self.sum_sq_separation_error += separation_error * separation_error;
        self.final_theta_c_error_rad = theta_error;
        self.final_separation_error_m = separation_error;
        self.final_centroid_m = [true_cluster.xc(), true_cluster.yc()];
        self.controller_updates = c.clock.updates;
        self.scaled_updates = c.command.scaled_updates;
        self.escapes = c.escape.escapes;
        self.plans = c.plan.plans;
        self.repairs = c.plan.repairs;
        self.planning_states = c.plan.expanded;
        self.planning_time_s = c.plan.planning_time_s;
        if self.planned_length_m.is_none() {
            self.planned_length_m = c.plan.path.as_ref().map(|p| p.length_m);
        }
        self.safety_interventions = c.command.safety_interventions;
    }

    /// The tick's progress and deadlock time, and a waypoint mission's arrival.
    fn record_progress(&mut self, now_s: f64, c: &ClusterReadItem, true_cluster: &ClusterVector) {
        let kind = &c.cluster.kind;
        let centroid = true_cluster.centroid();
        let nominal = &c.nominal.0;
        let commanded = match nominal.0.len() {
            n if n == kind.dimension() => nalgebra::Vector2::new(nominal[0], nominal[1]),
            _ => nalgebra::Vector2::zeros(),
        };
        if self.steps == 0 {
            self.cruise_speed_m_s = c.cluster.reference.cruise_speed_m_s();
            self.progress =
                ProgressMonitor::default().for_mission(c.cluster.reference.cruise_speed_m_s());
        }
        self.progress.add(now_s, centroid, commanded);
        self.deadlock_s = self.progress.deadlock_s;
        if self.time_to_goal_s.is_none()
            && let (Some(MissionSchedule::Legs { legs, end }), Some(started_s)) =
                (&c.desired.schedule, c.clock.started_at_s)
        {
            let t = now_s - started_s;
            let arrived = (centroid - end.centroid()).norm() <= goal_tolerance_m(kind, end);
            if arrived && t >= legs.last().map_or(0.0, |leg| leg.end_s) {
                self.time_to_goal_s = Some(t);
            }
        }
    }

    /// Progress over commanded distance over the run (`None` before any command).
    pub fn efficacy(&self) -> Option<f64> {
        self.progress.efficacy()
    }
}

/// One sample of the run's time series; cluster-space values in the kind's order.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct SeriesRow {
    /// Simulated time, s.
    pub time_s: f64,
    /// Each robot's true pose, robot 1 first.
    pub true_robots: Vec<RobotPose>,
    /// True cluster state.
    pub true_cluster: ClusterVector,
    /// The controller's estimate of the cluster state, if it has one.
    pub measured_cluster: Option<ClusterVector>,
    /// The reference C_des.
    pub desired: ClusterVector,
    /// The P law's command.
    pub proportional: ClusterVector,
    /// The avoidance law's cluster velocity (zero when off).
    pub avoidance: ClusterVector,
    /// The total cluster-space command, after scaling to the wheels' limits.
    pub command: ClusterVector,
    /// The factor the command was scaled by (1: not scaled).
    pub command_scale: f64,
    /// Smallest robot-obstacle distance at this sample, m.
    pub clearance_m: f64,
}

/// One cluster's time series.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ClusterSeries {
    /// The cluster's entity.
    pub cluster: Entity,
    /// Its name.
    pub name: String,
    /// Its kind (set at its first sample).
    pub kind: ClusterKind,
    /// The samples.
    #[reflect(ignore)]
    pub rows: Vec<SeriesRow>,
}

/// The run's time series, one per cluster, sampled at `series_rate_hz`.
#[derive(Resource, Debug, Clone, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct RunSeries {
    /// Samples per second, Hz.
    pub series_rate_hz: f64,
    /// Whether samples are kept. A run that writes no CSV or plot can switch this off,
    /// so that its memory stays flat however long it runs.
    pub recording: bool,
    /// Each cluster's samples, in the order the clusters were spawned.
    pub clusters: Vec<ClusterSeries>,
    clock: Option<SampleClock>,
    /// Where each cluster's entry is in `clusters`.
    #[reflect(ignore)]
    index: ClusterIndex,
}

impl Default for RunSeries {
    /// Ten samples per second, recorded.
    fn default() -> Self {
        Self {
            series_rate_hz: 10.0,
            recording: true,
            clusters: Vec::new(),
            clock: None,
            index: ClusterIndex::default(),
        }
    }
}

impl RunSeries {
    /// The series of `cluster`, added (as `name`) if it has none yet.
    pub fn entry(&mut self, cluster: Entity, name: &str) -> &mut ClusterSeries {
        self.entry_named(cluster, || name.to_string())
    }

    /// The series of `cluster`, added (named by `name`) if it has none yet.
    fn entry_named(
        &mut self,
        cluster: Entity,
        name: impl FnOnce() -> String,
    ) -> &mut ClusterSeries {
        let k = self.index.find(
            cluster,
            &mut self.clusters,
            |c| c.cluster,
            || ClusterSeries {
                cluster,
                name: name(),
                kind: ClusterKind::Pair,
                rows: Vec::new(),
            },
        );
        &mut self.clusters[k]
    }

    /// The first cluster's samples (none before a cluster is recorded).
    pub fn first_rows(&self) -> &[SeriesRow] {
        self.clusters.first().map_or(&[], |c| &c.rows)
    }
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

/// Bodies closer than this are in contact, m: Rapier's allowed penetration at a length
/// unit of one metre. Rapier starts a contact (and its `CollisionEvent`) at its prediction
/// distance, 2 cm, so that its solver sees the contact coming; those bodies have not met.
pub const CONTACT_DISTANCE_M: f64 = 1e-3;

/// Counts contact starts between a robot and an obstacle or another robot, by kind: a pair
/// Rapier reports within its prediction distance counts once, when its bodies come closer
/// than [`CONTACT_DISTANCE_M`], and again only after Rapier has reported them apart.
pub fn count_collisions(
    mut events: MessageReader<CollisionEvent>,
    robots: Query<(Option<&ClusterMember>, &Transform, &Collider), With<Chassis>>,
    obstacles: Query<(&Transform, &Collider), With<Obstacle>>,
    mut metrics: ResMut<RunMetrics>,
) {
    let metrics = &mut *metrics;
    for event in events.read() {
        match *event {
            CollisionEvent::Started(a, b, _) => metrics.near_contacts.push((a, b)),
            CollisionEvent::Stopped(a, b, _) => metrics
                .near_contacts
                .retain(|&pair| pair != (a, b) && pair != (b, a)),
        }
    }
    let (counts, by_kind, per_cluster) = (
        &mut metrics.collisions,
        &mut metrics.collisions_by_kind,
        &mut metrics.clusters,
    );
    metrics.near_contacts.retain(|&(a, b)| {
        let body = |e: Entity| {
            robots
                .get(e)
                .map(|(_, t, c)| (t, c))
                .or_else(|_| obstacles.get(e))
        };
        let kind = match (robots.get(a), robots.get(b)) {
            (Ok((Some(x), ..)), Ok((Some(y), ..))) if x == y => CollisionKind::WithinCluster,
            (Ok(_), Ok(_)) => CollisionKind::BetweenClusters,
            (Ok(_), Err(_)) if obstacles.contains(b) => CollisionKind::RobotObstacle,
            (Err(_), Ok(_)) if obstacles.contains(a) => CollisionKind::RobotObstacle,
            _ => return false,
        };
        let (Ok((pose_a, shape_a)), Ok((pose_b, shape_b))) = (body(a), body(b)) else {
            return false;
        };
        let touching = parry::query::distance(
            &parry_pose(pose_a),
            shape_a.raw.as_ref(),
            &parry_pose(pose_b),
            shape_b.raw.as_ref(),
        )
        .is_ok_and(|d| f64::from(d) < CONTACT_DISTANCE_M);
        if touching {
            *counts += 1;
            match kind {
                CollisionKind::RobotObstacle => by_kind.robot_obstacle += 1,
                CollisionKind::WithinCluster => by_kind.within_cluster += 1,
                CollisionKind::BetweenClusters => by_kind.between_clusters += 1,
            }
            let member = |e: Entity| robots.get(e).ok().and_then(|(m, ..)| m).map(|m| m.0);
            let (first, second) = (member(a), member(b));
            for cluster in [first, second.filter(|c| Some(*c) != first)]
                .into_iter()
                .flatten()
            {
                if let Some(m) = per_cluster.iter_mut().find(|m| m.cluster == cluster) {
                    m.collisions += 1;
                }
            }
        }
        !touching
    });
}

/// What a robot ran into.
enum CollisionKind {
    /// An obstacle.
    RobotObstacle,
    /// The other robot of its cluster.
    WithinCluster,
    /// A robot of another cluster, or one in no cluster.
    BetweenClusters,
}

fn parry_pose(transform: &Transform) -> parry::math::Pose {
    parry::math::Pose::new(
        transform.translation.truncate(),
        heading_rad(transform) as f32,
    )
}

/// The obstacles' bounding boxes in an R*-tree, for the clearance: rebuilt when an
/// obstacle is added, moved or removed.
#[derive(Default)]
pub struct ObstacleBoxes {
    tree: RTree<GeomWithData<Rectangle<[f64; 2]>, Entity>>,
    count: usize,
}

/// Slack, m, by which a pair's lower bound must exceed the best distance so far before the
/// pair is skipped, far above parry's rounding, so that the smallest distance found is
/// exactly the one every pair would give.
const CLEARANCE_PRUNE_SLACK_M: f64 = 1e-3;

/// What the clearance reads of each obstacle.
type ObstacleItem = (Entity, &'static Transform, &'static Collider);

/// Obstacles added, moved or reshaped since the last tick.
type ObstacleMoved = (With<Obstacle>, Or<(Changed<Transform>, Changed<Collider>)>);

/// The obstacles and their boxes' index, for [`record_run`]'s clearance.
#[derive(SystemParam)]
pub struct ObstacleClearance<'w, 's> {
    obstacles: Query<'w, 's, ObstacleItem, With<Obstacle>>,
    moved: Query<'w, 's, (), ObstacleMoved>,
    boxes: Local<'s, ObstacleBoxes>,
}

impl ObstacleClearance<'_, '_> {
    /// The smallest distance between a robot's body and an obstacle this tick, m
    /// (infinite without obstacles): for each robot, obstacles in order of their boxes'
    /// distance from the robot's bounding circle, until that lower bound passes the best
    /// so far.
    fn tick_clearance_m(&mut self, bodies: &Query<(&Transform, &Collider), With<Chassis>>) -> f64 {
        self.refresh_boxes();
        let mut clearance = f64::INFINITY;
        if self.boxes.count == 0 {
            return clearance;
        }
        for (body_pose, body) in bodies {
            let body_pose = parry_pose(body_pose);
            let sphere = body.raw.compute_bounding_sphere(&body_pose);
            let centre = [f64::from(sphere.center.x), f64::from(sphere.center.y)];
            let radius = f64::from(sphere.radius);
            for (near, distance_2) in self
                .boxes
                .tree
                .nearest_neighbor_iter_with_distance_2(centre)
            {
                if distance_2.sqrt() - radius > clearance + CLEARANCE_PRUNE_SLACK_M {
                    break;
                }
                let Ok((_, obstacle_pose, obstacle)) = self.obstacles.get(near.data) else {
                    continue;
                };
                if let Ok(d) = parry::query::distance(
                    &body_pose,
                    body.raw.as_ref(),
                    &parry_pose(obstacle_pose),
                    obstacle.raw.as_ref(),
                ) {
                    clearance = clearance.min(f64::from(d));
                }
            }
        }
        clearance
    }

    /// Rebuilds the boxes' index if an obstacle was added, moved, reshaped or removed
    /// since the last tick.
    fn refresh_boxes(&mut self) {
        let count = self.obstacles.iter().len();
        if count == self.boxes.count && self.moved.is_empty() {
            return;
        }
        let rectangles = self
            .obstacles
            .iter()
            .map(|(entity, pose, collider)| {
                let aabb = collider.raw.compute_aabb(&parry_pose(pose));
                GeomWithData::new(
                    Rectangle::from_corners(
                        [f64::from(aabb.mins.x), f64::from(aabb.mins.y)],
                        [f64::from(aabb.maxs.x), f64::from(aabb.maxs.y)],
                    ),
                    entity,
                )
            })
            .collect();
        self.boxes.tree = RTree::bulk_load(rectangles);
        self.boxes.count = count;
    }
}

/// One robot's bounding circle for the robot clearance, and the cluster it is in.
#[derive(Debug, Clone, Copy)]
struct RobotCircle {
    centre: [f64; 2],
    radius_m: f64,
    /// Whether the body is the disc itself (its distance needs no shape query).
    is_disc: bool,
    robot: Entity,
    cluster: Option<Entity>,
}

impl RobotCircle {
    /// Whether the distance between the two robots counts: robots of different clusters,
    /// or a cluster's robot and one in no cluster.
    fn counts_with(&self, other: &RobotCircle) -> bool {
        self.cluster != other.cluster && (self.cluster.is_some() || other.cluster.is_some())
    }
}

/// What the robot clearance reads of each robot.
type RobotBodyItem = (
    Entity,
    &'static Transform,
    &'static Collider,
    Option<&'static ClusterMember>,
);

/// The smallest cell of the robot clearance's grid, m.
const ROBOT_GRID_CELL_M: f64 = 2.0;

/// How much farther than the closest pair a pair may be and still be kept on the robot
/// clearance's list of near pairs, m: the list stands until robots have moved half this.
const NEAR_PAIRS_SKIN_M: f64 = 0.1;

/// The robot clearance's state, kept between ticks: the robots' bounding circles (in the
/// query's order), the grid order that finds near pairs, and the near pairs themselves
/// (a Verlet list). Each tick measures only the listed pairs; the list is found again,
/// through the grid, when robots were added or removed or have moved so far that a pair
/// off the list could be the closest. Once the world has its robots nothing is allocated.
#[derive(Default)]
pub struct RobotGrid {
    circles: Vec<RobotCircle>,
    /// (cell key, index into `circles`), sorted by key.
    order: Vec<(u64, u32)>,
    /// The pairs (indices into `circles`) within the closest distance plus
    /// [`NEAR_PAIRS_SKIN_M`] when the list was made.
    near: Vec<(u32, u32)>,
    /// Each robot's entity and centre when the list was made.
    anchors: Vec<(Entity, [f64; 2])>,
    /// Pairs off the list were farther apart than this when it was made, m.
    listed_within_m: f64,
}

/// The grid cell key of a position: rows of y, then x, each offset so that keys sort as
/// the cells do.
fn cell_key(cx: i64, cy: i64) -> u64 {
    let offset = |c: i64| (c + (1 << 31)).clamp(0, u32::MAX.into()) as u64;
    offset(cy) << 32 | offset(cx)
}

/// The lower bound of the distance between two robots' bodies from their circles, m, and
/// whether it counts (robots of different clusters, or a cluster's and one in none).
fn circle_gap_m(a: &RobotCircle, b: &RobotCircle) -> Option<f64> {
    a.counts_with(b).then(|| {
        let (dx, dy) = (b.centre[0] - a.centre[0], b.centre[1] - a.centre[1]);
        dx.hypot(dy) - a.radius_m - b.radius_m
    })
}

/// The robots and their grid, for [`record_run`]'s robot clearance.
#[derive(SystemParam)]
pub struct RobotClearance<'w, 's> {
    robots: Query<'w, 's, RobotBodyItem, With<Chassis>>,
    grid: Local<'s, RobotGrid>,
}

impl RobotClearance<'_, '_> {
    /// The distance between the bodies of two robots, m: two discs from their circles,
    /// other shapes by parry (infinite if either is gone).
    fn distance_m(&self, a: &RobotCircle, b: &RobotCircle) -> f64 {
        if a.is_disc && b.is_disc {
            let (dx, dy) = (b.centre[0] - a.centre[0], b.centre[1] - a.centre[1]);
            return (dx.hypot(dy) - a.radius_m - b.radius_m).max(0.0);
        }
        match (self.robots.get(a.robot), self.robots.get(b.robot)) {
            (Ok((_, pose_a, body_a, _)), Ok((_, pose_b, body_b, _))) => parry::query::distance(
                &parry_pose(pose_a),
                body_a.raw.as_ref(),
                &parry_pose(pose_b),
                body_b.raw.as_ref(),
            )
            .map_or(f64::INFINITY, f64::from),
            _ => f64::INFINITY,
        }
    }

    /// The smallest distance between two robots whose distance counts
    /// ([`RunMetrics::min_robot_clearance_m`]) this tick, m (infinite without such a
    /// pair).
    fn tick_clearance_m(&mut self) -> f64 {
        let mut grid = std::mem::take(&mut *self.grid);
        let clearance = self.clearance_with(&mut grid);
        *self.grid = grid;
        clearance
    }

    fn clearance_with(&self, grid: &mut RobotGrid) -> f64 {
        grid.circles.clear();
        grid.circles
            .extend(self.robots.iter().map(|(robot, pose, body, member)| {
                let (centre, radius_m, is_disc) = match body.raw.as_ball() {
                    Some(ball) => (pose.translation.truncate(), ball.radius, true),
                    None => {
                        let sphere = body.raw.compute_bounding_sphere(&parry_pose(pose));
                        (sphere.center, sphere.radius, false)
                    }
                };
                RobotCircle {
                    centre: [f64::from(centre.x), f64::from(centre.y)],
                    radius_m: f64::from(radius_m),
                    is_disc,
                    robot,
                    cluster: member.map(|m| m.0),
                }
            }));
        if grid.circles.iter().all(|c| c.cluster.is_none()) {
            grid.near.clear();
            grid.anchors.clear();
            return f64::INFINITY;
        }
        // How far any robot has moved since the list was made (infinite if the robots
        // are not those it was made for).
        let moved_m = if grid.anchors.len() == grid.circles.len() {
            grid.anchors
                .iter()
                .zip(&grid.circles)
                .map(|((robot, at), c)| {
                    if *robot == c.robot {
                        (c.centre[0] - at[0]).hypot(c.centre[1] - at[1])
                    } else {
                        f64::INFINITY
                    }
                })
                .fold(0.0, f64::max)
        } else {
            f64::INFINITY
        };
        let listed = grid
            .near
            .iter()
            .map(|&(i, j)| self.distance_m(&grid.circles[i as usize], &grid.circles[j as usize]))
            .fold(f64::INFINITY, f64::min);
        // A pair off the list was farther apart than `listed_within_m` when it was made,
        // and each of its robots has moved at most `moved_m` since.
        if listed <= grid.listed_within_m - 2.0 * moved_m {
            return listed;
        }
        self.list_near_pairs(grid)
    }

    /// Finds the closest pair and lists every pair within [`NEAR_PAIRS_SKIN_M`] of it,
    /// from the grid (cells at least four times the widest robot's radius, each robot
    /// against its own and the neighbouring cells), or, when the closest pair is too far
    /// apart for the grid to see, by a sweep along x over every pair; returns the closest
    /// distance.
    fn list_near_pairs(&self, grid: &mut RobotGrid) -> f64 {
        let RobotGrid {
            circles,
            order,
            near,
            anchors,
            listed_within_m,
        } = grid;
        let widest_m = circles.iter().map(|c| c.radius_m).fold(0.0, f64::max);
        let cell_m = ROBOT_GRID_CELL_M.max(4.0 * widest_m);
        let cell = |c: &RobotCircle| {
            (
                (c.centre[0] / cell_m).floor() as i64,
                (c.centre[1] / cell_m).floor() as i64,
            )
        };
        order.clear();
        order.extend(circles.iter().enumerate().map(|(i, c)| {
            let (cx, cy) = cell(c);
            (cell_key(cx, cy), i as u32)
        }));
        order.sort_unstable_by_key(|entry| entry.0);
        // Every pair of neighbouring cells once: a robot's own cell after it and the next
        // cell along x, then the three cells of the next row.
        let grid_pairs = |visit: &mut dyn FnMut(u32, u32)| {
            for (at, &(_, i)) in order.iter().enumerate() {
                let (cx, cy) = cell(&circles[i as usize]);
                let row_end = cell_key(cx + 1, cy);
                for &(_, j) in order[at + 1..].iter().take_while(|(k, _)| *k <= row_end) {
                    visit(i, j);
                }
                let (from, to) = (cell_key(cx - 1, cy + 1), cell_key(cx + 1, cy + 1));
                let first = order.partition_point(|(k, _)| *k < from);
                for &(_, j) in order[first..].iter().take_while(|(k, _)| *k <= to) {
                    visit(i, j);
                }
            }
        };
        let mut closest = f64::INFINITY;
        grid_pairs(&mut |i, j| {
            let (a, b) = (&circles[i as usize], &circles[j as usize]);
            if circle_gap_m(a, b).is_some_and(|gap| gap <= closest + CLEARANCE_PRUNE_SLACK_M) {
                closest = closest.min(self.distance_m(a, b));
            }
        });
        let within = closest + NEAR_PAIRS_SKIN_M;
        near.clear();
        if within + 2.0 * widest_m + CLEARANCE_PRUNE_SLACK_M <= cell_m {
            grid_pairs(&mut |i, j| {
                let (a, b) = (&circles[i as usize], &circles[j as usize]);
                if circle_gap_m(a, b).is_some_and(|gap| gap <= within) {
                    near.push((i, j));
                }
            });
        } else {
            // Farther apart than the grid sees: every pair, swept along x.
            order.sort_unstable_by(|a, b| {
                circles[a.1 as usize].centre[0].total_cmp(&circles[b.1 as usize].centre[0])
            });
            let sweep = |reach_of: &dyn Fn() -> f64, visit: &mut dyn FnMut(u32, u32)| {
                for (at, &(_, i)) in order.iter().enumerate() {
                    let a = &circles[i as usize];
                    for &(_, j) in &order[at + 1..] {
                        let b = &circles[j as usize];
                        if b.centre[0] - a.centre[0] - a.radius_m - widest_m > reach_of() {
                            break;
                        }
                        visit(i, j);
                    }
                }
            };
            let best = std::cell::Cell::new(f64::INFINITY);
            sweep(&|| best.get() + CLEARANCE_PRUNE_SLACK_M, &mut |i, j| {
                let (a, b) = (&circles[i as usize], &circles[j as usize]);
                if circle_gap_m(a, b).is_some_and(|gap| gap <= best.get() + CLEARANCE_PRUNE_SLACK_M)
                {
                    best.set(best.get().min(self.distance_m(a, b)));
                }
            });
            closest = best.get();
            let within = closest + NEAR_PAIRS_SKIN_M;
            sweep(&|| within, &mut |i, j| {
                let (a, b) = (&circles[i as usize], &circles[j as usize]);
                if circle_gap_m(a, b).is_some_and(|gap| gap <= within) {
                    near.push((i, j));
                }
            });
        }
        *listed_within_m = closest + NEAR_PAIRS_SKIN_M;
        anchors.clear();
        anchors.extend(circles.iter().map(|c| (c.robot, c.centre)));
        closest
    }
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
