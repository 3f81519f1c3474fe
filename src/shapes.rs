//! One owner for the outlines of obstacles and robots and what each becomes in the
//! simulation: a Rapier collider, and a polyline for plots and gizmos
//! ([`PlacedShape::outline_points`]). The viewer makes its meshes from the same outlines.
//!
//! | outline | collider | polyline |
//! |---|---|---|
//! | obstacle [`PlacedShape`] | [`obstacle_collider`] | [`PlacedShape::outline_points`] |
//! | robot [`Footprint`] | [`Footprint::collider`] | [`Footprint::placed`] then the same |

use bevy::prelude::*;
use bevy_rapier2d::prelude::Collider;
use nalgebra::{Point2, Vector2};

use crate::math::{PlacedShape, Shape};

/// The body's outline seen from above, centred on the centre of mass.
#[derive(Debug, Clone, Copy, PartialEq, Reflect)]
pub enum Footprint {
    /// A rectangle, `length_m` along body x (forward) and `width_m` along body y.
    Box {
        /// Length along body x, m.
        length_m: f64,
        /// Width along body y, m.
        width_m: f64,
    },
    /// A disc.
    Circle {
        /// Radius, m.
        radius_m: f64,
    },
}

impl Footprint {
    /// The Rapier collider of the outline, about the body's origin.
    pub fn collider(&self) -> Collider {
        match *self {
            Footprint::Box { length_m, width_m } => {
                Collider::cuboid(0.5 * length_m as f32, 0.5 * width_m as f32)
            }
            Footprint::Circle { radius_m } => Collider::ball(radius_m as f32),
        }
    }

    /// Radius of the smallest circle about the body's origin that holds the outline, m.
    pub fn bounding_radius_m(&self) -> f64 {
        match *self {
            Footprint::Box { length_m, width_m } => 0.5 * length_m.hypot(width_m),
            Footprint::Circle { radius_m } => radius_m,
        }
    }

    /// The outline as a shape placed at `position_m`, heading `heading_rad`.
    pub fn placed(&self, position_m: Point2<f64>, heading_rad: f64) -> PlacedShape {
        let shape = match *self {
            Footprint::Box { length_m, width_m } => Shape::Box {
                half_extents_m: Vector2::new(0.5 * length_m, 0.5 * width_m),
            },
            Footprint::Circle { radius_m } => Shape::Circle { radius_m },
        };
        PlacedShape {
            shape,
            position_m,
            rotation_rad: heading_rad,
        }
    }
}

fn v2(p: Point2<f64>) -> Vec2 {
    Vec2::new(p.x as f32, p.y as f32)
}

/// The Rapier collider of an obstacle's outline, in the obstacle's own frame (place it
/// with the outline's position and rotation).
pub fn obstacle_collider(outline: &PlacedShape) -> Collider {
    match &outline.shape {
        Shape::Circle { radius_m } => Collider::ball(*radius_m as f32),
        Shape::Box { half_extents_m } => {
            Collider::cuboid(half_extents_m.x as f32, half_extents_m.y as f32)
        }
        Shape::ConvexPolygon { vertices_m } => {
            let points: Vec<Vec2> = vertices_m.iter().map(|p| v2(*p)).collect();
            Collider::convex_hull(&points).expect("checked convex polygon")
        }
        Shape::Segment { a_m, b_m } => Collider::segment(v2(*a_m), v2(*b_m)),
    }
}
