//! The cluster-space collision avoidance law, paper eqs. (3) to (5).
//!
//! | quantity | formula | unit |
//! |---|---|---|
//! | repulsion of robot i from obstacle j, eq. (3) | `V_ij = -K_j P_ij / \|P_ij\|^r` | m/s |
//! | net repulsion of robot i, eq. (4) | `V_i = sum_j V_ij` (optionally capped) | m/s |
//! | cluster translation, eq. (5) | `V_c = sum_i V_i` | m/s |
//! | cluster rotation, eq. (5) | `theta_c_dot = -K_w sum_i (P_ci x V_i)_z` | rad/s |
//!
//! `P_ij` runs from robot i to obstacle point j, `P_ci` from the centroid to robot i. The
//! gain K_j has units m^r/s so that V is in m/s. The cross product's z component is
//! counter-clockwise positive while theta_c grows clockwise (DESIGN.md §2), hence the minus
//! sign. As in the paper, the first moment is used as the angular rate; it is in m²/s, so
//! eq. (5) is not dimensionally consistent and its strength depends on the length unit
//! the sums are computed in. `K_w` ([`AvoidanceParams::angular_gain_per_m2`], 1/m²) makes
//! that explicit: 1 is the paper's law computed in metres (the default), and
//! 1 / 0.0254² = 1550 the same law computed in inches, as on the paper's omniwheel testbed.

use nalgebra::{Point2, Vector2};

use super::error::{MathError, MathResult, finite, positive};
use super::pose::ClusterSpaceVelocity;

/// Parameters of the avoidance law. [`AvoidanceParams::paper`] gives the paper's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidanceParams {
    /// Default obstacle gain K, m^r/s, used for points without a gain of their own.
    pub gain: f64,
    /// Field exponent r of eq. (3); r >= 1 (1: constant magnitude, 2: magnitude K/|P|).
    pub exponent: f64,
    /// Whether the optional angular term of eq. (5) is applied.
    pub angular: bool,
    /// Scale K_w of the angular term, 1/m² (1: the paper's law computed in metres).
    pub angular_gain_per_m2: f64,
    /// Obstacle points farther than this from a robot, m, are ignored; `None` is the
    /// paper's field extending to infinity.
    pub detection_radius_m: Option<f64>,
    /// Cap on each robot's net repulsive speed |V_i|, m/s; `None` for no cap.
    pub max_robot_repulsion_m_s: Option<f64>,
    /// Guard for |P| -> 0, m: distances below it are raised to it in the magnitude, and
    /// points closer than [`COINCIDENT_POINT_M`] (no direction) contribute nothing.
    pub min_distance_m: f64,
}

/// Obstacle points closer to a robot than this, m, have no defined direction and are skipped.
pub const COINCIDENT_POINT_M: f64 = 1e-12;

impl AvoidanceParams {
    /// The paper's law: field to infinity, no cap, with the given K and r, and a 1 mm
    /// distance guard.
    pub fn paper(gain: f64, exponent: f64, angular: bool) -> Self {
        Self {
            gain,
            exponent,
            angular,
            angular_gain_per_m2: 1.0,
            detection_radius_m: None,
            max_robot_repulsion_m_s: None,
            min_distance_m: 1e-3,
        }
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        positive("avoidance gain K", self.gain, true)?;
        finite("avoidance exponent r", self.exponent)?;
        positive(
            "avoidance angular gain K_w (1/m^2)",
            self.angular_gain_per_m2,
            true,
        )?;
        if self.exponent < 1.0 {
            return Err(MathError::ExponentBelowOne { r: self.exponent });
        }
        if let Some(radius) = self.detection_radius_m {
            positive("avoidance detection radius (m)", radius, false)?;
        }
        if let Some(cap) = self.max_robot_repulsion_m_s {
            positive("avoidance speed cap (m/s)", cap, false)?;
        }
        positive("avoidance distance guard (m)", self.min_distance_m, false)?;
        Ok(())
    }
}

/// One obstacle point seen by a robot: an echo point, or the nearest surface point of a
/// tracked obstacle, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstaclePoint {
    /// Position in the world frame, m.
    pub position: Point2<f64>,
    /// This obstacle's gain K_j, m^r/s; `None` uses [`AvoidanceParams::gain`].
    pub gain: Option<f64>,
}

impl ObstaclePoint {
    /// A point that uses the default gain.
    pub fn new(x: f64, y: f64) -> Self {
        Self {
            position: Point2::new(x, y),
            gain: None,
        }
    }
}

/// A robot's position and the obstacle points it sees.
#[derive(Debug, Clone, Copy)]
pub struct RobotObstacles<'a> {
    /// Robot position in the world frame, m.
    pub position: Point2<f64>,
    /// Obstacle points seen by this robot.
    pub obstacles: &'a [ObstaclePoint],
}

/// Output of the avoidance law for a cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterRepulsion {
    /// Net repulsive velocity of each robot, eq. (4) after the cap, m/s, in input order.
    pub robot_repulsion_m_s: Vec<Vector2<f64>>,
    /// Cluster translational repulsion, eq. (5) top, m/s.
    pub translation_m_s: Vector2<f64>,
    /// Cluster angular repulsion, eq. (5) bottom, as a theta_c rate (clockwise positive),
    /// rad/s; zero when the angular term is off.
    pub theta_c_rate_rad_s: f64,
}

impl ClusterRepulsion {
    /// The repulsion as a cluster-space velocity to add to the controller's command.
    pub fn to_cluster_velocity(&self) -> ClusterSpaceVelocity {
        ClusterSpaceVelocity {
            xc_dot: self.translation_m_s.x,
            yc_dot: self.translation_m_s.y,
            theta_c_dot: self.theta_c_rate_rad_s,
            ..Default::default()
        }
    }
}

fn finite_point(quantity: &'static str, p: &Point2<f64>) -> MathResult<()> {
    finite(quantity, p.x)?;
    finite(quantity, p.y)?;
    Ok(())
}

/// Eqs. (3) and (4): net repulsive velocity of a robot at `robot` from `obstacles`, m/s,
/// with the detection radius, the distance guard and the speed cap of `params`.
///
/// `params` must have passed [`AvoidanceParams::validate`]; the points are checked here.
pub fn robot_repulsion(
    params: &AvoidanceParams,
    robot: Point2<f64>,
    obstacles: &[ObstaclePoint],
) -> MathResult<Vector2<f64>> {
    finite_point("robot position", &robot)?;
    let mut sum = Vector2::zeros();
    for obstacle in obstacles {
        finite_point("obstacle point", &obstacle.position)?;
        let p = obstacle.position - robot;
        let distance = p.norm();
        if distance < COINCIDENT_POINT_M
            || params
                .detection_radius_m
                .is_some_and(|radius| distance > radius)
        {
            continue;
        }
        let gain = match obstacle.gain {
            Some(k) => positive("obstacle gain K_j", k, true)?,
            None => params.gain,
        };
        // -K P/|P|^r = -K (P/|P|) / |P|^(r-1), with |P| raised to the guard in the magnitude.
        let guarded = distance.max(params.min_distance_m);
        let magnitude = match params.exponent {
            1.0 => gain,
            2.0 => gain / guarded,
            r => gain / guarded.powf(r - 1.0),
        };
        sum -= p * (magnitude / distance);
    }
    if let Some(cap) = params.max_robot_repulsion_m_s {
        let speed = sum.norm();
        if speed > cap {
            sum *= cap / speed;
        }
    }
    Ok(sum)
}

/// Eq. (5): the cluster's translational and (optional) angular repulsion about `centroid`.
///
/// Validates `params` first, so an r < 1 or a negative radius is an error, not a result.
pub fn cluster_repulsion(
    params: &AvoidanceParams,
    centroid: Point2<f64>,
    robots: &[RobotObstacles<'_>],
) -> MathResult<ClusterRepulsion> {
    params.validate()?;
    finite_point("cluster centroid", &centroid)?;
    let mut translation = Vector2::zeros();
    let mut first_moment_ccw = 0.0;
    let mut robot_repulsion_m_s = Vec::with_capacity(robots.len());
    for robot in robots {
        let v = robot_repulsion(params, robot.position, robot.obstacles)?;
        translation += v;
        first_moment_ccw += (robot.position - centroid).perp(&v);
        robot_repulsion_m_s.push(v);
    }
    Ok(ClusterRepulsion {
        robot_repulsion_m_s,
        translation_m_s: translation,
        theta_c_rate_rad_s: if params.angular {
            -params.angular_gain_per_m2 * first_moment_ccw
        } else {
            0.0
        },
    })
}
