//! The planner of a `Goal` mission ([`super::ControlSystems::Reference`], after the
//! reference): the cluster's reference path planned in cluster space
//! ([`crate::math::plan_cluster_path`]) through the obstacles it knows (the mapped
//! obstacles and the occupied cells of its own map, [`super::ClusterMap`]), within the
//! [`PlanningBounds`], at its first controller update, and again when cells on the rest of
//! the path become occupied or its own progress monitor finds a stall. The avoidance law
//! stays on top of the planned reference for what the map does not hold.

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};

use super::{Cluster, ClusterDesired, ClusterEstimate, ClusterMap, ClusterReference};
use super::{ControllerClock, NominalCommand, Obstacle};
use crate::chassis::Chassis;
use crate::math::{
    Mission, MissionSchedule, OccupancyGrid, PathSearch, PlacedShape, PlanError, PlanRequest,
    PlannedPath, PlannerParams, ProgressMonitor, Shape, Waypoint,
};
use crate::sim::state_time_s;

/// How far beyond its farthest robot a newly occupied cell makes a cluster repair its
/// path for the margin alone, m (farther cells repair it only when they stand in a
/// robot's way).
pub const NEAR_MARGIN_REACH_M: f64 = 1.0;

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

/// A `Goal` mission's plan: the path its reference follows, when it was made, how much
/// planning it took, and why the last attempt failed, if it did.
#[derive(Component, Debug, Clone, Default, Reflect)]
#[reflect(Component)]
pub struct ClusterPlan {
    /// The path the reference follows, if one was found.
    pub path: Option<PlannedPath>,
    /// When it was planned, state time, s.
    pub planned_at_s: Option<f64>,
    /// Paths planned so far, the first included (repairs too).
    pub plans: u64,
    /// Of those, the repairs of the kept search (the others searched from nothing).
    pub repairs: u64,
    /// Lattice states expanded by every plan and repair.
    pub expanded: u64,
    /// Wall time spent planning, s.
    pub planning_time_s: f64,
    /// Why the last attempt found no path (the reference then holds its last path, or the
    /// straight line to the goal).
    pub failure: Option<String>,
    /// The goal and planner setting the path was planned for.
    #[reflect(ignore)]
    planned_for: Option<(Waypoint, PlannerParams)>,
    /// The kept search, repaired when cells on the path become occupied.
    #[reflect(ignore)]
    search: Option<PathSearch>,
    /// Cells occupied since the search last planned, not yet given to it.
    #[reflect(ignore)]
    pending: Vec<PlacedShape>,
    /// The planner's own progress monitor, for replanning on a stall.
    #[reflect(ignore)]
    monitor: Option<ProgressMonitor>,
}

impl PartialEq for ClusterPlan {
    /// Plans are equal when they hold the same path and counts (the kept search's caches
    /// aside).
    fn eq(&self, other: &Self) -> bool {
        (
            &self.path,
            self.planned_at_s,
            self.plans,
            self.repairs,
            self.expanded,
            &self.failure,
            &self.planned_for,
        ) == (
            &other.path,
            other.planned_at_s,
            other.plans,
            other.repairs,
            other.expanded,
            &other.failure,
            &other.planned_for,
        )
    }
}

/// Cell `cell` of `grid` as an obstacle: its square.
fn cell_square(grid: &OccupancyGrid, cell: (usize, usize)) -> PlacedShape {
    PlacedShape {
        shape: Shape::Box {
            half_extents_m: Vector2::repeat(0.5 * grid.params().cell_m),
        },
        position_m: grid.cell_centre_m(cell),
        rotation_rad: 0.0,
    }
}

/// Whether `fresh` cells block the rest of the `path` from the cluster at `centroid`:
/// when they stand in a robot's body's way on it, or within the margin near the cluster.
/// Cells farther ahead that only eat into the margin (the far flank of a post seen
/// before) wait until the cluster comes near them or a repair plans round them anyway.
fn path_blocked(
    path: Option<&PlannedPath>,
    request: &PlanRequest,
    planner: &PlannerParams,
    fresh: &[PlacedShape],
    centroid: Point2<f64>,
) -> bool {
    let near_m = request.kind.largest_arm_m(request.goal) + NEAR_MARGIN_REACH_M;
    let margin_now = fresh
        .iter()
        .any(|cell| (cell.position_m - centroid).norm() < near_m);
    let check = PlannerParams {
        margin_m: if margin_now { planner.margin_m } else { 0.0 },
        ..*planner
    };
    path.is_some_and(|path| {
        !fresh.is_empty()
            && !path.stays_free(request, &check, fresh, path.current_stretch(centroid))
    })
}

/// The path for `request`: the kept search repaired with the cells found since the last
/// plan when `repair` allows and the search is for this goal and planner, else a new
/// search (kept for the next repair); the wall time goes into the plan's total. Also
/// whether it was a repair.
fn plan_or_repair(
    plan: &mut ClusterPlan,
    request: &PlanRequest,
    goal: &Waypoint,
    planner: &PlannerParams,
    repair: bool,
) -> (Result<PlannedPath, PlanError>, bool) {
    let started = std::time::Instant::now();
    let pending = std::mem::take(&mut plan.pending);
    let kept = plan
        .search
        .as_mut()
        .filter(|search| repair && search.is_for(&goal.pose, planner));
    let repaired = kept.is_some();
    let planned = if let Some(search) = kept {
        search.block(request, &pending);
        search.plan(request)
    } else {
        plan.search = None;
        PathSearch::new(request, planner).and_then(|mut search| {
            let path = search.plan(request);
            plan.search = Some(search);
            path
        })
    };
    plan.planning_time_s += started.elapsed().as_secs_f64();
    (planned, repaired)
}

/// What [`plan_goal_paths`] reads and writes of each cluster.
type PlanItem = (
    &'static Cluster,
    &'static ControllerClock,
    &'static ClusterEstimate,
    &'static NominalCommand,
    &'static mut ClusterMap,
    &'static mut ClusterDesired,
    &'static mut ClusterPlan,
);

/// [`super::ControlSystems::Reference`], after [`super::update_cluster_references`]: at
/// each due update of a `Goal` mission, plans its path when it has none, when cells of
/// its map on the rest of it became occupied, or when the cluster stalled, and sets the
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
    for (cluster, clock, estimate, nominal, mut map, mut desired, mut plan) in &mut clusters {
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
        let fresh: Vec<PlacedShape> = map.grid.as_mut().map_or_else(Vec::new, |grid| {
            let cells = grid.take_newly_occupied();
            cells.into_iter().map(|c| cell_square(grid, c)).collect()
        });
        let grid = map.grid.as_ref();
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
            map: None,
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
        let blocked = path_blocked(
            plan.path.as_ref(),
            &request,
            planner,
            &fresh,
            measured.centroid(),
        );
        plan.pending.extend(fresh);
        let first = plan.planned_at_s.is_none();
        if !(first || blocked || stalled) {
            continue;
        }
        plan.planned_at_s = Some(now_s);
        plan.planned_for = Some((goal.clone(), *planner));
        monitor.restart();
        // The map, gathered only when the cluster plans.
        let known: Vec<PlacedShape> = obstacles
            .iter()
            .filter(|o| o.mapped)
            .map(|o| o.outline.clone())
            .collect();
        let request = PlanRequest {
            obstacles: &known,
            map: grid.map(|g| (g, now_s)),
            ..request
        };
        let repair = !(first || stalled);
        let (planned, repaired) = plan_or_repair(plan, &request, goal, planner, repair);
        match planned {
            Ok(path) => {
                plan.expanded += path.expanded as u64;
                plan.repairs += u64::from(repaired);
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
