//! The scene file format (RON), as serde types. Documented for authors in
//! `scenes/README.md`; every struct refuses unknown fields.

use serde::{Deserialize, Serialize};

use crate::control::{
    AvoidanceLaw, AvoidanceMethod, Escape, ObstacleScan, ObstacleSensing, PoseEstimator,
    PoseSensing, SafetyLayer,
};
use crate::math::{OccupancyParams, PlannerParams};
use crate::sensors::FaultSensor;

/// Whether `value` is its type's default: such a field is left out of a written scene,
/// which reads it back the same.
fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

fn is_default_floor_friction(value: &f64) -> bool {
    *value == default_floor_friction()
}

fn is_default_physics_rate_hz(value: &f64) -> bool {
    *value == default_physics_rate_hz()
}

fn is_default_point_offset_m(value: &f64) -> bool {
    *value == default_point_offset_m()
}

fn is_default_true(value: &bool) -> bool {
    *value == default_true()
}

fn default_physics_rate_hz() -> f64 {
    crate::sim::DEFAULT_PHYSICS_RATE_HZ
}

fn default_floor_friction() -> f64 {
    crate::chassis::DEFAULT_FLOOR_FRICTION
}

fn default_point_offset_m() -> f64 {
    0.2
}

/// A whole scene, written `Scene( ... )` in a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Scene", deny_unknown_fields)]
pub struct SceneFile {
    /// Short name, used in reports.
    pub name: String,
    /// What the scene shows.
    #[serde(default, skip_serializing_if = "is_default")]
    pub description: String,
    /// Seed of all sensor noise.
    #[serde(default, skip_serializing_if = "is_default")]
    pub seed: u64,
    /// Simulated time to run, s.
    pub duration_s: f64,
    /// Physics (fixed tick) rate, Hz.
    #[serde(
        default = "default_physics_rate_hz",
        skip_serializing_if = "is_default_physics_rate_hz"
    )]
    pub physics_rate_hz: f64,
    /// The world's extent and floor.
    pub world: WorldSpec,
    /// Fixed obstacles.
    #[serde(default, skip_serializing_if = "is_default")]
    pub obstacles: Vec<ObstacleSpec>,
    /// The robots: the clusters' and any others (parked).
    pub robots: Vec<RobotSpec>,
    /// The clusters, each with its robots, mission, controller, avoidance and sensing.
    pub clusters: Vec<ClusterSpec>,
    /// The overhead camera every cluster that senses by vision shares.
    #[serde(default, skip_serializing_if = "is_default")]
    pub tracker: VisionSpec,
    /// The GPS error every receiver of the scene shares.
    #[serde(default, skip_serializing_if = "is_default")]
    pub gps_bias: GpsBiasSpec,
    /// Limits that `run --check` turns into a pass/fail exit status.
    #[serde(default, skip_serializing_if = "is_default")]
    pub expectations: ExpectationsSpec,
    /// Faults injected into the run, each in its own time window.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultSpec>,
    /// The one-cluster form of earlier files (now inside `clusters`); refused, with how to
    /// move it.
    #[serde(default, skip_serializing)]
    pub cluster: Option<ron::Value>,
    /// Earlier files' top-level controller (now each cluster's); refused.
    #[serde(default, skip_serializing)]
    pub controller: Option<ron::Value>,
    /// Earlier files' top-level avoidance (now each cluster's); refused.
    #[serde(default, skip_serializing)]
    pub avoidance: Option<ron::Value>,
    /// Earlier files' top-level sensing (now each cluster's, and `tracker`, `gps_bias`);
    /// refused.
    #[serde(default, skip_serializing)]
    pub sensing: Option<ron::Value>,
}

impl SceneFile {
    /// The first cluster: the one the editor edits and the viewer pilots.
    pub fn first_cluster(&self) -> Option<&ClusterSpec> {
        self.clusters.first()
    }

    /// The first cluster, mutably.
    pub fn first_cluster_mut(&mut self) -> Option<&mut ClusterSpec> {
        self.clusters.first_mut()
    }
}

/// The world rectangle and its floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "World", deny_unknown_fields)]
pub struct WorldSpec {
    /// Lower-left corner (x, y), m.
    pub min: (f64, f64),
    /// Upper-right corner (x, y), m.
    pub max: (f64, f64),
    /// Tyre-floor friction coefficient.
    #[serde(
        default = "default_floor_friction",
        skip_serializing_if = "is_default_floor_friction"
    )]
    pub floor_friction: f64,
    /// The occupancy grid each `Goal` mission keeps of what its robots sensed, over this
    /// rectangle: `map: (cell_m: 0.1, decay_s: 60.0)`.
    #[serde(default, skip_serializing_if = "is_default")]
    pub map: OccupancyParams,
}

/// An obstacle's outline, in its own frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Shape", deny_unknown_fields)]
pub enum ShapeSpec {
    /// A disc.
    Circle {
        /// Radius, m.
        radius_m: f64,
    },
    /// A rectangle centred on the obstacle's position.
    Box {
        /// Size along the obstacle's x, m.
        length_m: f64,
        /// Size along the obstacle's y, m.
        width_m: f64,
    },
    /// A convex polygon; vertices (x, y) in m, relative to the position, in either
    /// winding order.
    Polygon {
        /// The vertices.
        vertices: Vec<(f64, f64)>,
    },
    /// A wall segment of no thickness, ends relative to the position, m.
    Wall {
        /// One end (x, y).
        from: (f64, f64),
        /// The other end (x, y).
        to: (f64, f64),
    },
}

/// A fixed obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Obstacle", deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Optional name, for messages.
    #[serde(default, skip_serializing_if = "is_default")]
    pub name: Option<String>,
    /// Its outline.
    pub shape: ShapeSpec,
    /// Where the outline's origin sits (x, y), m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub position: (f64, f64),
    /// Rotation of the outline, deg, counter-clockwise.
    #[serde(default, skip_serializing_if = "is_default")]
    pub rotation_deg: f64,
    /// This obstacle's avoidance gain K_j, m^r/s (default: the avoidance gain).
    #[serde(default, skip_serializing_if = "is_default")]
    pub gain: Option<f64>,
    /// Whether it is on the map a `Goal` mission's planner starts from (default true); an
    /// unmapped obstacle is known only once a cluster's sensing sees it (an obstacle a
    /// fault brings never is on the map).
    #[serde(default = "default_true", skip_serializing_if = "is_default_true")]
    pub mapped: bool,
}

impl ObstacleSpec {
    /// An unnamed obstacle of `shape` at `position_m`, unrotated, with the default gain.
    pub fn new(shape: ShapeSpec, position_m: (f64, f64)) -> Self {
        Self {
            name: None,
            shape,
            position: position_m,
            rotation_deg: 0.0,
            gain: None,
            mapped: true,
        }
    }

    /// A post: a disc of `radius_m` at `position_m`.
    pub fn post(position_m: (f64, f64), radius_m: f64) -> Self {
        Self::new(ShapeSpec::Circle { radius_m }, position_m)
    }

    /// A wall from `from_m` to `to_m`, world frame.
    pub fn wall(from_m: (f64, f64), to_m: (f64, f64)) -> Self {
        Self::new(
            ShapeSpec::Wall {
                from: from_m,
                to: to_m,
            },
            (0.0, 0.0),
        )
    }

    /// The same obstacle called `name`.
    pub fn named(mut self, name: &str) -> Self {
        self.name = Some(name.into());
        self
    }
}

/// A robot's starting pose.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Pose", deny_unknown_fields)]
pub struct PoseSpec {
    /// Position x, m.
    pub x: f64,
    /// Position y, m.
    pub y: f64,
    /// Heading, deg, counter-clockwise from +x.
    #[serde(default, skip_serializing_if = "is_default")]
    pub heading_deg: f64,
}

/// Changes to a chassis preset; every field is optional.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Overrides", deny_unknown_fields)]
pub struct ChassisOverrides {
    /// Mass, kg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub mass_kg: Option<f64>,
    /// Yaw inertia, kg m².
    #[serde(default, skip_serializing_if = "is_default")]
    pub yaw_inertia_kg_m2: Option<f64>,
    /// Wheel radius of every wheel, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub wheel_radius_m: Option<f64>,
    /// Wheel-speed target limit, rad/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_wheel_speed_rad_s: Option<f64>,
    /// Motor stall torque of every wheel, N m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub stall_torque_n_m: Option<f64>,
    /// Motor no-load speed of every wheel, rad/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub no_load_speed_rad_s: Option<f64>,
    /// Wheel-speed loop rate, Hz.
    #[serde(default, skip_serializing_if = "is_default")]
    pub wheel_loop_rate_hz: Option<f64>,
    /// Wheel PI proportional gain, N m s/rad.
    #[serde(default, skip_serializing_if = "is_default")]
    pub wheel_kp: Option<f64>,
    /// Wheel PI integral gain, N m/rad.
    #[serde(default, skip_serializing_if = "is_default")]
    pub wheel_ki: Option<f64>,
    /// Share of the weight on the driven wheels, (0, 1].
    #[serde(default, skip_serializing_if = "is_default")]
    pub driven_load_fraction: Option<f64>,
    /// Friction of the body against obstacles and robots.
    #[serde(default, skip_serializing_if = "is_default")]
    pub body_friction: Option<f64>,
}

/// A robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Robot", deny_unknown_fields)]
pub struct RobotSpec {
    /// Unique name; the cluster refers to it.
    pub name: String,
    /// Chassis preset: `amigobot` or `omnibot`.
    pub chassis: String,
    /// Changes to the preset.
    #[serde(default, skip_serializing_if = "is_default")]
    pub overrides: ChassisOverrides,
    /// Starting pose.
    pub pose: PoseSpec,
    /// A path it drives on its own, as a moving obstacle (robots in no cluster only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<RobotPathSpec>,
}

/// A path a robot in no cluster drives on its own: a moving obstacle for the clusters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Path", deny_unknown_fields)]
pub struct RobotPathSpec {
    /// The points it drives to in turn, (x, y), m.
    pub waypoints: Vec<(f64, f64)>,
    /// Its speed, m/s.
    pub speed_m_s: f64,
    /// Whether it starts again from the first point after the last (else it stops there).
    #[serde(default = "default_true", skip_serializing_if = "is_default_true")]
    pub looped: bool,
}

fn default_true() -> bool {
    true
}

impl Default for RobotSpec {
    /// An omnibot called `robot` at the origin, facing +x.
    fn default() -> Self {
        Self::new("robot", "omnibot", (0.0, 0.0), 0.0)
    }
}

impl RobotSpec {
    /// A robot called `name` on the chassis preset `chassis` at `position_m` (x, y),
    /// heading `heading_deg` counter-clockwise from +x, without overrides.
    pub fn new(name: &str, chassis: &str, position_m: (f64, f64), heading_deg: f64) -> Self {
        Self {
            name: name.into(),
            chassis: chassis.into(),
            overrides: ChassisOverrides::default(),
            pose: PoseSpec {
                x: position_m.0,
                y: position_m.1,
                heading_deg,
            },
            path: None,
        }
    }
}

/// A cluster waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Waypoint", deny_unknown_fields)]
pub struct WaypointSpec {
    /// Centroid x, m.
    pub xc: f64,
    /// Centroid y, m.
    pub yc: f64,
    /// Half-separation d, m (a pair's; required for a pair, refused for other kinds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_m: Option<f64>,
    /// A rigid formation's scale (default 1; other kinds hold the shape of their `kind`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Cluster heading, deg (from +y, clockwise).
    #[serde(default, skip_serializing_if = "is_default")]
    pub theta_c_deg: f64,
    /// Robot 1's yaw relative to the cluster, deg (a pair's).
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi1_deg: f64,
    /// Robot 2's yaw relative to the cluster, deg (a pair's).
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi2_deg: f64,
    /// Every robot's yaw relative to the cluster, deg (a triangle's or formation's;
    /// default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_deg: Option<f64>,
    /// Speed of the leg to this waypoint, m/s.
    pub speed_m_s: f64,
}

impl WaypointSpec {
    /// A pair's waypoint: centroid `(xc, yc)`, m, half-separation `d_m`, heading
    /// `theta_c_deg`, robots' relative yaws 0, reached at `speed_m_s`.
    pub fn pair(xc: f64, yc: f64, d_m: f64, theta_c_deg: f64, speed_m_s: f64) -> Self {
        Self {
            xc,
            yc,
            d_m: Some(d_m),
            scale: None,
            theta_c_deg,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            phi_deg: None,
            speed_m_s,
        }
    }
}

/// What the cluster does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Mission", deny_unknown_fields)]
pub enum MissionSpec {
    /// Move the centroid at a constant velocity, holding the shape.
    Velocity {
        /// Centroid velocity (x, y), m/s.
        centroid_velocity_m_s: (f64, f64),
        /// Half-separation d, m (a pair's; required for a pair, refused for other kinds).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        d_m: Option<f64>,
        /// A rigid formation's scale (default 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        scale: Option<f64>,
        /// Cluster heading, deg (from +y, clockwise).
        #[serde(default, skip_serializing_if = "is_default")]
        theta_c_deg: f64,
        /// Robot 1's yaw relative to the cluster, deg (a pair's).
        #[serde(default, skip_serializing_if = "is_default")]
        phi1_deg: f64,
        /// Robot 2's yaw relative to the cluster, deg (a pair's).
        #[serde(default, skip_serializing_if = "is_default")]
        phi2_deg: f64,
        /// Every robot's yaw relative to the cluster, deg (a triangle's or formation's).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        phi_deg: Option<f64>,
    },
    /// Go through waypoints from the starting pose.
    Waypoints {
        /// The waypoints, in order.
        waypoints: Vec<WaypointSpec>,
    },
    /// Reach a goal along a reference path planned in cluster space (centroid and
    /// heading, the goal's shape held) through the obstacles the cluster knows: the
    /// scene's mapped obstacles and what its sensing has seen. The goal's `speed_m_s` is
    /// the cruise speed.
    Goal {
        /// The goal's centroid, heading and shape, and the cruise speed.
        goal: WaypointSpec,
        /// The planner's lattice and search (default: 10 cm, 16 headings, 5 cm margin).
        #[serde(default, skip_serializing_if = "is_default")]
        planner: PlannerParams,
    },
    /// Follow a pilot's rates (the interactive app); holds the start pose headless.
    Pilot,
}

impl MissionSpec {
    /// A pair's velocity mission: the centroid at `centroid_velocity_m_s` (x, y), m/s,
    /// half-separation `d_m`, theta_c and the relative yaws 0.
    pub fn pair_velocity(centroid_velocity_m_s: (f64, f64), d_m: f64) -> Self {
        Self::Velocity {
            centroid_velocity_m_s,
            d_m: Some(d_m),
            scale: None,
            theta_c_deg: 0.0,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            phi_deg: None,
        }
    }

    /// Constant centroid velocity `centroid_velocity_m_s` for a triangle or a formation,
    /// holding the kind's own shape at heading `theta_c_deg`, every relative yaw 0.
    pub fn velocity(centroid_velocity_m_s: (f64, f64), theta_c_deg: f64) -> Self {
        Self::Velocity {
            centroid_velocity_m_s,
            d_m: None,
            scale: None,
            theta_c_deg,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            phi_deg: Some(0.0),
        }
    }
}

/// A cluster of a scene: its robots, mission, controller, avoidance law and sensing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Cluster", deny_unknown_fields)]
pub struct ClusterSpec {
    /// Its name, in reports and file names (default: `cluster` for the first, then
    /// `cluster2`, `cluster3`, ...).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub name: String,
    /// Its cluster definition: the paper's pair (default), a triangle or a rigid
    /// formation.
    #[serde(default, skip_serializing_if = "ClusterKindSpec::is_pair")]
    pub kind: ClusterKindSpec,
    /// Its robots by name, robot 1 first: two for a pair, three for a triangle, one per
    /// offset for a rigid formation.
    pub robots: Vec<String>,
    /// What it does.
    pub mission: MissionSpec,
    /// Its cluster-space controller.
    pub controller: ControllerSpec,
    /// Its avoidance law (absent: off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub avoidance: Option<AvoidanceLaw>,
    /// How it avoids while it has a law: the paper's cluster-level law (default) or a
    /// robot-level baseline.
    #[serde(default, skip_serializing_if = "AvoidanceMethod::is_cluster_law")]
    pub method: AvoidanceMethod,
    /// Local-minimum escape for the cluster-level law (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub escape: Option<Escape>,
    /// How it measures its robots and sees obstacles and other clusters.
    #[serde(default, skip_serializing_if = "is_default")]
    pub sensing: SensingSpec,
    /// The robot-level safety layer under the avoidance (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetyLayer>,
}

impl ClusterSpec {
    /// The name of the cluster at position `k` of a scene: its own, or the default.
    pub fn name_at(&self, k: usize) -> String {
        match (self.name.is_empty(), k) {
            (false, _) => self.name.clone(),
            (true, 0) => "cluster".into(),
            (true, k) => format!("cluster{}", k + 1),
        }
    }
}

/// A cluster's definition ([`crate::math::ClusterKind`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Kind", deny_unknown_fields)]
pub enum ClusterKindSpec {
    /// Two robots: the paper's (xc, yc, d, theta_c, phi1, phi2).
    #[default]
    Pair,
    /// Three robots: (xc, yc, theta_c, phi1..phi3, p, q, beta), held at this shape.
    Triangle {
        /// Side p, robot 1 to robot 2, m.
        p_m: f64,
        /// Side q, robot 1 to robot 3, m.
        q_m: f64,
        /// Angle at robot 1 from side p to side q, deg, clockwise positive.
        beta_deg: f64,
    },
    /// Robots at fixed offsets in the cluster frame (x right, y along theta_c), m, at
    /// scale 1, taken about their mean: (xc, yc, theta_c, phi1..phin, scale).
    Rigid {
        /// Each robot's offset (x, y), m, robot 1 first.
        offsets_m: Vec<(f64, f64)>,
    },
}

impl ClusterKindSpec {
    /// Whether this is the paper's pair (left out of saved files).
    pub fn is_pair(&self) -> bool {
        matches!(self, Self::Pair)
    }
}

/// Proportional gains per cluster variable, 1/s; each kind uses its own (a pair: xc, yc,
/// d, theta_c, phi1, phi2; a triangle: xc, yc, theta_c, phi, p, q, beta; a rigid
/// formation: xc, yc, theta_c, phi, scale, formation).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Gains", deny_unknown_fields)]
pub struct GainsSpec {
    /// On xc.
    #[serde(default, skip_serializing_if = "is_default")]
    pub xc: f64,
    /// On yc.
    #[serde(default, skip_serializing_if = "is_default")]
    pub yc: f64,
    /// On d.
    #[serde(default, skip_serializing_if = "is_default")]
    pub d: f64,
    /// On theta_c.
    #[serde(default, skip_serializing_if = "is_default")]
    pub theta_c: f64,
    /// On phi1.
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi1: f64,
    /// On phi2.
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi2: f64,
    /// On every robot's relative yaw (triangle, rigid).
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi: f64,
    /// On a triangle's side p.
    #[serde(default, skip_serializing_if = "is_default")]
    pub p: f64,
    /// On a triangle's side q.
    #[serde(default, skip_serializing_if = "is_default")]
    pub q: f64,
    /// On a triangle's angle beta.
    #[serde(default, skip_serializing_if = "is_default")]
    pub beta: f64,
    /// On a rigid formation's scale.
    #[serde(default, skip_serializing_if = "is_default")]
    pub scale: f64,
    /// A rigid formation's pull of each robot to its slot, 1/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub formation: f64,
}

/// Largest commanded rate per cluster variable; absent means no limit.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Limits", deny_unknown_fields)]
pub struct LimitsSpec {
    /// On xc_dot, m/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub xc_m_s: Option<f64>,
    /// On yc_dot, m/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub yc_m_s: Option<f64>,
    /// On d_dot, m/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub d_m_s: Option<f64>,
    /// On theta_c_dot, deg/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub theta_c_deg_s: Option<f64>,
    /// On phi1_dot, deg/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi1_deg_s: Option<f64>,
    /// On phi2_dot, deg/s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub phi2_deg_s: Option<f64>,
    /// On every phi_i_dot, deg/s (triangle, rigid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_deg_s: Option<f64>,
    /// On a triangle's p_dot, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_m_s: Option<f64>,
    /// On a triangle's q_dot, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_m_s: Option<f64>,
    /// On a triangle's beta_dot, deg/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_deg_s: Option<f64>,
    /// On a rigid formation's scale rate, 1/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_per_s: Option<f64>,
}

/// The cluster-space controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Controller", deny_unknown_fields)]
pub struct ControllerSpec {
    /// Controller rate, Hz.
    pub rate_hz: f64,
    /// Proportional gains, 1/s.
    pub gains: GainsSpec,
    /// Saturation of the P law's command.
    #[serde(default, skip_serializing_if = "is_default")]
    pub limits: LimitsSpec,
    /// Look-ahead of the differential drives' point-offset mapping, m.
    #[serde(
        default = "default_point_offset_m",
        skip_serializing_if = "is_default_point_offset_m"
    )]
    pub point_offset_m: f64,
}

impl ControllerSpec {
    /// The controller a cluster of `kind` starts from in code ([`GainsSpec::for_kind`]): 2 Hz
    /// (the paper's omniwheel controller), no saturation.
    pub fn for_kind(kind: &ClusterKindSpec) -> Self {
        Self {
            gains: GainsSpec::for_kind(kind),
            ..Self::default()
        }
    }
}

impl GainsSpec {
    /// The gains a cluster of `kind` starts from in code (blueprints), each of its kind's
    /// variables and no other: 0.2/s on the centroid (xc, yc), soft enough that the
    /// avoidance law can move the cluster round an obstacle in its path
    /// ([`AvoidanceLaw::default`]); 0.5/s on theta_c, the relative yaws and the
    /// shape (d; p, q, beta; scale); 1/s pulling a formation's robots to their slots.
    pub fn for_kind(kind: &ClusterKindSpec) -> Self {
        let centroid = Self {
            xc: 0.2,
            yc: 0.2,
            theta_c: 0.5,
            ..Self::default()
        };
        match kind {
            ClusterKindSpec::Pair => Self {
                d: 0.5,
                phi1: 0.5,
                phi2: 0.5,
                ..centroid
            },
            ClusterKindSpec::Triangle { .. } => Self {
                phi: 0.5,
                p: 0.5,
                q: 0.5,
                beta: 0.5,
                ..centroid
            },
            ClusterKindSpec::Rigid { .. } => Self {
                phi: 0.5,
                scale: 0.5,
                formation: 1.0,
                ..centroid
            },
        }
    }
}

impl Default for ControllerSpec {
    /// 2 Hz (the paper's omniwheel controller), 0.5/s on each of a pair's variables (xc,
    /// yc, d, theta_c, phi1, phi2), no saturation: what a scene file's pair gets where it
    /// leaves gains out of a controller. Code starts from [`ControllerSpec::for_kind`].
    fn default() -> Self {
        Self {
            rate_hz: 2.0,
            gains: GainsSpec {
                xc: 0.5,
                yc: 0.5,
                d: 0.5,
                theta_c: 0.5,
                phi1: 0.5,
                phi2: 0.5,
                ..GainsSpec::default()
            },
            limits: LimitsSpec::default(),
            point_offset_m: default_point_offset_m(),
        }
    }
}

/// Changes to the sonar ring preset (AmigoBot's ring).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Sonar", deny_unknown_fields)]
pub struct SonarSpec {
    /// Exact ranges every tick.
    #[serde(default, skip_serializing_if = "is_default")]
    pub ground_truth: bool,
    /// Rays per cone.
    #[serde(default, skip_serializing_if = "is_default")]
    pub rays_per_beam: Option<usize>,
    /// Cone angle of every transducer, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub aperture_deg: Option<f64>,
    /// Minimum range, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub min_range_m: Option<f64>,
    /// Maximum range, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_range_m: Option<f64>,
    /// Time between pings, s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub firing_interval_s: Option<f64>,
    /// Constant part of the range noise, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub range_sigma_m: Option<f64>,
    /// Range noise per metre of range.
    #[serde(default, skip_serializing_if = "is_default")]
    pub range_sigma_per_m: Option<f64>,
    /// Probability of no echo.
    #[serde(default, skip_serializing_if = "is_default")]
    pub dropout_probability: Option<f64>,
    /// Probability of a spurious range.
    #[serde(default, skip_serializing_if = "is_default")]
    pub outlier_probability: Option<f64>,
    /// Specular loss beyond this incidence, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_incidence_deg: Option<f64>,
    /// Whether a ring also hears the other robots' pings (rings on one frequency).
    #[serde(default, skip_serializing_if = "is_default")]
    pub crosstalk: bool,
    /// How the cluster's rings share their firing interval.
    #[serde(default, skip_serializing_if = "is_default")]
    pub schedule: SonarSchedule,
}

/// How the rings of a cluster's robots share their firing interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SonarSchedule {
    /// Every ring pings at the same times (they start together).
    #[default]
    Synchronous,
    /// Robot k of n pings k / n of an interval after robot 1 and listens for 80 % of its
    /// slot, so that no other robot's ping arrives while it listens (at the cost of
    /// range).
    Staggered,
}

/// Changes to the overhead tracker's defaults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Vision", deny_unknown_fields)]
pub struct VisionSpec {
    /// Exact poses every tick.
    #[serde(default, skip_serializing_if = "is_default")]
    pub ground_truth: bool,
    /// Footprint lower-left corner (x, y), m (default: the world's).
    #[serde(default, skip_serializing_if = "is_default")]
    pub footprint_min: Option<(f64, f64)>,
    /// Footprint upper-right corner (x, y), m (default: the world's).
    #[serde(default, skip_serializing_if = "is_default")]
    pub footprint_max: Option<(f64, f64)>,
    /// Frames per second.
    #[serde(default, skip_serializing_if = "is_default")]
    pub frame_rate_hz: Option<f64>,
    /// Latency, s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub latency_s: Option<f64>,
    /// Position noise per axis, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub position_sigma_m: Option<f64>,
    /// Heading noise, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub heading_sigma_deg: Option<f64>,
    /// Probability of missing a target in a frame.
    #[serde(default, skip_serializing_if = "is_default")]
    pub dropout_probability: Option<f64>,
}

/// Changes to the GPS defaults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Gps", deny_unknown_fields)]
pub struct GpsSpec {
    /// Exact positions every tick.
    #[serde(default, skip_serializing_if = "is_default")]
    pub ground_truth: bool,
    /// Fixes per second.
    #[serde(default, skip_serializing_if = "is_default")]
    pub rate_hz: Option<f64>,
    /// Each receiver's own noise per axis, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub sigma_m: Option<f64>,
    /// Time from a fix to its arrival at the controller, s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub latency_s: Option<f64>,
}

/// Changes to the defaults of the GPS error every receiver shares (a drifting bias).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "GpsBias", deny_unknown_fields)]
pub struct GpsBiasSpec {
    /// Whether the shared drifting bias is on.
    #[serde(default, skip_serializing_if = "is_default")]
    pub enabled: Option<bool>,
    /// The shared bias's sigma per axis, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub sigma_m: Option<f64>,
    /// The shared bias's correlation time, s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub correlation_time_s: Option<f64>,
}

/// Changes to the compass defaults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Compass", deny_unknown_fields)]
pub struct CompassSpec {
    /// Exact headings every tick.
    #[serde(default, skip_serializing_if = "is_default")]
    pub ground_truth: bool,
    /// Readings per second.
    #[serde(default, skip_serializing_if = "is_default")]
    pub rate_hz: Option<f64>,
    /// Heading noise, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub sigma_deg: Option<f64>,
    /// Time from a reading to its arrival at the controller, s.
    #[serde(default, skip_serializing_if = "is_default")]
    pub latency_s: Option<f64>,
}

/// Changes to the wheel encoders of the robots' chassis presets.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Odometry", deny_unknown_fields)]
pub struct OdometrySpec {
    /// Encoder counts per wheel revolution.
    #[serde(default, skip_serializing_if = "is_default")]
    pub counts_per_rev: Option<u32>,
    /// Readings per second.
    #[serde(default, skip_serializing_if = "is_default")]
    pub rate_hz: Option<f64>,
}

/// How the controller measures the world.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Sensing", deny_unknown_fields)]
pub struct SensingSpec {
    /// Robot poses.
    #[serde(default, skip_serializing_if = "is_default")]
    pub robots: PoseSensing,
    /// How the poses are estimated from the readings: `Raw` or `Ekf(...)`.
    #[serde(default, skip_serializing_if = "PoseEstimator::is_raw")]
    pub estimator: PoseEstimator,
    /// The wheel encoders' settings.
    #[serde(default, skip_serializing_if = "is_default")]
    pub odometry: OdometrySpec,
    /// Obstacles.
    #[serde(default, skip_serializing_if = "is_default")]
    pub obstacles: ObstacleSensing,
    /// An on-board reach for `GroundTruth` or `Vision` obstacle sensing: a range and line
    /// of sight, `scan: (range_m: 4.0, resolution_deg: 1.0)`; absent, every outline is seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scan: Option<ObstacleScan>,
    /// Sonar settings (with `obstacles: Sonar`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub sonar: SonarSpec,
    /// GPS settings (with `robots: GpsCompass`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub gps: GpsSpec,
    /// Compass settings (with `robots: GpsCompass`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub compass: CompassSpec,
}

/// Limits on the run's metrics; each present one becomes a pass/fail check.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Expectations", deny_unknown_fields)]
pub struct ExpectationsSpec {
    /// Most contact starts between a robot and an obstacle or another robot.
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_collisions: Option<u32>,
    /// Smallest allowed distance between a robot's body and an obstacle, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub min_clearance_m: Option<f64>,
    /// Smallest allowed distance between the bodies of robots of different clusters, or
    /// of a cluster's robot and a robot in no cluster, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub min_robot_clearance_m: Option<f64>,
    /// Largest |theta_c - theta_c_des| over the run, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_theta_c_error_deg: Option<f64>,
    /// Largest |2d - 2d_des| over the run, m (pairs).
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_separation_error_m: Option<f64>,
    /// theta_c must leave its command by at least this at some point, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub min_peak_theta_c_error_deg: Option<f64>,
    /// |theta_c - theta_c_des| at the end, deg.
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_final_theta_c_error_deg: Option<f64>,
    /// |2d - 2d_des| at the end, m (pairs).
    #[serde(default, skip_serializing_if = "is_default")]
    pub max_final_separation_error_m: Option<f64>,
    /// Largest distance from a robot to its place in the reference's shape over the
    /// run, m (any kind).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_shape_error_m: Option<f64>,
    /// That distance at the end, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_final_shape_error_m: Option<f64>,
    /// Most time a cluster may spend deadlocked (making less than a fifth of the
    /// commanded progress over 5 s while told to move), s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_deadlock_s: Option<f64>,
    /// A `Goal` mission's time to goal over its first planned path's length at the cruise
    /// speed must be at most this (a cluster that never arrives fails it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_time_to_goal_ratio: Option<f64>,
    /// The centroid's x at the end must be at least this, m.
    #[serde(default, skip_serializing_if = "is_default")]
    pub min_final_centroid_x_m: Option<f64>,
}

/// A fault injected into the run, acting from `from_s` until `until_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Fault", deny_unknown_fields)]
pub struct FaultSpec {
    /// What goes wrong.
    pub kind: FaultKindSpec,
    /// When it starts, s of simulated time.
    pub from_s: f64,
    /// When it ends, s (absent: it lasts to the end of the run; a shove is instantaneous
    /// and has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until_s: Option<f64>,
}

/// What a [`FaultSpec`] breaks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "FaultKind", deny_unknown_fields)]
pub enum FaultKindSpec {
    /// A wheel's motor is off: it delivers no torque and the wheel rolls freely.
    DeadWheel {
        /// The robot, by name.
        robot: String,
        /// The wheel, an index into its chassis's wheels (0 first).
        wheel: usize,
    },
    /// A wheel's motor delivers only a fraction of the torque asked of it.
    WeakWheel {
        /// The robot, by name.
        robot: String,
        /// The wheel, an index into its chassis's wheels.
        wheel: usize,
        /// The share of the torque that reaches the wheel, in [0, 1].
        torque_fraction: f64,
    },
    /// A sensor gives nothing: no new readings.
    Blackout {
        /// Which sensor.
        sensor: FaultSensor,
        /// The robot whose sensor fails (absent: every robot's; for vision, the whole
        /// camera, obstacles included).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robot: Option<String>,
    },
    /// A sensor repeats its last reading, with fresh timestamps.
    Frozen {
        /// Which sensor.
        sensor: FaultSensor,
        /// The robot whose sensor freezes (absent: every robot's; for vision, the whole
        /// camera).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robot: Option<String>,
    },
    /// An impulse on a robot at `from_s`, as from a kick or a collision with something
    /// unmodelled.
    Shove {
        /// The robot, by name.
        robot: String,
        /// The impulse (x, y), world frame, N s.
        impulse_n_s: (f64, f64),
        /// An angular impulse, N m s, counter-clockwise positive.
        #[serde(default, skip_serializing_if = "is_default")]
        angular_impulse_n_m_s: f64,
    },
    /// An obstacle that appears at `from_s` (and goes at `until_s`, if given).
    Obstacle {
        /// The obstacle.
        obstacle: ObstacleSpec,
    },
    /// A cluster's controller sends no commands: its robots' watchdogs stop them.
    LostController {
        /// The cluster, by name.
        cluster: String,
    },
}

impl FaultKindSpec {
    /// The kind's name as a scene file writes it (`DeadWheel`, `Blackout`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Self::DeadWheel { .. } => "DeadWheel",
            Self::WeakWheel { .. } => "WeakWheel",
            Self::Blackout { .. } => "Blackout",
            Self::Frozen { .. } => "Frozen",
            Self::Shove { .. } => "Shove",
            Self::Obstacle { .. } => "Obstacle",
            Self::LostController { .. } => "LostController",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_kinds_name_is_the_variant_a_scene_file_writes() {
        let robot = || "r".to_string();
        let kinds = [
            FaultKindSpec::DeadWheel {
                robot: robot(),
                wheel: 0,
            },
            FaultKindSpec::WeakWheel {
                robot: robot(),
                wheel: 0,
                torque_fraction: 0.5,
            },
            FaultKindSpec::Blackout {
                sensor: FaultSensor::Gps,
                robot: None,
            },
            FaultKindSpec::Frozen {
                sensor: FaultSensor::Gps,
                robot: None,
            },
            FaultKindSpec::Shove {
                robot: robot(),
                impulse_n_s: (1.0, 0.0),
                angular_impulse_n_m_s: 0.0,
            },
            FaultKindSpec::Obstacle {
                obstacle: ObstacleSpec::post((1.0, 1.0), 0.1),
            },
            FaultKindSpec::LostController {
                cluster: "c".into(),
            },
        ];
        for kind in kinds {
            let written = ron::to_string(&kind).unwrap();
            assert!(
                written.starts_with(&format!("{}(", kind.name())),
                "{} for {written}",
                kind.name()
            );
        }
    }
}
