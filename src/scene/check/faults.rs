//! The faults section: windows, the robots, wheels, sensors and clusters they name.

use bevy::math::Vec2;

use super::obstacles::obstacle_outline;
use super::world::inside_world;
use super::{Checker, root};
use crate::control::PlacedObstacle;
use crate::faults::{Fault, FaultAction};
use crate::scene::FieldPath;
use crate::scene::schema::{FaultKindSpec, FaultSpec, ObstacleSpec, WorldSpec};
use crate::scene::{SceneCluster, SceneRobot};
use crate::sensors::{FaultSensor, SensorHealth};

/// Largest speed change a shove may give a robot, m/s: a push, not a launch.
pub const MAX_SHOVE_SPEED_CHANGE_M_S: f64 = 50.0;

/// Largest yaw rate change a shove may give a robot, rad/s.
pub const MAX_SHOVE_YAW_RATE_CHANGE_RAD_S: f64 = 100.0;

/// What the faults section needs of the rest of a checked scene.
pub(super) struct FaultContext<'a> {
    /// The world rectangle.
    pub world: &'a WorldSpec,
    /// The robots, in file order.
    pub robots: &'a [SceneRobot],
    /// The clusters, in file order (those that checked).
    pub clusters: &'a [SceneCluster],
    /// Per cluster, its robots' indices into `robots`.
    pub cluster_robots: &'a [Vec<usize>],
    /// Whether the tracker follows every robot (some cluster sees obstacles by vision).
    pub tracks_every_robot: bool,
}

impl FaultContext<'_> {
    /// The cluster robot `i` belongs to.
    fn cluster_of(&self, i: usize) -> Option<&SceneCluster> {
        self.cluster_robots
            .iter()
            .position(|members| members.contains(&i))
            .map(|k| &self.clusters[k])
    }

    /// Whether robot `i` (or, with none, some robot) carries `sensor`.
    fn carries(&self, robot: Option<usize>, sensor: FaultSensor) -> bool {
        let has = |plan: &SceneCluster| match sensor {
            FaultSensor::Gps | FaultSensor::Compass => plan.sensing.gps_compass.is_some(),
            FaultSensor::Sonar => plan.sensing.sonar.is_some(),
            FaultSensor::Vision => {
                self.tracks_every_robot
                    || plan.sensing.robots == crate::control::PoseSensing::Vision
            }
        };
        match robot {
            Some(i) => self.cluster_of(i).is_some_and(has),
            None => self.clusters.iter().any(has),
        }
    }
}

fn sensor_name(sensor: FaultSensor) -> &'static str {
    match sensor {
        FaultSensor::Vision => "vision",
        FaultSensor::Gps => "GPS",
        FaultSensor::Compass => "compass",
        FaultSensor::Sonar => "sonar",
    }
}

/// Checks every fault of `specs` and returns the valid ones, naming robots and clusters
/// by their indices into the scene's lists: one line per kind, handing off to the kind's
/// own check.
pub(super) fn check_faults(
    c: &mut Checker,
    specs: &[FaultSpec],
    cx: &FaultContext<'_>,
) -> Vec<Fault<usize>> {
    let mut faults = Vec::new();
    for (k, spec) in specs.iter().enumerate() {
        let path = root().field("faults").index(k);
        let window_ok = check_window(c, &path, spec);
        let at = &path.field("kind");
        let planned = match &spec.kind {
            FaultKindSpec::DeadWheel { robot, wheel } => dead_wheel(c, at, cx, robot, *wheel),
            FaultKindSpec::WeakWheel {
                robot,
                wheel,
                torque_fraction,
            } => weak_wheel(c, at, cx, robot, *wheel, *torque_fraction),
            FaultKindSpec::Blackout { sensor, robot } => {
                sensor_fault(c, at, cx, *sensor, robot.as_deref(), SensorHealth::Blackout)
            }
            FaultKindSpec::Frozen { sensor, robot } => {
                sensor_fault(c, at, cx, *sensor, robot.as_deref(), SensorHealth::Frozen)
            }
            FaultKindSpec::Shove {
                robot,
                impulse_n_s,
                angular_impulse_n_m_s,
            } => shove(c, at, cx, robot, *impulse_n_s, *angular_impulse_n_m_s),
            FaultKindSpec::Obstacle { obstacle } => appearing_obstacle(c, at, cx, obstacle),
            FaultKindSpec::LostController { cluster } => lost_controller(c, at, cx, cluster),
        };
        if let (true, Some((label, action))) = (window_ok, planned) {
            faults.push(Fault {
                label,
                kind: spec.kind.name(),
                action,
                from_s: spec.from_s,
                until_s: spec.until_s,
                fired_at_s: None,
                ended_at_s: None,
            });
        }
    }
    faults
}

/// A checked fault: its label for reports and what it does.
type Planned = Option<(String, FaultAction<usize>)>;

/// The index of `name` among `names`, a `what` (robot, cluster) of the scene, or an error
/// at `at.what` naming them all.
fn index_by_name<'a>(
    c: &mut Checker,
    at: &FieldPath,
    what: &'static str,
    names: impl Iterator<Item = &'a str> + Clone,
    name: &str,
) -> Option<usize> {
    let found = names.clone().position(|n| n == name);
    if found.is_none() {
        let names: Vec<&str> = names.collect();
        c.fail(
            &at.field(what),
            format!("no {what} is called {name:?}"),
            format!("name one of the scene's {what}s: {names:?}"),
        );
    }
    found
}

/// The index of the robot called `name`, or an error at `at.robot` naming the robots.
fn robot_index(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    name: &str,
) -> Option<usize> {
    let names = cx.robots.iter().map(|r| r.name.as_str());
    index_by_name(c, at, "robot", names, name)
}

/// `DeadWheel`: the wheel's motor gives no torque.
fn dead_wheel(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    name: &str,
    wheel: usize,
) -> Planned {
    let i = robot_index(c, at, cx, name).and_then(|i| check_wheel(c, at, cx, i, wheel))?;
    Some((
        format!("dead wheel {wheel} of robot {name:?}"),
        FaultAction::Motor {
            robot: i,
            wheel,
            torque_fraction: 0.0,
        },
    ))
}

/// `WeakWheel`: the wheel's motor gives a share of its torque, in [0, 1].
fn weak_wheel(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    name: &str,
    wheel: usize,
    torque_fraction: f64,
) -> Planned {
    let fraction_ok = (0.0..=1.0).contains(&torque_fraction);
    if !fraction_ok {
        c.fail(
            &at.field("torque_fraction"),
            format!("torque fraction {torque_fraction} is not allowed"),
            "use a share of the motor's torque in [0, 1] (0 is a dead wheel)",
        );
    }
    let i = robot_index(c, at, cx, name)
        .and_then(|i| check_wheel(c, at, cx, i, wheel))
        .filter(|_| fraction_ok)?;
    Some((
        format!(
            "wheel {wheel} of robot {name:?} at {:.0} % of its torque",
            100.0 * torque_fraction
        ),
        FaultAction::Motor {
            robot: i,
            wheel,
            torque_fraction,
        },
    ))
}

/// `Blackout` or `Frozen` (`health`): a sensor of one robot, or of every robot (for vision,
/// the whole camera), that the robot's cluster measures with.
fn sensor_fault(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    sensor: FaultSensor,
    name: Option<&str>,
    health: SensorHealth,
) -> Planned {
    let index = match name {
        Some(name) => Some(robot_index(c, at, cx, name)?),
        None => None,
    };
    let what = sensor_name(sensor);
    if !cx.carries(index, sensor) {
        let message = name.map_or_else(
            || format!("no robot of the scene has {what} to fail"),
            |n| format!("robot {n:?} has no {what} to fail"),
        );
        c.fail(
            &at.field("sensor"),
            message,
            "name a sensor the robot's cluster measures with (its `sensing`), or a robot \
             whose cluster has it",
        );
        return None;
    }
    let on = name.map_or_else(
        || match sensor {
            FaultSensor::Vision => "the whole camera".to_string(),
            _ => "every robot".to_string(),
        },
        |n| format!("robot {n:?}"),
    );
    let state = match health {
        SensorHealth::Frozen => "frozen",
        _ => "blackout",
    };
    Some((
        format!("{what} {state} on {on}"),
        FaultAction::Sensor {
            sensor,
            robot: index,
            health,
        },
    ))
}

/// `Shove`: an impulse that changes the robot's speed by at most
/// [`MAX_SHOVE_SPEED_CHANGE_M_S`] and its yaw rate by at most
/// [`MAX_SHOVE_YAW_RATE_CHANGE_RAD_S`].
fn shove(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    name: &str,
    impulse_n_s: (f64, f64),
    angular_impulse_n_m_s: f64,
) -> Planned {
    let i = robot_index(c, at, cx, name)?;
    let body = &cx.robots[i].model.body;
    let impulse = nalgebra::Vector2::new(impulse_n_s.0, impulse_n_s.1);
    let dv = impulse.norm() / body.mass_kg;
    let dw = angular_impulse_n_m_s.abs() / body.yaw_inertia_kg_m2;
    let mut ok = true;
    if !(dv.is_finite() && dv <= MAX_SHOVE_SPEED_CHANGE_M_S) {
        c.fail(
            &at.field("impulse_n_s"),
            format!(
                "an impulse of {impulse_n_s:?} N s gives robot {name:?} ({} kg) {dv:e} m/s",
                body.mass_kg
            ),
            format!(
                "a shove is a push: keep |impulse| / mass at most \
                 {MAX_SHOVE_SPEED_CHANGE_M_S} m/s"
            ),
        );
        ok = false;
    }
    if !(dw.is_finite() && dw <= MAX_SHOVE_YAW_RATE_CHANGE_RAD_S) {
        c.fail(
            &at.field("angular_impulse_n_m_s"),
            format!(
                "an angular impulse of {angular_impulse_n_m_s} N m s gives robot {name:?} \
                 {dw:e} rad/s"
            ),
            format!(
                "keep |angular impulse| / yaw inertia at most \
                 {MAX_SHOVE_YAW_RATE_CHANGE_RAD_S} rad/s"
            ),
        );
        ok = false;
    }
    ok.then(|| {
        (
            format!(
                "shove of ({}, {}) N s on robot {name:?}",
                impulse.x, impulse.y
            ),
            FaultAction::Shove {
                robot: i,
                impulse_n_s: Vec2::new(impulse.x as f32, impulse.y as f32),
                angular_impulse_n_m_s: angular_impulse_n_m_s as f32,
            },
        )
    })
}

/// `Obstacle`: an obstacle inside the world that appears, never on the planner's map.
fn appearing_obstacle(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    obstacle: &ObstacleSpec,
) -> Planned {
    let obstacle_path = at.field("obstacle");
    let outline = match obstacle_outline(obstacle) {
        Ok(outline) => outline,
        Err((field, message, help)) => {
            c.fail(&obstacle_path.field("shape").field(field), message, help);
            return None;
        }
    };
    let (lo, hi) = outline.bounding_box();
    let inside = inside_world(cx.world, lo, -1e-9) && inside_world(cx.world, hi, -1e-9);
    if !inside {
        c.fail(
            &obstacle_path.field("position"),
            "the appearing obstacle reaches outside the world",
            format!(
                "keep it within world.min {:?} and world.max {:?}",
                cx.world.min, cx.world.max
            ),
        );
    }
    let gain_ok = obstacle
        .gain
        .is_none_or(|g| c.positive(&obstacle_path.field("gain"), g, true).is_some());
    (inside && gain_ok).then(|| {
        let name = obstacle.name.clone();
        (
            match &name {
                Some(n) => format!("obstacle {n:?} appears"),
                None => format!(
                    "an obstacle appears at ({}, {})",
                    obstacle.position.0, obstacle.position.1
                ),
            },
            FaultAction::Obstacle {
                // It was not there when the map was made.
                obstacle: PlacedObstacle {
                    name,
                    outline,
                    gain: obstacle.gain,
                    mapped: false,
                },
                spawned: None,
            },
        )
    })
}

/// `LostController`: a cluster, by name, whose controller goes quiet.
fn lost_controller(
    c: &mut Checker,
    at: &FieldPath,
    cx: &FaultContext<'_>,
    cluster: &str,
) -> Planned {
    let names = cx.clusters.iter().map(|p| p.name.as_str());
    index_by_name(c, at, "cluster", names, cluster).map(|k| {
        (
            format!("lost controller of cluster {cluster:?}"),
            FaultAction::LostController { cluster: k },
        )
    })
}

/// Checks a fault's window: a start at or after 0, an end after it (none for a shove).
fn check_window(c: &mut Checker, path: &crate::scene::FieldPath, spec: &FaultSpec) -> bool {
    let mut ok = c
        .positive(&path.field("from_s"), spec.from_s, true)
        .is_some();
    if let Some(until) = spec.until_s {
        if matches!(spec.kind, FaultKindSpec::Shove { .. }) {
            c.fail(
                &path.field("until_s"),
                "a shove is instantaneous and has no end",
                "remove until_s; the impulse acts at from_s",
            );
            ok = false;
        } else if !(until.is_finite() && until > spec.from_s) {
            c.fail(
                &path.field("until_s"),
                format!(
                    "the fault ends at {until} s, not after it starts at {} s",
                    spec.from_s
                ),
                "give an end after from_s, or leave until_s out for a fault that lasts",
            );
            ok = false;
        }
    }
    ok
}

/// Checks that robot `i` has a wheel `wheel`; `i` when it has.
fn check_wheel(
    c: &mut Checker,
    kind_path: &crate::scene::FieldPath,
    cx: &FaultContext<'_>,
    i: usize,
    wheel: usize,
) -> Option<usize> {
    let wheels = cx.robots[i].model.wheels.len();
    if wheel < wheels {
        Some(i)
    } else {
        c.fail(
            &kind_path.field("wheel"),
            format!(
                "robot {:?} has {wheels} wheels; there is no wheel {wheel}",
                cx.robots[i].name
            ),
            format!("use a wheel index from 0 to {}", wheels - 1),
        );
        None
    }
}
