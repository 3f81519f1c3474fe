//! The obstacles section: shapes, placement inside the world, own gains.

use bevy::math::Vec2;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::Collider;
use nalgebra::{Point2, Vector2};

use super::world::inside_world;
use super::{Checker, root};
use crate::control::PlacedObstacle;
use crate::math::{PlacedShape, Shape};
use crate::scene::schema::{ObstacleSpec, ShapeSpec, WorldSpec};
use crate::shapes::obstacle_collider;

/// A collider and where it sits, for overlap tests.
pub(super) type PlacedCollider = (Collider, parry::math::Pose);

/// The parry pose of a body at (x, y) turned by `angle_rad`.
pub(super) fn pose(x: f64, y: f64, angle_rad: f64) -> parry::math::Pose {
    parry::math::Pose::new(Vec2::new(x as f32, y as f32), angle_rad as f32)
}

/// Whether two placed colliders overlap.
pub(super) fn overlap(
    a: (&Collider, parry::math::Pose),
    b: (&Collider, parry::math::Pose),
) -> bool {
    parry::query::intersection_test(&a.1, a.0.raw.as_ref(), &b.1, b.0.raw.as_ref()).unwrap_or(false)
}

/// The obstacle's outline in the world, or why it has none: the field under the
/// obstacle, what is wrong with it and the fix.
pub fn obstacle_outline(
    spec: &ObstacleSpec,
) -> Result<PlacedShape, (&'static str, String, String)> {
    let shape = match &spec.shape {
        ShapeSpec::Circle { radius_m } => {
            if !(radius_m.is_finite() && *radius_m > 0.0) {
                return Err((
                    "radius_m",
                    format!("circle radius {radius_m} m"),
                    "use a radius > 0".into(),
                ));
            }
            Shape::Circle {
                radius_m: *radius_m,
            }
        }
        ShapeSpec::Box { length_m, width_m } => {
            if !(length_m.is_finite() && width_m.is_finite() && *length_m > 0.0 && *width_m > 0.0) {
                return Err((
                    "length_m",
                    format!("box of {length_m} m x {width_m} m"),
                    "use a length and width > 0".into(),
                ));
            }
            Shape::Box {
                half_extents_m: Vector2::new(0.5 * length_m, 0.5 * width_m),
            }
        }
        ShapeSpec::Polygon { vertices } => {
            let mut points: Vec<Point2<f64>> =
                vertices.iter().map(|&(x, y)| Point2::new(x, y)).collect();
            let twice_area: f64 = (0..points.len())
                .map(|i| {
                    let (a, b) = (points[i], points[(i + 1) % points.len()]);
                    a.x * b.y - b.x * a.y
                })
                .sum();
            if twice_area < 0.0 {
                points.reverse();
            }
            let convex = points.len() >= 3
                && twice_area.abs() > 1e-12
                && (0..points.len()).all(|i| {
                    let (a, b, c) = (
                        points[i],
                        points[(i + 1) % points.len()],
                        points[(i + 2) % points.len()],
                    );
                    (b - a).perp(&(c - b)) >= 0.0
                });
            if !convex {
                return Err((
                    "vertices",
                    format!("polygon of {} vertices is not convex", points.len()),
                    "give at least 3 vertices of a convex outline, in order around it".into(),
                ));
            }
            Shape::ConvexPolygon { vertices_m: points }
        }
        ShapeSpec::Wall { from, to } => {
            let (a, b) = (Point2::new(from.0, from.1), Point2::new(to.0, to.1));
            if (b - a).norm() < 1e-9 {
                return Err((
                    "to",
                    "wall of zero length".into(),
                    "give two different ends".into(),
                ));
            }
            Shape::Segment { a_m: a, b_m: b }
        }
    };
    Ok(PlacedShape {
        shape,
        position_m: Point2::new(spec.position.0, spec.position.1),
        rotation_rad: spec.rotation_deg.to_radians(),
    })
}

/// Checks every obstacle of `specs` (at `obstacles[j]`) against `world`, and returns the
/// valid ones and, per spec, its placed collider (`None` for an invalid one).
pub(super) fn check_obstacles(
    c: &mut Checker,
    world: &WorldSpec,
    specs: &[ObstacleSpec],
) -> (Vec<PlacedObstacle>, Vec<Option<PlacedCollider>>) {
    let mut obstacles = Vec::new();
    let mut colliders = Vec::new();
    for (j, spec) in specs.iter().enumerate() {
        let path = root().field("obstacles").index(j);
        match obstacle_outline(spec) {
            Ok(placed) => {
                let (lo, hi) = placed.bounding_box();
                if !inside_world(world, lo, -1e-9) || !inside_world(world, hi, -1e-9) {
                    c.fail(
                        &path.field("position"),
                        format!(
                            "obstacle reaches outside the world ({:.3}, {:.3}) to ({:.3}, {:.3})",
                            lo.x, lo.y, hi.x, hi.y
                        ),
                        format!(
                            "keep it within world.min {:?} and world.max {:?}",
                            world.min, world.max
                        ),
                    );
                }
                if let Some(gain) = spec.gain {
                    c.positive(&path.field("gain"), gain, true);
                }
                colliders.push(Some((
                    obstacle_collider(&placed),
                    pose(
                        placed.position_m.x,
                        placed.position_m.y,
                        placed.rotation_rad,
                    ),
                )));
                obstacles.push(PlacedObstacle {
                    name: spec.name.clone(),
                    outline: placed,
                    gain: spec.gain,
                    mapped: spec.mapped,
                });
            }
            Err((field, message, help)) => {
                c.fail(&path.field("shape").field(field), message, help);
                colliders.push(None);
            }
        }
    }
    (obstacles, colliders)
}
