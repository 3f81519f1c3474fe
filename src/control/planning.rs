//! The planner of a `Goal` mission ([`super::ControlSystems::Reference`], after the
//! reference): the cluster's reference path planned in cluster space
//! ([`crate::math::plan_cluster_path`]) through the obstacles it knows (the mapped
//! obstacles and the points off them that its own sensing has seen in the last
//! [`SEEN_MEMORY_S`]), within the [`PlanningBounds`], at its first controller update, and again when its sensing finds an obstacle on the rest
//! of the path or its own progress monitor finds a stall. The avoidance law stays on top
//! of the planned reference for what the map does not hold.

use bevy::prelude::*;
use nalgebra::Point2;

use super::{Cluster, ClusterDesired, ClusterEstimate, ClusterReference, ControllerClock};
use super::{NominalCommand, Obstacle, SeenObstacles};
use crate::chassis::Chassis;
use crate::math::{
    Mission, MissionSchedule, PlacedShape, PlanRequest, PlannedPath, PlannerParams,
    ProgressMonitor, Shape, Waypoint, plan_cluster_path,
};
use crate::sim::state_time_s;

/// How long a point the cluster's sensing saw stays on its planner's map, s (a robot that
/// passed by is not a wall for ever).
pub const SEEN_MEMORY_S: f64 = 10.0;

/// The radius a seen obstacle point stands for on the planner's map, m.
const SEEN_POINT_RADIUS_M: f64 = 0.02;

/// Seen points closer than this to one already remembered refresh it instead, m.
const SEEN_POINT_SPACING_M: f64 = 0.05;

/// Seen points closer than this to a mapped obstacle's outline are that obstacle, already
/// on the map, m (sensing noise and sonar's beam width put them a little off it).
const ON_MAP_TOLERANCE_M: f64 = 0.03;

/// The rectangle a `Goal` mission's planner keeps every robot's body within (a scene's
/// world, inserted when the scene is spawned); without it, plans are unbounded.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct PlanningBounds {
    /// The lower-left corner (x, y), m.
    pub min_m: [f64; 2],
    /// The upper-right corner (x, y), m.
    pub max_m: [f64; 2],
}

/// A `Goal` mission's plan: the path its reference follows, when it was made, and why the
/// last attempt failed, if it did.
#[derive(Component, Debug, Clone, PartialEq, Default, Reflect)]
#[reflect(Component)]
pub struct ClusterPlan {
    /// The path the reference follows, if one was found.
    pub path: Option<PlannedPath>,
    /// When it was planned, state time, s.
    pub planned_at_s: Option<f64>,
    /// Paths planned so far, the first included.
    pub plans: u64,
    /// Why the last attempt found no path (the reference then holds its last path, or the
    /// straight line to the goal).
    pub failure: Option<String>,
    /// The goal and planner setting the path was planned for.
    #[reflect(ignore)]
    planned_for: Option<(Waypoint, PlannerParams)>,
    /// Points the cluster's sensing saw, and when (state time, s), for the planner's map.
    #[reflect(ignore)]
    seen: Vec<(Point2<f64>, f64)>,
    /// The planner's own progress monitor, for replanning on a stall.
    #[reflect(ignore)]
    monitor: Option<ProgressMonitor>,
}

impl ClusterPlan {
    /// Remembers the points seen at `now_s` that are not on the map already (`on_map`),
    /// forgets those older than [`SEEN_MEMORY_S`], and returns the points that are new
    /// (none remembered near them).
    fn remember(
        &mut self,
        seen: &SeenObstacles,
        now_s: f64,
        on_map: impl Fn(Point2<f64>) -> bool,
    ) -> Vec<Point2<f64>> {
        self.seen.retain(|(_, t)| now_s - t <= SEEN_MEMORY_S);
        let mut fresh = Vec::new();
        for point in seen.points.iter().flatten() {
            let p = point.position;
            match self
                .seen
                .iter_mut()
                .find(|(q, _)| (q - p).norm() < SEEN_POINT_SPACING_M)
            {
                Some(known) => known.1 = now_s,
                None if on_map(p) => {}
                None => {
                    self.seen.push((p, now_s));
                    fresh.push(p);
                }
            }
        }
        fresh
    }
}

/// A seen point on the planner's map.
fn seen_disc(p: Point2<f64>) -> PlacedShape {
    PlacedShape {
        shape: Shape::Circle {
            radius_m: SEEN_POINT_RADIUS_M,
        },
        position_m: p,
        rotation_rad: 0.0,
    }
}

/// What [`plan_goal_paths`] reads and writes of each cluster.
type PlanItem = (
    &'static Cluster,
    &'static ControllerClock,
    &'static ClusterEstimate,
    &'static NominalCommand,
    &'static SeenObstacles,
    &'static mut ClusterDesired,
    &'static mut ClusterPlan,
);

/// [`super::ControlSystems::Reference`], after [`super::update_cluster_references`]: at
/// each due update of a `Goal` mission, plans its path when it has none, when sensing
/// found an obstacle on the rest of it, or when the cluster stalled, and sets the
/// reference's schedule to follow it from now.
pub fn plan_goal_paths(
    time: Res<Time>,
    mut clusters: Query<PlanItem>,
    obstacles: Query<&Obstacle>,
    robots: Query<&Chassis>,
    bounds: Option<Res<PlanningBounds>>,
) {
    let bounds_m = bounds.map(|b| (Point2::from(b.min_m), Point2::from(b.max_m)));
    let now_s = state_time_s(&time);
    for (cluster, clock, estimate, nominal, seen, mut desired, mut plan) in &mut clusters {
        let ClusterReference::Mission(Mission::Goal { goal, planner, .. }) = &cluster.reference
        else {
            continue;
        };
        // A new goal or planner setting: plan again (other changes of the cluster, such
        // as a viewer's gain sliders, leave the plan alone).
        if plan.planned_for.as_ref() != Some(&(goal.clone(), *planner)) {
            plan.planned_at_s = None;
        }
        let (true, Some(measured), Some(started_s)) =
            (clock.due, &estimate.pose, clock.started_at_s)
        else {
            continue;
        };
        let plan = &mut *plan;
        let fresh = plan.remember(seen, now_s, |p| {
            obstacles
                .iter()
                .any(|o| o.mapped && o.outline.signed_distance(p) < ON_MAP_TOLERANCE_M)
        });
        let kind = &cluster.kind;
        let radii: Vec<f64> = cluster
            .robots
            .iter()
            .map(|r| robots.get(*r).map_or(0.0, |c| c.0.bounding_radius_m()))
            .collect();
        let request = PlanRequest {
            kind,
            start: measured,
            goal: &goal.pose,
            obstacles: &[],
            robot_radii_m: &radii,
            bounds_m,
        };
        let monitor = plan
            .monitor
            .get_or_insert_with(|| ProgressMonitor::default().for_mission(Some(goal.speed_m_s)));
        let n = kind.dimension();
        let commanded = match nominal.0.0.len() {
            len if len == n => nalgebra::Vector2::new(nominal.0[0], nominal.0[1]),
            _ => nalgebra::Vector2::zeros(),
        };
        let stalled = monitor.add(now_s, measured.centroid(), commanded);
        let blocked = plan.path.as_ref().is_some_and(|path| {
            let fresh: Vec<PlacedShape> = fresh.iter().map(|p| seen_disc(*p)).collect();
            !fresh.is_empty()
                && !path.stays_free(
                    &request,
                    planner,
                    &fresh,
                    path.current_stretch(measured.centroid()),
                )
        });
        let first = plan.planned_at_s.is_none();
        if !(first || blocked || stalled) {
            continue;
        }
        plan.planned_at_s = Some(now_s);
        plan.planned_for = Some((goal.clone(), *planner));
        monitor.restart();
        // The map, gathered only when the cluster plans.
        let mut known: Vec<PlacedShape> = obstacles
            .iter()
            .filter(|o| o.mapped)
            .map(|o| o.outline.clone())
            .collect();
        known.extend(plan.seen.iter().map(|(p, _)| seen_disc(*p)));
        let request = PlanRequest {
            obstacles: &known,
            ..request
        };
        match plan_cluster_path(&request, planner) {
            Ok(path) => {
                let schedule =
                    MissionSchedule::along_path(kind, &path, goal.speed_m_s, now_s - started_s);
                (desired.pose, desired.rate) = schedule.reference(now_s - started_s);
                desired.schedule = Some(schedule);
                plan.path = Some(path);
                plan.plans += 1;
                plan.failure = None;
            }
            Err(e) => plan.failure = Some(e.to_string()),
        }
    }
}
