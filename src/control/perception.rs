//! What a cluster sees to avoid: every obstacle's and robot's outline as its sensing places
//! it (true, or where the overhead tracker measured it), indexed by an R*-tree, and the
//! obstacle points P_ij of eqs. (3) to (5) from those outlines or from sonar echoes.

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

use super::{MeasuredPose, Obstacle, ObstacleSensing};
use crate::chassis::Chassis;
use crate::math::{ObstaclePoint, PlacedShape};
use crate::sensors::{SonarReadings, SonarRing, VisionFix};
use crate::sim::heading_rad;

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

/// What [`compute_cluster_avoidance`] reads of every robot, for the other clusters.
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
pub(super) fn obstacle_points(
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
