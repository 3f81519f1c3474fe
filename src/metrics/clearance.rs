//! The clearances: the smallest distance from a robot's body to an obstacle (an R*-tree
//! of the obstacles' boxes) and to a robot of another cluster (a grid of the robots).

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::*;
use rstar::RTree;
use rstar::primitives::{GeomWithData, Rectangle};

use crate::chassis::Chassis;
use crate::control::{ClusterMember, Obstacle};
use crate::sim::heading_rad;

/// `transform` as a pose in the plane for parry's distance queries.
pub(super) fn parry_pose(transform: &Transform) -> parry::math::Pose {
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

/// The obstacles and their boxes' index, for [`record_run`](super::record_run)'s clearance.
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
    pub(super) fn tick_clearance_m(
        &mut self,
        bodies: &Query<(&Transform, &Collider), With<Chassis>>,
    ) -> f64 {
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

/// The robots and their grid, for [`record_run`](super::record_run)'s robot clearance.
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
    pub(super) fn tick_clearance_m(&mut self) -> f64 {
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
