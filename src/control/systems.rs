//! The Estimate and Control systems.

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

use super::{
    AvoidanceMethod, Cluster, ClusterControlState, ClusterEstimate, ClusterReference,
    ControlStatus, ControllerLost, CustomControlLaw, EscapeState, MeasuredPose, Obstacle,
    ObstacleSensing, PilotInput, PoseSensing, RobotPath, RobotRate,
};
use crate::chassis::{Chassis, DriveCommand, DriveKind};
use crate::math::{
    BarrierParams, BarrierShare, BodyVelocity, ClusterKind, ClusterRepulsion, ClusterVector,
    EscapeField, EscapeMotion, EscapeParams, NoiseStream, ObstaclePoint, OrcaAgent, OrcaParams,
    PlacedShape, ProgressMonitor, RobotObstacles, RobotPose, barrier_constraint, barrier_filter,
    cluster_repulsion, holonomic_command, orca_polygon, orca_velocity, point_offset_command,
    wheel_speed_headroom,
};
use crate::sensors::{CompassReading, GpsFix, SensorSeed, SonarReadings, SonarRing, VisionFix};
use crate::sim::{SampleClock, heading_rad, state_time_s};

/// What [`estimate_clusters`] reads of each robot.
type RobotSensorsItem = (
    &'static Transform,
    Option<&'static PoseSensing>,
    Option<&'static GpsFix>,
    Option<&'static CompassReading>,
    Option<&'static VisionFix>,
);

/// A robot's pose as its [`PoseSensing`] measures it.
fn measured_pose(
    (pose, sensing, gps, compass, vision): (
        &Transform,
        Option<&PoseSensing>,
        Option<&GpsFix>,
        Option<&CompassReading>,
        Option<&VisionFix>,
    ),
) -> Option<MeasuredPose> {
    match sensing.copied().unwrap_or_default() {
        PoseSensing::GroundTruth => Some(MeasuredPose {
            position_m: Point2::new(f64::from(pose.translation.x), f64::from(pose.translation.y)),
            heading_rad: heading_rad(pose),
        }),
        PoseSensing::GpsCompass => {
            let fix = gps.filter(|g| !g.stale)?.latest?;
            let heading = compass.filter(|c| !c.stale)?.latest?;
            Some(MeasuredPose {
                position_m: Point2::new(f64::from(fix.position_m.x), f64::from(fix.position_m.y)),
                heading_rad: heading.heading_rad,
            })
        }
        PoseSensing::Vision => {
            let vision = vision.filter(|v| !v.stale)?;
            let m = vision.latest?;
            Some(MeasuredPose {
                position_m: Point2::new(f64::from(m.position_m.x), f64::from(m.position_m.y)),
                heading_rad: m.heading_rad?,
            })
        }
    }
}

/// Estimates each cluster's state from its robots' measured poses.
pub fn estimate_clusters(
    mut clusters: Query<(&Cluster, &mut ClusterEstimate)>,
    robots: Query<RobotSensorsItem>,
) {
    for (cluster, mut estimate) in &mut clusters {
        let estimate = &mut *estimate;
        estimate.robots.clear();
        estimate.robots.extend(
            cluster
                .robots
                .iter()
                .map(|robot| robots.get(*robot).ok().and_then(measured_pose)),
        );
        estimate.pose = robot_poses(&estimate.robots)
            .and_then(|poses| cluster.kind.forward_kinematics(&poses).ok());
    }
}

/// Every robot's pose in robot space, when every one is measured.
pub fn robot_poses(measured: &[Option<MeasuredPose>]) -> Option<Vec<RobotPose>> {
    measured
        .iter()
        .map(|m| m.map(|m| RobotPose::from_heading(m.position_m.x, m.position_m.y, m.heading_rad)))
        .collect()
}

/// Margin around a partner robot's outline inside which a sonar echo is taken to be that
/// partner and ignored, m.
const PARTNER_ECHO_MARGIN_M: f64 = 0.15;

/// What the control systems read and write of each robot.
type RobotActuatorItem = (
    &'static Chassis,
    Option<&'static SonarRing>,
    Option<&'static SonarReadings>,
    &'static mut DriveCommand,
);

/// An outline a cluster may avoid, where one kind of sensing puts it: an obstacle's, or
/// a robot's footprint (with the robot, so that its own cluster can skip it).
#[derive(Debug, Clone)]
struct SeenOutline {
    robot: Option<Entity>,
    outline: PlacedShape,
    gain: Option<f64>,
    /// A robot's bounding radius, m (0 for an obstacle).
    radius_m: f64,
    /// A robot's velocity as this sensing knows it, m/s (zero for an obstacle, and for a
    /// robot the tracker sees: it measures no velocity).
    velocity_m_s: Vector2<f64>,
}

/// The outlines one kind of sensing sees, with an R*-tree over their bounding boxes for
/// the clusters that look only within a detection radius.
struct SeenWorld {
    outlines: Vec<SeenOutline>,
    index: RTree<GeomWithData<Rectangle<[f64; 2]>, usize>>,
}

impl SeenWorld {
    fn new(outlines: Vec<SeenOutline>) -> Self {
        let boxes = outlines
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let (lo, hi) = s.outline.bounding_box();
                GeomWithData::new(Rectangle::from_corners([lo.x, lo.y], [hi.x, hi.y]), k)
            })
            .collect();
        Self {
            outlines,
            index: RTree::bulk_load(boxes),
        }
    }

    /// The outlines that may lie within `radius_m` of `p` (all of them without a radius).
    fn near(&self, p: Point2<f64>, radius_m: Option<f64>) -> Vec<&SeenOutline> {
        match radius_m {
            None => self.outlines.iter().collect(),
            Some(r) => self
                .index
                .locate_in_envelope_intersecting(AABB::from_corners(
                    [p.x - r, p.y - r],
                    [p.x + r, p.y + r],
                ))
                .map(|b| &self.outlines[b.data])
                .collect(),
        }
    }
}

/// What [`compute_cluster_avoidance`] reads of every robot, for the other clusters.
type RobotBodyItem = (
    Entity,
    &'static Transform,
    &'static Chassis,
    Option<&'static VisionFix>,
    Option<&'static bevy_rapier2d::prelude::Velocity>,
);

/// Every obstacle's and robot's outline as `sensing` sees it: true outlines, or outlines
/// placed where the tracker measured them (stale or missing measurements skipped).
fn seen_outlines(
    sensing: ObstacleSensing,
    obstacles: &Query<(&Obstacle, Option<&VisionFix>)>,
    bodies: &Query<RobotBodyItem>,
) -> Vec<SeenOutline> {
    let tracked = |fix: Option<&VisionFix>| fix.filter(|v| !v.stale).and_then(|v| v.latest);
    let vision = sensing == ObstacleSensing::Vision;
    let mut seen = Vec::new();
    for (obstacle, fix) in obstacles {
        let mut outline = obstacle.outline.clone();
        if vision {
            let Some(m) = tracked(fix) else {
                continue;
            };
            outline.position_m = Point2::new(f64::from(m.position_m.x), f64::from(m.position_m.y));
        }
        seen.push(SeenOutline {
            robot: None,
            outline,
            gain: obstacle.gain,
            radius_m: 0.0,
            velocity_m_s: Vector2::zeros(),
        });
    }
    for (entity, transform, Chassis(model), fix, velocity) in bodies {
        let (position, heading) = if vision {
            let Some(m) = tracked(fix) else {
                continue;
            };
            (
                Point2::new(f64::from(m.position_m.x), f64::from(m.position_m.y)),
                m.heading_rad.unwrap_or_else(|| heading_rad(transform)),
            )
        } else {
            (
                Point2::new(
                    f64::from(transform.translation.x),
                    f64::from(transform.translation.y),
                ),
                heading_rad(transform),
            )
        };
        let velocity_m_s = match (vision, velocity) {
            (false, Some(v)) => Vector2::new(f64::from(v.linear.x), f64::from(v.linear.y)),
            _ => Vector2::zeros(),
        };
        seen.push(SeenOutline {
            robot: Some(entity),
            outline: model.footprint.placed(position, heading),
            gain: None,
            radius_m: model.bounding_radius_m(),
            velocity_m_s,
        });
    }
    seen
}

/// The obstacle points robot `me` of a cluster with robots `own` sees, world frame, per
/// the cluster's sensing: the nearest point of every outline in `seen` (obstacles and
/// other clusters' robots) that may be within `radius_m`, or its sonar echoes less those
/// off its `partners` (the cluster's other robots: measured pose, bounding radius, m).
#[allow(clippy::too_many_arguments)]
fn obstacle_points(
    sensing: ObstacleSensing,
    me: MeasuredPose,
    own: &[Entity],
    partners: &[(MeasuredPose, f64)],
    sonar: Option<(&SonarRing, &SonarReadings)>,
    seen: Option<&SeenWorld>,
    radius_m: Option<f64>,
    now_s: f64,
    out: &mut Vec<ObstaclePoint>,
) {
    out.clear();
    match sensing {
        ObstacleSensing::GroundTruth | ObstacleSensing::Vision => {
            let Some(seen) = seen else {
                return;
            };
            for s in seen.near(me.position_m, radius_m) {
                if s.robot.is_some_and(|r| own.contains(&r)) {
                    continue;
                }
                out.push(ObstaclePoint {
                    position: s.outline.nearest_surface_point(me.position_m),
                    gain: s.gain,
                });
            }
        }
        ObstacleSensing::Sonar => {
            let Some((ring, readings)) = sonar else {
                return;
            };
            let cycle_s = ring.firing_interval_s * ring.transducers.len() as f64;
            let (s, c) = me.heading_rad.sin_cos();
            for reading in readings.latest.iter().flatten() {
                let Some(echo) = reading
                    .echo_body_m
                    .filter(|_| reading.time_s >= now_s - cycle_s)
                else {
                    continue;
                };
                // The robot knows the echo in its own frame; it places it with its measured
                // pose.
                let (bx, by) = (f64::from(echo.x), f64::from(echo.y));
                let point = me.position_m + Vector2::new(c * bx - s * by, s * bx + c * by);
                let is_partner = partners.iter().any(|(p, radius)| {
                    (point - p.position_m).norm() < radius + PARTNER_ECHO_MARGIN_M
                });
                if !is_partner {
                    out.push(ObstaclePoint {
                        position: point,
                        gain: None,
                    });
                }
            }
        }
    }
}

/// [`ControlSystems::Reference`]: decides which clusters' controllers run this tick (at
/// each controller's rate, none while [`ControllerLost`]) and updates their reference C_des, C_dot_des from the mission
/// or the pilot.
///
/// [`ControlSystems::Reference`]: super::ControlSystems::Reference
pub fn update_cluster_references(
    time: Res<Time>,
    mut clusters: Query<(
        Ref<Cluster>,
        &PilotInput,
        &mut ClusterControlState,
        Has<ControllerLost>,
    )>,
) {
    let now_s = state_time_s(&time);
    for (cluster, pilot, mut state, lost) in &mut clusters {
        let state = &mut *state;
        // The mission's legs, timed again only when the cluster (its mission) changes.
        if cluster.is_changed() || state.schedule.is_none() {
            state.schedule = match &cluster.reference {
                ClusterReference::Mission(mission) => Some(mission.schedule(&cluster.kind)),
                ClusterReference::Pilot { .. } => None,
            };
        }
        let previous_s = state.updated_at_s;
        let rate_hz = cluster.controller.rate_hz;
        let clock = state
            .clock
            .get_or_insert_with(|| SampleClock::new(rate_hz, now_s));
        // A lost controller keeps its clock but sends nothing.
        state.due = clock.due(now_s) && !lost;
        if !state.due {
            continue;
        }
        let start_s = *state.started_at_s.get_or_insert(now_s);
        let control_dt = previous_s.map_or(0.0, |p| now_s - p);
        state.updated_at_s = Some(now_s);
        state.updates += 1;
        let n = cluster.kind.dimension();
        match &cluster.reference {
            ClusterReference::Mission(mission) => {
                (state.desired, state.desired_rate) = match &state.schedule {
                    Some(schedule) => schedule.reference(now_s - start_s),
                    None => mission.reference(&cluster.kind, now_s - start_s),
                };
            }
            ClusterReference::Pilot { start } => {
                if previous_s.is_none() || state.desired.0.len() != n {
                    state.desired = start.clone();
                    state.desired_rate = ClusterVector::zeros(n);
                }
                state.desired = state.desired.plus(&state.desired_rate.scaled(control_dt));
                state.desired_rate = if pilot.0.0.len() == n {
                    pilot.0.clone()
                } else {
                    ClusterVector::zeros(n)
                };
            }
        }
    }
}

/// [`ControlSystems::Law`]: the proportional law `C_dot_des + Kp (C_des - C)`, saturated,
/// into [`ClusterControlState::proportional`] of every due cluster with an estimate, except
/// those marked [`CustomControlLaw`], whose law is the app's own system in this set.
///
/// [`ControlSystems::Law`]: super::ControlSystems::Law
pub fn apply_proportional_law(
    mut clusters: Query<
        (&Cluster, &ClusterEstimate, &mut ClusterControlState),
        Without<CustomControlLaw>,
    >,
) {
    for (cluster, estimate, mut state) in &mut clusters {
        let (true, Some(measured)) = (state.due, &estimate.pose) else {
            continue;
        };
        let state = &mut *state;
        let kind = &cluster.kind;
        state.proportional = cluster
            .controller
            .law
            .command(kind, &state.desired, &state.desired_rate, measured)
            .unwrap_or_else(|_| ClusterVector::zeros(kind.dimension()));
    }
}

/// [`ControlSystems::Avoidance`]: the obstacle points each robot of a due cluster sees,
/// and what its avoidance method makes of them: the cluster's repulsion (eqs. 3 to 5) into
/// [`ClusterControlState::avoidance`], with the escape when it is deadlocked, or a
/// robot-level baseline's velocity for each robot into
/// [`ClusterControlState::robot_avoidance_m_s`]. A cluster with only the safety layer
/// gathers the points for it.
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
pub fn compute_cluster_avoidance(
    time: Res<Time>,
    seed: Option<Res<SensorSeed>>,
    mut clusters: Query<(&Cluster, &ClusterEstimate, &mut ClusterControlState)>,
    robots: Query<RobotActuatorItem>,
    bodies: Query<RobotBodyItem>,
    obstacles: Query<(&Obstacle, Option<&VisionFix>)>,
) {
    let now_s = state_time_s(&time);
    let seed = seed.map_or(0, |s| s.0);
    // What is there to see, by each kind of sensing, computed once a tick when needed.
    let mut truth: Option<SeenWorld> = None;
    let mut vision: Option<SeenWorld> = None;
    for (cluster, estimate, mut state) in &mut clusters {
        if !state.due {
            continue;
        }
        let state = &mut *state;
        state.avoidance = None;
        state.robot_avoidance_m_s.clear();
        state.obstacle_sensing_lost = false;
        let config = &cluster.controller;
        let (Some(measured), Some(robot_poses)) = (
            &estimate.pose,
            estimate.robots.iter().copied().collect::<Option<Vec<_>>>(),
        ) else {
            continue;
        };
        if config.avoidance.is_none() && config.safety.is_none() {
            continue;
        }
        let sensing = config.obstacle_sensing;
        if sensing == ObstacleSensing::Sonar
            && cluster.robots.iter().any(|r| {
                robots.get(*r).is_ok_and(|(_, ring, readings, _)| {
                    !sonar_heard_within_cycle(ring, readings, now_s)
                })
            })
        {
            state.obstacle_sensing_lost = true;
            continue;
        }
        let seen: Option<&SeenWorld> = match sensing {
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
        state.obstacle_points.resize_with(n, Vec::new);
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
            obstacle_points(
                sensing,
                *pose,
                &cluster.robots,
                &others,
                sonar,
                seen,
                radius_m,
                now_s,
                &mut state.obstacle_points[i],
            );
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
                state.avoidance = repulsion(&state.obstacle_points);
                if let Some(escape) = &config.escape {
                    let positions: Vec<Point2<f64>> =
                        robot_poses.iter().map(|p| p.position_m).collect();
                    update_escape(escape, cluster, &positions, measured, seed, now_s, state);
                }
            }
            AvoidanceMethod::RobotFields => {
                state.robot_avoidance_m_s = repulsion(&state.obstacle_points)
                    .map(|r| r.robot_repulsion_m_s.iter().map(|v| [v.x, v.y]).collect())
                    .unwrap_or_default();
            }
            AvoidanceMethod::Orca(orca) => {
                let Some(preferred) = robot_rates(cluster, estimate, measured, &state.proportional)
                else {
                    continue;
                };
                let world = OrcaWorld {
                    params: &orca,
                    partners: &partners,
                    preferred: &preferred,
                    last: &state.robot_velocity,
                    seen,
                    radius_m,
                    time_step_s: 1.0 / config.rate_hz,
                };
                state.robot_avoidance_m_s = (0..n)
                    .map(|i| {
                        let top_speed = robots
                            .get(cluster.robots[i])
                            .map_or(f64::INFINITY, |(c, ..)| c.0.top_speed_m_s());
                        let v = world.velocity(
                            i,
                            &cluster.robots,
                            &state.obstacle_points[i],
                            top_speed,
                        );
                        let p = preferred[i].velocity_m_s;
                        [v.x - p[0], v.y - p[1]]
                    })
                    .collect();
            }
            AvoidanceMethod::Barrier(barrier) => {
                let Some(preferred) = robot_rates(cluster, estimate, measured, &state.proportional)
                else {
                    continue;
                };
                state.robot_avoidance_m_s = (0..n)
                    .map(|i| {
                        let p = Vector2::from(preferred[i].velocity_m_s);
                        let v =
                            barrier_velocity(&barrier, i, &partners, &state.obstacle_points[i], p)
                                .0;
                        [v.x - p.x, v.y - p.y]
                    })
                    .collect();
            }
        }
    }
}

/// Each robot of `cluster` at its measured pose, with its bounding radius, m.
fn partner_poses(
    cluster: &Cluster,
    poses: &[MeasuredPose],
    robots: &Query<RobotActuatorItem>,
) -> Vec<(MeasuredPose, f64)> {
    cluster
        .robots
        .iter()
        .zip(poses)
        .map(|(r, pose)| {
            let radius = robots
                .get(*r)
                .map_or(0.0, |(c, ..)| c.0.bounding_radius_m());
            (*pose, radius)
        })
        .collect()
}

/// Robot `i`'s velocity nearest `nominal` that keeps the barrier of `params` to each of
/// `points` (obstacles, other clusters' robots: all its own) and to each other robot of
/// its cluster in `robots` (shared), and whether the filter changed it; a robot that
/// cannot keep them all is stopped.
fn barrier_velocity(
    params: &BarrierParams,
    i: usize,
    robots: &[(MeasuredPose, f64)],
    points: &[ObstaclePoint],
    nominal: Vector2<f64>,
) -> (Vector2<f64>, bool) {
    let (me, radius) = robots[i];
    let constraints: Vec<_> = points
        .iter()
        .filter_map(|p| {
            barrier_constraint(
                params,
                me.position_m,
                radius,
                p.position,
                0.0,
                BarrierShare::Whole,
            )
        })
        .chain(
            robots
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != i)
                .filter_map(|(_, (other, other_radius))| {
                    barrier_constraint(
                        params,
                        me.position_m,
                        radius,
                        other.position_m,
                        *other_radius,
                        BarrierShare::Half,
                    )
                }),
        )
        .collect();
    match barrier_filter(nominal, &constraints) {
        Ok(out) => (out.velocity, out.intervened),
        Err(_) => (Vector2::zeros(), true),
    }
}

/// The speed ORCA is held to for a chassis with no top speed of its own (no wheel rolls
/// forward), m/s: ORCA needs a finite one.
const ORCA_SPEED_CAP_M_S: f64 = 1e3;

/// What ORCA sees around one cluster at an update.
struct OrcaWorld<'a> {
    params: &'a OrcaParams,
    /// The cluster's robots at their measured poses, with their radii.
    partners: &'a [(MeasuredPose, f64)],
    /// Each robot's velocity from the formation controller.
    preferred: &'a [RobotRate],
    /// Each robot's velocity commanded at the last update (empty before the first).
    last: &'a [RobotRate],
    seen: Option<&'a SeenWorld>,
    radius_m: Option<f64>,
    time_step_s: f64,
}

impl OrcaWorld<'_> {
    /// Robot `i`'s ORCA velocity, at most `top_speed_m_s`: the cluster's other robots
    /// avoid reciprocally; obstacles are polygons, other clusters' robots agents that
    /// leave the avoiding to it, and sonar echoes (`points`, when there is no seen world)
    /// points that do.
    fn velocity(
        &self,
        i: usize,
        own: &[Entity],
        points: &[ObstaclePoint],
        top_speed_m_s: f64,
    ) -> Vector2<f64> {
        let velocity =
            |k: usize| Vector2::from(self.last.get(k).unwrap_or(&self.preferred[k]).velocity_m_s);
        let (pose, radius_m) = self.partners[i];
        let me = OrcaAgent {
            position_m: pose.position_m,
            velocity_m_s: velocity(i),
            radius_m,
            responsibility: 1.0,
        };
        let mut neighbours: Vec<OrcaAgent> = self
            .partners
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(k, (p, r))| OrcaAgent {
                position_m: p.position_m,
                velocity_m_s: velocity(k),
                radius_m: *r,
                responsibility: 1.0,
            })
            .collect();
        let mut polygons = Vec::new();
        match self.seen {
            Some(seen) => {
                for s in seen.near(pose.position_m, self.radius_m) {
                    match s.robot {
                        Some(r) if own.contains(&r) => {}
                        Some(_) => neighbours.push(OrcaAgent {
                            position_m: s.outline.position_m,
                            velocity_m_s: s.velocity_m_s,
                            radius_m: s.radius_m,
                            responsibility: 0.0,
                        }),
                        None => polygons.push(orca_polygon(&s.outline)),
                    }
                }
            }
            None => neighbours.extend(points.iter().map(|p| OrcaAgent {
                position_m: p.position,
                velocity_m_s: Vector2::zeros(),
                radius_m: 0.0,
                responsibility: 0.0,
            })),
        }
        let preferred = Vector2::from(self.preferred[i].velocity_m_s);
        orca_velocity(
            self.params,
            &me,
            &neighbours,
            &polygons,
            preferred,
            top_speed_m_s.min(ORCA_SPEED_CAP_M_S),
            self.time_step_s,
        )
        .unwrap_or_else(|_| Vector2::zeros())
    }
}

/// An escape ends once the cluster law's command, repulsion included, moves the centroid
/// along the nominal command at this share of the nominal speed.
const ESCAPE_END_SHARE: f64 = 0.5;

/// The share of the nominal centroid command `commanded` that is left along it once the
/// repulsion `avoidance` is added (1 without repulsion, 0 or less when it cancels it).
fn free_share(commanded: Vector2<f64>, avoidance: Option<&ClusterRepulsion>) -> f64 {
    let speed = commanded.norm();
    if speed == 0.0 {
        return 0.0;
    }
    let repulsion = avoidance.map_or(Vector2::zeros(), |a| a.translation_m_s);
    (commanded + repulsion).dot(&commanded) / (speed * speed)
}

/// Updates a cluster's escape at a controller update, from the controller's own progress
/// monitor (the estimate `measured`, its robots at `positions`, and the nominal law's
/// centroid command): an escape starts when the monitor finds a stall and ends when the
/// cluster moves on again; while on, it gives the cluster velocity of `escape` for the
/// repulsion this update found.
#[allow(clippy::too_many_arguments)]
fn update_escape(
    escape: &EscapeParams,
    cluster: &Cluster,
    positions: &[Point2<f64>],
    measured: &ClusterVector,
    seed: u64,
    now_s: f64,
    state: &mut ClusterControlState,
) {
    let commanded = Vector2::new(state.proportional[0], state.proportional[1]);
    let centroid = measured.centroid();
    let monitor = state.progress.get_or_insert_with(|| {
        ProgressMonitor::new(escape.window_s, escape.stall_fraction).unwrap_or_default()
    });
    let stalled = monitor.add(now_s, centroid, commanded);
    let (arms, repulsion): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = match &state.avoidance {
        Some(a) => positions
            .iter()
            .map(|p| p - centroid)
            .zip(a.robot_repulsion_m_s.iter().copied())
            .unzip(),
        None => (Vec::new(), Vec::new()),
    };
    // A dither's direction: a fresh draw from the run's seed, the cluster and the time.
    let draw = |t: f64| {
        let index = cluster
            .robots
            .first()
            .map_or(0, |r| u64::from(r.index_u32()));
        let mut stream = NoiseStream::new(seed, "escape dither", index << 32 ^ (t * 1e3) as u64);
        let angle = stream.uniform() * std::f64::consts::TAU;
        [angle.cos(), angle.sin()]
    };
    match &mut state.escape {
        None if stalled => {
            let dither = draw(now_s);
            state.escape = Some(EscapeState {
                started_s: now_s,
                sense: escape.sense(&arms, &repulsion, commanded, Vector2::from(dither)),
                dither,
                next_draw_s: now_s,
                velocity: [0.0; 3],
            });
            state.escapes += 1;
        }
        // Free again: the law's own command, repulsion included, makes half the progress
        // the nominal law asks for. A rotation is held a window at least: the P law on
        // theta_c turns the cluster back the moment it stops.
        Some(on)
            if free_share(commanded, state.avoidance.as_ref()) >= ESCAPE_END_SHARE
                && (escape.motion == EscapeMotion::Translate
                    || now_s - on.started_s >= escape.window_s) =>
        {
            state.escape = None;
            monitor.restart();
        }
        _ => {}
    }
    let Some(on) = &mut state.escape else {
        return;
    };
    if let EscapeField::Dither { period_s, .. } = escape.field
        && now_s >= on.next_draw_s
    {
        on.dither = draw(now_s);
        on.next_draw_s = now_s + period_s;
        on.sense = escape.sense(&arms, &repulsion, commanded, Vector2::from(on.dither));
    }
    let (translation, theta_rate) = escape.cluster_velocity(
        &arms,
        &repulsion,
        commanded.norm(),
        on.sense,
        Vector2::from(on.dither),
    );
    on.velocity = [translation.x, translation.y, theta_rate];
}

/// Whether a robot's sonar ring has pinged within its last cycle (every transducer once):
/// a ring that has not is blind, or missing.
fn sonar_heard_within_cycle(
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

/// [`ControlSystems::Command`]: for every due cluster, the law's output plus the
/// avoidance, scaled as one to the wheels' limits, through the inverse Jacobian to each
/// robot's [`DriveCommand`], held until the next update; robots of a cluster without an
/// estimate, or whose sonar has gone quiet, are told to stop.
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
pub fn command_cluster_robots(
    mut clusters: Query<(&Cluster, &ClusterEstimate, &mut ClusterControlState)>,
    mut robots: Query<RobotActuatorItem>,
) {
    for (cluster, estimate, mut state) in &mut clusters {
        if !state.due {
            continue;
        }
        let state = &mut *state;
        let kind = &cluster.kind;
        let rates = estimate
            .pose
            .as_ref()
            .ok_or(ControlStatus::NoEstimate)
            .and_then(|measured| {
                if state.obstacle_sensing_lost {
                    return Err(ControlStatus::ObstaclesUnseen);
                }
                let mut unscaled = match &state.avoidance {
                    Some(a) => state.proportional.plus(&a.to_cluster_vector(kind)),
                    None => state.proportional.clone(),
                };
                if let Some(escape) = &state.escape {
                    let [x, y, theta_rate] = escape.velocity;
                    unscaled[0] += x;
                    unscaled[1] += y;
                    unscaled[kind.theta_c_index()] += theta_rate;
                }
                let mut rates = robot_rates(cluster, estimate, measured, &unscaled)
                    .ok_or(ControlStatus::Singular)?;
                for (rate, [x, y]) in rates.iter_mut().zip(&state.robot_avoidance_m_s) {
                    rate.velocity_m_s[0] += x;
                    rate.velocity_m_s[1] += y;
                }
                if let Some(safety) = &cluster.controller.safety {
                    state.safety_interventions +=
                        apply_safety_layer(safety, cluster, estimate, state, &robots, &mut rates);
                }
                Ok((unscaled, rates))
            });
        let (unscaled, rates) = match rates {
            Ok(ok) => ok,
            Err(status) => {
                state.status = status;
                for robot in &cluster.robots {
                    if let Ok((.., mut drive)) = robots.get_mut(*robot) {
                        drive.0 = Default::default();
                    }
                }
                continue;
            }
        };
        let (drives, scale) = drive_commands(&rates, estimate, cluster, &robots);
        state.command_scale = scale;
        if scale < 1.0 {
            state.scaled_updates += 1;
        }
        state.command = unscaled.scaled(scale);
        state.robot_velocity = rates
            .iter()
            .map(|r| RobotRate {
                velocity_m_s: [r.velocity_m_s[0] * scale, r.velocity_m_s[1] * scale],
                yaw_rate_rad_s: r.yaw_rate_rad_s * scale,
            })
            .collect();
        state.status = ControlStatus::Tracking;
        for (robot, drive) in cluster.robots.iter().zip(drives) {
            if let Ok((.., mut command)) = robots.get_mut(*robot) {
                command.0 = drive.scaled(scale);
            }
        }
    }
}

/// The safety layer: each robot's velocity in `rates` through the barrier filter of
/// `params` against the obstacle points it saw at this update and the cluster's other
/// robots; returns how many robots' velocities it changed.
fn apply_safety_layer(
    params: &BarrierParams,
    cluster: &Cluster,
    estimate: &ClusterEstimate,
    state: &ClusterControlState,
    robots: &Query<RobotActuatorItem>,
    rates: &mut [RobotRate],
) -> u64 {
    let Some(poses) = estimate.robots.iter().copied().collect::<Option<Vec<_>>>() else {
        return 0;
    };
    let partners = partner_poses(cluster, &poses, robots);
    let mut changed = 0;
    for (i, rate) in rates.iter_mut().enumerate() {
        let points = state.obstacle_points.get(i).map_or(&[][..], Vec::as_slice);
        let nominal = Vector2::from(rate.velocity_m_s);
        let (v, intervened) = barrier_velocity(params, i, &partners, points, nominal);
        if intervened {
            rate.velocity_m_s = [v.x, v.y];
            changed += 1;
        }
    }
    changed
}

/// How close a robot on its own path comes to a point before it heads for the next, m.
const PATH_ARRIVAL_M: f64 = 0.05;

/// Look-ahead of the point-offset mapping for differential drives on their own paths, m.
const PATH_POINT_OFFSET_M: f64 = 0.2;

/// Steers every robot that has a [`RobotPath`] to its next point at its speed, from its
/// true pose, every tick (slowing into the last point of a path that does not loop); the
/// command is scaled to its wheels' limits.
pub fn drive_robot_paths(
    mut robots: Query<(&Transform, &Chassis, &mut RobotPath, &mut DriveCommand)>,
) {
    for (transform, Chassis(model), mut path, mut drive) in &mut robots {
        let here = Point2::new(
            f64::from(transform.translation.x),
            f64::from(transform.translation.y),
        );
        let heading = heading_rad(transform);
        let mut to = None;
        while let Some(&[x, y]) = path.waypoints.get(path.next) {
            let offset = Point2::new(x, y) - here;
            if offset.norm() > PATH_ARRIVAL_M {
                to = Some(offset);
                break;
            }
            let last = path.next + 1 == path.waypoints.len();
            match (last, path.looped) {
                (true, true) if path.waypoints.len() > 1 => path.next = 0,
                (true, _) => break,
                (false, _) => path.next += 1,
            }
        }
        let Some(offset) = to else {
            drive.0 = BodyVelocity::default();
            continue;
        };
        let stopping = !path.looped && path.next + 1 == path.waypoints.len();
        let speed = if stopping {
            path.speed_m_s.min(0.5 * offset.norm())
        } else {
            path.speed_m_s
        };
        let velocity = offset.normalize() * speed;
        let command = match model.drive {
            DriveKind::Omni => holonomic_command(velocity, 0.0, heading),
            DriveKind::Differential => point_offset_command(velocity, heading, PATH_POINT_OFFSET_M),
        };
        let scale = wheel_speed_headroom(&model.wheels, &command, model.max_wheel_speed_rad_s);
        drive.0 = command.scaled(scale);
    }
}

/// Each robot's velocity for the cluster-space command `c_dot` at the estimate
/// `measured`: the inverse Jacobian's, plus for a rigid formation the pull of each robot
/// to its slot at the formation gain. `None` at a singular configuration.
fn robot_rates(
    cluster: &Cluster,
    estimate: &ClusterEstimate,
    measured: &ClusterVector,
    c_dot: &ClusterVector,
) -> Option<Vec<RobotRate>> {
    let kind = &cluster.kind;
    let r_dot = kind.inverse_jacobian(measured).ok()? * c_dot.to_dvector();
    let residual = match kind {
        ClusterKind::Rigid(_) => kind
            .formation_residual(&robot_poses(&estimate.robots)?)
            .ok()?,
        _ => vec![Vector2::zeros(); kind.robot_count()],
    };
    let k = cluster.controller.formation_gain_per_s;
    Some(
        residual
            .iter()
            .enumerate()
            .map(|(i, e)| RobotRate {
                velocity_m_s: [r_dot[3 * i] + k * e.x, r_dot[3 * i + 1] + k * e.y],
                // The paper's yaw rates are clockwise; a body turns counter-clockwise.
                yaw_rate_rad_s: -r_dot[3 * i + 2],
            })
            .collect(),
    )
}

/// Each robot's body-frame command for its velocity in `rates` (omniwheels directly,
/// differential drives by the point-offset mapping), and the factor in (0, 1] that keeps
/// every robot's wheels within their speed limit. Every command is linear in the rates,
/// so multiplying them all by that one factor keeps the cluster's shape while the
/// fastest wheel is at its limit.
fn drive_commands(
    rates: &[RobotRate],
    estimate: &ClusterEstimate,
    cluster: &Cluster,
    robots: &Query<RobotActuatorItem>,
) -> (Vec<BodyVelocity>, f64) {
    let mut drives = vec![BodyVelocity::default(); rates.len()];
    let mut scale: f64 = 1.0;
    for (i, rate) in rates.iter().enumerate() {
        let velocity = Vector2::new(rate.velocity_m_s[0], rate.velocity_m_s[1]);
        let yaw_rate = rate.yaw_rate_rad_s;
        let Ok((Chassis(model), ..)) = robots.get(cluster.robots[i]) else {
            continue;
        };
        let heading = estimate
            .robots
            .get(i)
            .copied()
            .flatten()
            .map_or(0.0, |r| r.heading_rad);
        drives[i] = match model.drive {
            DriveKind::Omni => holonomic_command(velocity, yaw_rate, heading),
            DriveKind::Differential => {
                point_offset_command(velocity, heading, cluster.controller.point_offset_m)
            }
        };
        scale = scale.min(wheel_speed_headroom(
            &model.wheels,
            &drives[i],
            model.max_wheel_speed_rad_s,
        ));
    }
    (drives, scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{NoiseStream, Shape};

    #[test]
    fn the_index_finds_every_outline_within_the_radius() {
        let mut stream = NoiseStream::new(5, "index", 0);
        let outlines: Vec<SeenOutline> = (0..400)
            .map(|k| SeenOutline {
                robot: None,
                outline: PlacedShape {
                    shape: if k % 2 == 0 {
                        Shape::Circle {
                            radius_m: 0.05 + 0.2 * stream.uniform(),
                        }
                    } else {
                        Shape::Box {
                            half_extents_m: Vector2::new(0.3 * stream.uniform() + 0.01, 0.05),
                        }
                    },
                    position_m: Point2::new(20.0 * stream.uniform(), 20.0 * stream.uniform()),
                    rotation_rad: 3.0 * stream.uniform(),
                },
                gain: None,
                radius_m: 0.0,
                velocity_m_s: Vector2::zeros(),
            })
            .collect();
        let world = SeenWorld::new(outlines.clone());
        for _ in 0..200 {
            let p = Point2::new(20.0 * stream.uniform(), 20.0 * stream.uniform());
            let radius = 0.2 + 2.0 * stream.uniform();
            let near: Vec<Point2<f64>> = world
                .near(p, Some(radius))
                .iter()
                .map(|s| s.outline.position_m)
                .collect();
            for s in &outlines {
                let within = (s.outline.nearest_surface_point(p) - p).norm() <= radius;
                if within {
                    assert!(
                        near.contains(&s.outline.position_m),
                        "missed an outline within {radius} m"
                    );
                }
            }
            assert!(near.len() < outlines.len(), "the index must prune");
        }
        assert_eq!(world.near(Point2::origin(), None).len(), outlines.len());
    }
}
