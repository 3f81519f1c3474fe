//! Semantic checks, section by section, of scenes and of clusters built in code, and their
//! conversion into the simulator's types.
//!
//! | section | checks |
//! |---|---|
//! | `world` | duration, physics rate, the world rectangle, floor friction |
//! | `obstacles` | shapes (positive sizes, convex polygons, walls of some length), inside the world, own gains |
//! | `robots` | names, chassis presets and overrides, finite poses, inside the world, not overlapping obstacles or each other |
//! | `cluster` | two different robots, the mission (shape, waypoints inside the world) |
//! | `controller` | rate, gains, limits, point offset; the avoidance law |
//! | `sensing` | sonar, tracker, GPS and compass settings |
//! | `expectations` | limits that are numbers of the right sign |
//! | `faults` | windows that start at 0 or later and end after they start; robots, wheels, sensors and clusters that exist; shoves that push, not launch; appearing obstacles inside the world |
//!
//! A parameter set the controller runs (the avoidance law, its method, the escape, the
//! safety layer's barrier) checks its own rules once, in the model (`check`, which gives
//! each problem's field path inside the set); the scene adds the path of the set and its
//! rules across sections (an escape needs the law on and the cluster-level method).
//!
//! Every problem is a [`SpecError`] with the [`FieldPath`] of the field at fault. Code that
//! builds specs gets these directly; [`super::parse_scene`] adds the file, line and column
//! of each path.

mod cluster;
mod controller;
mod expectations;
mod faults;
mod obstacles;
mod robots;
mod sensing;
mod world;

pub use faults::{MAX_SHOVE_SPEED_CHANGE_M_S, MAX_SHOVE_YAW_RATE_CHANGE_RAD_S};
pub use world::{MAX_DURATION_S, MAX_PHYSICS_RATE_HZ};

pub(crate) use cluster::{check_kind, check_mission};
pub(crate) use controller::{ControlSections, check_controller};
pub use obstacles::obstacle_outline;
pub(crate) use robots::check_robot_list;
pub(crate) use sensing::check_sensing;

use std::fmt;

use super::locate::{FieldPath, SourceLocator};
use super::schema::SceneFile;
use super::{Scene, SceneError, SceneErrors, SceneRobot};
use crate::math::{MathResult, ParamError};

/// One problem with a spec: the field at fault, what is wrong and how to fix it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecError {
    /// The field, like `robots[1].pose.x`.
    pub path: FieldPath,
    /// What is wrong.
    pub message: String,
    /// What is allowed, or how to fix it.
    pub help: String,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)?;
        if !self.help.is_empty() {
            write!(f, "\n  help: {}", self.help)?;
        }
        Ok(())
    }
}

/// Every problem found in a spec; a spec with any is never spawned. Its `Debug` is its
/// `Display`, one message with its field path a line, so that an `unwrap()` prints what
/// to fix.
#[derive(Clone, PartialEq, Eq)]
pub struct SpecErrors(pub Vec<SpecError>);

impl fmt::Display for SpecErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        super::write_error_list(f, &self.0)
    }
}

impl fmt::Debug for SpecErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl std::error::Error for SpecErrors {}

impl SpecErrors {
    /// The errors located in the scene file `source`, named `origin` in messages.
    pub fn located(self, source: &str, origin: &str) -> SceneErrors {
        let mut locator = SourceLocator::new(source);
        SceneErrors(
            self.0
                .into_iter()
                .map(|e| {
                    let (line, column) = locator.locate(&e.path);
                    SceneError {
                        file: origin.to_string(),
                        line,
                        column,
                        field: e.path.to_string(),
                        message: e.message,
                        help: e.help,
                    }
                })
                .collect(),
        )
    }
}

/// Collects the problems of a spec while it is checked.
#[derive(Debug, Default)]
pub(crate) struct Checker {
    errors: Vec<SpecError>,
}

impl Checker {
    pub(crate) fn fail(
        &mut self,
        path: &FieldPath,
        message: impl Into<String>,
        help: impl Into<String>,
    ) {
        self.errors.push(SpecError {
            path: path.clone(),
            message: message.into(),
            help: help.into(),
        });
    }

    /// Fails unless `value` is finite and above zero (or at least zero); the value when
    /// it passes.
    pub(crate) fn positive(
        &mut self,
        path: &FieldPath,
        value: f64,
        allow_zero: bool,
    ) -> Option<f64> {
        let ok = value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0));
        if ok {
            Some(value)
        } else {
            let allowed = if allow_zero {
                "a number >= 0"
            } else {
                "a number > 0"
            };
            self.fail(
                path,
                format!("{value} is not allowed"),
                format!("use {allowed}"),
            );
            None
        }
    }

    /// Reports each problem a parameter set's own check found, at its field under `path`.
    pub(crate) fn params(&mut self, path: &FieldPath, errors: Vec<ParamError>) {
        for e in errors {
            let at = e.field.iter().fold(path.clone(), |p, f| p.field(f));
            self.fail(&at, e.error.to_string(), e.fix);
        }
    }

    /// Reports a failed model check (chassis, sensor) at `path`.
    pub(crate) fn model(&mut self, path: &FieldPath, result: MathResult<()>, help: &str) {
        if let Err(e) = result {
            self.fail(path, e.to_string(), help);
        }
    }

    /// Every problem found so far.
    pub(crate) fn into_errors(self) -> SpecErrors {
        SpecErrors(self.errors)
    }

    /// `value` if nothing failed, else every problem.
    pub(crate) fn finish<T>(self, value: T) -> Result<T, SpecErrors> {
        if self.errors.is_empty() {
            Ok(value)
        } else {
            Err(SpecErrors(self.errors))
        }
    }
}

/// The path of a field at the scene's top level.
pub(crate) fn root() -> FieldPath {
    FieldPath::default()
}

/// Reports each top-level field of the one-cluster form of earlier files, with where it
/// now goes.
fn refuse_the_one_cluster_form(c: &mut Checker, file: &SceneFile) {
    for (field, present) in [
        ("cluster", file.cluster.is_some()),
        ("controller", file.controller.is_some()),
        ("avoidance", file.avoidance.is_some()),
        ("sensing", file.sensing.is_some()),
    ] {
        if present {
            c.fail(
                &root().field(field),
                format!("`{field}` at the top level is the one-cluster form of earlier files"),
                "list the clusters instead: clusters: [(robots: [\"a\", \"b\"], mission: ..., \
                 controller: ..., avoidance: ..., sensing: ...)], with the tracker's settings \
                 in `tracker` and the shared GPS error in `gps_bias` (scenes/README.md, \
                 \"Clusters\")",
            );
        }
    }
}

/// Refuses a path of its own on any robot of the cluster at `path` (`indices` into
/// `robots`): a cluster's robots follow the cluster.
fn refuse_paths_in_a_cluster(
    c: &mut Checker,
    path: &FieldPath,
    indices: &[usize],
    robots: &[SceneRobot],
) {
    for (j, &i) in indices.iter().enumerate() {
        if robots[i].path.is_some() {
            c.fail(
                &path.field("robots").index(j),
                format!("robot {:?} has a path of its own", robots[i].name),
                "a cluster's robots follow the cluster; give paths to robots in no cluster",
            );
        }
    }
}

/// Checks `file` completely, section by section, and converts it, or returns every
/// problem found.
pub(crate) fn check_scene(file: SceneFile, origin: &str) -> Result<Scene, SpecErrors> {
    let mut c = Checker::default();
    refuse_the_one_cluster_form(&mut c, &file);
    let floor = world::check_world(&mut c, &file);
    let (obstacles, obstacle_colliders) =
        obstacles::check_obstacles(&mut c, &file.world, &file.obstacles);
    let robots = robots::check_scene_robots(&mut c, &file, &obstacle_colliders);
    if file.clusters.is_empty() {
        c.fail(
            &root().field("clusters"),
            "the scene has no cluster",
            "list at least one: clusters: [(robots: [\"a\", \"b\"], mission: ..., controller: ...)]",
        );
    }
    let mut clusters = Vec::new();
    let mut cluster_robots = Vec::new();
    let mut taken = Vec::new();
    for (k, spec) in file.clusters.iter().enumerate() {
        let path = root().field("clusters").index(k);
        let Some(kind) = cluster::check_kind(&mut c, &path.field("kind"), &spec.kind) else {
            continue;
        };
        let indices = cluster::cluster_robot_indices(
            &mut c,
            &path,
            spec,
            kind.robot_count(),
            &robots,
            &taken,
        );
        let sensing = sensing::check_sensing(&mut c, &path.field("sensing"), &spec.sensing);
        let sections = controller::ControlSections {
            controller: &spec.controller,
            avoidance: spec.avoidance.as_ref(),
            method: &spec.method,
            escape: spec.escape.as_ref(),
            safety: spec.safety.as_ref(),
        };
        let controller = controller::check_controller(
            &mut c,
            &path,
            &sections,
            &kind,
            Some(file.physics_rate_hz),
        );
        let Some(indices) = indices else {
            continue;
        };
        refuse_paths_in_a_cluster(&mut c, &path, &indices, &robots);
        taken.extend(indices.iter().copied());
        let members: Vec<&SceneRobot> = indices.iter().map(|&i| &robots[i]).collect();
        let reference = cluster::check_mission(
            &mut c,
            &path.field("mission"),
            &spec.mission,
            &kind,
            &spec.kind,
            &members,
            Some(&file.world),
        );
        clusters.push(super::SceneCluster {
            name: spec.name_at(k),
            kind,
            robots: indices.iter().map(|&i| robots[i].clone()).collect(),
            reference,
            controller,
            sensing,
            map: file.world.map,
        });
        cluster_robots.push(indices);
    }
    world::check_maps(&mut c, &file.world, &clusters);
    let uses_vision = clusters.iter().any(|p| {
        p.sensing.robots == crate::control::PoseSensing::Vision
            || p.sensing.obstacles == crate::control::ObstacleSensing::Vision
    });
    let uses_gps = clusters.iter().any(|p| p.sensing.gps_compass.is_some());
    let tracker = sensing::check_tracker(
        &mut c,
        &root().field("tracker"),
        &file.tracker,
        (file.world.min, file.world.max),
        uses_vision,
    );
    let gps_common =
        sensing::check_gps_bias(&mut c, &root().field("gps_bias"), &file.gps_bias, uses_gps);
    let has_pair = clusters
        .iter()
        .any(|p| p.kind == crate::math::ClusterKind::Pair);
    expectations::check_expectations(&mut c, &file.expectations, has_pair);
    let faults = faults::check_faults(
        &mut c,
        &file.faults,
        &faults::FaultContext {
            world: &file.world,
            robots: &robots,
            clusters: &clusters,
            cluster_robots: &cluster_robots,
            tracks_every_robot: clusters
                .iter()
                .any(|p| p.sensing.obstacles == crate::control::ObstacleSensing::Vision),
        },
    );
    c.finish(Scene {
        faults,
        origin: origin.to_string(),
        floor,
        robots,
        obstacles,
        clusters,
        cluster_robots,
        tracker,
        gps_common,
        file,
    })
}
