//! Obstacle shapes in the plane: nearest surface points (the avoidance law's P_ij for a
//! tracked obstacle of known shape), distances and containment.

use nalgebra::{Point2, Vector2};

/// An obstacle's outline, in its own frame (centre at the origin, unrotated).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
pub enum Shape {
    /// A disc.
    Circle {
        /// Radius, m.
        radius_m: f64,
    },
    /// A rectangle centred on the origin.
    Box {
        /// Half the size along x and y, m.
        half_extents_m: Vector2<f64>,
    },
    /// A convex polygon, vertices counter-clockwise, m.
    ConvexPolygon {
        /// The vertices.
        vertices_m: Vec<Point2<f64>>,
    },
    /// A wall of no thickness from `a` to `b`, m.
    Segment {
        /// One end.
        a_m: Point2<f64>,
        /// The other end.
        b_m: Point2<f64>,
    },
}

/// A shape placed in the world: rotated by `rotation_rad` (counter-clockwise) about its
/// origin, which sits at `position_m`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
pub struct PlacedShape {
    /// The outline.
    pub shape: Shape,
    /// Position of the shape's origin, world frame, m.
    pub position_m: Point2<f64>,
    /// Rotation, rad, counter-clockwise.
    pub rotation_rad: f64,
}

fn closest_on_segment(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> Point2<f64> {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return a;
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

/// Where the ray `o + t d` (t >= 0) meets the segment from `a` to `b`: t, or `None`.
fn ray_segment(o: Point2<f64>, d: Vector2<f64>, a: Point2<f64>, b: Point2<f64>) -> Option<f64> {
    let e = b - a;
    let denom = d.perp(&e);
    if denom == 0.0 {
        return None;
    }
    let w = a - o;
    let (t, u) = (w.perp(&e) / denom, w.perp(&d) / denom);
    (t >= 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
}

impl Shape {
    /// The boundary point nearest to `p` (shape frame), and whether `p` is inside.
    fn nearest_boundary(&self, p: Point2<f64>) -> (Point2<f64>, bool) {
        match self {
            Shape::Circle { radius_m } => {
                let r = p.coords.norm();
                let dir = if r > 0.0 { p.coords / r } else { Vector2::x() };
                (Point2::from(dir * *radius_m), r < *radius_m)
            }
            Shape::Box { half_extents_m: h } => {
                let inside = p.x.abs() < h.x && p.y.abs() < h.y;
                if inside {
                    // Push out through the nearest face.
                    let (dx, dy) = (h.x - p.x.abs(), h.y - p.y.abs());
                    let q = if dx < dy {
                        Point2::new(h.x.copysign(p.x), p.y)
                    } else {
                        Point2::new(p.x, h.y.copysign(p.y))
                    };
                    (q, true)
                } else {
                    (
                        Point2::new(p.x.clamp(-h.x, h.x), p.y.clamp(-h.y, h.y)),
                        false,
                    )
                }
            }
            Shape::ConvexPolygon { vertices_m: v } => {
                let n = v.len();
                let mut best = v[0];
                let mut best_d2 = f64::INFINITY;
                let mut inside = n >= 3;
                for i in 0..n {
                    let (a, b) = (v[i], v[(i + 1) % n]);
                    if (b - a).perp(&(p - a)) <= 0.0 {
                        inside = false;
                    }
                    let q = closest_on_segment(p, a, b);
                    let d2 = (p - q).norm_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = q;
                    }
                }
                (best, inside)
            }
            Shape::Segment { a_m, b_m } => (closest_on_segment(p, *a_m, *b_m), false),
        }
    }
}

impl PlacedShape {
    /// The outline as a polyline in the world frame, m: closed (last point = first) for
    /// areas, with circles as `circle_segments`-gons; a segment's two ends.
    pub fn outline_points(&self, circle_segments: usize) -> Vec<Point2<f64>> {
        let local: Vec<Point2<f64>> = match &self.shape {
            Shape::Circle { radius_m } => (0..=circle_segments.max(3))
                .map(|i| {
                    let a = i as f64 / circle_segments.max(3) as f64 * std::f64::consts::TAU;
                    Point2::new(radius_m * a.cos(), radius_m * a.sin())
                })
                .collect(),
            Shape::Box { half_extents_m: h } => [
                (-1.0, -1.0),
                (1.0, -1.0),
                (1.0, 1.0),
                (-1.0, 1.0),
                (-1.0, -1.0),
            ]
            .into_iter()
            .map(|(sx, sy)| Point2::new(sx * h.x, sy * h.y))
            .collect(),
            Shape::ConvexPolygon { vertices_m } => vertices_m
                .iter()
                .chain(vertices_m.first())
                .copied()
                .collect(),
            Shape::Segment { a_m, b_m } => vec![*a_m, *b_m],
        };
        let (s, c) = self.rotation_rad.sin_cos();
        local
            .into_iter()
            .map(|p| self.position_m + Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y))
            .collect()
    }

    fn to_local(&self, p: Point2<f64>) -> Point2<f64> {
        let (s, c) = self.rotation_rad.sin_cos();
        let d = p - self.position_m;
        Point2::new(c * d.x + s * d.y, -s * d.x + c * d.y)
    }

    fn to_world(&self, q: Point2<f64>) -> Point2<f64> {
        let (s, c) = self.rotation_rad.sin_cos();
        self.position_m + Vector2::new(c * q.x - s * q.y, s * q.x + c * q.y)
    }

    /// The point of the outline nearest to world point `p`, world frame, m.
    pub fn nearest_surface_point(&self, p: Point2<f64>) -> Point2<f64> {
        self.to_world(self.shape.nearest_boundary(self.to_local(p)).0)
    }

    /// Whether world point `p` is strictly inside the shape (never, for a segment).
    pub fn contains(&self, p: Point2<f64>) -> bool {
        self.shape.nearest_boundary(self.to_local(p)).1
    }

    /// Signed distance from world point `p` to the outline, m: negative inside.
    pub fn signed_distance(&self, p: Point2<f64>) -> f64 {
        let (q, inside) = self.shape.nearest_boundary(self.to_local(p));
        let d = (self.to_local(p) - q).norm();
        if inside { -d } else { d }
    }

    /// Where a ray from world point `origin` along the unit vector `direction` first meets
    /// the outline within `max_m`: the distance along the ray, m (0 when `origin` is inside
    /// the shape), or `None`.
    pub fn ray_distance(
        &self,
        origin: Point2<f64>,
        direction: Vector2<f64>,
        max_m: f64,
    ) -> Option<f64> {
        let o = self.to_local(origin);
        let (s, c) = self.rotation_rad.sin_cos();
        let d = Vector2::new(
            c * direction.x + s * direction.y,
            -s * direction.x + c * direction.y,
        );
        let t = match &self.shape {
            Shape::Circle { radius_m } => {
                let (b, cc) = (
                    o.coords.dot(&d),
                    o.coords.norm_squared() - radius_m * radius_m,
                );
                if cc <= 0.0 {
                    return Some(0.0);
                }
                let disc = b * b - cc;
                if b > 0.0 || disc < 0.0 {
                    return None;
                }
                -b - disc.sqrt()
            }
            Shape::Box { half_extents_m: h } => {
                let (mut near, mut far) = (0.0_f64, f64::INFINITY);
                for (oa, da, ha) in [(o.x, d.x, h.x), (o.y, d.y, h.y)] {
                    if da == 0.0 {
                        if oa.abs() > ha {
                            return None;
                        }
                        continue;
                    }
                    let (t1, t2) = ((-ha - oa) / da, (ha - oa) / da);
                    near = near.max(t1.min(t2));
                    far = far.min(t1.max(t2));
                }
                if near > far {
                    return None;
                }
                near
            }
            Shape::ConvexPolygon { vertices_m: v } => {
                if self.contains(origin) {
                    return Some(0.0);
                }
                (0..v.len())
                    .filter_map(|i| ray_segment(o, d, v[i], v[(i + 1) % v.len()]))
                    .min_by(f64::total_cmp)?
            }
            Shape::Segment { a_m, b_m } => ray_segment(o, d, *a_m, *b_m)?,
        };
        (t <= max_m).then_some(t)
    }

    /// Corners of the shape's axis-aligned bounding box in the world, m.
    pub fn bounding_box(&self) -> (Point2<f64>, Point2<f64>) {
        let local: Vec<Point2<f64>> = match &self.shape {
            Shape::Circle { radius_m } => {
                let r = *radius_m;
                return (
                    self.position_m - Vector2::new(r, r),
                    self.position_m + Vector2::new(r, r),
                );
            }
            Shape::Box { half_extents_m: h } => vec![
                Point2::new(-h.x, -h.y),
                Point2::new(h.x, -h.y),
                Point2::new(h.x, h.y),
                Point2::new(-h.x, h.y),
            ],
            Shape::ConvexPolygon { vertices_m } => vertices_m.clone(),
            Shape::Segment { a_m, b_m } => vec![*a_m, *b_m],
        };
        let world: Vec<Point2<f64>> = local.into_iter().map(|q| self.to_world(q)).collect();
        let min = world
            .iter()
            .fold(Point2::new(f64::INFINITY, f64::INFINITY), |m, p| {
                Point2::new(m.x.min(p.x), m.y.min(p.y))
            });
        let max = world
            .iter()
            .fold(Point2::new(-f64::INFINITY, -f64::INFINITY), |m, p| {
                Point2::new(m.x.max(p.x), m.y.max(p.y))
            });
        (min, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outline_points_are_the_placed_outline_closed_for_areas() {
        let board = PlacedShape {
            shape: Shape::Box {
                half_extents_m: Vector2::new(1.0, 0.1),
            },
            position_m: Point2::new(5.0, 2.0),
            rotation_rad: std::f64::consts::FRAC_PI_2,
        };
        let points = board.outline_points(16);
        assert_eq!(points.len(), 5);
        assert_eq!(points.first(), points.last());
        // Turned a quarter: its length runs along y.
        assert!(
            (points[0] - Point2::new(5.1, 1.0)).norm() < 1e-12,
            "{points:?}"
        );
        let post = PlacedShape {
            shape: Shape::Circle { radius_m: 0.5 },
            position_m: Point2::new(1.0, 1.0),
            rotation_rad: 0.0,
        };
        let ring = post.outline_points(12);
        assert_eq!(ring.len(), 13);
        assert!(
            ring.iter()
                .all(|p| ((p - post.position_m).norm() - 0.5).abs() < 1e-12)
        );
        let wall = PlacedShape {
            shape: Shape::Segment {
                a_m: Point2::new(0.0, 0.0),
                b_m: Point2::new(1.0, 0.0),
            },
            position_m: Point2::new(0.0, 3.0),
            rotation_rad: 0.0,
        };
        assert_eq!(
            wall.outline_points(8),
            vec![Point2::new(0.0, 3.0), Point2::new(1.0, 3.0)]
        );
    }

    fn placed(shape: Shape, x: f64, y: f64, rotation_deg: f64) -> PlacedShape {
        PlacedShape {
            shape,
            position_m: Point2::new(x, y),
            rotation_rad: rotation_deg.to_radians(),
        }
    }

    #[test]
    fn circle_nearest_point_and_distance() {
        let c = placed(Shape::Circle { radius_m: 0.5 }, 1.0, 1.0, 0.0);
        let q = c.nearest_surface_point(Point2::new(3.0, 1.0));
        assert!((q - Point2::new(1.5, 1.0)).norm() < 1e-12);
        assert!((c.signed_distance(Point2::new(3.0, 1.0)) - 1.5).abs() < 1e-12);
        assert!(c.contains(Point2::new(1.2, 1.1)));
        assert!((c.signed_distance(Point2::new(1.0, 1.25)) + 0.25).abs() < 1e-12);
    }

    #[test]
    fn rotated_box_nearest_point() {
        // A 2 x 1 box turned 90 deg: it now spans x in [-0.5, 0.5], y in [-1, 1].
        let b = placed(
            Shape::Box {
                half_extents_m: Vector2::new(1.0, 0.5),
            },
            0.0,
            0.0,
            90.0,
        );
        let q = b.nearest_surface_point(Point2::new(2.0, 0.3));
        assert!((q - Point2::new(0.5, 0.3)).norm() < 1e-12, "{q}");
        assert!(b.contains(Point2::new(0.2, 0.9)));
        assert!(!b.contains(Point2::new(0.7, 0.0)));
        let (min, max) = b.bounding_box();
        assert!((min - Point2::new(-0.5, -1.0)).norm() < 1e-12);
        assert!((max - Point2::new(0.5, 1.0)).norm() < 1e-12);
        // From inside, the nearest face.
        assert!((b.signed_distance(Point2::new(0.4, 0.0)) + 0.1).abs() < 1e-12);
    }

    #[test]
    fn rays_meet_each_shape_at_its_outline() {
        let east = Vector2::x();
        let post = placed(Shape::Circle { radius_m: 0.5 }, 3.0, 0.0, 0.0);
        let t = post.ray_distance(Point2::origin(), east, 10.0).unwrap();
        assert!((t - 2.5).abs() < 1e-12, "{t}");
        assert_eq!(
            post.ray_distance(Point2::origin(), east, 2.0),
            None,
            "beyond max"
        );
        assert_eq!(
            post.ray_distance(Point2::origin(), -east, 10.0),
            None,
            "behind"
        );
        assert_eq!(
            post.ray_distance(Point2::new(3.0, 0.2), east, 10.0),
            Some(0.0)
        );
        // A box turned 90 deg: 1 m across along x, 2 m along y.
        let board = placed(
            Shape::Box {
                half_extents_m: Vector2::new(1.0, 0.5),
            },
            4.0,
            0.0,
            90.0,
        );
        let t = board.ray_distance(Point2::origin(), east, 10.0).unwrap();
        assert!((t - 3.5).abs() < 1e-12, "{t}");
        let up = Vector2::new(1.0, 1.0).normalize();
        assert_eq!(board.ray_distance(Point2::new(0.0, 2.0), up, 10.0), None);
        let tri = placed(
            Shape::ConvexPolygon {
                vertices_m: vec![
                    Point2::new(0.0, 0.0),
                    Point2::new(2.0, 0.0),
                    Point2::new(0.0, 2.0),
                ],
            },
            1.0,
            -1.0,
            0.0,
        );
        let t = tri.ray_distance(Point2::new(0.0, 0.0), east, 10.0).unwrap();
        assert!((t - 1.0).abs() < 1e-12, "{t}");
        let wall = placed(
            Shape::Segment {
                a_m: Point2::new(0.0, -1.0),
                b_m: Point2::new(0.0, 1.0),
            },
            2.0,
            0.0,
            0.0,
        );
        let t = wall.ray_distance(Point2::origin(), east, 10.0).unwrap();
        assert!((t - 2.0).abs() < 1e-12, "{t}");
        assert_eq!(
            wall.ray_distance(Point2::origin(), Vector2::y(), 10.0),
            None
        );
    }

    #[test]
    fn polygon_and_segment() {
        let tri = placed(
            Shape::ConvexPolygon {
                vertices_m: vec![
                    Point2::new(0.0, 0.0),
                    Point2::new(2.0, 0.0),
                    Point2::new(0.0, 2.0),
                ],
            },
            0.0,
            0.0,
            0.0,
        );
        assert!(tri.contains(Point2::new(0.5, 0.5)));
        assert!(!tri.contains(Point2::new(1.5, 1.5)));
        let q = tri.nearest_surface_point(Point2::new(2.0, 2.0));
        assert!((q - Point2::new(1.0, 1.0)).norm() < 1e-12);
        let wall = placed(
            Shape::Segment {
                a_m: Point2::new(-1.0, 0.0),
                b_m: Point2::new(1.0, 0.0),
            },
            0.0,
            3.0,
            0.0,
        );
        let q = wall.nearest_surface_point(Point2::new(5.0, 4.0));
        assert!((q - Point2::new(1.0, 3.0)).norm() < 1e-12);
        assert!(!wall.contains(Point2::new(0.0, 3.0)));
    }
}
