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
//!
//! Every problem is a [`SpecError`] with the [`FieldPath`] of the field at fault. Code that
//! builds specs gets these directly; [`super::parse_scene`] adds the file, line and column
//! of each path.

mod cluster;
mod controller;
mod expectations;
mod obstacles;
mod robots;
mod sensing;
mod world;

pub(crate) use cluster::check_mission;
pub(crate) use controller::check_controller;
pub(crate) use obstacles::obstacle_outline;
pub(crate) use robots::check_robot_list;
pub(crate) use sensing::check_sensing;

use std::fmt;

use super::locate::{FieldPath, locate};
use super::schema::SceneFile;
use super::{Scene, SceneError, SceneErrors};
use crate::math::MathResult;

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

/// Every problem found in a spec; a spec with any is never spawned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecErrors(pub Vec<SpecError>);

impl fmt::Display for SpecErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        super::write_error_list(f, &self.0)
    }
}

impl std::error::Error for SpecErrors {}

impl SpecErrors {
    /// The errors located in the scene file `source`, named `origin` in messages.
    pub fn located(self, source: &str, origin: &str) -> SceneErrors {
        SceneErrors(
            self.0
                .into_iter()
                .map(|e| {
                    let (line, column) = locate(source, &e.path);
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

    /// Fails unless `value` is finite and above zero (or at least zero).
    pub(crate) fn positive(&mut self, path: &FieldPath, value: f64, allow_zero: bool) {
        let ok = value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0));
        if !ok {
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

/// Checks `file` completely, section by section, and converts it, or returns every
/// problem found.
pub(crate) fn check_scene(file: SceneFile, origin: &str) -> Result<Scene, SpecErrors> {
    let mut c = Checker::default();
    let floor = world::check_world(&mut c, &file);
    let (obstacles, obstacle_colliders) =
        obstacles::check_obstacles(&mut c, &file.world, &file.obstacles);
    let robots = robots::check_scene_robots(&mut c, &file, &obstacle_colliders);
    let cluster_robots = cluster::cluster_robot_indices(&mut c, &file, &robots);
    let sensing = sensing::check_sensing(
        &mut c,
        &root().field("sensing"),
        &file.sensing,
        (file.world.min, file.world.max),
    );
    let controller = controller::check_controller(
        &mut c,
        &root().field("controller"),
        &file.controller,
        Some(file.physics_rate_hz),
        &root().field("avoidance"),
        &file.avoidance,
        sensing.obstacles,
    );
    let reference = cluster_robots.map(|indices| {
        cluster::check_mission(
            &mut c,
            &root().field("cluster").field("mission"),
            &file.cluster.mission,
            indices.map(|i| &robots[i]),
            Some(&file.world),
        )
    });
    expectations::check_expectations(&mut c, &file.expectations);
    let (Some(cluster_robots), Some(reference)) = (cluster_robots, reference) else {
        return Err(SpecErrors(c.errors));
    };
    let plan = super::ClusterPlan {
        name: "cluster".into(),
        robots: cluster_robots.map(|i| robots[i].clone()),
        reference,
        controller,
        sensing,
    };
    c.finish(Scene {
        origin: origin.to_string(),
        floor,
        robots,
        obstacles,
        cluster_robots,
        cluster: plan,
        file,
    })
}
