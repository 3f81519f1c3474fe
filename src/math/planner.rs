//! A cluster's path planned in cluster space: A* (the `pathfinding` crate) over a lattice
//! of centroid positions and cluster headings theta_c, the cluster's shape held, every
//! state checked with the formation's whole footprint (each robot's disc where inverse
//! kinematics puts it) against the obstacles the cluster knows. Heading is part of the
//! state, so a gap too narrow for the cluster abreast is passed by turning into a column.
//!
//! | step | what it does |
//! |---|---|
//! | lattice | centroids `cell_m` apart from the start's, `headings` headings a turn from the start's; moves to the 8 neighbouring centroids (cost: the distance) and to the next heading either way (cost: the farthest robot's arc) |
//! | footprint | a state is free when every robot's disc, grown by `margin_m`, is clear of every obstacle and inside the bounds |
//! | search | A* with the octile distance plus the heading bins left times their arc as the heuristic (admissible), at most `max_expansions` states |
//! | smoothing | from each kept pose, the farthest later pose of the lattice path that a straight interpolation reaches free |
//!
//! The avoidance law stays on top of the planned reference for what the map does not hold.

use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::f64::consts::TAU;

use nalgebra::{Point2, Vector2};
use thiserror::Error;

use super::angle::wrap_angle;
use super::cluster_kind::{ClusterKind, ClusterVector};
use super::error::{MathError, MathResult, ParamCheck, ParamError, first_error};
use super::geometry::PlacedShape;

/// How the planner's lattice and search are set; a scene file writes
/// `planner: (cell_m: 0.1, headings: 16, margin_m: 0.05)`, each field optional.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Planner", default, deny_unknown_fields)
)]
pub struct PlannerParams {
    /// The lattice's spacing of centroid positions, m.
    pub cell_m: f64,
    /// Headings in a full turn of theta_c (at least 4).
    pub headings: u32,
    /// Distance every robot's body keeps from every obstacle along the path, m.
    pub margin_m: f64,
    /// Lattice states the search may expand before it gives up.
    pub max_expansions: usize,
}

impl Default for PlannerParams {
    /// 10 cm cells, 16 headings (22.5 deg), a 5 cm margin, 400,000 states.
    fn default() -> Self {
        Self {
            cell_m: 0.1,
            headings: 16,
            margin_m: 0.05,
            max_expansions: 400_000,
        }
    }
}

impl PlannerParams {
    /// Every parameter out of range, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive("cell_m", "planner cell (m)", self.cell_m, false);
        c.positive("margin_m", "planner margin (m)", self.margin_m, true);
        if self.headings < 4 {
            c.fail(
                "headings",
                MathError::OutOfRange {
                    quantity: "planner headings",
                    value: f64::from(self.headings),
                    allowed: ">= 4",
                },
                "use 16 (22.5 deg) or more",
            );
        }
        if self.max_expansions == 0 {
            c.fail(
                "max_expansions",
                MathError::OutOfRange {
                    quantity: "planner max_expansions",
                    value: 0.0,
                    allowed: ">= 1",
                },
                "leave it out for 400,000",
            );
        }
        c.done()
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }
}

/// What a plan is asked for.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// The cluster's kind.
    pub kind: &'a ClusterKind,
    /// Where the cluster is, in its kind's order.
    pub start: &'a ClusterVector,
    /// Where it is to be; its shape is held along the path.
    pub goal: &'a ClusterVector,
    /// The obstacles the cluster knows.
    pub obstacles: &'a [PlacedShape],
    /// Each robot's body radius, m, robot 1 first.
    pub robot_radii_m: &'a [f64],
    /// The world's corners (min, max), m, that every robot's body stays within, if any.
    pub bounds_m: Option<(Point2<f64>, Point2<f64>)>,
}

/// A planned path: cluster states from the start to the goal, each straight stretch
/// between them free for the whole footprint.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct PlannedPath {
    /// The states, the start first and the goal last, in the kind's order.
    pub poses: Vec<ClusterVector>,
    /// The centroid's travel along them, m.
    pub length_m: f64,
    /// Lattice states the search expanded.
    pub expanded: usize,
}

/// Why no path was planned.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    /// The goal's footprint overlaps an obstacle or leaves the bounds.
    #[error(
        "the goal at ({x_m:.2}, {y_m:.2}) m puts a robot within the margin of an obstacle or \
         outside the world"
    )]
    GoalBlocked {
        /// The goal's centroid x, m.
        x_m: f64,
        /// The goal's centroid y, m.
        y_m: f64,
    },
    /// The search ended without reaching the goal.
    #[error(
        "no path for the cluster's footprint to the goal after {expanded} lattice states{}",
        if *.exhausted { " (every reachable state tried)" } else { " (the search's limit)" }
    )]
    NoPath {
        /// States expanded.
        expanded: usize,
        /// Whether every reachable state was tried (otherwise the limit was hit).
        exhausted: bool,
    },
    /// The request itself is wrong (sizes, a singular shape).
    #[error("{0}")]
    Request(String),
}

impl PlannedPath {
    /// Whether the stretches from pose `from` on stay free of `obstacles` for the
    /// footprint of `request` (its start, goal and own obstacles aside) with `params`'
    /// margin, checked at steps of half a cell: whether sensing has found an obstacle on
    /// the rest of the path.
    pub fn stays_free(
        &self,
        request: &PlanRequest,
        params: &PlannerParams,
        obstacles: &[PlacedShape],
        from: usize,
    ) -> bool {
        let footprint = Footprint::new(
            &PlanRequest {
                obstacles,
                ..*request
            },
            params.margin_m,
        );
        let arm_m = request.kind.largest_arm_m(request.goal);
        self.poses
            .windows(2)
            .skip(from)
            .all(|w| stretch_is_free(&footprint, request.kind, arm_m, params.cell_m, &w[0], &w[1]))
    }

    /// The stretch that ends at the pose nearest to `centroid` (the first for the
    /// start): from it on, the rest of the path lies ahead of a cluster there.
    pub fn current_stretch(&self, centroid: Point2<f64>) -> usize {
        (0..self.poses.len())
            .min_by(|a, b| {
                let d = |k: usize| (self.poses[k].centroid() - centroid).norm();
                d(*a).total_cmp(&d(*b))
            })
            .map_or(0, |k| k.saturating_sub(1))
    }
}

/// A lattice state: centroid cell (i, j) from the start's, heading bin k.
type Node = (i32, i32, u32);

/// Costs are integers for A*: micrometres of robot travel.
const COST_PER_M: f64 = 1e6;

/// A cluster's footprint among obstacles (with their boxes), answering whether a cluster
/// state is free.
struct Footprint<'a> {
    kind: &'a ClusterKind,
    robot_radii_m: &'a [f64],
    bounds_m: Option<(Point2<f64>, Point2<f64>)>,
    obstacles: &'a [PlacedShape],
    margin_m: f64,
    boxes: Vec<(Point2<f64>, Point2<f64>)>,
}

impl<'a> Footprint<'a> {
    fn new(request: &PlanRequest<'a>, margin_m: f64) -> Self {
        Self {
            kind: request.kind,
            robot_radii_m: request.robot_radii_m,
            bounds_m: request.bounds_m,
            obstacles: request.obstacles,
            margin_m,
            boxes: request.obstacles.iter().map(|o| o.bounding_box()).collect(),
        }
    }

    /// Whether every robot's disc at `c`, grown by the margin, is clear of every obstacle
    /// and inside the bounds.
    fn is_free(&self, c: &ClusterVector) -> bool {
        let Ok(robots) = self.kind.inverse_kinematics(c) else {
            return false;
        };
        robots
            .iter()
            .zip(self.robot_radii_m)
            .all(|(robot, radius)| self.disc_is_free(robot.position_m, radius + self.margin_m))
    }

    fn disc_is_free(&self, p: Point2<f64>, reach_m: f64) -> bool {
        if let Some((min, max)) = self.bounds_m
            && (p.x - reach_m < min.x
                || p.y - reach_m < min.y
                || p.x + reach_m > max.x
                || p.y + reach_m > max.y)
        {
            return false;
        }
        self.obstacles
            .iter()
            .zip(&self.boxes)
            .all(|(obstacle, (min, max))| {
                let outside = Vector2::new(
                    (min.x - p.x).max(p.x - max.x).max(0.0),
                    (min.y - p.y).max(p.y - max.y).max(0.0),
                );
                outside.norm() >= reach_m || obstacle.signed_distance(p) >= reach_m
            })
    }
}

/// The lattice of a request: where each node is in cluster space.
struct Lattice<'a> {
    kind: &'a ClusterKind,
    shape: ClusterVector,
    origin: Point2<f64>,
    theta_0: f64,
    cell_m: f64,
    headings: u32,
    arm_m: f64,
}

impl Lattice<'_> {
    fn theta(&self, k: u32) -> f64 {
        wrap_angle(self.theta_0 + f64::from(k) * TAU / f64::from(self.headings))
    }

    fn state(&self, (i, j, k): Node) -> ClusterVector {
        let mut c = self.shape.clone();
        c[0] = self.origin.x + f64::from(i) * self.cell_m;
        c[1] = self.origin.y + f64::from(j) * self.cell_m;
        c[self.kind.theta_c_index()] = self.theta(k);
        c
    }

    /// The heading bin nearest to `theta_rad`.
    fn bin(&self, theta_rad: f64) -> u32 {
        let turns = wrap_angle(theta_rad - self.theta_0).rem_euclid(TAU) / TAU;
        ((turns * f64::from(self.headings)).round() as u32) % self.headings
    }

    /// Heading bins between `a` and `b`, the short way round.
    fn bins_apart(&self, a: u32, b: u32) -> u32 {
        let d = a.abs_diff(b);
        d.min(self.headings - d)
    }

    /// The cost of a turn by one heading bin: the farthest robot's arc.
    fn turn_cost(&self) -> u64 {
        (self.arm_m * TAU / f64::from(self.headings) * COST_PER_M).round() as u64 + 1
    }
}

/// Whether the straight interpolation from `a` to `b` (centroid linearly, theta_c the
/// short way, the shape held) is free at steps of at most half a cell of any robot's
/// travel.
fn stretch_is_free(
    footprint: &Footprint,
    kind: &ClusterKind,
    arm_m: f64,
    cell_m: f64,
    a: &ClusterVector,
    b: &ClusterVector,
) -> bool {
    let t = kind.theta_c_index();
    let turn = wrap_angle(b[t] - a[t]);
    let travel = (b.centroid() - a.centroid()).norm() + arm_m * turn.abs();
    let steps = (travel / (0.5 * cell_m)).ceil().max(1.0) as usize;
    (1..=steps).all(|s| {
        let f = s as f64 / steps as f64;
        let mut c = b.clone();
        c[0] = a[0] + f * (b[0] - a[0]);
        c[1] = a[1] + f * (b[1] - a[1]);
        c[t] = wrap_angle(a[t] + f * turn);
        footprint.is_free(&c)
    })
}

/// Plans a path for the cluster of `request` with `params`: the start (taken as it is,
/// even if it is within the margin of an obstacle), lattice states, then the goal itself.
pub fn plan_cluster_path(
    request: &PlanRequest,
    params: &PlannerParams,
) -> Result<PlannedPath, PlanError> {
    params
        .validate()
        .map_err(|e| PlanError::Request(e.to_string()))?;
    let kind = request.kind;
    let n = kind.dimension();
    if request.start.0.len() != n || request.goal.0.len() != n {
        return Err(PlanError::Request(format!(
            "start and goal must have the {n} variables of a {} cluster",
            kind.name()
        )));
    }
    if request.robot_radii_m.len() != kind.robot_count() {
        return Err(PlanError::Request(format!(
            "{} robot radii for a {} cluster of {} robots",
            request.robot_radii_m.len(),
            kind.name(),
            kind.robot_count()
        )));
    }
    let footprint = Footprint::new(request, params.margin_m);
    if !footprint.is_free(request.goal) {
        return Err(PlanError::GoalBlocked {
            x_m: request.goal.xc(),
            y_m: request.goal.yc(),
        });
    }
    let t = kind.theta_c_index();
    let lattice = Lattice {
        kind,
        shape: request.goal.clone(),
        origin: request.start.centroid(),
        theta_0: request.start[t],
        cell_m: params.cell_m,
        headings: params.headings,
        arm_m: kind.largest_arm_m(request.goal),
    };
    let goal_node: Node = (
        ((request.goal.xc() - lattice.origin.x) / params.cell_m).round() as i32,
        ((request.goal.yc() - lattice.origin.y) / params.cell_m).round() as i32,
        lattice.bin(request.goal[t]),
    );
    let start_node: Node = (0, 0, 0);
    let free = RefCell::new(HashMap::<Node, bool>::new());
    let is_free = |node: Node| {
        *free
            .borrow_mut()
            .entry(node)
            .or_insert_with(|| footprint.is_free(&lattice.state(node)))
    };
    let expanded = Cell::new(0usize);
    let straight = (params.cell_m * COST_PER_M).round() as u64;
    let diagonal = (params.cell_m * std::f64::consts::SQRT_2 * COST_PER_M).round() as u64;
    let turn = lattice.turn_cost();
    let successors = |&(i, j, k): &Node| -> Vec<(Node, u64)> {
        expanded.set(expanded.get() + 1);
        if expanded.get() > params.max_expansions {
            return Vec::new();
        }
        let mut next = Vec::with_capacity(10);
        for (di, dj) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let node = (i + di, j + dj, k);
            let cost = if di != 0 && dj != 0 {
                diagonal
            } else {
                straight
            };
            if is_free(node) {
                next.push((node, cost));
            }
        }
        let headings = params.headings;
        for k2 in [(k + 1) % headings, (k + headings - 1) % headings] {
            let node = (i, j, k2);
            if is_free(node)
                && stretch_is_free(
                    &footprint,
                    kind,
                    lattice.arm_m,
                    params.cell_m,
                    &lattice.state((i, j, k)),
                    &lattice.state(node),
                )
            {
                next.push((node, turn));
            }
        }
        next
    };
    let heuristic = |&(i, j, k): &Node| -> u64 {
        let (dx, dy) = (
            u64::from((goal_node.0 - i).unsigned_abs()),
            u64::from((goal_node.1 - j).unsigned_abs()),
        );
        let (long, short) = (dx.max(dy), dx.min(dy));
        (long - short) * straight
            + short * diagonal
            + u64::from(lattice.bins_apart(k, goal_node.2)) * turn
    };
    let found = pathfinding::prelude::astar(&start_node, successors, heuristic, |node| {
        *node == goal_node
    });
    let expanded = expanded.get().min(params.max_expansions);
    let Some((nodes, _)) = found else {
        return Err(PlanError::NoPath {
            expanded,
            exhausted: expanded < params.max_expansions,
        });
    };
    let mut lattice_path: Vec<ClusterVector> = nodes.iter().map(|n| lattice.state(*n)).collect();
    lattice_path[0] = request.start.clone();
    lattice_path.push(request.goal.clone());
    let poses = smooth(&footprint, &lattice, &lattice_path);
    let length_m = poses
        .windows(2)
        .map(|w| (w[1].centroid() - w[0].centroid()).norm())
        .sum();
    Ok(PlannedPath {
        poses,
        length_m,
        expanded,
    })
}

/// The lattice path shortened: from each kept pose, the farthest later one a straight
/// interpolation reaches free (the next one always is, or the lattice would not link
/// them; the goal is reached from the last lattice state).
fn smooth(footprint: &Footprint, lattice: &Lattice, path: &[ClusterVector]) -> Vec<ClusterVector> {
    let mut kept = vec![path[0].clone()];
    let mut at = 0;
    while at + 1 < path.len() {
        let reach = (at + 1..path.len())
            .rev()
            .find(|&b| {
                b == at + 1
                    || stretch_is_free(
                        footprint,
                        lattice.kind,
                        lattice.arm_m,
                        lattice.cell_m,
                        &path[at],
                        &path[b],
                    )
            })
            .unwrap_or(at + 1);
        kept.push(path[reach].clone());
        at = reach;
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{ClusterSpacePose, Shape};

    fn pair(xc: f64, yc: f64, d: f64, theta_c: f64) -> ClusterVector {
        ClusterSpacePose {
            xc,
            yc,
            d,
            theta_c,
            ..Default::default()
        }
        .into()
    }

    fn wall(from: (f64, f64), to: (f64, f64)) -> PlacedShape {
        PlacedShape {
            shape: Shape::Segment {
                a_m: Point2::new(from.0, from.1),
                b_m: Point2::new(to.0, to.1),
            },
            position_m: Point2::origin(),
            rotation_rad: 0.0,
        }
    }

    fn post(x: f64, y: f64, radius_m: f64) -> PlacedShape {
        PlacedShape {
            shape: Shape::Circle { radius_m },
            position_m: Point2::new(x, y),
            rotation_rad: 0.0,
        }
    }

    /// Every stretch of `path` free for the request's footprint at fine steps.
    fn assert_free(request: &PlanRequest, params: &PlannerParams, path: &PlannedPath) {
        let footprint = Footprint::new(request, params.margin_m - 1e-9);
        let arm = request.kind.largest_arm_m(request.goal);
        for w in path.poses.windows(2) {
            assert!(
                stretch_is_free(&footprint, request.kind, arm, 0.02, &w[0], &w[1]),
                "{:?} -> {:?} is not free",
                w[0],
                w[1]
            );
        }
    }

    #[test]
    fn an_open_field_gives_the_straight_line() {
        let (start, goal) = (pair(0.0, 0.0, 0.5, 0.0), pair(4.0, 1.0, 0.5, 0.0));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &[],
            robot_radii_m: &[0.15, 0.15],
            bounds_m: None,
        };
        let path = plan_cluster_path(&request, &PlannerParams::default()).unwrap();
        assert_eq!(path.poses.len(), 2, "{:?}", path.poses);
        assert!((path.length_m - 17f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn a_gap_too_narrow_abreast_is_passed_by_turning_into_a_column() {
        // A wall across x = 3 m with a 0.6 m gap at y = 0; the pair is 1.2 m wide abreast
        // (theta_c = 0: robots side by side along y, travelling along x).
        let obstacles = [wall((3.0, -5.0), (3.0, -0.3)), wall((3.0, 0.3), (3.0, 5.0))];
        let (start, goal) = (pair(0.0, 0.0, 0.6, 0.0), pair(6.0, 0.0, 0.6, 0.0));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &obstacles,
            robot_radii_m: &[0.15, 0.15],
            bounds_m: Some((Point2::new(-1.0, -5.0), Point2::new(7.0, 5.0))),
        };
        let params = PlannerParams::default();
        let path = plan_cluster_path(&request, &params).unwrap();
        assert_free(&request, &params, &path);
        // Through the gap turned from abreast towards a column: each robot crosses the
        // wall within 0.1 m of the gap's middle, which abreast (1.2 m across) neither
        // could.
        let mut crossings = [None, None];
        for w in path.poses.windows(2) {
            for s in 0..=200 {
                let f = f64::from(s) / 200.0;
                let mut c = w[1].clone();
                c[0] = w[0][0] + f * (w[1][0] - w[0][0]);
                c[1] = w[0][1] + f * (w[1][1] - w[0][1]);
                c[3] = w[0][3] + f * wrap_angle(w[1][3] - w[0][3]);
                let robots = ClusterKind::Pair.inverse_kinematics(&c).unwrap();
                for (crossing, robot) in crossings.iter_mut().zip(&robots) {
                    if crossing.is_none() && robot.position_m.x >= 3.0 {
                        *crossing = Some((robot.position_m.y, c[3]));
                    }
                }
            }
        }
        for crossing in crossings {
            let (y, theta) = crossing.expect("both robots cross the wall");
            assert!(y.abs() <= 0.1 + 1e-6, "crosses at y = {y}");
            assert!(
                theta.abs() > 0.5,
                "crosses at theta_c = {theta}, nearly abreast"
            );
        }
        assert!(path.poses.last().unwrap()[3].abs() < 1e-9, "ends abreast");
    }

    #[test]
    fn a_wall_with_no_gap_is_no_path_and_a_blocked_goal_is_named() {
        let obstacles = [wall((3.0, -2.0), (3.0, 2.0))];
        let (start, goal) = (pair(0.0, 0.0, 0.5, 0.0), pair(6.0, 0.0, 0.5, 0.0));
        let bounds = Some((Point2::new(-1.0, -2.0), Point2::new(7.0, 2.0)));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &obstacles,
            robot_radii_m: &[0.15, 0.15],
            bounds_m: bounds,
        };
        let coarse = PlannerParams {
            cell_m: 0.2,
            headings: 8,
            ..Default::default()
        };
        match plan_cluster_path(&request, &coarse) {
            Err(PlanError::NoPath { exhausted, .. }) => assert!(exhausted),
            other => panic!("{other:?}"),
        }
        let posted = [post(6.0, 0.5, 0.1)];
        let blocked = PlanRequest {
            obstacles: &posted,
            ..request
        };
        assert!(matches!(
            plan_cluster_path(&blocked, &coarse),
            Err(PlanError::GoalBlocked { .. })
        ));
        let bad = PlannerParams {
            headings: 2,
            ..Default::default()
        };
        assert!(matches!(
            plan_cluster_path(&request, &bad),
            Err(PlanError::Request(_))
        ));
    }

    #[test]
    fn a_rigid_formation_threads_a_post_field_with_its_whole_footprint() {
        let kind = ClusterKind::Rigid(
            crate::math::RigidFormation::new(&[[0.0, 0.4], [0.35, -0.2], [-0.35, -0.2]]).unwrap(),
        );
        let state = |x: f64| {
            let mut c = ClusterVector::zeros(kind.dimension());
            c[0] = x;
            c[kind.theta_c_index()] = std::f64::consts::FRAC_PI_2;
            c[kind.dimension() - 1] = 1.0;
            c
        };
        let (start, goal) = (state(0.0), state(8.0));
        let mut obstacles = Vec::new();
        for (k, x) in [2.0, 4.0, 6.0].into_iter().enumerate() {
            for m in -3..=3 {
                let y = f64::from(m) * 1.2 + if k % 2 == 0 { 0.0 } else { 0.6 };
                obstacles.push(post(x, y, 0.15));
            }
        }
        let request = PlanRequest {
            kind: &kind,
            start: &start,
            goal: &goal,
            obstacles: &obstacles,
            robot_radii_m: &[0.15, 0.15, 0.15],
            bounds_m: Some((Point2::new(-1.0, -3.0), Point2::new(9.0, 3.0))),
        };
        let params = PlannerParams::default();
        let path = plan_cluster_path(&request, &params).unwrap();
        assert_free(&request, &params, &path);
        assert!(
            path.length_m >= 8.0 && path.length_m < 10.0,
            "{}",
            path.length_m
        );
    }
}
