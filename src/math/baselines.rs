//! Robot-level avoidance, the baselines the paper's cluster-level law is compared with, and
//! the robot-level safety layer under it:
//!
//! | item | what it does to one robot's commanded velocity u (world frame, m/s) |
//! |---|---|
//! | robot-level potential fields | `u = u_formation + V_i`, V_i of eqs. (3) and (4) added to each robot on its own ([`super::robot_repulsion`]) |
//! | [`orca_velocity`] | ORCA (reciprocal velocity obstacles, the `dodgy_2d` port of RVO2) with `u_formation` as the preferred velocity |
//! | [`barrier_filter`] | a control barrier function filter: the u nearest `u_formation` with `dh/dt >= -alpha h` for every obstacle and robot |
//!
//! The barrier function of robot i (bounding radius r_i) for an obstacle point q is
//! `h = |p_i - q| - r_i - d_min`, and for robot j `h = |p_i - p_j| - r_i - r_j - d_min`.
//! With `n = (p_i - q) / |p_i - q|` the condition `dh/dt >= -alpha h` on a single
//! integrator is the half-plane `n . u >= -alpha h`; for another robot that runs the
//! same filter each takes half: `n . u_i >= -alpha h / 2` (the decentralised barrier
//! certificates of Wang, Ames and Egerstedt, 2017). One violated half-plane has the
//! closed-form projection; several are a QP solved with `clarabel`.

use std::borrow::Cow;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use nalgebra::{Point2, Vector2};

use super::error::{MathResult, ParamCheck, ParamError, finite, first_error, positive};
use super::geometry::{PlacedShape, Shape};

/// The barrier filter's parameters, as the controller runs them and as a scene file writes
/// them (`safety: (min_distance_m: 0.05, rate_per_s: 1.0)`, each field optional).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Barrier", deny_unknown_fields)
)]
pub struct BarrierParams {
    /// d_min: the distance kept between a robot's bounding circle and an obstacle's
    /// surface or another robot's bounding circle, m.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_barrier_distance_m",
            skip_serializing_if = "is_default_barrier_distance_m"
        )
    )]
    pub min_distance_m: f64,
    /// alpha, 1/s: how fast the allowed approach speed falls as the margin h closes
    /// (`dh/dt >= -alpha h`); larger lets a robot come closer faster.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_barrier_rate_per_s",
            skip_serializing_if = "is_default_barrier_rate_per_s"
        )
    )]
    pub rate_per_s: f64,
}

#[cfg(feature = "sim")]
serde_f64_default!(
    default_barrier_distance_m,
    is_default_barrier_distance_m,
    BarrierParams::DEFAULT.min_distance_m
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_barrier_rate_per_s,
    is_default_barrier_rate_per_s,
    BarrierParams::DEFAULT.rate_per_s
);

impl Default for BarrierParams {
    /// [`BarrierParams::DEFAULT`].
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl BarrierParams {
    /// 5 cm kept, at alpha = 1/s.
    pub const DEFAULT: Self = Self {
        min_distance_m: 0.05,
        rate_per_s: 1.0,
    };

    /// Both parameters out of range, at their fields.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive(
            "min_distance_m",
            "barrier minimum distance d_min (m)",
            self.min_distance_m,
            true,
        );
        c.positive(
            "rate_per_s",
            "barrier rate alpha (1/s)",
            self.rate_per_s,
            false,
        );
        c.done()
    }

    /// Checks both parameters, naming the one out of range.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }
}

/// A half-plane of allowed velocities: `normal . u >= bound`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityConstraint {
    /// The half-plane's inward normal, a unit vector.
    pub normal: Vector2<f64>,
    /// The smallest allowed `normal . u`, m/s.
    pub bound: f64,
}

impl VelocityConstraint {
    /// How far `u` is inside the half-plane, m/s (negative: outside).
    pub fn slack(&self, u: &Vector2<f64>) -> f64 {
        self.normal.dot(u) - self.bound
    }
}

/// How a robot may share a barrier with what it keeps its distance from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BarrierShare {
    /// A static obstacle, or a robot that may not avoid back: the robot takes all of it.
    Whole,
    /// A robot that runs the same filter: each takes half.
    Half,
}

/// The barrier half-plane of a robot at `robot` with bounding radius `robot_radius_m`
/// for a point `other` with radius `other_radius_m` (0 for an obstacle's surface point);
/// `None` when the two coincide (no direction).
pub fn barrier_constraint(
    params: &BarrierParams,
    robot: Point2<f64>,
    robot_radius_m: f64,
    other: Point2<f64>,
    other_radius_m: f64,
    share: BarrierShare,
) -> Option<VelocityConstraint> {
    let away = robot - other;
    let distance = away.norm();
    if distance < super::COINCIDENT_POINT_M {
        return None;
    }
    let h = distance - robot_radius_m - other_radius_m - params.min_distance_m;
    let portion = match share {
        BarrierShare::Whole => 1.0,
        BarrierShare::Half => 0.5,
    };
    Some(VelocityConstraint {
        normal: away / distance,
        bound: -params.rate_per_s * h * portion,
    })
}

/// What the barrier filter did to one robot's velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilteredVelocity {
    /// The velocity to command, m/s.
    pub velocity: Vector2<f64>,
    /// Whether it differs from the nominal one (some half-plane was active).
    pub intervened: bool,
    /// False when no velocity meets every half-plane (the robot is already inside two
    /// margins that pull apart): the robot is stopped.
    pub feasible: bool,
}

/// Velocities this close to a half-plane's edge count as inside it, m/s.
const SLACK_TOLERANCE_M_S: f64 = 1e-9;

/// The velocity nearest `nominal` in every half-plane of `constraints`: `nominal` itself
/// when it is inside them all, the closed-form projection when that meets them all, else
/// the QP `min |u - nominal|^2` subject to them (clarabel). Half-planes that cannot bind
/// are left out of the QP: when every bound is <= 0 (no margin already broken) the
/// answer is no faster than `nominal`, so one with `bound <= -|nominal|` holds anyway.
pub fn barrier_filter(
    nominal: Vector2<f64>,
    constraints: &[VelocityConstraint],
) -> MathResult<FilteredVelocity> {
    finite("nominal velocity x", nominal.x)?;
    finite("nominal velocity y", nominal.y)?;
    for c in constraints {
        finite("barrier bound", c.bound)?;
    }
    let inside = |u: &Vector2<f64>| {
        constraints
            .iter()
            .all(|c| c.slack(u) >= -SLACK_TOLERANCE_M_S)
    };
    let kept = |velocity| FilteredVelocity {
        velocity,
        intervened: velocity != nominal,
        feasible: true,
    };
    if inside(&nominal) {
        return Ok(kept(nominal));
    }
    let mut violated = constraints.iter().filter(|c| c.slack(&nominal) < 0.0);
    if let (Some(only), None) = (violated.next(), violated.next()) {
        let projected = nominal - only.normal * only.slack(&nominal);
        if inside(&projected) {
            return Ok(kept(projected));
        }
    }
    let speed = nominal.norm();
    let all_clear = constraints.iter().all(|c| c.bound <= 0.0);
    let binding: Vec<&VelocityConstraint> = constraints
        .iter()
        .filter(|c| !all_clear || c.bound > -speed)
        .collect();
    Ok(match nearest_in_half_planes(nominal, &binding) {
        Some(u) => kept(u),
        None => FilteredVelocity {
            velocity: Vector2::zeros(),
            intervened: true,
            feasible: false,
        },
    })
}

/// The QP `min 1/2 |u|^2 - nominal . u` subject to `normal . u >= bound` for each
/// half-plane, by clarabel (written `-normal . u + s = -bound`, `s >= 0`); `None` when it
/// is infeasible or the solver fails.
fn nearest_in_half_planes(
    nominal: Vector2<f64>,
    constraints: &[&VelocityConstraint],
) -> Option<Vector2<f64>> {
    let p = CscMatrix::identity(2);
    let q = [-nominal.x, -nominal.y];
    let rows: Vec<[f64; 2]> = constraints
        .iter()
        .map(|c| [-c.normal.x, -c.normal.y])
        .collect();
    let a = CscMatrix::from(&rows);
    let b: Vec<f64> = constraints.iter().map(|c| -c.bound).collect();
    let cones = [NonnegativeConeT(constraints.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    )
    .then(|| Vector2::new(solver.solution.x[0], solver.solution.x[1]))
}

/// ORCA's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Orca", deny_unknown_fields)
)]
pub struct OrcaParams {
    /// How far ahead collisions with other robots are avoided, s.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_orca_horizon_s",
            skip_serializing_if = "is_default_orca_horizon_s"
        )
    )]
    pub time_horizon_s: f64,
    /// How far ahead collisions with obstacles are avoided, s.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_orca_obstacle_horizon_s",
            skip_serializing_if = "is_default_orca_obstacle_horizon_s"
        )
    )]
    pub obstacle_time_horizon_s: f64,
    /// Padding on every robot's radius, m: ORCA's velocities keep bodies just apart, so
    /// without it tracking error and sensor noise turn near misses into contacts.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_orca_margin_m",
            skip_serializing_if = "is_default_orca_margin_m"
        )
    )]
    pub margin_m: f64,
}

#[cfg(feature = "sim")]
serde_f64_default!(
    default_orca_horizon_s,
    is_default_orca_horizon_s,
    OrcaParams::DEFAULT.time_horizon_s
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_orca_obstacle_horizon_s,
    is_default_orca_obstacle_horizon_s,
    OrcaParams::DEFAULT.obstacle_time_horizon_s
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_orca_margin_m,
    is_default_orca_margin_m,
    OrcaParams::DEFAULT.margin_m
);

impl Default for OrcaParams {
    /// [`OrcaParams::DEFAULT`].
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl OrcaParams {
    /// RVO2's example settings scaled to slow robots: 2 s for robots, 1 s for obstacles,
    /// and 2 cm of padding.
    pub const DEFAULT: Self = Self {
        time_horizon_s: 2.0,
        obstacle_time_horizon_s: 1.0,
        margin_m: 0.02,
    };

    /// The horizons and the margin out of range, at their fields.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive(
            "time_horizon_s",
            "ORCA time horizon (s)",
            self.time_horizon_s,
            false,
        );
        c.positive(
            "obstacle_time_horizon_s",
            "ORCA obstacle time horizon (s)",
            self.obstacle_time_horizon_s,
            false,
        );
        c.positive("margin_m", "ORCA margin (m)", self.margin_m, true);
        c.done()
    }

    /// Checks both horizons and the margin, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }
}

/// A robot (or an echo point) as ORCA sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrcaAgent {
    /// Position, world frame, m.
    pub position_m: Point2<f64>,
    /// Its current velocity, m/s.
    pub velocity_m_s: Vector2<f64>,
    /// Its bounding radius, m.
    pub radius_m: f64,
    /// Its share of avoiding the others: 1 for a robot that runs ORCA too, 0 for one that
    /// does not (or an echo point), which leaves it all to the robot.
    pub responsibility: f64,
}

impl OrcaAgent {
    fn to_dodgy(self) -> dodgy_2d::Agent {
        dodgy_2d::Agent {
            position: vec2(self.position_m.coords),
            velocity: vec2(self.velocity_m_s),
            radius: self.radius_m as f32,
            avoidance_responsibility: self.responsibility as f32,
        }
    }
}

fn vec2(v: Vector2<f64>) -> dodgy_2d::Vec2 {
    dodgy_2d::Vec2::new(v.x as f32, v.y as f32)
}

/// Sides of the polygon a disc is given to ORCA as.
const ORCA_CIRCLE_SIDES: usize = 16;

/// An outline as the counter-clockwise polygon ORCA avoids, world frame: a disc as the
/// 16-gon around it (its sides touch the circle, so the polygon contains the disc).
pub fn orca_polygon(outline: &PlacedShape) -> Vec<Point2<f64>> {
    let mut points = match outline.shape {
        Shape::Circle { radius_m } => {
            let circumscribed = PlacedShape {
                shape: Shape::Circle {
                    radius_m: radius_m / (std::f64::consts::PI / ORCA_CIRCLE_SIDES as f64).cos(),
                },
                ..outline.clone()
            };
            circumscribed.outline_points(ORCA_CIRCLE_SIDES)
        }
        _ => outline.outline_points(ORCA_CIRCLE_SIDES),
    };
    if points.len() > 2 && points.first() == points.last() {
        points.pop();
    }
    points
}

/// The velocity ORCA gives robot `me` that wants `preferred`, m/s, at most `max_speed_m_s`,
/// avoiding `neighbours` (other robots, echo points) and `obstacles` (counter-clockwise
/// polygons, [`orca_polygon`]) for the horizons of `params`, over a controller period of
/// `time_step_s`; every radius is padded by the margin. ORCA runs in `f32` (dodgy_2d).
pub fn orca_velocity(
    params: &OrcaParams,
    me: &OrcaAgent,
    neighbours: &[OrcaAgent],
    obstacles: &[Vec<Point2<f64>>],
    preferred: Vector2<f64>,
    max_speed_m_s: f64,
    time_step_s: f64,
) -> MathResult<Vector2<f64>> {
    finite("ORCA preferred velocity x", preferred.x)?;
    finite("ORCA preferred velocity y", preferred.y)?;
    positive("ORCA time step (s)", time_step_s, false)?;
    positive("ORCA maximum speed (m/s)", max_speed_m_s, false)?;
    let padded = |a: &OrcaAgent| OrcaAgent {
        radius_m: a.radius_m + params.margin_m,
        ..*a
    };
    let agents: Vec<Cow<'_, dodgy_2d::Agent>> = neighbours
        .iter()
        .map(|a| Cow::Owned(padded(a).to_dodgy()))
        .collect();
    let polygons: Vec<Cow<'_, dodgy_2d::Obstacle>> = obstacles
        .iter()
        .map(|vertices| {
            Cow::Owned(dodgy_2d::Obstacle::Closed {
                vertices: vertices.iter().map(|p| vec2(p.coords)).collect(),
            })
        })
        .collect();
    let options = dodgy_2d::AvoidanceOptions {
        obstacle_margin: (me.radius_m + params.margin_m) as f32,
        time_horizon: params.time_horizon_s as f32,
        obstacle_time_horizon: params.obstacle_time_horizon_s as f32,
    };
    let v = padded(me).to_dodgy().compute_avoiding_velocity(
        &agents,
        &polygons,
        vec2(preferred),
        max_speed_m_s as f32,
        time_step_s as f32,
        &options,
    );
    Ok(Vector2::new(f64::from(v.x), f64::from(v.y)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMS: BarrierParams = BarrierParams {
        min_distance_m: 0.05,
        rate_per_s: 1.0,
    };

    #[test]
    fn a_robot_far_from_everything_keeps_its_velocity() {
        let c = barrier_constraint(
            &PARAMS,
            Point2::origin(),
            0.1,
            Point2::new(2.0, 0.0),
            0.0,
            BarrierShare::Whole,
        )
        .unwrap();
        let out = barrier_filter(Vector2::new(0.2, 0.0), &[c]).unwrap();
        assert_eq!(out.velocity, Vector2::new(0.2, 0.0));
        assert!(!out.intervened && out.feasible);
    }

    #[test]
    fn one_constraint_is_projected_in_closed_form() {
        // An obstacle point 0.25 m ahead of a robot of radius 0.1: h = 0.1 m, so the robot
        // may approach at alpha h = 0.1 m/s, whatever it wants; sideways is free.
        let c = barrier_constraint(
            &PARAMS,
            Point2::origin(),
            0.1,
            Point2::new(0.25, 0.0),
            0.0,
            BarrierShare::Whole,
        )
        .unwrap();
        assert!((c.bound + 0.1).abs() < 1e-12 && c.normal == Vector2::new(-1.0, 0.0));
        let out = barrier_filter(Vector2::new(0.3, 0.2), &[c]).unwrap();
        assert!(
            (out.velocity - Vector2::new(0.1, 0.2)).norm() < 1e-12,
            "{out:?}"
        );
        assert!(out.intervened && out.feasible);
        // Another robot running the filter takes half of it.
        let half = barrier_constraint(
            &PARAMS,
            Point2::origin(),
            0.1,
            Point2::new(0.35, 0.0),
            0.1,
            BarrierShare::Half,
        )
        .unwrap();
        assert!((half.bound + 0.05).abs() < 1e-12, "{half:?}");
    }

    #[test]
    fn a_corner_of_two_constraints_is_the_qp_optimum() {
        // Walls ahead (x) and to the left (y), each with margin 0.1 m: the robot may
        // approach each at 0.1 m/s. Wanting (0.5, 0.5), the nearest allowed is (0.1, 0.1).
        let ahead = VelocityConstraint {
            normal: Vector2::new(-1.0, 0.0),
            bound: -0.1,
        };
        let left = VelocityConstraint {
            normal: Vector2::new(0.0, -1.0),
            bound: -0.1,
        };
        let out = barrier_filter(Vector2::new(0.5, 0.5), &[ahead, left]).unwrap();
        assert!(
            (out.velocity - Vector2::new(0.1, 0.1)).norm() < 1e-6,
            "{out:?}"
        );
        // A diagonal wall cuts the corner: the optimum lies on it and on the nearer wall.
        let diagonal = VelocityConstraint {
            normal: -Vector2::new(1.0, 1.0).normalize(),
            bound: -0.1,
        };
        let out = barrier_filter(Vector2::new(0.5, 0.5), &[ahead, left, diagonal]).unwrap();
        for c in [ahead, left, diagonal] {
            assert!(c.slack(&out.velocity) > -1e-6, "{out:?} breaks {c:?}");
        }
        let on_diagonal = Vector2::new(1.0, 1.0) * (0.1 / 2f64.sqrt());
        assert!((out.velocity - on_diagonal).norm() < 1e-6, "{out:?}");
    }

    #[test]
    fn margins_that_pull_apart_stop_the_robot() {
        // Inside both margins of two walls facing each other: no velocity meets both.
        let push_left = VelocityConstraint {
            normal: Vector2::new(-1.0, 0.0),
            bound: 0.1,
        };
        let push_right = VelocityConstraint {
            normal: Vector2::new(1.0, 0.0),
            bound: 0.1,
        };
        let out = barrier_filter(Vector2::new(0.2, 0.0), &[push_left, push_right]).unwrap();
        assert!(!out.feasible && out.velocity == Vector2::zeros());
    }

    #[test]
    fn orca_turns_aside_from_a_wall_it_would_hit_and_leaves_a_clear_path_alone() {
        let me = OrcaAgent {
            position_m: Point2::origin(),
            velocity_m_s: Vector2::new(0.3, 0.0),
            radius_m: 0.15,
            responsibility: 1.0,
        };
        let wall = PlacedShape {
            shape: Shape::Box {
                half_extents_m: Vector2::new(0.05, 1.0),
            },
            position_m: Point2::new(0.4, 0.3),
            rotation_rad: 0.0,
        };
        let polygon = orca_polygon(&wall);
        assert_eq!(polygon.len(), 4);
        let v = orca_velocity(
            &OrcaParams::DEFAULT,
            &me,
            &[],
            &[polygon],
            Vector2::new(0.3, 0.0),
            0.5,
            0.5,
        )
        .unwrap();
        // At 0.3 m/s its rim would reach the wall, 0.2 m ahead, within the 1 s obstacle
        // horizon: ORCA slows it.
        assert!(v.x < 0.3 - 1e-3, "{v:?}");
        let clear = orca_velocity(
            &OrcaParams::DEFAULT,
            &me,
            &[],
            &[],
            Vector2::new(0.3, 0.0),
            0.5,
            0.5,
        )
        .unwrap();
        assert!((clear - Vector2::new(0.3, 0.0)).norm() < 1e-6, "{clear:?}");
    }

    #[test]
    fn two_robots_head_on_share_the_avoidance() {
        let a = OrcaAgent {
            position_m: Point2::new(-0.5, 0.0),
            velocity_m_s: Vector2::new(0.3, 0.0),
            radius_m: 0.15,
            responsibility: 1.0,
        };
        let b = OrcaAgent {
            position_m: Point2::new(0.5, 0.01),
            velocity_m_s: Vector2::new(-0.3, 0.0),
            ..a
        };
        let va = orca_velocity(
            &OrcaParams::DEFAULT,
            &a,
            &[b],
            &[],
            a.velocity_m_s,
            0.5,
            0.5,
        )
        .unwrap();
        let vb = orca_velocity(
            &OrcaParams::DEFAULT,
            &b,
            &[a],
            &[],
            b.velocity_m_s,
            0.5,
            0.5,
        )
        .unwrap();
        // 1 m apart closing at 0.6 m/s, they would touch within 1.2 s, inside the 2 s
        // horizon. Each turns to its own side: a goes down (b is a hair above), b up.
        assert!(va.y < -1e-3 && vb.y > 1e-3, "{va:?} {vb:?}");
    }

    #[test]
    fn a_disc_is_inside_its_orca_polygon() {
        let disc = PlacedShape {
            shape: Shape::Circle { radius_m: 0.2 },
            position_m: Point2::new(1.0, 2.0),
            rotation_rad: 0.3,
        };
        let polygon = orca_polygon(&disc);
        assert_eq!(polygon.len(), ORCA_CIRCLE_SIDES);
        for k in 0..polygon.len() {
            let (a, b) = (polygon[k], polygon[(k + 1) % polygon.len()]);
            // Counter-clockwise: the centre is to the left of every edge, at least r away.
            let edge = (b - a).normalize();
            let to_centre = disc.position_m - a;
            let left = edge.perp(&to_centre);
            assert!(left >= 0.2 - 1e-9, "edge {k}: {left}");
        }
    }
}
