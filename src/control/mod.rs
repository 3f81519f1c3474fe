//! The cluster-space controller with avoidance (paper Fig. 1), as two phases of the tick:
//!
//! | set | does |
//! |---|---|
//! | [`TickSystems::Estimate`] | each robot's measured pose (ground truth, GPS + compass, or the vision tracker, per [`PoseSensing`]; raw, or filtered with odometry per [`PoseEstimator`]) -> the cluster state C by forward kinematics ([`ClusterEstimate`]) |
//! | [`TickSystems::Control`] | at the controller's rate: `C_dot_cmd = C_dot_des + Kp (C_des - C) + avoidance`, the avoidance from the measured obstacle points ([`ObstacleSensing`]); inverse Jacobian -> robot velocities -> each chassis's [`DriveCommand`], held until the next controller tick |
//!
//! Inside Control, in order ([`ControlSystems`]): `Reference` (who is due, C_des), `Law`
//! (the P law, or the app's own for a [`CustomControlLaw`] cluster), `Avoidance` (eqs. 3
//! to 5), `Command` (sum, scaling to the wheels, inverse Jacobian, drive commands).
//!
//! Omniwheel robots take their velocity and yaw rate directly; differential drives use the
//! point-offset mapping (`math::point_offset_command`), so for them the cluster controls
//! (xc, yc, d, theta_c) and the headings follow.
//!
//! [`TickSystems::Estimate`]: crate::sim::TickSystems::Estimate
//! [`TickSystems::Control`]: crate::sim::TickSystems::Control
//! [`DriveCommand`]: crate::chassis::DriveCommand

mod avoidance;
mod barrier;
mod command;
mod escape;
mod estimation;
mod filter;
mod guard;
mod mapping;
mod orca;
mod perception;
mod planning;
mod plugin;
mod reference;
mod robot_paths;
mod robots;
mod safety;

pub use avoidance::*;
pub use command::*;
pub use escape::{ClusterEscape, Escape, EscapeState};
pub use estimation::*;
pub use filter::*;
pub use guard::*;
pub use mapping::{ClusterMap, UNBOUNDED_MAP_MARGIN_M, update_cluster_maps};
pub use perception::{ObstacleScan, SeenObstacles, SensedSpace, SonarCone};
pub use planning::{ClusterPlan, PlanningBounds, plan_goal_paths};
pub use plugin::*;
pub use reference::*;
pub use robot_paths::*;
pub use robots::RobotRate;
pub use safety::SafetyLayer;

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use bevy_rapier2d::prelude::RigidBody;
use nalgebra::{Matrix3, Point2};

use crate::math::{ClusterKind, ClusterVector, Mission, PlacedShape, VariableRole};
use crate::shapes::obstacle_collider;

/// How a robot's pose is measured for the controller (a scene's `sensing.robots`).
#[derive(
    Component,
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    Reflect,
    serde::Serialize,
    serde::Deserialize,
)]
#[reflect(Component)]
pub enum PoseSensing {
    /// The body's true pose, every tick.
    #[default]
    GroundTruth,
    /// Position from its [`crate::sensors::GpsReceiver`], heading from its
    /// [`crate::sensors::Compass`].
    GpsCompass,
    /// Position and heading from the overhead tracker (the robot is a
    /// [`crate::sensors::VisionTarget::Robot`]).
    Vision,
}

/// How the cluster's robots see obstacles (a scene's `sensing.obstacles`); every
/// [`Cluster`] has one, ground truth unless set.
#[derive(
    Component,
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    Reflect,
    serde::Serialize,
    serde::Deserialize,
)]
#[reflect(Component)]
pub enum ObstacleSensing {
    /// The nearest surface point of every [`Obstacle`]'s true outline.
    #[default]
    GroundTruth,
    /// Each robot's own sonar echoes from the last ring cycle.
    Sonar,
    /// The nearest surface point of each obstacle's known outline, placed at the position
    /// the overhead tracker measured (stale measurements are not used).
    Vision,
}

/// Marks a cluster whose controller is lost: it sends no commands while this is on (a
/// scene's `LostController` fault sets it).
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
#[reflect(Component)]
pub struct ControllerLost;

/// An obstacle the controller may avoid: its true outline and optional gain K_j.
#[derive(Component, Debug, Clone, PartialEq, Reflect)]
#[reflect(Component)]
pub struct Obstacle {
    /// The outline in the world.
    pub outline: PlacedShape,
    /// This obstacle's avoidance gain K_j, m^r/s; `None` for the controller's default.
    pub gain: Option<f64>,
    /// Whether it is on the map a `Goal` mission's planner starts from; an unmapped one
    /// is known only where the cluster's sensing has seen it.
    pub mapped: bool,
}

/// An obstacle placed in the world: its name, outline and own gain. What a scene lists and
/// a fault brings; [`PlacedObstacle::bundle`] makes its entity.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedObstacle {
    /// Its name, if it has one.
    pub name: Option<String>,
    /// Its outline in the world.
    pub outline: PlacedShape,
    /// Its avoidance gain K_j, m^r/s, if it has its own.
    pub gain: Option<f64>,
    /// Whether it is on the planner's map ([`Obstacle::mapped`]).
    pub mapped: bool,
}

impl PlacedObstacle {
    /// The components of the obstacle, called by its name or else `unnamed`: its outline
    /// for the controller ([`Obstacle`]), and a fixed Rapier body and collider.
    pub fn bundle(&self, unnamed: &str) -> impl Bundle + use<> {
        let o = &self.outline;
        (
            Name::new(self.name.clone().unwrap_or_else(|| unnamed.to_string())),
            Obstacle {
                outline: o.clone(),
                gain: self.gain,
                mapped: self.mapped,
            },
            RigidBody::Fixed,
            obstacle_collider(o),
            Transform::from_xyz(o.position_m.x as f32, o.position_m.y as f32, 0.0)
                .with_rotation(Quat::from_rotation_z(o.rotation_rad as f32)),
        )
    }
}

/// Where the cluster's reference comes from.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub enum ClusterReference {
    /// A mission: velocity regulation or waypoints.
    Mission(Mission),
    /// The cluster's pilot's rates ([`PilotInput`]), integrated from `start`.
    Pilot {
        /// The desired state when piloting starts.
        start: ClusterVector,
    },
}

impl ClusterReference {
    /// The mission's own speed, m/s ([`Mission::cruise_speed_m_s`]; `None` for a pilot,
    /// whose speed is the pilot's).
    pub fn cruise_speed_m_s(&self) -> Option<f64> {
        match self {
            ClusterReference::Mission(mission) => mission.cruise_speed_m_s(),
            ClusterReference::Pilot { .. } => None,
        }
    }
}

/// A cluster's pilot: the cluster-space rates its reference moves at while it follows
/// [`ClusterReference::Pilot`], in its kind's variable order (empty: no motion). Every
/// [`Cluster`] has one; an app's own input system writes it (the viewer's keyboard does,
/// through [`PilotSettings::rates`]).
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct PilotInput(pub ClusterVector);

/// A pilot's stick deflections, each in [-1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Reflect)]
pub struct PilotSticks {
    /// Centroid along world +x (right).
    pub right: f64,
    /// Centroid along world +y (up).
    pub up: f64,
    /// theta_c, clockwise positive (the paper's sense).
    pub turn_clockwise: f64,
    /// Size: positive grows the shape (d; p and q; a formation's scale).
    pub grow: f64,
}

/// Full-deflection rates of the pilot's sticks.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct PilotSettings {
    /// Centroid speed, m/s.
    pub speed_m_s: f64,
    /// theta_c rate, rad/s.
    pub turn_rate_rad_s: f64,
    /// Rate the robots move apart at when the shape grows, m/s (the half-separation's
    /// rate for a pair).
    pub growth_m_s: f64,
}

impl PilotSettings {
    /// Rates that suit a cluster whose farthest robot is `arm_m` from the centroid and
    /// whose robots reach `top_speed_m_s`: a quarter of the top speed, the same
    /// tangential speed for turns, and a tenth of it for the shape's growth.
    pub fn for_cluster(arm_m: f64, top_speed_m_s: f64) -> Self {
        let speed = 0.25 * top_speed_m_s;
        Self {
            speed_m_s: speed,
            turn_rate_rad_s: speed / arm_m.max(0.05),
            growth_m_s: 0.1 * speed,
        }
    }

    /// The cluster-space rates of a `kind` cluster at `at` for `sticks` (each clamped to
    /// [-1, 1]): the centroid, theta_c, and growth on the shape's lengths (d; p and q)
    /// or a formation's scale, at `growth_m_s` of robot speed.
    pub fn rates(
        &self,
        kind: &ClusterKind,
        at: &ClusterVector,
        sticks: &PilotSticks,
    ) -> ClusterVector {
        let c = |v: f64| v.clamp(-1.0, 1.0);
        let mut rates = ClusterVector::zeros(kind.dimension());
        rates[0] = c(sticks.right) * self.speed_m_s;
        rates[1] = c(sticks.up) * self.speed_m_s;
        rates[kind.theta_c_index()] = c(sticks.turn_clockwise) * self.turn_rate_rad_s;
        let speeds = kind.robot_speed_per_unit_rate(at);
        for k in 0..kind.dimension() {
            if matches!(
                kind.role(k),
                VariableRole::ShapeLength | VariableRole::ShapeScale
            ) && speeds[k] > 0.0
            {
                rates[k] = c(sticks.grow) * self.growth_m_s / speeds[k];
            }
        }
        rates
    }
}

/// A cluster: its kind, its robots (robot 1 first) and reference. Its controller's
/// settings are components of its own beside it: every cluster has a [`ControllerRate`],
/// a [`ProportionalLaw`], a [`PointOffset`] and an [`ObstacleSensing`]; it avoids while it
/// has an [`AvoidanceLaw`] (by its [`AvoidanceMethod`], with an [`Escape`] if it has one),
/// and filters its robots' velocities while it has a [`SafetyLayer`].
#[derive(Component, Debug, Clone, PartialEq, Reflect)]
#[reflect(Component)]
#[require(
    ControllerRate,
    ProportionalLaw,
    PointOffset,
    ObstacleSensing,
    ClusterEstimate,
    ControllerClock,
    ClusterDesired,
    NominalCommand,
    SeenObstacles,
    ClusterAvoidance,
    ClusterEscape,
    ClusterCommand,
    ControlStatus,
    PilotInput,
    ClusterPlan,
    SensedSpace,
    ClusterMap
)]
pub struct Cluster {
    /// Its definition: the paper's pair, a triangle or a rigid formation.
    pub kind: ClusterKind,
    /// Its robots, robot 1 first, as many as its kind has.
    pub robots: Vec<Entity>,
    /// The reference to track.
    pub reference: ClusterReference,
}

/// Marks a robot as one of a cluster's: the cluster's entity. Its cluster does not avoid
/// it; every other cluster does.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Reflect)]
#[reflect(Component)]
pub struct ClusterMember(pub Entity);

/// A path a robot in no cluster drives on its own, at its own speed (a moving obstacle for
/// the clusters): [`drive_robot_paths`] steers it, from its true pose, to each point in
/// turn.
#[derive(Component, Debug, Clone, PartialEq, Reflect)]
#[reflect(Component)]
pub struct RobotPath {
    /// The points it drives to in turn, (x, y), m.
    pub waypoints: Vec<[f64; 2]>,
    /// Its speed, m/s.
    pub speed_m_s: f64,
    /// Whether it starts again from the first point after the last (else it stops).
    pub looped: bool,
    /// The point it drives to now.
    pub next: usize,
}

/// A robot's measured pose.
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[reflect(opaque, Clone, Debug, PartialEq)]
pub struct MeasuredPose {
    /// Position, world frame, m.
    pub position_m: Point2<f64>,
    /// Heading, rad, counter-clockwise from +x.
    pub heading_rad: f64,
    /// The covariance of (x, y, heading), in m², m rad and rad², when a filter estimated
    /// the pose ([`PoseEstimator::Ekf`]); `None` for raw readings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<Matrix3<f64>>,
}

/// The cluster state as the controller knows it.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ClusterEstimate {
    /// Each robot's measured pose, `None` while its sensors have nothing (fresh) to give.
    pub robots: Vec<Option<MeasuredPose>>,
    /// C from the measured poses by forward kinematics, when every one is known.
    pub pose: Option<ClusterVector>,
}

/// A cluster as the systems after the step read it (the metrics, the non-finite guard, a
/// recorder): its entity, name, definition, estimate and what its controller holds.
#[derive(QueryData)]
pub struct ClusterRead {
    /// The cluster's entity.
    pub entity: Entity,
    /// Its name, if it has one.
    pub name: Option<&'static Name>,
    /// Its definition.
    pub cluster: &'static Cluster,
    /// The controller's estimate.
    pub estimate: &'static ClusterEstimate,
    /// When the controller runs.
    pub clock: &'static ControllerClock,
    /// C_des and C_dot_des.
    pub desired: &'static ClusterDesired,
    /// The nominal law's output.
    pub nominal: &'static NominalCommand,
    /// The avoidance's output.
    pub avoidance: &'static ClusterAvoidance,
    /// The escape.
    pub escape: &'static ClusterEscape,
    /// The total command.
    pub command: &'static ClusterCommand,
    /// Why the controller did what it did.
    pub status: &'static ControlStatus,
    /// A `Goal` mission's plan.
    pub plan: &'static ClusterPlan,
}

/// Marks a cluster whose nominal control law is the app's own: the built-in P law leaves
/// its [`NominalCommand`] alone, and the app's system in [`ControlSystems::Law`] writes
/// it when [`ControllerClock::due`]; the avoidance law, the scaling to the wheels and the
/// inverse Jacobian still apply.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
#[reflect(Component)]
pub struct CustomControlLaw;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sticks_map_to_cluster_rates_at_their_settings() {
        let settings = PilotSettings::for_cluster(0.2, 0.6);
        assert!((settings.speed_m_s - 0.15).abs() < 1e-12);
        assert!((settings.turn_rate_rad_s - 0.75).abs() < 1e-12);
        let sticks = PilotSticks {
            right: 1.0,
            up: -0.5,
            turn_clockwise: 3.0,
            grow: -1.0,
        };
        let at = ClusterVector::from(vec![0.0, 0.0, 0.2, 0.0, 0.0, 0.0]);
        let rates = settings.rates(&ClusterKind::Pair, &at, &sticks);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(
            close(rates[0], 0.15) && close(rates[1], -0.075),
            "{rates:?}"
        );
        assert!(close(rates[3], 0.75), "deflection clamped to 1: {rates:?}");
        assert!(close(rates[2], -0.015), "{rates:?}");
        assert_eq!((rates[4], rates[5]), (0.0, 0.0));
        // A triangle grows both sides from robot 1; beta is left alone.
        let tri = ClusterVector::from(vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        let rates = settings.rates(&ClusterKind::Triangle, &tri, &sticks);
        assert!(
            close(rates[6], -0.015) && close(rates[7], -0.015) && rates[8] == 0.0,
            "{rates:?}"
        );
        assert!(close(rates[2], 0.75), "{rates:?}");
    }
}
