//! The faults section: windows, the robots, wheels, sensors and clusters they name.

use bevy::math::Vec2;

use super::obstacles::obstacle_outline;
use super::world::inside_world;
use super::{Checker, root};
use crate::control::PlacedObstacle;
use crate::faults::{Fault, FaultAction};
use crate::scene::schema::{FaultKindSpec, FaultSpec, WorldSpec};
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
/// by their indices into the scene's lists.
pub(super) fn check_faults(
    c: &mut Checker,
    specs: &[FaultSpec],
    cx: &FaultContext<'_>,
) -> Vec<Fault<usize>> {
    let mut faults = Vec::new();
    for (k, spec) in specs.iter().enumerate() {
        let path = root().field("faults").index(k);
        let kind_path = path.field("kind");
        let window_ok = check_window(c, &path, spec);
        let robot = |c: &mut Checker, name: &str| -> Option<usize> {
            let found = cx.robots.iter().position(|r| r.name == name);
            if found.is_none() {
                let names: Vec<&str> = cx.robots.iter().map(|r| r.name.as_str()).collect();
                c.fail(
                    &kind_path.field("robot"),
                    format!("no robot is called {name:?}"),
                    format!("name one of the scene's robots: {names:?}"),
                );
            }
            found
        };
        let planned = match &spec.kind {
            FaultKindSpec::DeadWheel { robot: name, wheel } => robot(c, name)
                .and_then(|i| check_wheel(c, &kind_path, cx, i, *wheel))
                .map(|i| {
                    (
                        "DeadWheel",
                        format!("dead wheel {wheel} of robot {name:?}"),
                        FaultAction::Motor {
                            robot: i,
                            wheel: *wheel,
                            torque_fraction: 0.0,
                        },
                    )
                }),
            FaultKindSpec::WeakWheel {
                robot: name,
                wheel,
                torque_fraction,
            } => {
                let fraction_ok = (0.0..=1.0).contains(torque_fraction);
                if !fraction_ok {
                    c.fail(
                        &kind_path.field("torque_fraction"),
                        format!("torque fraction {torque_fraction} is not allowed"),
                        "use a share of the motor's torque in [0, 1] (0 is a dead wheel)",
                    );
                }
                robot(c, name)
                    .and_then(|i| check_wheel(c, &kind_path, cx, i, *wheel))
                    .filter(|_| fraction_ok)
                    .map(|i| {
                        (
                            "WeakWheel",
                            format!(
                                "wheel {wheel} of robot {name:?} at {:.0} % of its torque",
                                100.0 * torque_fraction
                            ),
                            FaultAction::Motor {
                                robot: i,
                                wheel: *wheel,
                                torque_fraction: *torque_fraction,
                            },
                        )
                    })
            }
            FaultKindSpec::Blackout {
                sensor,
                robot: name,
            }
            | FaultKindSpec::Frozen {
                sensor,
                robot: name,
            } => {
                let (kind, health, what) = match spec.kind {
                    FaultKindSpec::Blackout { .. } => {
                        ("Blackout", SensorHealth::Blackout, "blackout")
                    }
                    _ => ("Frozen", SensorHealth::Frozen, "frozen"),
                };
                let sensor = *sensor;
                let index = match name {
                    Some(name) => robot(c, name).map(Some),
                    None => Some(None),
                };
                index.and_then(|index| {
                    if !cx.carries(index, sensor) {
                        let what = sensor_name(sensor);
                        let message = name.as_ref().map_or_else(
                            || format!("no robot of the scene has {what} to fail"),
                            |n| format!("robot {n:?} has no {what} to fail"),
                        );
                        c.fail(
                            &kind_path.field("sensor"),
                            message,
                            "name a sensor the robot's cluster measures with (its `sensing`), \
                             or a robot whose cluster has it",
                        );
                        return None;
                    }
                    let on = name.as_ref().map_or_else(
                        || match sensor {
                            FaultSensor::Vision => "the whole camera".to_string(),
                            _ => "every robot".to_string(),
                        },
                        |n| format!("robot {n:?}"),
                    );
                    Some((
                        kind,
                        format!("{} {what} on {on}", sensor_name(sensor)),
                        FaultAction::Sensor {
                            sensor,
                            robot: index,
                            health,
                        },
                    ))
                })
            }
            FaultKindSpec::Shove {
                robot: name,
                impulse_n_s,
                angular_impulse_n_m_s,
            } => robot(c, name).and_then(|i| {
                let body = &cx.robots[i].model.body;
                let impulse = nalgebra::Vector2::new(impulse_n_s.0, impulse_n_s.1);
                let dv = impulse.norm() / body.mass_kg;
                let dw = angular_impulse_n_m_s.abs() / body.yaw_inertia_kg_m2;
                let mut ok = true;
                if !(dv.is_finite() && dv <= MAX_SHOVE_SPEED_CHANGE_M_S) {
                    c.fail(
                        &kind_path.field("impulse_n_s"),
                        format!(
                            "an impulse of {impulse_n_s:?} N s gives robot {name:?} ({} kg) \
                             {dv:e} m/s",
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
                        &kind_path.field("angular_impulse_n_m_s"),
                        format!(
                            "an angular impulse of {angular_impulse_n_m_s} N m s gives robot \
                             {name:?} {dw:e} rad/s"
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
                        "Shove",
                        format!(
                            "shove of ({}, {}) N s on robot {name:?}",
                            impulse.x, impulse.y
                        ),
                        FaultAction::Shove {
                            robot: i,
                            impulse_n_s: Vec2::new(impulse.x as f32, impulse.y as f32),
                            angular_impulse_n_m_s: *angular_impulse_n_m_s as f32,
                        },
                    )
                })
            }),
            FaultKindSpec::Obstacle { obstacle } => {
                let obstacle_path = kind_path.field("obstacle");
                match obstacle_outline(obstacle) {
                    Ok(outline) => {
                        let (lo, hi) = outline.bounding_box();
                        let inside =
                            inside_world(cx.world, lo, -1e-9) && inside_world(cx.world, hi, -1e-9);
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
                        let gain_ok = obstacle.gain.is_none_or(|g| {
                            c.positive(&obstacle_path.field("gain"), g, true).is_some()
                        });
                        (inside && gain_ok).then(|| {
                            let name = obstacle.name.clone();
                            (
                                "Obstacle",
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
                    Err((field, message, help)) => {
                        c.fail(&obstacle_path.field("shape").field(field), message, help);
                        None
                    }
                }
            }
            FaultKindSpec::LostController { cluster } => {
                let found = cx.clusters.iter().position(|p| &p.name == cluster);
                if found.is_none() {
                    let names: Vec<&str> = cx.clusters.iter().map(|p| p.name.as_str()).collect();
                    c.fail(
                        &kind_path.field("cluster"),
                        format!("no cluster is called {cluster:?}"),
                        format!("name one of the scene's clusters: {names:?}"),
                    );
                }
                found.map(|k| {
                    (
                        "LostController",
                        format!("lost controller of cluster {cluster:?}"),
                        FaultAction::LostController { cluster: k },
                    )
                })
            }
        };
        if let (true, Some((kind, label, action))) = (window_ok, planned) {
            faults.push(Fault {
                label,
                kind,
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
