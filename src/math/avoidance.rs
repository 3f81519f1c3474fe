//! The cluster-space collision avoidance law, paper eqs. (3) to (5).
//!
//! | quantity | formula | unit |
//! |---|---|---|
//! | repulsion of robot i from obstacle j, eq. (3) | `V_ij = -K_j P_ij / \|P_ij\|^r` | m/s |
//! | net repulsion of robot i, eq. (4) | `V_i = sum_j V_ij` (optionally capped) | m/s |
//! | cluster translation, eq. (5) | `V_c = sum_i V_i` | m/s |
//! | cluster rotation, normalised ([`AngularLaw::Normalised`]) | `theta_c_dot = -k_w sum_i (P_ci x V_i)_z / \|P_ci\|^2` | rad/s |
//! | cluster rotation, eq. (5) as printed ([`AngularLaw::PaperMoment`]) | `theta_c_dot = -K_w sum_i (P_ci x V_i)_z` | rad/s |
//!
//! `P_ij` runs from robot i to obstacle point j, `P_ci` from the centroid to robot i. The
//! gain K_j has units m^r/s so that V is in m/s. The cross product's z component is
//! counter-clockwise positive while theta_c grows clockwise (`docs/conventions.md`), hence
//! the minus sign.
//!
//! Eq. (5) as printed sums first moments (m²/s) and uses them as a rate, so its strength
//! depends on the length unit the sums are computed in; [`AngularLaw::PaperMoment`] keeps
//! it with an explicit gain K_w in 1/m² (1: the law computed in metres; 1 / 0.0254² = 1550:
//! in inches). [`AngularLaw::Normalised`] divides each robot's moment by its squared arm,
//! so each robot contributes the angular rate that moves it at its own tangential
//! repulsion speed; its gain k_w is dimensionless and the same setting behaves the same at
//! any size and in any unit. For two robots both arms are d, so the two laws agree when
//! `k_w = K_w d²`.

use nalgebra::{Point2, Vector2};

use super::cluster_kind::{ClusterKind, ClusterVector};
use super::error::{MathError, MathResult, ParamCheck, ParamError, finite, first_error, positive};

/// The optional angular term of eq. (5), as the controller runs it and as a scene file
/// writes it (`angular: Normalised(gain: 1.0)`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Angular", deny_unknown_fields)
)]
pub enum AngularLaw {
    /// No angular term: the cluster only translates away (the paper's IV.A and Fig. 6).
    #[default]
    Off,
    /// Each robot's moment divided by its squared arm:
    /// `theta_c_dot = -k_w sum_i (P_ci x V_i)_z / |P_ci|^2`.
    Normalised {
        /// k_w, dimensionless (1: each robot turns the cluster at the rate that moves it
        /// at its tangential repulsion speed).
        gain: f64,
    },
    /// Eq. (5) as printed, the first moments used as a rate:
    /// `theta_c_dot = -K_w sum_i (P_ci x V_i)_z`.
    PaperMoment {
        /// K_w, 1/m² (1: the paper's law computed in metres; 1550: in inches).
        gain_per_m2: f64,
    },
}

impl AngularLaw {
    /// The normalised law with k_w = 1, the default for new scenes.
    pub const NORMALISED: Self = Self::Normalised { gain: 1.0 };

    /// Whether this is [`AngularLaw::Off`], the default (left out of written scenes).
    pub fn is_off(&self) -> bool {
        *self == Self::Off
    }

    /// Whether the angular term is applied at all.
    pub fn is_on(&self) -> bool {
        !matches!(self, Self::Off)
    }

    /// Every problem with the gain, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        match *self {
            Self::Off => {}
            Self::Normalised { gain } => {
                c.positive("gain", "normalised angular gain k_w", gain, true);
            }
            Self::PaperMoment { gain_per_m2 } => c.positive(
                "gain_per_m2",
                "paper moment angular gain K_w (1/m^2)",
                gain_per_m2,
                true,
            ),
        }
        c.done()
    }

    /// Checks the gain, naming the law.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }

    /// The theta_c rate, rad/s, clockwise positive, from each robot's arm `P_ci`, m, and
    /// net repulsion `V_i`, m/s. Under the normalised law a robot closer to the centroid
    /// than [`COINCIDENT_POINT_M`] has no arm and contributes nothing.
    pub fn theta_c_rate(&self, arms_and_repulsion: &[(Vector2<f64>, Vector2<f64>)]) -> f64 {
        let moments_ccw = arms_and_repulsion.iter().map(|(arm, v)| (arm, arm.perp(v)));
        match *self {
            Self::Off => 0.0,
            Self::Normalised { gain } => {
                let floor = COINCIDENT_POINT_M * COINCIDENT_POINT_M;
                -gain
                    * moments_ccw
                        .filter(|(arm, _)| arm.norm_squared() >= floor)
                        .map(|(arm, moment)| moment / arm.norm_squared())
                        .sum::<f64>()
            }
            Self::PaperMoment { gain_per_m2 } => {
                -gain_per_m2 * moments_ccw.map(|(_, moment)| moment).sum::<f64>()
            }
        }
    }
}

/// Parameters of the avoidance law. [`AvoidanceParams::paper`] gives the paper's defaults.
/// A scene file writes `avoidance: (gain: 0.01, exponent: 2.0, detection_radius_m: 0.6)`;
/// all but the gain are optional.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Avoidance", deny_unknown_fields)
)]
pub struct AvoidanceParams {
    /// Default obstacle gain K, m^r/s, used for points without a gain of their own.
    pub gain: f64,
    /// Field exponent r of eq. (3); r >= 1 (1: constant magnitude, 2: magnitude K/|P|).
    #[cfg_attr(
        feature = "sim",
        serde(default = "default_one", skip_serializing_if = "is_default_one")
    )]
    pub exponent: f64,
    /// The optional angular term of eq. (5), and its law.
    #[cfg_attr(
        feature = "sim",
        serde(default, skip_serializing_if = "AngularLaw::is_off")
    )]
    pub angular: AngularLaw,
    /// Obstacle points farther than this from a robot, m, are ignored; `None` is the
    /// paper's field extending to infinity.
    #[cfg_attr(
        feature = "sim",
        serde(default, skip_serializing_if = "Option::is_none")
    )]
    pub detection_radius_m: Option<f64>,
    /// Cap on each robot's net repulsive speed |V_i|, m/s; `None` for no cap.
    #[cfg_attr(
        feature = "sim",
        serde(default, skip_serializing_if = "Option::is_none")
    )]
    pub max_speed_m_s: Option<f64>,
    /// Guard for |P| -> 0, m: distances below it are raised to it in the magnitude, and
    /// points closer than [`COINCIDENT_POINT_M`] (no direction) contribute nothing.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_min_distance_m",
            skip_serializing_if = "is_default_min_distance_m"
        )
    )]
    pub min_distance_m: f64,
}

#[cfg(feature = "sim")]
serde_f64_default!(default_one, is_default_one, 1.0);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_min_distance_m,
    is_default_min_distance_m,
    DEFAULT_MIN_DISTANCE_M
);

/// Obstacle points closer to a robot than this, m, have no defined direction and are skipped.
pub const COINCIDENT_POINT_M: f64 = 1e-12;

/// The default guard for |P| -> 0, m ([`AvoidanceParams::min_distance_m`]).
pub const DEFAULT_MIN_DISTANCE_M: f64 = 1e-3;

/// How to fix an exponent r below one.
const EXPONENT_FIX: &str = "use r >= 1: 1 for a constant magnitude, 2 for K/|P|";

impl AvoidanceParams {
    /// The paper's law: field to infinity, no cap, with the given K, r and angular law,
    /// and a [`DEFAULT_MIN_DISTANCE_M`] distance guard.
    pub fn paper(gain: f64, exponent: f64, angular: AngularLaw) -> Self {
        Self {
            gain,
            exponent,
            angular,
            detection_radius_m: None,
            max_speed_m_s: None,
            min_distance_m: DEFAULT_MIN_DISTANCE_M,
        }
    }

    /// Every parameter out of range, at its field (named as a scene's `avoidance` names
    /// it).
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive("gain", "avoidance gain K", self.gain, true);
        match finite("avoidance exponent r", self.exponent) {
            Err(error) => c.fail("exponent", error, EXPONENT_FIX),
            Ok(r) if r < 1.0 => c.fail("exponent", MathError::ExponentBelowOne { r }, EXPONENT_FIX),
            Ok(_) => {}
        }
        c.nested("angular", self.angular.check());
        if let Some(radius) = self.detection_radius_m {
            c.positive(
                "detection_radius_m",
                "avoidance detection radius (m)",
                radius,
                false,
            );
        }
        if let Some(cap) = self.max_speed_m_s {
            c.positive("max_speed_m_s", "avoidance speed cap (m/s)", cap, false);
        }
        c.positive(
            "min_distance_m",
            "avoidance distance guard (m)",
            self.min_distance_m,
            false,
        );
        c.done()
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }
}

/// One obstacle point seen by a robot: an echo point, or the nearest surface point of a
/// tracked obstacle, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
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
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct ClusterRepulsion {
    /// Net repulsive velocity of each robot, eq. (4) after the cap, m/s, in input order.
    pub robot_repulsion_m_s: Vec<Vector2<f64>>,
    /// Cluster translational repulsion, eq. (5) top, m/s.
    pub translation_m_s: Vector2<f64>,
    /// Cluster angular repulsion, eq. (5) bottom under the chosen [`AngularLaw`], as a
    /// theta_c rate (clockwise positive), rad/s; zero when the angular term is off.
    pub theta_c_rate_rad_s: f64,
}

impl ClusterRepulsion {
    /// The repulsion as a cluster-space velocity of a `kind` cluster, to add to the
    /// controller's command: the centroid's rate and theta_c's, zero on the rest.
    pub fn to_cluster_vector(&self, kind: &ClusterKind) -> ClusterVector {
        let mut v = ClusterVector::zeros(kind.dimension());
        v[0] = self.translation_m_s.x;
        v[1] = self.translation_m_s.y;
        v[kind.theta_c_index()] = self.theta_c_rate_rad_s;
        v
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
    if let Some(cap) = params.max_speed_m_s {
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
    let mut robot_repulsion_m_s = Vec::with_capacity(robots.len());
    let mut arms_and_repulsion = Vec::with_capacity(robots.len());
    for robot in robots {
        let v = robot_repulsion(params, robot.position, robot.obstacles)?;
        translation += v;
        arms_and_repulsion.push((robot.position - centroid, v));
        robot_repulsion_m_s.push(v);
    }
    Ok(ClusterRepulsion {
        robot_repulsion_m_s,
        translation_m_s: translation,
        theta_c_rate_rad_s: params.angular.theta_c_rate(&arms_and_repulsion),
    })
}
