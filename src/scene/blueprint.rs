//! Clusters and obstacles described in code, checked by the rules scene files are checked
//! by, and spawned with one call.

use bevy::prelude::*;

use super::check::{self, Checker, obstacle_outline};
use super::schema::{
    AvoidanceSpec, ClusterKindSpec, ControllerSpec, MissionSpec, ObstacleSpec, RobotSpec,
    SafetySpec, SensingSpec,
};
use super::spawn::{ClusterEntities, obstacle_bundle, spawn_cluster_as};
use super::{ClusterPlan, FieldPath, SceneObstacle, SpecErrors};
use crate::math::{ClusterSpacePose, inverse_kinematics};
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
///     ..ClusterBlueprint::placed(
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
    /// Its avoidance law.
    pub avoidance: AvoidanceSpec,
    /// How it senses its robots and the obstacles.
    pub sensing: SensingSpec,
    /// The robot-level safety layer (`None`: none).
    pub safety: Option<SafetySpec>,
}

impl Default for ClusterBlueprint {
    /// Two omnibots 0.5 m apart, abreast about the origin (robot 1 at +y), facing +x,
    /// following a pilot ([`MissionSpec::Pilot`]), with the default controller, no
    /// avoidance and ground-truth sensing.
    fn default() -> Self {
        Self::placed(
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
    /// A piloted cluster called `name` of two `chassis` robots placed at the cluster pose
    /// `start` (robot 1 is `name`1, robot 2 `name`2; their headings come from phi), with
    /// the default controller, no avoidance and ground-truth sensing.
    pub fn placed(name: &str, chassis: &str, start: ClusterSpacePose) -> Self {
        let r = inverse_kinematics(&start).unwrap_or_default();
        let [h1, h2] = r.headings_rad();
        Self {
            name: name.into(),
            kind: ClusterKindSpec::Pair,
            robots: vec![
                RobotSpec::new(&format!("{name}1"), chassis, (r.x1, r.y1), h1.to_degrees()),
                RobotSpec::new(&format!("{name}2"), chassis, (r.x2, r.y2), h2.to_degrees()),
            ],
            mission: MissionSpec::Pilot,
            controller: ControllerSpec::default(),
            avoidance: AvoidanceSpec::default(),
            sensing: SensingSpec::default(),
            safety: None,
        }
    }

    /// Checks the blueprint by the scene files' rules, with paths from the blueprint's
    /// fields, and returns the cluster ready to spawn. The overhead tracker and the GPS
    /// error all receivers share are the world's: the `OverheadTracker` and
    /// `GpsCommonError` resources, which an app sets as it likes.
    pub fn check(&self) -> Result<ClusterPlan, SpecErrors> {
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
        let controller = check::check_controller(
            &mut c,
            &root.field("controller"),
            &self.controller,
            &kind,
            None,
            &root.field("avoidance"),
            &self.avoidance,
            sensing.obstacles,
            (&root.field("safety"), self.safety.as_ref()),
        );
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
        c.finish(ClusterPlan {
            name: self.name.clone(),
            kind,
            robots,
            reference,
            controller,
            sensing,
        })
    }
}

/// Checks an obstacle described in code (shape and gain; paths from its fields).
pub fn check_obstacle(spec: &ObstacleSpec) -> Result<SceneObstacle, SpecErrors> {
    let mut c = Checker::default();
    let root = FieldPath::default();
    if let Some(gain) = spec.gain {
        c.positive(&root.field("gain"), gain, true);
    }
    match obstacle_outline(spec) {
        Ok(outline) => c.finish(SceneObstacle {
            name: spec.name.clone(),
            outline,
            gain: spec.gain,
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
    /// controller, the metrics and the viewer look for). Returns the cluster's entity, or
    /// every problem; nothing is spawned then.
    fn spawn_cluster(&mut self, blueprint: &ClusterBlueprint) -> Result<Entity, SpecErrors>;

    /// Checks `spec` and, if it passes, spawns the obstacle: its outline for the
    /// avoidance law, a fixed Rapier body and collider, and a target of the overhead
    /// tracker. Returns its entity, or every problem.
    fn spawn_obstacle(&mut self, spec: &ObstacleSpec) -> Result<Entity, SpecErrors>;
}

impl SpawnClusterExt for Commands<'_, '_> {
    fn spawn_cluster(&mut self, blueprint: &ClusterBlueprint) -> Result<Entity, SpecErrors> {
        let plan = blueprint.check()?;
        let cluster = self.spawn_empty().id();
        self.queue(move |world: &mut World| {
            let _: ClusterEntities = spawn_cluster_as(world, &plan, cluster);
        });
        Ok(cluster)
    }

    fn spawn_obstacle(&mut self, spec: &ObstacleSpec) -> Result<Entity, SpecErrors> {
        let obstacle = check_obstacle(spec)?;
        let name = obstacle.name.clone().unwrap_or_else(|| "obstacle".into());
        Ok(self
            .spawn((obstacle_bundle(&obstacle, name), VisionTarget::Obstacle))
            .id())
    }
}
