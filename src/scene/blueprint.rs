//! Clusters and obstacles described in code, checked by the rules scene files are checked
//! by, and spawned with one call.

use bevy::prelude::*;
use nalgebra::Point2;

use super::check::{self, Checker, obstacle_outline};
use super::schema::{
    ClusterKindSpec, ControllerSpec, MissionSpec, ObstacleSpec, RobotSpec, SensingSpec,
};
use super::spawn::{ClusterEntities, spawn_cluster_into};
use super::{FieldPath, SceneCluster, SpecErrors};
use crate::control::{AvoidanceLaw, AvoidanceMethod, Escape, PlacedObstacle, SafetyLayer};
use crate::math::{ClusterSpacePose, OccupancyParams, RobotPose, inverse_kinematics};
use crate::sensors::VisionTarget;

/// A cluster described in code: its kind, robots, mission, controller, avoidance law
/// and sensing, in the types of the scene files (`scenes/README.md` documents every
/// field). [`ClusterBlueprint::check`] applies the scene files' rules and reports every
/// problem with its field path (`robots[1].pose.x`, `controller.rate_hz`, ...).
///
/// ```
/// use clusterspace::math::ClusterSpacePose;
/// use clusterspace::scene::{ClusterBlueprint, MissionSpec};
///
/// // Two omnibots 0.6 m apart, abreast about (1, 2), driving along +x at 5 cm/s.
/// let pair = ClusterBlueprint {
///     mission: MissionSpec::Velocity {
///         centroid_velocity_m_s: (0.05, 0.0),
///         d_m: Some(0.3),
///         scale: None,
///         theta_c_deg: 0.0,
///         phi1_deg: 0.0,
///         phi2_deg: 0.0,
///         phi_deg: None,
///     },
///     ..ClusterBlueprint::pair(
///         "pair",
///         "omnibot",
///         ClusterSpacePose { xc: 1.0, yc: 2.0, d: 0.3, ..Default::default() },
///     )
/// };
/// let plan = pair.check().unwrap();
/// assert_eq!(plan.robots[0].position_m, (1.0, 2.3));
///
/// let mut broken = pair.clone();
/// broken.robots[1].pose.x = f64::NAN;
/// let errors = broken.check().unwrap_err();
/// assert_eq!(errors.0[0].path.to_string(), "robots[1].pose.x");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterBlueprint {
    /// The cluster's name (its entity's `Name`, and its entry in the report).
    pub name: String,
    /// Its definition: the paper's pair, a triangle or a rigid formation.
    pub kind: ClusterKindSpec,
    /// Its robots, robot 1 first, as many as its kind has.
    pub robots: Vec<RobotSpec>,
    /// What it does.
    pub mission: MissionSpec,
    /// Its cluster-space controller.
    pub controller: ControllerSpec,
    /// Its avoidance law (`None`: off).
    pub avoidance: Option<AvoidanceLaw>,
    /// How it avoids while it has a law.
    pub method: AvoidanceMethod,
    /// Its local-minimum escape, for the cluster-level law (`None`: none).
    pub escape: Option<Escape>,
    /// How it senses its robots and the obstacles.
    pub sensing: SensingSpec,
    /// The robot-level safety layer (`None`: none).
    pub safety: Option<SafetyLayer>,
}

impl Default for ClusterBlueprint {
    /// [`ClusterBlueprint::pair`]: two omnibots 0.5 m apart, abreast about the origin
    /// (robot 1 at +y), facing +x, following a pilot ([`MissionSpec::Pilot`]), with a
    /// pair's default controller and avoidance law and ground-truth sensing.
    fn default() -> Self {
        Self::pair(
            "cluster",
            "omnibot",
            ClusterSpacePose {
                d: 0.25,
                ..Default::default()
            },
        )
    }
}

impl ClusterBlueprint {
    /// A piloted pair called `name` of two `chassis` robots placed at the cluster pose
    /// `start` (robot 1 is `name`1, robot 2 `name`2; their headings come from phi), with
    /// the pair's controller ([`ControllerSpec::for_kind`]), the avoidance law blueprints
    /// start with ([`AvoidanceLaw::default`]) and ground-truth sensing.
    pub fn pair(name: &str, chassis: &str, start: ClusterSpacePose) -> Self {
        let r = inverse_kinematics(&start).unwrap_or_default();
        let [h1, h2] = r.headings_rad();
        Self::with_robots(
            name,
            chassis,
            ClusterKindSpec::Pair,
            &[
                RobotPose::from_heading(r.x1, r.y1, h1),
                RobotPose::from_heading(r.x2, r.y2, h2),
            ],
        )
    }

    /// A piloted triangle called `name` of three `chassis` robots: sides `p_m` (robot 1 to
    /// 2) and `q_m` (robot 1 to 3), m, and the angle `beta_deg` between them at robot 1,
    /// its centroid at `centroid_m`, heading `theta_c_deg` (from +y, clockwise), every
    /// robot's relative yaw 0; the triangle's controller and the blueprints' avoidance law.
    /// A triangle that cannot be placed is refused with the `kind` field at fault.
    ///
    /// ```
    /// use clusterspace::scene::{ClusterBlueprint, MissionSpec};
    ///
    /// let mut triangle =
    ///     ClusterBlueprint::triangle("tri", "omnibot", (0.8, 0.8, 60.0), (1.0, 2.0), 90.0).unwrap();
    /// triangle.mission = MissionSpec::velocity((0.1, 0.0), 90.0);
    /// let plan = triangle.check().unwrap();
    /// // Robot 1 leads, 2/3 of the median ahead of the centroid along +x.
    /// assert!((plan.robots[0].position_m.0 - (1.0 + 0.8 * 3f64.sqrt() / 3.0)).abs() < 1e-9);
    /// assert!(ClusterBlueprint::triangle("flat", "omnibot", (0.8, 0.8, 180.0), (0.0, 0.0), 0.0).is_err());
    /// ```
    pub fn triangle(
        name: &str,
        chassis: &str,
        (p_m, q_m, beta_deg): (f64, f64, f64),
        centroid_m: (f64, f64),
        theta_c_deg: f64,
    ) -> Result<Self, SpecErrors> {
        let spec = ClusterKindSpec::Triangle { p_m, q_m, beta_deg };
        Self::placed_by_kind(
            name,
            chassis,
            spec,
            centroid_m,
            theta_c_deg,
            &[p_m, q_m, beta_deg.to_radians()],
        )
    }

    /// A piloted rigid formation called `name` of one `chassis` robot per offset of
    /// `offsets_m` ((x, y) in the cluster frame at scale 1, m, robot 1 first), its centroid
    /// at `centroid_m`, heading `theta_c_deg`, every relative yaw 0; the formation's
    /// controller and the blueprints' avoidance law. Offsets that make no formation are
    /// refused with the `kind` field at fault.
    pub fn formation(
        name: &str,
        chassis: &str,
        offsets_m: &[(f64, f64)],
        centroid_m: (f64, f64),
        theta_c_deg: f64,
    ) -> Result<Self, SpecErrors> {
        let spec = ClusterKindSpec::Rigid {
            offsets_m: offsets_m.to_vec(),
        };
        Self::placed_by_kind(name, chassis, spec, centroid_m, theta_c_deg, &[1.0])
    }

    /// The robots of a `spec` cluster where its kind's inverse kinematics puts them for
    /// the centroid, heading and `shape` given, relative yaws 0.
    fn placed_by_kind(
        name: &str,
        chassis: &str,
        spec: ClusterKindSpec,
        centroid_m: (f64, f64),
        theta_c_deg: f64,
        shape: &[f64],
    ) -> Result<Self, SpecErrors> {
        let mut c = Checker::default();
        let Some(kind) = check::check_kind(&mut c, &FieldPath::default().field("kind"), &spec)
        else {
            return Err(c.into_errors());
        };
        let placed = kind
            .state(
                Point2::new(centroid_m.0, centroid_m.1),
                theta_c_deg.to_radians(),
                &vec![0.0; kind.robot_count()],
                shape,
            )
            .and_then(|state| kind.inverse_kinematics(&state));
        match placed {
            Ok(robots) => Ok(Self::with_robots(name, chassis, spec, &robots)),
            Err(e) => {
                c.fail(
                    &FieldPath::default().field("kind"),
                    e.to_string(),
                    "give a shape whose robots can be placed",
                );
                Err(c.into_errors())
            }
        }
    }

    /// A piloted cluster of `kind` whose robots `name`1, `name`2, ... stand at `robots`,
    /// with the kind's controller, the blueprints' avoidance law and ground truth.
    fn with_robots(name: &str, chassis: &str, kind: ClusterKindSpec, robots: &[RobotPose]) -> Self {
        Self {
            name: name.into(),
            robots: robots
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    RobotSpec::new(
                        &format!("{name}{}", i + 1),
                        chassis,
                        (r.position_m.x, r.position_m.y),
                        r.heading_rad().to_degrees(),
                    )
                })
                .collect(),
            mission: MissionSpec::Pilot,
            controller: ControllerSpec::for_kind(&kind),
            avoidance: Some(AvoidanceLaw::default()),
            method: AvoidanceMethod::ClusterLaw,
            escape: None,
            sensing: SensingSpec::default(),
            safety: None,
            kind,
        }
    }

    /// Checks the blueprint by the scene files' rules, with paths from the blueprint's
    /// fields, and returns the cluster ready to spawn. The overhead tracker and the GPS
    /// error all receivers share are the world's: the `OverheadTracker` and
    /// `GpsCommonError` resources, which an app sets as it likes.
    pub fn check(&self) -> Result<SceneCluster, SpecErrors> {
        let mut c = Checker::default();
        let root = FieldPath::default();
        if self.name.is_empty() {
            c.fail(
                &root.field("name"),
                "empty cluster name",
                "give the cluster a name",
            );
        }
        let robots = check::check_robot_list(&mut c, &self.robots, None, &[]);
        for (i, robot) in self.robots.iter().enumerate() {
            if robot.path.is_some() {
                c.fail(
                    &root.field("robots").index(i).field("path"),
                    "a cluster's robot has a path of its own",
                    "a cluster's robots follow the cluster; leave `path` out",
                );
            }
        }
        let kind = check::check_kind(&mut c, &root.field("kind"), &self.kind);
        if let Some(kind) = &kind
            && self.robots.len() != kind.robot_count()
        {
            c.fail(
                &root.field("robots"),
                format!(
                    "a {} cluster has {} robots, the blueprint {}",
                    kind.name(),
                    kind.robot_count(),
                    self.robots.len()
                ),
                "give one robot spec per robot of the kind",
            );
        }
        let sensing = check::check_sensing(&mut c, &root.field("sensing"), &self.sensing);
        let Some(kind) = kind else {
            return Err(c.into_errors());
        };
        let sections = check::ControlSections {
            controller: &self.controller,
            avoidance: self.avoidance.as_ref(),
            method: &self.method,
            escape: self.escape.as_ref(),
            safety: self.safety.as_ref(),
        };
        let controller = check::check_controller(&mut c, &root, &sections, &kind, None);
        // An invalid robot has been reported; the mission needs them all.
        if robots.len() != self.robots.len() || robots.len() != kind.robot_count() {
            return Err(c.into_errors());
        }
        let members: Vec<_> = robots.iter().collect();
        let reference = check::check_mission(
            &mut c,
            &root.field("mission"),
            &self.mission,
            &kind,
            &self.kind,
            &members,
            None,
        );
        c.finish(SceneCluster {
            name: self.name.clone(),
            kind,
            robots,
            reference,
            controller,
            sensing,
            map: OccupancyParams::default(),
        })
    }
}

/// Checks an obstacle described in code (shape and gain; paths from its fields).
pub fn check_obstacle(spec: &ObstacleSpec) -> Result<PlacedObstacle, SpecErrors> {
    let mut c = Checker::default();
    let root = FieldPath::default();
    if let Some(gain) = spec.gain {
        c.positive(&root.field("gain"), gain, true);
    }
    match obstacle_outline(spec) {
        Ok(outline) => c.finish(PlacedObstacle {
            name: spec.name.clone(),
            outline,
            gain: spec.gain,
            mapped: spec.mapped,
        }),
        Err((field, message, help)) => {
            c.fail(&root.field("shape").field(field), message, help);
            Err(c.into_errors())
        }
    }
}

/// Spawning clusters and obstacles described in code through [`Commands`].
pub trait SpawnClusterExt {
    /// Checks `blueprint` and, if it passes, spawns the cluster and its robots with
    /// their sensors (robots then carry `Chassis`, the cluster `Cluster`: what the
    /// controller, the metrics and the viewer look for). Returns the cluster's and its
    /// robots' entities (as `HeadlessSim::spawn_cluster` does), or every
    /// problem; nothing is spawned then.
    fn spawn_cluster(
        &mut self,
        blueprint: &ClusterBlueprint,
    ) -> Result<ClusterEntities, SpecErrors>;

    /// Checks `spec` and, if it passes, spawns the obstacle: its outline for the
    /// avoidance law, a fixed Rapier body and collider, and a target of the overhead
    /// tracker. Returns its entity, or every problem.
    fn spawn_obstacle(&mut self, spec: &ObstacleSpec) -> Result<Entity, SpecErrors>;
}

impl SpawnClusterExt for Commands<'_, '_> {
    fn spawn_cluster(
        &mut self,
        blueprint: &ClusterBlueprint,
    ) -> Result<ClusterEntities, SpecErrors> {
        let plan = blueprint.check()?;
        let cluster = self.spawn_empty().id();
        let robots = plan
            .robots
            .iter()
            .map(|_| self.spawn_empty().id())
            .collect();
        let entities = ClusterEntities { cluster, robots };
        let reserved = entities.clone();
        self.queue(move |world: &mut World| spawn_cluster_into(world, &plan, &reserved));
        Ok(entities)
    }

    fn spawn_obstacle(&mut self, spec: &ObstacleSpec) -> Result<Entity, SpecErrors> {
        let obstacle = check_obstacle(spec)?;
        Ok(self
            .spawn((obstacle.bundle("obstacle"), VisionTarget::Obstacle))
            .id())
    }
}
