//! A cluster's path planned in cluster space: D* Lite (Koenig and Likhachev) over a
//! lattice of centroid positions and cluster headings theta_c, the cluster's shape held,
//! every state checked with the formation's whole footprint (each robot's disc where
//! inverse kinematics puts it) against the obstacles the cluster knows and its map's
//! occupied cells. Heading is part of the state, so a gap too narrow for the cluster
//! abreast is passed by turning into a column. The search is kept ([`PathSearch`]): when
//! obstacles appear on the map it is repaired from the cluster's state then.
//!
//! | step | what it does |
//! |---|---|
//! | lattice | centroids `cell_m` apart from the first plan's start, `headings` headings a turn from its heading; moves to the 8 neighbouring centroids (cost: the distance) and to the next heading either way (cost: the farthest robot's arc) |
//! | footprint | a state is free when every robot's disc, grown by `margin_m`, is clear of every obstacle and occupied cell and inside the bounds |
//! | search | D* Lite from the goal back to the cluster's node, with the octile distance plus the heading bins between times their arc as the (consistent) heuristic, at most `max_expansions` states a plan |
//! | repair | the states and turns new obstacles block are blocked and their neighbours' costs made again; then a forward A* from the cluster's node splices a detour onto the rest of the last path that is still free (the kept costs as its estimates), or, where the kept search was wide or the splice grows as large, D* Lite goes on from the cluster's node: only what the change touched is searched again |
//! | smoothing | from each kept pose, the farthest later pose of the lattice path that a straight interpolation reaches free |
//!
//! The avoidance law stays on top of the planned reference for what the map does not hold.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::f64::consts::TAU;

use nalgebra::{Point2, Vector2};
use thiserror::Error;

use super::angle::wrap_angle;
use super::cluster_kind::{ClusterKind, ClusterVector};
use super::error::{MathError, MathResult, ParamCheck, ParamError, first_error};
use super::geometry::PlacedShape;
use super::occupancy::OccupancyGrid;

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
    /// The cluster's own map and the time to read it at (state time, s): its occupied
    /// cells are obstacles too.
    pub map: Option<(&'a OccupancyGrid, f64)>,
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
                map: None,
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
    map: Option<(&'a OccupancyGrid, f64)>,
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
            map: request.map,
            margin_m,
            boxes: request.obstacles.iter().map(|o| o.bounding_box()).collect(),
        }
    }

    /// Whether every robot's disc at `c`, grown by the margin, is clear of every obstacle
    /// and every occupied cell of the map, and inside the bounds.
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
            && self
                .map
                .is_none_or(|(grid, now_s)| !grid.disc_touches_occupied(p, reach_m, now_s))
    }
}

/// The lattice of a search: where each node is in cluster space.
#[derive(Debug, Clone, PartialEq)]
struct Lattice {
    shape: ClusterVector,
    origin: Point2<f64>,
    theta_0: f64,
    theta_index: usize,
    cell_m: f64,
    headings: u32,
    arm_m: f64,
}

impl Lattice {
    fn theta(&self, k: u32) -> f64 {
        wrap_angle(self.theta_0 + f64::from(k) * TAU / f64::from(self.headings))
    }

    fn state(&self, (i, j, k): Node) -> ClusterVector {
        let mut c = self.shape.clone();
        c[0] = self.origin.x + f64::from(i) * self.cell_m;
        c[1] = self.origin.y + f64::from(j) * self.cell_m;
        c[self.theta_index] = self.theta(k);
        c
    }

    /// The node nearest to cluster state `c`.
    fn node(&self, c: &ClusterVector) -> Node {
        (
            ((c.xc() - self.origin.x) / self.cell_m).round() as i32,
            ((c.yc() - self.origin.y) / self.cell_m).round() as i32,
            self.bin(c[self.theta_index]),
        )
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

    /// The cost of a move to a face neighbour.
    fn straight_cost(&self) -> u64 {
        (self.cell_m * COST_PER_M).round() as u64
    }

    /// The cost of a move to a corner neighbour.
    fn diagonal_cost(&self) -> u64 {
        (self.cell_m * std::f64::consts::SQRT_2 * COST_PER_M).round() as u64
    }

    /// The cost of a turn by one heading bin: the farthest robot's arc.
    fn turn_cost(&self) -> u64 {
        (self.arm_m * TAU / f64::from(self.headings) * COST_PER_M).round() as u64 + 1
    }

    /// The octile distance between two nodes' cells plus the heading bins between them
    /// times a turn's cost: a consistent heuristic for the lattice's costs.
    fn heuristic(&self, a: Node, b: Node) -> u64 {
        let (dx, dy) = (
            u64::from((a.0 - b.0).unsigned_abs()),
            u64::from((a.1 - b.1).unsigned_abs()),
        );
        let (long, short) = (dx.max(dy), dx.min(dy));
        (long - short) * self.straight_cost()
            + short * self.diagonal_cost()
            + u64::from(self.bins_apart(a.2, b.2)) * self.turn_cost()
    }

    /// The cost of the move from `a` to `b`, when `b` is one of `a`'s neighbours.
    fn move_cost(&self, a: Node, b: Node) -> Option<u64> {
        self.neighbours(a)
            .into_iter()
            .find_map(|(next, cost)| (next == b).then_some(cost))
    }

    /// A node's neighbours and the moves' costs: the 8 cells around at the same heading,
    /// then the next heading either way in the same cell.
    fn neighbours(&self, (i, j, k): Node) -> [(Node, u64); 10] {
        let (s, d, t) = (self.straight_cost(), self.diagonal_cost(), self.turn_cost());
        let h = self.headings;
        [
            ((i + 1, j, k), s),
            ((i - 1, j, k), s),
            ((i, j + 1, k), s),
            ((i, j - 1, k), s),
            ((i + 1, j + 1, k), d),
            ((i + 1, j - 1, k), d),
            ((i - 1, j + 1, k), d),
            ((i - 1, j - 1, k), d),
            ((i, j, (k + 1) % h), t),
            ((i, j, (k + h - 1) % h), t),
        ]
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

/// A search key of D* Lite: (min(g, rhs) + h + k_m, min(g, rhs)).
type Key = (u64, u64);

/// A repair splices ([`PathSearch::plan`]) while the kept search holds costs for at most
/// this many states a node of its path: a few in an open field, 23 through the bench's field
/// of posts, 177 behind its fence whose gap is far off the straight line.
const SPLICE_STATES_PER_PATH_NODE: usize = 50;

/// A cost that is no path.
const UNREACHED: u64 = u64::MAX;

/// A kept search for a cluster's path: D* Lite (Koenig and Likhachev, "Fast Replanning for
/// Navigation in Unknown Terrain", 2005) over the planner's lattice, searched from the goal
/// back to the cluster, so that when obstacles appear ([`PathSearch::block`]) the path is
/// repaired from the cluster's state then ([`PathSearch::plan`]), reusing every cost the
/// change left valid, instead of searched again from nothing.
#[derive(Debug, Clone)]
pub struct PathSearch {
    params: PlannerParams,
    kind: ClusterKind,
    goal: ClusterVector,
    lattice: Lattice,
    goal_node: Node,
    /// The node the search plans from (free by definition: the cluster is there).
    start: Node,
    /// The start when the keys were last made consistent, for k_m.
    last_start: Node,
    k_m: u64,
    /// Per reached node: (g, rhs).
    costs: HashMap<Node, (u64, u64)>,
    queue: BinaryHeap<Reverse<(Key, Node)>>,
    /// The key each node in the queue holds now (older entries in the heap are stale).
    queued: HashMap<Node, Key>,
    /// Whether each node's footprint was free, once checked.
    free: HashMap<Node, bool>,
    /// Whether each turn from heading k to k + 1 in a cell is free, keyed by (i, j, k).
    turns: HashMap<Node, bool>,
    /// The last plan's lattice path, each node with its cost to the goal along it (empty
    /// before the first plan).
    last_path: Vec<(Node, u64)>,
}

impl PathSearch {
    /// A search for the cluster of `request` with `params`, its lattice anchored at the
    /// request's start; checks the request and that the goal is free.
    pub fn new(request: &PlanRequest, params: &PlannerParams) -> Result<Self, PlanError> {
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
        let theta_index = kind.theta_c_index();
        let lattice = Lattice {
            shape: request.goal.clone(),
            origin: request.start.centroid(),
            theta_0: request.start[theta_index],
            theta_index,
            cell_m: params.cell_m,
            headings: params.headings,
            arm_m: kind.largest_arm_m(request.goal),
        };
        let goal_node = lattice.node(request.goal);
        let start = (0, 0, 0);
        let mut search = Self {
            params: *params,
            kind: kind.clone(),
            goal: request.goal.clone(),
            lattice,
            goal_node,
            start,
            last_start: start,
            k_m: 0,
            costs: HashMap::new(),
            queue: BinaryHeap::new(),
            queued: HashMap::new(),
            free: HashMap::new(),
            turns: HashMap::new(),
            last_path: Vec::new(),
        };
        search.costs.insert(goal_node, (UNREACHED, 0));
        let key = search.key(goal_node);
        search.push(goal_node, key);
        Ok(search)
    }

    /// Whether this search is for `goal` and `params`.
    pub fn is_for(&self, goal: &ClusterVector, params: &PlannerParams) -> bool {
        self.goal == *goal && self.params == *params
    }

    /// The path from `request.start` (its nearest lattice node, taken as free) to the
    /// goal through the request's obstacles and map: the first plan, or a repair of the
    /// last after [`PathSearch::block`] and a move of the start. Expands at most the
    /// planner's `max_expansions` states.
    pub fn plan(&mut self, request: &PlanRequest) -> Result<PlannedPath, PlanError> {
        let footprint = Footprint::new(request, self.params.margin_m);
        let start = self.lattice.node(request.start);
        if start != self.start {
            let old = self.start;
            self.start = start;
            self.k_m = self
                .k_m
                .saturating_add(self.lattice.heuristic(self.last_start, start));
            self.last_start = start;
            // The old start is no longer free by definition, the new one is.
            for node in [old, start] {
                self.update_around(&footprint, node);
            }
        }
        let (nodes, expanded) = match self.splice(&footprint) {
            Ok(spliced) => spliced,
            Err(tried) => {
                let expanded = self.compute(&footprint).map_err(|e| match e {
                    PlanError::NoPath {
                        expanded,
                        exhausted,
                    } => PlanError::NoPath {
                        expanded: expanded + tried,
                        exhausted,
                    },
                    other => other,
                })?;
                (self.extract(&footprint)?, expanded + tried)
            }
        };
        self.keep_path(&nodes);
        let mut lattice_path: Vec<ClusterVector> =
            nodes.iter().map(|n| self.lattice.state(*n)).collect();
        lattice_path[0] = request.start.clone();
        lattice_path.push(request.goal.clone());
        let poses = smooth(&footprint, &self.kind, &self.lattice, &lattice_path);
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

    /// Takes `obstacles` that appeared since the last plan (a map's newly occupied cells):
    /// every checked state and turn they now block is blocked, and the costs through them
    /// are made to be repaired at the next [`PathSearch::plan`].
    pub fn block(&mut self, request: &PlanRequest, obstacles: &[PlacedShape]) {
        if obstacles.is_empty() {
            return;
        }
        let fresh = Footprint::new(
            &PlanRequest {
                obstacles,
                map: None,
                bounds_m: None,
                ..*request
            },
            self.params.margin_m,
        );
        // Only states whose centroid is within a robot's reach of the new obstacles.
        let reach = self.lattice.arm_m
            + request.robot_radii_m.iter().copied().fold(0.0, f64::max)
            + self.params.margin_m
            + self.params.cell_m;
        let (lo, hi) = fresh.boxes.iter().fold(
            (
                Point2::new(f64::INFINITY, f64::INFINITY),
                Point2::new(-f64::INFINITY, -f64::INFINITY),
            ),
            |(lo, hi), (a, b)| (lo.inf(a), hi.sup(b)),
        );
        let (lo, hi) = (lo - Vector2::repeat(reach), hi + Vector2::repeat(reach));
        let near = |lattice: &Lattice, node: Node| {
            let c = lattice.state(node);
            (lo.x..=hi.x).contains(&c.xc()) && (lo.y..=hi.y).contains(&c.yc())
        };
        let mut changed: Vec<Node> = self
            .free
            .iter_mut()
            .filter(|(node, free)| **free && near(&self.lattice, **node))
            .filter_map(|(node, free)| {
                (!fresh.is_free(&self.lattice.state(*node))).then(|| {
                    *free = false;
                    *node
                })
            })
            .collect();
        let h = self.params.headings;
        for (node, free) in self.turns.iter_mut() {
            let (i, j, k) = *node;
            let to = (i, j, (k + 1) % h);
            if *free
                && near(&self.lattice, *node)
                && !stretch_is_free(
                    &fresh,
                    &self.kind,
                    self.lattice.arm_m,
                    self.params.cell_m,
                    &self.lattice.state(*node),
                    &self.lattice.state(to),
                )
            {
                *free = false;
                changed.extend([*node, to]);
            }
        }
        changed.sort_unstable();
        changed.dedup();
        let footprint = Footprint::new(request, self.params.margin_m);
        for node in changed {
            self.update_around(&footprint, node);
        }
    }

    /// A repair by splicing: a forward A* from the start to the goal or to the last plan's
    /// path after the last node or move on it that is now blocked, whose costs to the goal
    /// still hold (blocking only raises costs, so that part stays optimal). Elsewhere a
    /// node's estimate is the largest of the lattice's heuristic and the kept search's g
    /// and rhs (each a cost that held before obstacles were added, so a lower bound now):
    /// every estimate is a lower bound, and the first node of that part taken from the
    /// queue ends an optimal path. The nodes and the states
    /// expanded; or the states it expanded, for D* Lite's repair to go on: before a first
    /// plan, when the kept search holds costs for more than
    /// [`SPLICE_STATES_PER_PATH_NODE`] states a node of its path (its heuristic was poor
    /// there, so a forward search would be wide, while D* Lite reuses those costs), with
    /// no path, or once the splice has expanded as many states as the kept search holds.
    fn splice(&mut self, footprint: &Footprint) -> Result<(Vec<Node>, usize), usize> {
        if self.last_path.is_empty()
            || self.costs.len() > SPLICE_STATES_PER_PATH_NODE * self.last_path.len()
        {
            return Err(0);
        }
        let mut trusted_from = 0;
        for i in 1..self.last_path.len() {
            let (a, b) = (self.last_path[i - 1].0, self.last_path[i].0);
            let blocked = match self.lattice.move_cost(a, b) {
                Some(cost) => self.edge(footprint, a, b, cost) == UNREACHED,
                None => true,
            };
            if blocked {
                trusted_from = i;
            }
        }
        let on_path: HashMap<Node, usize> = self.last_path[trusted_from..]
            .iter()
            .enumerate()
            .map(|(i, (node, _))| (*node, trusted_from + i))
            .collect();
        let estimate = |search: &Self, node: Node| match on_path.get(&node) {
            Some(&i) => search.last_path[i].1,
            None => [search.g(node), search.rhs(node)]
                .into_iter()
                .filter(|cost| *cost != UNREACHED)
                .fold(search.lattice.heuristic(node, search.goal_node), u64::max),
        };
        let budget = self.costs.len();
        let mut reached: HashMap<Node, (u64, Node)> =
            HashMap::from([(self.start, (0, self.start))]);
        let mut open = BinaryHeap::from([Reverse((estimate(self, self.start), 0, self.start))]);
        let mut expanded = 0;
        while let Some(Reverse((_, g, node))) = open.pop() {
            if reached.get(&node).is_some_and(|r| r.0 < g) {
                continue;
            }
            if node == self.goal_node || on_path.contains_key(&node) {
                let mut nodes = vec![node];
                while let Some(&(_, from)) = reached.get(nodes.last().unwrap())
                    && from != *nodes.last().unwrap()
                {
                    nodes.push(from);
                }
                nodes.reverse();
                if let Some(&i) = on_path.get(&node) {
                    nodes.extend(self.last_path[i + 1..].iter().map(|(n, _)| *n));
                }
                return Ok((nodes, expanded));
            }
            if expanded >= budget {
                return Err(expanded);
            }
            expanded += 1;
            for (next, cost) in self.lattice.neighbours(node) {
                let c = self.edge(footprint, node, next, cost);
                if c == UNREACHED {
                    continue;
                }
                let through = g + c;
                if reached.get(&next).is_none_or(|r| through < r.0) {
                    reached.insert(next, (through, node));
                    open.push(Reverse((through + estimate(self, next), through, next)));
                }
            }
        }
        Err(expanded)
    }

    /// Keeps `nodes`, a path to the goal, with each node's cost to the goal along it.
    fn keep_path(&mut self, nodes: &[Node]) {
        let mut to_goal = 0;
        let mut kept: Vec<(Node, u64)> = Vec::with_capacity(nodes.len());
        for (i, node) in nodes.iter().enumerate().rev() {
            if let Some(next) = nodes.get(i + 1) {
                let cost = self.lattice.move_cost(*node, *next).unwrap_or(UNREACHED);
                to_goal = cost.saturating_add(to_goal);
            }
            kept.push((*node, to_goal));
        }
        kept.reverse();
        self.last_path = kept;
    }

    fn g(&self, node: Node) -> u64 {
        self.costs.get(&node).map_or(UNREACHED, |c| c.0)
    }

    fn rhs(&self, node: Node) -> u64 {
        self.costs.get(&node).map_or(UNREACHED, |c| c.1)
    }

    fn key(&self, node: Node) -> Key {
        let m = self.g(node).min(self.rhs(node));
        (
            m.saturating_add(self.lattice.heuristic(self.start, node))
                .saturating_add(self.k_m),
            m,
        )
    }

    fn push(&mut self, node: Node, key: Key) {
        self.queued.insert(node, key);
        self.queue.push(Reverse((key, node)));
    }

    /// The queue's least valid entry, stale ones dropped.
    fn top(&mut self) -> Option<(Key, Node)> {
        while let Some(Reverse((key, node))) = self.queue.peek().copied() {
            if self.queued.get(&node) == Some(&key) {
                return Some((key, node));
            }
            self.queue.pop();
        }
        None
    }

    /// Whether `node`'s footprint is free (the start always is).
    fn is_free(&mut self, footprint: &Footprint, node: Node) -> bool {
        if node == self.start {
            return true;
        }
        let lattice = &self.lattice;
        *self
            .free
            .entry(node)
            .or_insert_with(|| footprint.is_free(&lattice.state(node)))
    }

    /// The cost of the move from `a` to its neighbour `b` (`cost` when free).
    fn edge(&mut self, footprint: &Footprint, a: Node, b: Node, cost: u64) -> u64 {
        if !(self.is_free(footprint, a) && self.is_free(footprint, b)) {
            return UNREACHED;
        }
        if a.2 == b.2 {
            return cost;
        }
        // A turn: keyed by its lower heading bin, the way round the lattice goes up.
        let lower = if (a.2 + 1) % self.params.headings == b.2 {
            a
        } else {
            b
        };
        let upper = (lower.0, lower.1, (lower.2 + 1) % self.params.headings);
        let (lattice, kind, cell_m) = (&self.lattice, &self.kind, self.params.cell_m);
        let free = *self.turns.entry(lower).or_insert_with(|| {
            stretch_is_free(
                footprint,
                kind,
                lattice.arm_m,
                cell_m,
                &lattice.state(lower),
                &lattice.state(upper),
            )
        });
        if free { cost } else { UNREACHED }
    }

    /// D* Lite's UpdateVertex: `node`'s rhs from its neighbours, and its place in the
    /// queue.
    fn update(&mut self, footprint: &Footprint, node: Node) {
        if node != self.goal_node {
            let mut rhs = UNREACHED;
            for (next, cost) in self.lattice.neighbours(node) {
                let g = self.g(next);
                if g == UNREACHED {
                    continue;
                }
                let c = self.edge(footprint, node, next, cost);
                rhs = rhs.min(c.saturating_add(g));
            }
            let g = self.g(node);
            self.costs.insert(node, (g, rhs));
        }
        if self.g(node) == self.rhs(node) {
            self.queued.remove(&node);
        } else {
            let key = self.key(node);
            self.push(node, key);
        }
    }

    /// [`PathSearch::update`] for `node` and its neighbours.
    fn update_around(&mut self, footprint: &Footprint, node: Node) {
        self.update(footprint, node);
        for (next, _) in self.lattice.neighbours(node) {
            self.update(footprint, next);
        }
    }

    /// D* Lite's ComputeShortestPath: the states it expanded.
    fn compute(&mut self, footprint: &Footprint) -> Result<usize, PlanError> {
        let mut expanded = 0;
        loop {
            let start_key = self.key(self.start);
            let start_consistent = self.g(self.start) == self.rhs(self.start);
            let Some((old_key, node)) = self.top() else {
                if start_consistent && self.g(self.start) != UNREACHED {
                    return Ok(expanded);
                }
                return Err(PlanError::NoPath {
                    expanded,
                    exhausted: true,
                });
            };
            if old_key >= start_key && start_consistent {
                if self.g(self.start) == UNREACHED {
                    return Err(PlanError::NoPath {
                        expanded,
                        exhausted: true,
                    });
                }
                return Ok(expanded);
            }
            if expanded >= self.params.max_expansions {
                return Err(PlanError::NoPath {
                    expanded,
                    exhausted: false,
                });
            }
            expanded += 1;
            let new_key = self.key(node);
            if old_key < new_key {
                self.push(node, new_key);
                continue;
            }
            self.queued.remove(&node);
            let (g, rhs) = (self.g(node), self.rhs(node));
            if g > rhs {
                self.costs.insert(node, (rhs, rhs));
                for (next, _) in self.lattice.neighbours(node) {
                    self.update(footprint, next);
                }
            } else {
                self.costs.insert(node, (UNREACHED, rhs));
                self.update_around(footprint, node);
            }
        }
    }

    /// The nodes from the start to the goal, each the neighbour that is cheapest to reach
    /// the goal through (lattice order breaks ties).
    fn extract(&mut self, footprint: &Footprint) -> Result<Vec<Node>, PlanError> {
        let mut nodes = vec![self.start];
        let mut at = self.start;
        while at != self.goal_node {
            let mut best: Option<(u64, Node)> = None;
            for (next, cost) in self.lattice.neighbours(at) {
                let g = self.g(next);
                if g == UNREACHED {
                    continue;
                }
                let through = self.edge(footprint, at, next, cost).saturating_add(g);
                if through != UNREACHED && best.is_none_or(|b| (through, next) < b) {
                    best = Some((through, next));
                }
            }
            match best {
                Some((_, node)) if nodes.len() <= self.costs.len() => {
                    nodes.push(node);
                    at = node;
                }
                _ => {
                    return Err(PlanError::NoPath {
                        expanded: 0,
                        exhausted: true,
                    });
                }
            }
        }
        Ok(nodes)
    }
}

/// Plans a path for the cluster of `request` with `params`: the start (taken as it is,
/// even if it is within the margin of an obstacle), lattice states, then the goal itself.
/// A search that is to be repaired later is a [`PathSearch`].
pub fn plan_cluster_path(
    request: &PlanRequest,
    params: &PlannerParams,
) -> Result<PlannedPath, PlanError> {
    PathSearch::new(request, params)?.plan(request)
}

/// The lattice path shortened: from each kept pose, the farthest later one a straight
/// interpolation reaches free (the next one always is, or the lattice would not link
/// them; the goal is reached from the last lattice state).
fn smooth(
    footprint: &Footprint,
    kind: &ClusterKind,
    lattice: &Lattice,
    path: &[ClusterVector],
) -> Vec<ClusterVector> {
    let mut kept = vec![path[0].clone()];
    let mut at = 0;
    while at + 1 < path.len() {
        let reach = (at + 1..path.len())
            .rev()
            .find(|&b| {
                b == at + 1
                    || stretch_is_free(
                        footprint,
                        kind,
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

    /// `search` repaired after `new` joined `now`'s obstacles, checked free and no longer
    /// than a plan made from nothing (whose lattice lies a little otherwise), with that
    /// plan.
    fn repair_against_a_fresh_plan(
        search: &mut PathSearch,
        now: &PlanRequest,
        new: &[PlacedShape],
        params: &PlannerParams,
    ) -> (PlannedPath, PlannedPath) {
        search.block(now, new);
        let repaired = search.plan(now).unwrap();
        assert_free(now, params, &repaired);
        let fresh = plan_cluster_path(now, params).unwrap();
        assert!(
            repaired.length_m < 1.02 * fresh.length_m,
            "repaired {} m, planned {} m",
            repaired.length_m,
            fresh.length_m
        );
        (repaired, fresh)
    }

    #[test]
    fn an_open_field_gives_the_straight_line() {
        let (start, goal) = (pair(0.0, 0.0, 0.5, 0.0), pair(4.0, 1.0, 0.5, 0.0));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &[],
            map: None,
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
            map: None,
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
            map: None,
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
    fn a_repair_goes_round_a_new_wall_from_where_the_cluster_is() {
        let (start, goal) = (pair(0.0, 0.0, 0.4, 0.0), pair(8.0, 0.0, 0.4, 0.0));
        let bounds = Some((Point2::new(-1.0, -4.0), Point2::new(9.0, 4.0)));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &[],
            map: None,
            robot_radii_m: &[0.15, 0.15],
            bounds_m: bounds,
        };
        let params = PlannerParams::default();
        let mut search = PathSearch::new(&request, &params).unwrap();
        let first = search.plan(&request).unwrap();
        assert_eq!(first.poses.len(), 2, "the straight line: {:?}", first.poses);
        // The cluster has moved 2 m on; a wall appears across the line ahead of it.
        let across = [wall((5.0, -1.5), (5.0, 1.5))];
        let moved = pair(2.0, 0.05, 0.4, 0.02);
        let now = PlanRequest {
            start: &moved,
            obstacles: &across,
            ..request
        };
        search.block(&now, &across);
        let repaired = search.plan(&now).unwrap();
        assert_free(&now, &params, &repaired);
        assert_eq!(repaired.poses[0], moved, "from where the cluster is");
        assert!(
            repaired.length_m > 6.0,
            "round the wall: {}",
            repaired.length_m
        );
        // No longer than a search from nothing (whose lattice lies a little otherwise).
        let fresh = plan_cluster_path(&now, &params).unwrap();
        assert!(
            repaired.length_m < 1.02 * fresh.length_m,
            "repaired {} m, planned {} m",
            repaired.length_m,
            fresh.length_m
        );
        // Walled in on every side, the repair says so.
        let closed = [wall((5.0, -4.0), (5.0, 4.0)), wall((5.0, -1.5), (5.0, 1.5))];
        let now = PlanRequest {
            obstacles: &closed,
            ..now
        };
        search.block(&now, &closed[..1]);
        let coarse = search.plan(&now);
        assert!(
            matches!(coarse, Err(PlanError::NoPath { .. })),
            "{coarse:?}"
        );
    }

    #[test]
    fn a_repair_near_the_cluster_costs_a_fraction_of_a_plan() {
        // A fence of posts with one gap far from the straight line: the first plan
        // searches much of the field; then a post appears just ahead of the cluster.
        let fence: Vec<PlacedShape> = (0..15)
            .map(|k| -3.5 + 0.5 * f64::from(k))
            .filter(|y| (y - 2.5).abs() > 0.6)
            .map(|y| post(6.0, y, 0.2))
            .collect();
        let (start, goal) = (pair(0.0, 0.0, 0.4, 0.0), pair(8.0, 0.0, 0.4, 0.0));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &fence,
            map: None,
            robot_radii_m: &[0.15, 0.15],
            bounds_m: Some((Point2::new(-1.0, -4.0), Point2::new(9.0, 4.0))),
        };
        let params = PlannerParams::default();
        let mut search = PathSearch::new(&request, &params).unwrap();
        let first = search.plan(&request).unwrap();
        assert_free(&request, &params, &first);
        let moved = first.poses[0].clone();
        let ahead = first.poses[1].centroid() - moved.centroid();
        let at = moved.centroid() + ahead.normalize() * 1.2;
        let new_post = post(at.x, at.y, 0.15);
        let grown: Vec<PlacedShape> = fence.iter().chain([&new_post]).cloned().collect();
        let now = PlanRequest {
            obstacles: &grown,
            ..request
        };
        let (repaired, fresh) =
            repair_against_a_fresh_plan(&mut search, &now, &[new_post], &params);
        assert!(
            repaired.expanded * 5 < fresh.expanded,
            "repair expanded {}, a plan {}",
            repaired.expanded,
            fresh.expanded
        );
    }

    #[test]
    fn a_repair_on_a_straight_path_splices_round_new_posts_for_a_fraction_of_a_plan() {
        // The first search of an open field expands little more than its path, so D* Lite
        // alone would search the detour's band back to the goal as a new plan does.
        let (start, goal) = (pair(0.0, 0.0, 0.4, 0.0), pair(8.0, 0.0, 0.4, 0.0));
        let request = PlanRequest {
            kind: &ClusterKind::Pair,
            start: &start,
            goal: &goal,
            obstacles: &[],
            map: None,
            robot_radii_m: &[0.15, 0.15],
            bounds_m: Some((Point2::new(-1.0, -4.0), Point2::new(9.0, 4.0))),
        };
        let params = PlannerParams::default();
        let mut search = PathSearch::new(&request, &params).unwrap();
        search.plan(&request).unwrap();
        let mut posts = Vec::new();
        // Each post on a robot's track (the robots are 0.4 m either side of the line).
        for (x, y) in [(1.2, 0.4), (4.0, -0.4)] {
            let new_post = post(x, y, 0.15);
            posts.push(new_post.clone());
            let now = PlanRequest {
                obstacles: &posts,
                ..request
            };
            let (repaired, fresh) =
                repair_against_a_fresh_plan(&mut search, &now, &[new_post], &params);
            // The first repair; the second, from the same start, searches the first's
            // detour again and is only checked for its length.
            if posts.len() == 1 {
                assert!(
                    repaired.expanded * 5 < fresh.expanded,
                    "repair expanded {}, a plan {}",
                    repaired.expanded,
                    fresh.expanded
                );
            }
        }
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
            map: None,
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
