//! What a cluster sees to avoid: every obstacle's and robot's outline as its sensing places
//! it (true, or where the overhead tracker measured it), indexed by an R*-tree, and the
//! obstacle points P_ij of eqs. (3) to (5) from those outlines or from sonar echoes; with
//! an [`ObstacleScan`], only what each robot reaches within its range along straight lines
//! from itself. What was sensed of free and occupied space goes to the cluster's map
//! ([`SensedSpace`]).

use std::f64::consts::TAU;

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

use super::{MeasuredPose, Obstacle, ObstacleSensing};
use crate::chassis::Chassis;
use crate::math::{MathError, ObstaclePoint, ParamCheck, ParamError, PlacedShape, ScanRay};
use crate::sensors::{SonarReadings, SonarRing, VisionFix};
use crate::sim::heading_rad;

/// An on-board reach for a cluster's ground-truth or vision obstacle sensing (a scene's
/// `sensing.scan: (range_m: 4.0, resolution_deg: 1.0)`): each robot sees only within
/// `range_m` and along straight lines from itself, nothing through an obstacle or another
/// robot, and scans its surroundings every `resolution_deg` for its cluster's map. A
/// cluster without one sees every outline wherever it is, as an overhead camera would.
/// Sonar has its own reach (its transducers' range and cones).
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
#[serde(rename = "Scan", default, deny_unknown_fields)]
pub struct ObstacleScan {
    /// How far a robot sees, m.
    pub range_m: f64,
    /// The angle between two rays of a robot's scan, deg.
    pub resolution_deg: f64,
}

impl Default for ObstacleScan {
    /// 4 m, a ray every degree.
    fn default() -> Self {
        Self {
            range_m: 4.0,
            resolution_deg: 1.0,
        }
    }
}

impl ObstacleScan {
    /// Every setting out of range, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive("range_m", "scan range (m)", self.range_m, false);
        if !(0.1..=10.0).contains(&self.resolution_deg) {
            c.fail(
                "resolution_deg",
                MathError::OutOfRange {
                    quantity: "scan resolution (deg)",
                    value: self.resolution_deg,
                    allowed: "in [0.1, 10]",
                },
                "use 1 (a ray every degree), or leave it out",
            );
        }
        c.done()
    }

    /// The rays of one robot's scan.
    fn rays(&self) -> usize {
        (360.0 / self.resolution_deg).round() as usize
    }
}

/// A sonar echo as a cluster's map takes it: the transducer's cone, world frame, and the
/// range read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarCone {
    /// The transducer, m.
    pub origin_m: Point2<f64>,
    /// The beam's axis, rad, counter-clockwise from +x.
    pub axis_rad: f64,
    /// Half the cone's angle, rad.
    pub half_aperture_rad: f64,
    /// The range read, m.
    pub range_m: f64,
    /// Whether the echo came off an obstacle (a robot's is no wall: its cone is free).
    pub hit: bool,
    /// When the ping was taken, state time, s.
    pub time_s: f64,
}

/// What a cluster's robots sensed of free and occupied space at its controller's last
/// update, world frame, for its map ([`super::ClusterMap`]): scans' rays, sonar echoes
/// not yet mapped, and the points of unmapped obstacles seen without a scan.
#[derive(Component, Debug, Clone, PartialEq, Default, Reflect)]
#[reflect(Component)]
pub struct SensedSpace {
    /// When it was sensed, state time, s (`None` before the first update).
    pub time_s: Option<f64>,
    /// Every robot's scan rays.
    #[reflect(ignore)]
    pub rays: Vec<ScanRay>,
    /// Sonar echoes heard since the update before.
    #[reflect(ignore)]
    pub cones: Vec<SonarCone>,
    /// Unmapped obstacles' points seen with no scan (no ray to them: such sensing sees
    /// through obstacles).
    #[reflect(ignore)]
    pub points: Vec<Point2<f64>>,
}

impl SensedSpace {
    /// Empties it for an update at `now_s`, returning the update before's time.
    pub(super) fn restart(&mut self, now_s: f64) -> Option<f64> {
        self.rays.clear();
        self.cones.clear();
        self.points.clear();
        self.time_s.replace(now_s)
    }
}

/// Margin around a partner robot's outline inside which a sonar echo is taken to be that
/// partner and ignored, m.
pub(super) const PARTNER_ECHO_MARGIN_M: f64 = 0.15;

/// The obstacle points P_ij each robot of a cluster saw at its controller's last update
/// ([`ControlSystems::Avoidance`] writes them; the safety layer reads them).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct SeenObstacles {
    /// Each robot's points, robot 1 first.
    pub points: Vec<Vec<ObstaclePoint>>,
    /// Whether, at that update, some robot's sonar had not pinged for a whole cycle.
    pub sensing_lost: bool,
}

/// An outline a cluster may avoid, where one kind of sensing puts it: an obstacle's, or
/// a robot's footprint (with the robot, so that its own cluster can skip it).
#[derive(Debug, Clone)]
pub(super) struct SeenOutline {
    pub(super) robot: Option<Entity>,
    pub(super) outline: PlacedShape,
    pub(super) gain: Option<f64>,
    /// Whether it is a mapped obstacle (on the planner's map already).
    pub(super) mapped: bool,
    /// A robot's bounding radius, m (0 for an obstacle).
    pub(super) radius_m: f64,
    /// A robot's velocity as this sensing knows it, m/s (zero for an obstacle, and for a
    /// robot the tracker sees: it measures no velocity).
    pub(super) velocity_m_s: Vector2<f64>,
}

/// The outlines one kind of sensing sees, with an R*-tree over their bounding boxes for
/// the clusters that look only within a detection radius.
pub(super) struct SeenWorld {
    outlines: Vec<SeenOutline>,
    index: RTree<GeomWithData<Rectangle<[f64; 2]>, usize>>,
}

impl SeenWorld {
    pub(super) fn new(outlines: Vec<SeenOutline>) -> Self {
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
    pub(super) fn near(&self, p: Point2<f64>, radius_m: Option<f64>) -> Vec<&SeenOutline> {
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

/// What [`super::perceive_obstacles`] and [`super::apply_orca`] read of every robot, for
/// the other clusters.
pub(super) type RobotBodyItem = (
    Entity,
    &'static Transform,
    &'static Chassis,
    Option<&'static VisionFix>,
    Option<&'static bevy_rapier2d::prelude::Velocity>,
);

/// Every obstacle's and robot's outline as `sensing` sees it: true outlines, or outlines
/// placed where the tracker measured them (stale or missing measurements skipped).
pub(super) fn seen_outlines(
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
            mapped: obstacle.mapped,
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
            mapped: false,
            radius_m: model.bounding_radius_m(),
            velocity_m_s,
        });
    }
    seen
}

/// One robot of a cluster looking for obstacles, by the cluster's sensing.
pub(super) struct RobotView<'a> {
    /// How the cluster sees obstacles.
    pub(super) sensing: ObstacleSensing,
    /// The on-board reach of ground-truth or vision sensing, if it has one.
    pub(super) scan: Option<&'a ObstacleScan>,
    /// The robot's entity and measured pose.
    pub(super) me: (Entity, MeasuredPose),
    /// The cluster's robots.
    pub(super) own: &'a [Entity],
    /// The cluster's other robots: measured pose, bounding radius, m.
    pub(super) partners: &'a [(MeasuredPose, f64)],
    /// Its sonar ring and readings, if it has them.
    pub(super) sonar: Option<(&'a SonarRing, &'a SonarReadings)>,
    /// The outlines ground truth or vision places.
    pub(super) seen: Option<&'a SeenWorld>,
    /// The avoidance law's detection radius, m, which bounds the search without a scan.
    pub(super) radius_m: Option<f64>,
    /// Now, and the cluster's update before, state time, s.
    pub(super) now_s: f64,
    pub(super) since_s: Option<f64>,
}

impl RobotView<'_> {
    /// The obstacle points the robot sees, world frame, into `out`: the nearest point of
    /// every outline in `seen` (obstacles and other clusters' robots) that may be within the
    /// radius (with a scan: within its range and in sight, else the nearest point of it a
    /// ray reached), or its sonar echoes of the last cycle less those off its partners; and
    /// what it sensed of space into `space`.
    pub(super) fn look(&self, out: &mut Vec<ObstaclePoint>, space: &mut SensedSpace) {
        out.clear();
        match self.sensing {
            ObstacleSensing::GroundTruth | ObstacleSensing::Vision => {
                let Some(seen) = self.seen else {
                    return;
                };
                match self.scan {
                    Some(scan) => self.scan_outlines(scan, seen, out, space),
                    None => self.all_outlines(seen, out, space),
                }
            }
            ObstacleSensing::Sonar => self.sonar_echoes(out, space),
        }
    }

    fn all_outlines(
        &self,
        seen: &SeenWorld,
        out: &mut Vec<ObstaclePoint>,
        space: &mut SensedSpace,
    ) {
        let at = self.me.1.position_m;
        for s in seen.near(at, self.radius_m) {
            if s.robot.is_some_and(|r| self.own.contains(&r)) {
                continue;
            }
            let position = s.outline.nearest_surface_point(at);
            if s.robot.is_none() && !s.mapped {
                space.points.push(position);
            }
            out.push(ObstaclePoint {
                position,
                gain: s.gain,
            });
        }
    }

    fn scan_outlines(
        &self,
        scan: &ObstacleScan,
        seen: &SeenWorld,
        out: &mut Vec<ObstaclePoint>,
        space: &mut SensedSpace,
    ) {
        let (me, at) = (self.me.0, self.me.1.position_m);
        let range = scan.range_m;
        // Everything that may stand within the range, the robot itself aside.
        let near: Vec<&SeenOutline> = seen
            .near(at, Some(range))
            .into_iter()
            .filter(|s| s.robot != Some(me))
            .collect();
        // The scan: each ray to the first outline it meets within the range.
        let rays = scan.rays();
        let mut reached: Vec<Option<(f64, Point2<f64>)>> = vec![None; near.len()];
        for r in 0..rays {
            let angle = r as f64 * TAU / rays as f64;
            let direction = Vector2::new(angle.cos(), angle.sin());
            let mut first: Option<(f64, usize)> = None;
            for (k, s) in near.iter().enumerate() {
                let best = first.map_or(range, |(t, _)| t);
                if let Some(t) = s.outline.ray_distance(at, direction, best)
                    && first.is_none_or(|(b, _)| t < b)
                {
                    first = Some((t, k));
                }
            }
            let end = at + direction * first.map_or(range, |(t, _)| t);
            if let Some((t, k)) = first
                && reached[k].is_none_or(|(b, _)| t < b)
            {
                reached[k] = Some((t, end));
            }
            space.rays.push(ScanRay {
                from_m: at,
                to_m: end,
                hit: first.is_some_and(|(_, k)| near[k].robot.is_none() && !near[k].mapped),
            });
        }
        // Each outline's nearest point when it is in sight, else the nearest point of it a
        // ray reached.
        for (k, s) in near.iter().enumerate() {
            if s.robot.is_some_and(|r| self.own.contains(&r)) {
                continue;
            }
            let nearest = s.outline.nearest_surface_point(at);
            let distance = (nearest - at).norm();
            let in_sight = distance <= range && {
                let direction = (nearest - at) / distance.max(f64::MIN_POSITIVE);
                near.iter().enumerate().all(|(j, other)| {
                    j == k
                        || distance == 0.0
                        || other
                            .outline
                            .ray_distance(at, direction, distance - 1e-9)
                            .is_none()
                })
            };
            let position = if in_sight {
                nearest
            } else if let Some((_, point)) = reached[k] {
                point
            } else {
                continue;
            };
            out.push(ObstaclePoint {
                position,
                gain: s.gain,
            });
        }
    }

    fn sonar_echoes(&self, out: &mut Vec<ObstaclePoint>, space: &mut SensedSpace) {
        let Some((ring, readings)) = self.sonar else {
            return;
        };
        let me = self.me.1;
        let cycle_s = ring.firing_interval_s * ring.transducers.len() as f64;
        let (s, c) = me.heading_rad.sin_cos();
        // The robot knows an echo in its own frame; it places it with its measured pose.
        let to_world = |x: f32, y: f32| {
            let (bx, by) = (f64::from(x), f64::from(y));
            me.position_m + Vector2::new(c * bx - s * by, s * bx + c * by)
        };
        for reading in readings.latest.iter().flatten() {
            if let (Some(range_m), true) = (
                reading.range_m,
                self.since_s.is_none_or(|since| reading.time_s > since),
            ) && let Some(transducer) = ring.transducers.get(reading.transducer)
            {
                space.cones.push(SonarCone {
                    origin_m: to_world(transducer.position_m.x, transducer.position_m.y),
                    axis_rad: me.heading_rad + f64::from(transducer.azimuth_rad),
                    half_aperture_rad: 0.5 * transducer.aperture_rad,
                    range_m,
                    hit: !reading.robot_echo,
                    time_s: reading.time_s,
                });
            }
            let Some(echo) = reading
                .echo_body_m
                .filter(|_| reading.time_s >= self.now_s - cycle_s)
            else {
                continue;
            };
            let point = to_world(echo.x, echo.y);
            let is_partner = self
                .partners
                .iter()
                .any(|(p, radius)| (point - p.position_m).norm() < radius + PARTNER_ECHO_MARGIN_M);
            if !is_partner {
                out.push(ObstaclePoint {
                    position: point,
                    gain: None,
                });
            }
        }
    }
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
                mapped: false,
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
