//! Cluster definitions of any size: the paper's two-robot cluster, the three-robot
//! triangle of the Santa Clara cluster-space literature, and an n-robot rigid formation,
//! each with forward and inverse position kinematics, the forward Jacobian and its
//! inverse, and its singular configurations refused as errors.
//!
//! A cluster-space state is a [`ClusterVector`] in its kind's order
//! ([`ClusterKind::variables`]); robot space is each robot's (x_i, y_i, theta_i) in turn,
//! theta_i the paper's clockwise yaw. Every kind shares the centroid (xc, yc) as its
//! first two variables and theta_c, from +y and clockwise, pointing from the centroid
//! toward robot 1 (for two robots that is the paper's `atan2(x1 - x2, y1 - y2)`); each
//! robot's relative yaw is `phi_i = theta_i - theta_c`.
//!
//! | kind | variables | singular where |
//! |---|---|---|
//! | [`ClusterKind::Pair`] | xc, yc, d, theta_c, phi1, phi2 (paper eq. 2) | the robots coincide (d = 0) |
//! | [`ClusterKind::Triangle`] | xc, yc, theta_c, phi1..phi3, p, q, beta | robots coincide (p or q = 0); robot 1 at the centroid (collinear, midway between 2 and 3) |
//! | [`ClusterKind::Rigid`] | xc, yc, theta_c, phi1..phin, scale | the robots collapse onto their centroid (scale = 0) |
//!
//! The triangle's p = |r2 - r1| and q = |r3 - r1| are the sides from robot 1 and beta the
//! angle at robot 1 from side p to side q, clockwise positive. The literature's beta is an
//! arccos in [0, pi], singular at every collinear configuration and blind to a mirrored
//! triangle; the signed beta here equals it for a triangle whose robots 3 lies clockwise
//! of robot 2 seen from robot 1, tells mirror images apart, and is smooth through
//! collinear configurations except the one where theta_c has no direction.
//!
//! A rigid formation has fewer variables (n + 4) than its robots have (3n): its forward
//! kinematics fits the formation to the robots by least squares (centroid, then rotation
//! and scale), and [`ClusterKind::formation_residual`] is what the fit leaves, each robot's
//! offset to its slot, which the controller drives to zero on its own gain.

use nalgebra::{DMatrix, DVector, Point2, Vector2};
use smallvec::SmallVec;

use super::angle::{angle_difference, wrap_angle};
use super::error::{MathError, MathResult};
use super::kinematics as pair;
use super::pose::{ClusterSpacePose, RobotSpacePose};

/// One robot's place in robot space: its position, m, world frame, and the paper's yaw
/// theta_i, rad, clockwise positive (minus its heading, [`super::theta_from_heading`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct RobotPose {
    /// Position, world frame, m.
    pub position_m: Point2<f64>,
    /// Yaw theta_i, rad, clockwise positive.
    pub theta_rad: f64,
}

impl RobotPose {
    /// The pose at `(x, y)`, m, heading `heading_rad` counter-clockwise from +x.
    pub fn from_heading(x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        Self {
            position_m: Point2::new(x_m, y_m),
            theta_rad: super::theta_from_heading(heading_rad),
        }
    }

    /// The heading, rad, counter-clockwise from +x.
    pub fn heading_rad(&self) -> f64 {
        super::heading_from_theta(self.theta_rad)
    }
}

/// Variables a [`ClusterVector`] holds in place, without a heap allocation: a pair's 6, a
/// triangle's 9, a rigid formation's of up to 8 robots (n + 4). Larger formations spill
/// to the heap.
pub const INLINE_CLUSTER_VARIABLES: usize = 12;

/// Robots a [`RobotPoses`] holds in place, without a heap allocation.
pub const INLINE_CLUSTER_ROBOTS: usize = 8;

/// A cluster's robot poses, robot 1 first, held in place up to [`INLINE_CLUSTER_ROBOTS`].
pub type RobotPoses = SmallVec<[RobotPose; INLINE_CLUSTER_ROBOTS]>;

/// A cluster-space state (a pose, a rate or an error) in its kind's variable order, held
/// in place up to [`INLINE_CLUSTER_VARIABLES`] variables, so that the tick's per-cluster
/// arithmetic allocates nothing. Written and read (serde) as a plain sequence.
#[derive(Debug, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct ClusterVector(pub SmallVec<[f64; INLINE_CLUSTER_VARIABLES]>);

impl ClusterVector {
    /// `n` zeros.
    pub fn zeros(n: usize) -> Self {
        Self(smallvec::smallvec![0.0; n])
    }

    /// Centroid x, m (every kind's first variable).
    pub fn xc(&self) -> f64 {
        self.0[0]
    }

    /// Centroid y, m (every kind's second variable).
    pub fn yc(&self) -> f64 {
        self.0[1]
    }

    /// The centroid, m.
    pub fn centroid(&self) -> Point2<f64> {
        Point2::new(self.0[0], self.0[1])
    }

    /// As an nalgebra column vector.
    pub fn to_dvector(&self) -> DVector<f64> {
        DVector::from_column_slice(&self.0)
    }

    /// Component-wise sum.
    pub fn plus(&self, other: &Self) -> Self {
        Self(self.0.iter().zip(&other.0).map(|(a, b)| a + b).collect())
    }

    /// Every component multiplied by `k`.
    pub fn scaled(&self, k: f64) -> Self {
        Self(self.0.iter().map(|a| a * k).collect())
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }

    /// A pair's state as the paper's typed pose, `None` unless it has six components.
    pub fn pair_pose(&self) -> Option<ClusterSpacePose> {
        (self.0.len() == 6).then(|| paper_pose(self))
    }
}

impl Clone for ClusterVector {
    /// A copy of the variables in one move (`SmallVec`'s own clone goes element by
    /// element).
    fn clone(&self) -> Self {
        Self(SmallVec::from_slice(&self.0))
    }
}

impl From<ClusterSpacePose> for ClusterVector {
    /// The paper's pose in [`ClusterKind::Pair`]'s order.
    fn from(c: ClusterSpacePose) -> Self {
        Self(SmallVec::from_slice(c.to_vector().as_slice()))
    }
}

impl From<super::ClusterSpaceVelocity> for ClusterVector {
    /// The paper's rates in [`ClusterKind::Pair`]'s order.
    fn from(c: super::ClusterSpaceVelocity) -> Self {
        Self(SmallVec::from_slice(c.to_vector().as_slice()))
    }
}

impl From<Vec<f64>> for ClusterVector {
    /// The variables of `values`, in order.
    fn from(values: Vec<f64>) -> Self {
        Self(SmallVec::from_vec(values))
    }
}

impl std::ops::Index<usize> for ClusterVector {
    type Output = f64;

    fn index(&self, i: usize) -> &f64 {
        &self.0[i]
    }
}

impl std::ops::IndexMut<usize> for ClusterVector {
    fn index_mut(&mut self, i: usize) -> &mut f64 {
        &mut self.0[i]
    }
}

/// What a cluster variable measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VariableRole {
    /// The centroid's x or y, m.
    Centroid,
    /// theta_c, rad.
    Heading,
    /// A robot's relative yaw phi_i, rad.
    RelativeYaw,
    /// A length of the shape, m (d, p, q).
    ShapeLength,
    /// An angle of the shape, rad (beta).
    ShapeAngle,
    /// A dimensionless scale of the shape (a rigid formation's).
    ShapeScale,
}

impl VariableRole {
    /// Whether the variable is an angle, differenced the short way round.
    pub fn is_angle(self) -> bool {
        matches!(self, Self::Heading | Self::RelativeYaw | Self::ShapeAngle)
    }

    /// Whether the variable is part of the cluster's shape.
    pub fn is_shape(self) -> bool {
        matches!(
            self,
            Self::ShapeLength | Self::ShapeAngle | Self::ShapeScale
        )
    }

    /// The SI unit of the variable (`m`, `rad` or `1`).
    pub fn unit(self) -> &'static str {
        match self {
            Self::Centroid | Self::ShapeLength => "m",
            Self::Heading | Self::RelativeYaw | Self::ShapeAngle => "rad",
            Self::ShapeScale => "1",
        }
    }
}

/// One cluster variable: its name (`xc`, `theta_c`, `phi2`, `beta`, ...) and role.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClusterVariable {
    /// The name, as in the scene files and the CSV columns.
    pub name: String,
    /// What it measures.
    pub role: VariableRole,
}

/// A rigid formation's robot offsets in the cluster frame, at scale 1, about their mean.
///
/// The cluster frame has its y axis along theta_c and its x axis 90 deg clockwise of it
/// (as {G}'s x is of its y), so an offset `(x, y)` puts a robot at
/// `c + s (x cos theta_c + y sin theta_c, -x sin theta_c + y cos theta_c)`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct RigidFormation {
    offsets_m: Vec<[f64; 2]>,
}

/// Smallest spread of a rigid formation's offsets about their mean (RMS), m.
pub const MIN_FORMATION_SPREAD_M: f64 = 1e-6;

impl RigidFormation {
    /// The formation of `offsets_m` (x, y), m, cluster frame, taken about their mean; at
    /// least two robots that do not all coincide.
    pub fn new(offsets_m: &[[f64; 2]]) -> MathResult<Self> {
        let n = offsets_m.len();
        if n < 2 {
            return Err(MathError::OutOfRange {
                quantity: "rigid formation robot count",
                value: n as f64,
                allowed: ">= 2",
            });
        }
        for o in offsets_m {
            super::error::finite("rigid formation offset", o[0])?;
            super::error::finite("rigid formation offset", o[1])?;
        }
        let mean = offsets_m
            .iter()
            .fold([0.0, 0.0], |m, o| [m[0] + o[0], m[1] + o[1]])
            .map(|s| s / n as f64);
        let centred: Vec<[f64; 2]> = offsets_m
            .iter()
            .map(|o| [o[0] - mean[0], o[1] - mean[1]])
            .collect();
        let spread = (centred
            .iter()
            .map(|o| o[0] * o[0] + o[1] * o[1])
            .sum::<f64>()
            / n as f64)
            .sqrt();
        if spread < MIN_FORMATION_SPREAD_M {
            return Err(MathError::OutOfRange {
                quantity: "rigid formation spread about the centroid (m)",
                value: spread,
                allowed: "> 1e-6: the robots must not all share one place",
            });
        }
        Ok(Self { offsets_m: centred })
    }

    /// The offsets about their mean, m, cluster frame, at scale 1.
    pub fn offsets_m(&self) -> &[[f64; 2]] {
        &self.offsets_m
    }

    fn weight(&self) -> f64 {
        self.offsets_m
            .iter()
            .map(|o| o[0] * o[0] + o[1] * o[1])
            .sum()
    }
}

/// Which cluster definition a cluster uses.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub enum ClusterKind {
    /// The paper's two robots: (xc, yc, d, theta_c, phi1, phi2), eq. (2).
    #[default]
    Pair,
    /// Three robots: (xc, yc, theta_c, phi1, phi2, phi3, p, q, beta).
    Triangle,
    /// n robots holding a formation: (xc, yc, theta_c, phi1..phin, scale).
    Rigid(RigidFormation),
}

/// Smallest side p or q of a triangle cluster, m; below it the robots coincide.
pub const MIN_TRIANGLE_SIDE_M: f64 = 1e-6;

/// Smallest distance from a triangle's centroid to robot 1, as a share of its longer
/// side p or q; below it theta_c has no direction (robot 1 midway between 2 and 3).
pub const MIN_TRIANGLE_ARM_FRACTION: f64 = 0.02;

/// Smallest scale of a rigid formation; below it the robots have collapsed.
pub const MIN_FORMATION_SCALE: f64 = 1e-6;

/// The column of robot `i`'s coordinate `k` (0: x, 1: y, 2: theta) in robot space.
fn col(i: usize, k: usize) -> usize {
    3 * i + k
}

fn singular(kind: &'static str, why: String) -> MathError {
    MathError::SingularCluster { kind, why }
}

/// `v` rotated clockwise by `theta` (cluster frame to world frame).
fn rotate_cw(theta: f64, v: [f64; 2]) -> Vector2<f64> {
    let (s, k) = theta.sin_cos();
    Vector2::new(v[0] * k + v[1] * s, -v[0] * s + v[1] * k)
}

/// Which cluster definition a kind is, without a formation's offsets: what a report and
/// a metric name (`pair`, `triangle`, `rigid` as text).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum ClusterKindName {
    /// [`ClusterKind::Pair`].
    Pair,
    /// [`ClusterKind::Triangle`].
    Triangle,
    /// [`ClusterKind::Rigid`].
    Rigid,
}

impl ClusterKindName {
    /// `pair`, `triangle` or `rigid`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pair => "pair",
            Self::Triangle => "triangle",
            Self::Rigid => "rigid",
        }
    }
}

impl std::fmt::Display for ClusterKindName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl ClusterKind {
    /// Which definition this kind is.
    pub fn kind_name(&self) -> ClusterKindName {
        match self {
            Self::Pair => ClusterKindName::Pair,
            Self::Triangle => ClusterKindName::Triangle,
            Self::Rigid(_) => ClusterKindName::Rigid,
        }
    }

    /// The kind's name in reports: `pair`, `triangle` or `rigid`.
    pub fn name(&self) -> &'static str {
        self.kind_name().as_str()
    }

    /// How many robots a cluster of this kind has.
    pub fn robot_count(&self) -> usize {
        match self {
            Self::Pair => 2,
            Self::Triangle => 3,
            Self::Rigid(f) => f.offsets_m.len(),
        }
    }

    /// How many cluster variables it has.
    pub fn dimension(&self) -> usize {
        match self {
            Self::Pair => 6,
            Self::Triangle => 9,
            Self::Rigid(f) => f.offsets_m.len() + 4,
        }
    }

    /// Its variables, in order.
    pub fn variables(&self) -> Vec<ClusterVariable> {
        (0..self.dimension())
            .map(|k| {
                let role = self.role(k);
                let name = match (role, k) {
                    (VariableRole::Centroid, 0) => "xc".to_string(),
                    (VariableRole::Centroid, _) => "yc".to_string(),
                    (VariableRole::Heading, _) => "theta_c".to_string(),
                    (VariableRole::RelativeYaw, k) => format!("phi{}", k - self.phi_index(0) + 1),
                    (VariableRole::ShapeLength, _) => match self {
                        Self::Pair => "d".to_string(),
                        _ => ["p", "q"][k - 6].to_string(),
                    },
                    (VariableRole::ShapeAngle, _) => "beta".to_string(),
                    (VariableRole::ShapeScale, _) => "scale".to_string(),
                };
                ClusterVariable { name, role }
            })
            .collect()
    }

    /// What variable `k` measures: the kind's layout, which [`Self::variables`] names.
    pub fn role(&self, k: usize) -> VariableRole {
        use VariableRole::*;
        let n = self.robot_count();
        match (self, k) {
            (_, 0 | 1) => Centroid,
            (Self::Pair, 2) => ShapeLength,
            (Self::Pair, 3) => Heading,
            (Self::Pair, _) => RelativeYaw,
            (_, 2) => Heading,
            (_, k) if k < 3 + n => RelativeYaw,
            (Self::Triangle, 6 | 7) => ShapeLength,
            (Self::Triangle, _) => ShapeAngle,
            (Self::Rigid(_), _) => ShapeScale,
        }
    }

    /// The index of theta_c among the variables.
    pub fn theta_c_index(&self) -> usize {
        match self {
            Self::Pair => 3,
            _ => 2,
        }
    }

    /// The index of robot `i`'s relative yaw phi_i (0-based `i`).
    pub fn phi_index(&self, i: usize) -> usize {
        match self {
            Self::Pair => 4 + i,
            _ => 3 + i,
        }
    }

    /// The state of a cluster of this kind with its centroid at `centroid_m`, heading
    /// `theta_c_rad`, each robot's relative yaw `phi_rad` (one per robot) and the shape
    /// `shape` (pair: `[d]`, m; triangle: `[p, q, beta]`, m, m, rad; rigid: `[scale]`).
    pub fn state(
        &self,
        centroid_m: Point2<f64>,
        theta_c_rad: f64,
        phi_rad: &[f64],
        shape: &[f64],
    ) -> MathResult<ClusterVector> {
        self.check_len("relative yaws", phi_rad.len(), self.robot_count())?;
        let shape_len = self.dimension() - 3 - self.robot_count();
        self.check_len("shape variables", shape.len(), shape_len)?;
        let mut out: SmallVec<_> = smallvec::smallvec![centroid_m.x, centroid_m.y];
        match self {
            Self::Pair => {
                out.extend([shape[0], theta_c_rad]);
                out.extend_from_slice(phi_rad);
            }
            _ => {
                out.push(theta_c_rad);
                out.extend_from_slice(phi_rad);
                out.extend_from_slice(shape);
            }
        }
        Ok(ClusterVector(out))
    }

    /// `to - from`, component-wise, angles the short way round.
    pub fn difference(&self, to: &ClusterVector, from: &ClusterVector) -> ClusterVector {
        ClusterVector(
            (0..to.0.len().min(from.0.len()))
                .map(|k| {
                    if self.role(k).is_angle() {
                        angle_difference(to[k], from[k])
                    } else {
                        to[k] - from[k]
                    }
                })
                .collect(),
        )
    }

    fn check_len(&self, what: &'static str, len: usize, expected: usize) -> MathResult<()> {
        if len == expected {
            Ok(())
        } else {
            Err(MathError::WrongSize {
                quantity: what,
                kind: self.name(),
                found: len,
                expected,
            })
        }
    }

    fn check_robots(&self, robots: &[RobotPose]) -> MathResult<()> {
        self.check_len("robot poses", robots.len(), self.robot_count())?;
        for r in robots {
            super::error::finite("robot position x", r.position_m.x)?;
            super::error::finite("robot position y", r.position_m.y)?;
            super::error::finite("robot yaw theta_i", r.theta_rad)?;
        }
        Ok(())
    }

    fn check_cluster(&self, c: &ClusterVector) -> MathResult<()> {
        self.check_len("cluster-space state", c.0.len(), self.dimension())?;
        for v in &c.0 {
            super::error::finite("cluster-space variable", *v)?;
        }
        Ok(())
    }

    /// Forward position kinematics: the cluster's variables from its robots' poses.
    pub fn forward_kinematics(&self, robots: &[RobotPose]) -> MathResult<ClusterVector> {
        self.check_robots(robots)?;
        match self {
            Self::Pair => Ok(pair::forward_kinematics(&pair_robots(robots))?.into()),
            Self::Triangle => {
                let [r1, r2, r3] = [0, 1, 2].map(|i| robots[i].position_m);
                let c = Point2::from((r1.coords + r2.coords + r3.coords) / 3.0);
                let u = r1 - c;
                let (a, b) = (r2 - r1, r3 - r1);
                let theta_c = wrap_angle(u.x.atan2(u.y));
                let mut out: SmallVec<_> = smallvec::smallvec![c.x, c.y, theta_c];
                out.extend(robots.iter().map(|r| wrap_angle(r.theta_rad - theta_c)));
                out.extend([
                    a.norm(),
                    b.norm(),
                    wrap_angle(a.y.atan2(a.x) - b.y.atan2(b.x)),
                ]);
                Ok(ClusterVector(out))
            }
            Self::Rigid(f) => {
                let n = robots.len() as f64;
                let c = robots
                    .iter()
                    .fold(Vector2::zeros(), |s, r| s + r.position_m.coords)
                    / n;
                let (re, im) = rigid_fit(f, robots);
                let theta_c = wrap_angle(-im.atan2(re));
                let mut out: SmallVec<_> = smallvec::smallvec![c.x, c.y, theta_c];
                out.extend(robots.iter().map(|r| wrap_angle(r.theta_rad - theta_c)));
                out.push(re.hypot(im));
                Ok(ClusterVector(out))
            }
        }
    }

    /// Inverse position kinematics: the robots' poses from the cluster's variables.
    /// Refuses a singular state ([`ClusterKind::check_regular`]).
    pub fn inverse_kinematics(&self, c: &ClusterVector) -> MathResult<Vec<RobotPose>> {
        self.check_regular(c)?;
        let theta_c = c[self.theta_c_index()];
        let yaw = |i: usize| wrap_angle(c[self.phi_index(i)] + theta_c);
        match self {
            Self::Pair => {
                let pose = paper_pose(c);
                let r = pair::inverse_kinematics(&pose)?;
                Ok(vec![
                    RobotPose {
                        position_m: Point2::new(r.x1, r.y1),
                        theta_rad: r.theta1,
                    },
                    RobotPose {
                        position_m: Point2::new(r.x2, r.y2),
                        theta_rad: r.theta2,
                    },
                ])
            }
            Self::Triangle => {
                let local = triangle_local(c[6], c[7], c[8]);
                let g = (local[1] + local[2]) / 3.0;
                let u = -g;
                let rho = (std::f64::consts::FRAC_PI_2 - theta_c) - u.y.atan2(u.x);
                let rot = nalgebra::Rotation2::new(rho);
                Ok((0..3)
                    .map(|i| RobotPose {
                        position_m: c.centroid() + rot * (local[i] - g),
                        theta_rad: yaw(i),
                    })
                    .collect())
            }
            Self::Rigid(f) => {
                let s = c[self.dimension() - 1];
                Ok(f.offsets_m
                    .iter()
                    .enumerate()
                    .map(|(i, o)| RobotPose {
                        position_m: c.centroid() + rotate_cw(theta_c, *o) * s,
                        theta_rad: yaw(i),
                    })
                    .collect())
            }
        }
    }

    /// An error when `c` is at or near a singular configuration of this kind (see the
    /// module's table), where theta_c or the shape has no defined rate.
    pub fn check_regular(&self, c: &ClusterVector) -> MathResult<()> {
        self.check_cluster(c)?;
        match self {
            Self::Pair => {
                if c[2].abs() <= pair::MIN_HALF_SEPARATION_M {
                    return Err(singular(
                        "pair",
                        format!(
                            "the robots coincide (d = {} m): theta_c has no direction",
                            c[2]
                        ),
                    ));
                }
            }
            Self::Triangle => {
                let (p, q) = (c[6], c[7]);
                if p < MIN_TRIANGLE_SIDE_M || q < MIN_TRIANGLE_SIDE_M {
                    return Err(singular(
                        "triangle",
                        format!("robot 1 coincides with robot 2 or 3 (p = {p} m, q = {q} m)"),
                    ));
                }
                let local = triangle_local(p, q, c[8]);
                let arm = ((local[1] + local[2]) / 3.0).norm();
                if arm < MIN_TRIANGLE_ARM_FRACTION * p.max(q) {
                    return Err(singular(
                        "triangle",
                        format!(
                            "robot 1 is {arm:.3e} m from the centroid, midway between robots 2 \
                             and 3 on one line (beta = {:.1} deg, p = {p} m, q = {q} m): theta_c \
                             has no direction",
                            c[8].to_degrees()
                        ),
                    ));
                }
            }
            Self::Rigid(_) => {
                let s = c[self.dimension() - 1];
                if s < MIN_FORMATION_SCALE {
                    return Err(singular(
                        "rigid",
                        format!(
                            "the formation's scale is {s}: the robots have collapsed onto the centroid"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The inverse Jacobian `J^-1(C)`, 3n by m: `R_dot = J^-1 C_dot`, robot space in the
    /// order (x_1, y_1, theta_1, x_2, ...). Refuses a singular state.
    pub fn inverse_jacobian(&self, c: &ClusterVector) -> MathResult<DMatrix<f64>> {
        self.check_regular(c)?;
        match self {
            Self::Pair => {
                let pose = paper_pose(c);
                let paper = pair::inverse_jacobian(&pose)?;
                // Paper rows are (x1, x2, y1, y2, theta1, theta2): row 2k + i is robot i's k.
                Ok(DMatrix::from_fn(6, 6, |row, column| {
                    let (i, k) = (row / 3, row % 3);
                    paper[(2 * k + i, column)]
                }))
            }
            Self::Triangle => {
                let robots = self.inverse_kinematics(c)?;
                self.forward_jacobian(&robots)?
                    .try_inverse()
                    .ok_or_else(|| singular("triangle", "the Jacobian has no inverse".into()))
            }
            Self::Rigid(f) => {
                let n = f.offsets_m.len();
                let theta = c[2];
                let s = c[n + 3];
                let (sin, cos) = theta.sin_cos();
                let mut j = DMatrix::zeros(3 * n, n + 4);
                for (i, o) in f.offsets_m.iter().enumerate() {
                    j[(col(i, 0), 0)] = 1.0;
                    j[(col(i, 1), 1)] = 1.0;
                    j[(col(i, 0), 2)] = s * (-o[0] * sin + o[1] * cos);
                    j[(col(i, 1), 2)] = s * (-o[0] * cos - o[1] * sin);
                    j[(col(i, 2), 2)] = 1.0;
                    j[(col(i, 2), 3 + i)] = 1.0;
                    let unit = rotate_cw(theta, *o);
                    j[(col(i, 0), n + 3)] = unit.x;
                    j[(col(i, 1), n + 3)] = unit.y;
                }
                Ok(j)
            }
        }
    }

    /// The forward Jacobian `J(R)`, m by 3n: `C_dot = J R_dot`, at the robots' poses.
    /// For the pair and the triangle it is the inverse of [`ClusterKind::inverse_jacobian`];
    /// for a rigid formation it is the derivative of the least-squares fit, with
    /// `J J^-1 = I`. Refuses a singular configuration.
    pub fn forward_jacobian(&self, robots: &[RobotPose]) -> MathResult<DMatrix<f64>> {
        let c = self.forward_kinematics(robots)?;
        self.check_regular(&c)?;
        let n = robots.len();
        match self {
            Self::Pair => {
                let pose = paper_pose(&c);
                let paper = pair::forward_jacobian(&pose)?;
                Ok(DMatrix::from_fn(6, 6, |row, column| {
                    let (i, k) = (column / 3, column % 3);
                    paper[(row, 2 * k + i)]
                }))
            }
            Self::Triangle => {
                let [r1, r2, r3] = [0, 1, 2].map(|i| robots[i].position_m);
                let centroid = Point2::from((r1.coords + r2.coords + r3.coords) / 3.0);
                let u = r1 - centroid;
                let (a, b) = (r2 - r1, r3 - r1);
                let mut j = DMatrix::zeros(9, 9);
                let set_xy = |j: &mut DMatrix<f64>, row: usize, i: usize, g: Vector2<f64>| {
                    j[(row, col(i, 0))] += g.x;
                    j[(row, col(i, 1))] += g.y;
                };
                // theta_c = atan2(ux, uy), u = (2 r1 - r2 - r3) / 3.
                let grad_theta = Vector2::new(u.y, -u.x) / u.norm_squared();
                for (i, w) in [(0, 2.0 / 3.0), (1, -1.0 / 3.0), (2, -1.0 / 3.0)] {
                    set_xy(&mut j, 0, i, Vector2::new(1.0 / 3.0, 0.0));
                    set_xy(&mut j, 1, i, Vector2::new(0.0, 1.0 / 3.0));
                    set_xy(&mut j, 2, i, grad_theta * w);
                }
                for i in 0..3 {
                    for k in 0..9 {
                        j[(3 + i, k)] = -j[(2, k)];
                    }
                    j[(3 + i, col(i, 2))] += 1.0;
                }
                let (ea, eb) = (a / a.norm(), b / b.norm());
                set_xy(&mut j, 6, 1, ea);
                set_xy(&mut j, 6, 0, -ea);
                set_xy(&mut j, 7, 2, eb);
                set_xy(&mut j, 7, 0, -eb);
                // beta = angle(a) - angle(b), d angle(v) = (-vy, vx) . dv / |v|^2.
                let grad_a = Vector2::new(-a.y, a.x) / a.norm_squared();
                let grad_b = Vector2::new(-b.y, b.x) / b.norm_squared();
                set_xy(&mut j, 8, 1, grad_a);
                set_xy(&mut j, 8, 2, -grad_b);
                set_xy(&mut j, 8, 0, grad_b - grad_a);
                Ok(j)
            }
            Self::Rigid(f) => {
                let (re, im) = rigid_fit(f, robots);
                let s2 = re * re + im * im;
                let s = s2.sqrt();
                let w = f.weight();
                let mut j = DMatrix::zeros(n + 4, 3 * n);
                for (i, o) in f.offsets_m.iter().enumerate() {
                    // d re = (ox dx + oy dy) / W, d im = (ox dy - oy dx) / W.
                    let d_re = [o[0] / w, o[1] / w];
                    let d_im = [-o[1] / w, o[0] / w];
                    for k in 0..2 {
                        j[(k, col(i, k))] = 1.0 / n as f64;
                        let d_theta = -(re * d_im[k] - im * d_re[k]) / s2;
                        j[(2, col(i, k))] = d_theta;
                        j[(n + 3, col(i, k))] = (re * d_re[k] + im * d_im[k]) / s;
                        for m in 0..n {
                            j[(3 + m, col(i, k))] = -d_theta;
                        }
                    }
                    j[(3 + i, col(i, 2))] = 1.0;
                }
                Ok(j)
            }
        }
    }

    /// For a rigid formation: each robot's offset, m, from its slot in the formation
    /// fitted to `robots` (zero for the other kinds, whose variables fix every robot).
    pub fn formation_residual(&self, robots: &[RobotPose]) -> MathResult<Vec<Vector2<f64>>> {
        let Self::Rigid(_) = self else {
            return Ok(vec![Vector2::zeros(); robots.len()]);
        };
        let slots = self.inverse_kinematics(&self.forward_kinematics(robots)?)?;
        Ok(slots
            .iter()
            .zip(robots)
            .map(|(slot, r)| slot.position_m - r.position_m)
            .collect())
    }

    /// The distance, m, from the centroid to the farthest robot at `c` (the arm that turns
    /// a theta_c rate into robot speed).
    pub fn largest_arm_m(&self, c: &ClusterVector) -> f64 {
        self.inverse_kinematics(c).map_or(0.0, |robots| {
            robots
                .iter()
                .map(|r| (r.position_m - c.centroid()).norm())
                .fold(0.0, f64::max)
        })
    }

    /// How fast, m/s, the robots move at most for a unit rate of each variable at `c`
    /// (0 for the relative yaws, which turn robots in place): weights that make a leg's
    /// length comparable across variables.
    pub fn robot_speed_per_unit_rate(&self, c: &ClusterVector) -> Vec<f64> {
        let arm = self.largest_arm_m(c);
        (0..self.dimension())
            .map(|k| match self.role(k) {
                VariableRole::Centroid | VariableRole::RelativeYaw => 0.0,
                VariableRole::ShapeLength => 1.0,
                VariableRole::Heading => arm,
                VariableRole::ShapeAngle => match self {
                    Self::Triangle => c[6].max(c[7]),
                    _ => arm,
                },
                VariableRole::ShapeScale => match self {
                    Self::Rigid(f) => f
                        .offsets_m
                        .iter()
                        .map(|o| o[0].hypot(o[1]))
                        .fold(0.0, f64::max),
                    _ => arm,
                },
            })
            .collect()
    }

    /// The largest distance, m, between a robot and where the shape of `desired` puts it
    /// when placed at the centroid and heading (and yaws) of `actual`: how far the
    /// cluster is from its desired shape, in one number for every kind. For the pair it
    /// is `|d - d_des|`.
    pub fn shape_error_m(
        &self,
        actual: &ClusterVector,
        desired: &ClusterVector,
    ) -> MathResult<f64> {
        if let Self::Pair = self {
            // Both robots move along their common line by the change of d.
            self.check_cluster(actual)?;
            self.check_cluster(desired)?;
            return Ok((actual[2] - desired[2]).abs());
        }
        let mut target = desired.clone();
        for k in 0..self.dimension() {
            if !self.role(k).is_shape() {
                target[k] = actual[k];
            }
        }
        let a = self.inverse_kinematics(actual)?;
        let t = self.inverse_kinematics(&target)?;
        Ok(a.iter()
            .zip(&t)
            .map(|(a, t)| (a.position_m - t.position_m).norm())
            .fold(0.0, f64::max))
    }
}

/// A six-component state as the paper's typed pose (the caller has checked the size).
fn paper_pose(c: &ClusterVector) -> ClusterSpacePose {
    ClusterSpacePose::from_vector(&nalgebra::Vector6::from_column_slice(&c.0))
}

/// The paper's R from two robot poses.
fn pair_robots(robots: &[RobotPose]) -> RobotSpacePose {
    RobotSpacePose {
        x1: robots[0].position_m.x,
        x2: robots[1].position_m.x,
        y1: robots[0].position_m.y,
        y2: robots[1].position_m.y,
        theta1: robots[0].theta_rad,
        theta2: robots[1].theta_rad,
    }
}

/// A triangle's robots relative to robot 1 in a local frame: robot 2 at p along +x,
/// robot 3 at q, beta clockwise of it.
fn triangle_local(p: f64, q: f64, beta: f64) -> [Vector2<f64>; 3] {
    [
        Vector2::zeros(),
        Vector2::new(p, 0.0),
        Vector2::new(q * beta.cos(), -q * beta.sin()),
    ]
}

/// The least-squares fit of a rigid formation to `robots`: the complex factor
/// `a = s e^(-i theta_c)` (real, imaginary) that best maps the offsets onto the robots'
/// positions about their centroid.
fn rigid_fit(f: &RigidFormation, robots: &[RobotPose]) -> (f64, f64) {
    let w = f.weight();
    let (mut re, mut im) = (0.0, 0.0);
    for (o, r) in f.offsets_m.iter().zip(robots) {
        // conj(o) * p, the centroid term vanishing because the offsets sum to zero.
        let p = r.position_m;
        re += o[0] * p.x + o[1] * p.y;
        im += o[0] * p.y - o[1] * p.x;
    }
    (re / w, im / w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn robots(poses: &[(f64, f64, f64)]) -> Vec<RobotPose> {
        poses
            .iter()
            .map(|&(x, y, theta)| RobotPose {
                position_m: Point2::new(x, y),
                theta_rad: theta,
            })
            .collect()
    }

    fn five() -> ClusterKind {
        ClusterKind::Rigid(
            RigidFormation::new(&[
                [0.0, 0.8],
                [-0.5, 0.3],
                [0.5, 0.3],
                [-0.9, -0.2],
                [0.9, -0.2],
            ])
            .unwrap(),
        )
    }

    #[test]
    fn every_kind_points_theta_c_from_the_centroid_to_robot_1() {
        let tri = ClusterKind::Triangle;
        // Robot 1 right of the other two: theta_c = +90 deg (clockwise from +y).
        let c = tri
            .forward_kinematics(&robots(&[
                (1.0, 0.0, 0.0),
                (-0.5, 0.5, 0.0),
                (-0.5, -0.5, 0.0),
            ]))
            .unwrap();
        assert!((c[2] - FRAC_PI_2).abs() < 1e-12, "{c:?}");
        // Robot 3 is counter-clockwise of robot 2 seen from robot 1: beta < 0.
        assert!((c[8] + 2.0 * 0.5f64.atan2(1.5)).abs() < 1e-12, "{c:?}");
        let rigid = five();
        let placed = rigid
            .inverse_kinematics(&ClusterVector::from(vec![
                1.0, 2.0, FRAC_PI_2, 0., 0., 0., 0., 0., 1.0,
            ]))
            .unwrap();
        // The leader's offset (0, 0.8) about the mean (0, 0.2) points along theta_c: +x.
        assert!(
            (placed[0].position_m - Point2::new(1.6, 2.0)).norm() < 1e-12,
            "{placed:?}"
        );
    }

    #[test]
    fn triangle_round_trips_and_tells_mirror_images_apart() {
        let tri = ClusterKind::Triangle;
        let r = robots(&[(0.3, 1.0, 0.2), (1.0, -0.2, -1.0), (-0.6, -0.4, 2.5)]);
        let c = tri.forward_kinematics(&r).unwrap();
        let back = tri.inverse_kinematics(&c).unwrap();
        for (a, b) in r.iter().zip(&back) {
            assert!((a.position_m - b.position_m).norm() < 1e-12);
            assert!(angle_difference(a.theta_rad, b.theta_rad).abs() < 1e-12);
        }
        let mirrored: Vec<RobotPose> = r
            .iter()
            .map(|p| RobotPose {
                position_m: Point2::new(-p.position_m.x, p.position_m.y),
                ..*p
            })
            .collect();
        let m = tri.forward_kinematics(&mirrored).unwrap();
        assert!(
            (m[8] + c[8]).abs() < 1e-12,
            "beta changes sign: {} {}",
            m[8],
            c[8]
        );
    }

    #[test]
    fn robot_1_midway_between_the_others_is_singular() {
        let tri = ClusterKind::Triangle;
        let line = robots(&[(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)]);
        let message = tri.forward_jacobian(&line).unwrap_err().to_string();
        assert!(message.contains("midway"), "{message}");
        let c = ClusterVector::from(vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, PI]);
        assert!(tri.inverse_kinematics(&c).is_err());
        assert!(tri.inverse_jacobian(&c).is_err());
        // Collinear with robot 1 at an end is regular in the signed beta.
        let end = robots(&[(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (2.0, 0.0, 0.0)]);
        assert!(tri.forward_jacobian(&end).is_ok());
        let coincident = robots(&[(0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, 0.0, 0.0)]);
        assert!(tri.forward_jacobian(&coincident).is_err());
    }

    #[test]
    fn rigid_fit_recovers_the_pose_and_measures_the_residual() {
        let rigid = five();
        let c = ClusterVector::from(vec![3.0, -1.0, 0.7, 0.1, 0.2, 0.3, 0.4, 0.5, 1.3]);
        let r = rigid.inverse_kinematics(&c).unwrap();
        let back = rigid.forward_kinematics(&r).unwrap();
        for k in 0..c.0.len() {
            assert!((back[k] - c[k]).abs() < 1e-12, "variable {k}: {back:?}");
        }
        assert!(
            rigid
                .formation_residual(&r)
                .unwrap()
                .iter()
                .all(|e| e.norm() < 1e-12)
        );
        let mut pushed = r.clone();
        pushed[3].position_m.x += 0.1;
        let residual = rigid.formation_residual(&pushed).unwrap();
        let largest = residual.iter().map(|e| e.norm()).fold(0.0, f64::max);
        assert!(
            residual[3].norm() == largest && largest > 0.03,
            "{residual:?}"
        );
        let collapsed = robots(&[(1.0, 1.0, 0.0); 5]);
        let message = rigid.forward_jacobian(&collapsed).unwrap_err().to_string();
        assert!(message.contains("collapsed"), "{message}");
        assert!(RigidFormation::new(&[[0.0, 0.0]]).is_err());
        assert!(RigidFormation::new(&[[1.0, 1.0], [1.0, 1.0]]).is_err());
    }

    #[test]
    fn wrong_sizes_are_errors_not_panics() {
        let message = ClusterKind::Triangle
            .forward_kinematics(&robots(&[(0.0, 0.0, 0.0); 2]))
            .unwrap_err()
            .to_string();
        assert!(message.contains("3"), "{message}");
        assert!(
            ClusterKind::Pair
                .inverse_jacobian(&ClusterVector::zeros(5))
                .is_err()
        );
    }

    #[test]
    fn the_pair_kind_is_the_papers_cluster() {
        let r = robots(&[(1.0, 2.0, 0.3), (-1.0, 0.5, -0.2)]);
        let c = ClusterKind::Pair.forward_kinematics(&r).unwrap();
        let paper = pair::forward_kinematics(&pair_robots(&r)).unwrap();
        assert_eq!(c, ClusterVector::from(paper));
        // The pair's shape error, |d - d_des|, is the robots' distance from their places
        // in the desired shape at the actual pose.
        let desired = ClusterVector::from(vec![0.0, 0.0, c[2] - 0.1, 1.0, 0.0, 0.0]);
        let error = ClusterKind::Pair.shape_error_m(&c, &desired).unwrap();
        let mut target = c.clone();
        target[2] = desired[2];
        let places = ClusterKind::Pair.inverse_kinematics(&target).unwrap();
        let moved = r
            .iter()
            .zip(&places)
            .map(|(a, b)| (a.position_m - b.position_m).norm())
            .fold(0.0, f64::max);
        assert!(
            (error - 0.1).abs() < 1e-12 && (moved - 0.1).abs() < 1e-12,
            "{error} {moved}"
        );
    }
}
