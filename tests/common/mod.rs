//! Shared helpers for the headless integration tests: an app with a fixed timestep that
//! advances exactly one physics tick per `update()`, and robot handles.
#![allow(
    dead_code,
    reason = "each test binary uses its own subset of the helpers"
)]

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_rapier2d::prelude::*;
use clusterspace::chassis::{
    ChassisModel, ChassisPlugin, DriveCommand, WheelStates, chassis_bundle,
};
use clusterspace::math::BodyVelocity;
use clusterspace::sim::{DEFAULT_PHYSICS_RATE_HZ, SimulationPlugin};

/// A headless app at `physics_rate_hz` with the plugins `setup` adds, already past the
/// first update (which runs no fixed tick), so that each later `update()` runs exactly
/// one fixed tick.
pub fn test_app(physics_rate_hz: f64, setup: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, SimulationPlugin::at_rate(physics_rate_hz)))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / physics_rate_hz,
        )));
    setup(&mut app);
    app.finish();
    app.cleanup();
    app.update();
    app
}

/// [`test_app`] at the default rate with the chassis plugin.
pub fn chassis_app() -> App {
    chassis_app_at(DEFAULT_PHYSICS_RATE_HZ)
}

/// [`test_app`] at `physics_rate_hz` with the chassis plugin.
pub fn chassis_app_at(physics_rate_hz: f64) -> App {
    test_app(physics_rate_hz, |app| {
        app.add_plugins(ChassisPlugin);
    })
}

/// [`test_app`] at the default rate with the chassis and sensor plugins.
pub fn sensor_app() -> App {
    test_app(DEFAULT_PHYSICS_RATE_HZ, |app| {
        app.add_plugins((ChassisPlugin, clusterspace::sensors::SensorPlugin));
    })
}

/// [`test_app`] at the default rate with chassis, sensors and the cluster controller.
pub fn control_app() -> App {
    test_app(DEFAULT_PHYSICS_RATE_HZ, |app| {
        app.add_plugins((
            ChassisPlugin,
            clusterspace::sensors::SensorPlugin,
            clusterspace::control::ControlPlugin,
        ));
    })
}

/// Runs `ticks` fixed ticks.
pub fn step(app: &mut App, ticks: usize) {
    for _ in 0..ticks {
        app.update();
    }
}

/// Number of ticks in `seconds` at the default rate.
pub fn ticks(seconds: f64) -> usize {
    (seconds * DEFAULT_PHYSICS_RATE_HZ).round() as usize
}

/// Spawns a robot at rest and returns its entity.
pub fn spawn_robot(app: &mut App, model: ChassisModel, x: f32, y: f32, heading_rad: f32) -> Entity {
    app.world_mut()
        .spawn(chassis_bundle(model, Vec2::new(x, y), heading_rad))
        .id()
}

/// Spawns a fixed box obstacle centred at (x, y) with half extents (hx, hy).
pub fn spawn_wall(app: &mut App, x: f32, y: f32, hx: f32, hy: f32) -> Entity {
    app.world_mut()
        .spawn((
            RigidBody::Fixed,
            Collider::cuboid(hx, hy),
            Transform::from_xyz(x, y, 0.0),
        ))
        .id()
}

/// Sets a robot's body-velocity command.
pub fn command(app: &mut App, robot: Entity, forward: f64, lateral: f64, yaw_rate: f64) {
    app.world_mut().get_mut::<DriveCommand>(robot).unwrap().0 = BodyVelocity {
        forward_m_s: forward,
        lateral_m_s: lateral,
        yaw_rate_rad_s: yaw_rate,
    };
}

/// A robot's pose (x, y, heading), m and rad, heading counter-clockwise from +x.
pub fn pose(app: &App, robot: Entity) -> (f64, f64, f64) {
    let t = app.world().get::<Transform>(robot).unwrap();
    let heading = 2.0 * f64::from(t.rotation.z).atan2(f64::from(t.rotation.w));
    (
        f64::from(t.translation.x),
        f64::from(t.translation.y),
        heading,
    )
}

/// A robot's velocity in its own frame: (forward, leftward, yaw rate), m/s and rad/s.
pub fn body_velocity(app: &App, robot: Entity) -> (f64, f64, f64) {
    let (_, _, heading) = pose(app, robot);
    let v = app.world().get::<Velocity>(robot).unwrap();
    let (vx, vy) = (f64::from(v.linear.x), f64::from(v.linear.y));
    let (s, c) = heading.sin_cos();
    (c * vx + s * vy, -s * vx + c * vy, f64::from(v.angular))
}

/// A robot's wheel states.
pub fn wheels(app: &App, robot: Entity) -> &WheelStates {
    app.world().get::<WheelStates>(robot).unwrap()
}

/// The library's folder, the repository's root, where `scenes/` is: this package's own
/// folder for the library's tests, two up for the tools' (`crates/clusterspace-cli`).
pub fn root() -> std::path::PathBuf {
    let package = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    package
        .ancestors()
        .find(|dir| dir.join("scenes/paper_iv_b_rotational.ron").is_file())
        .unwrap_or_else(|| panic!("no scenes/ folder at or above {}", package.display()))
        .to_path_buf()
}

/// A shipped scene from `scenes/`, loaded and checked.
pub fn shipped(file: &str) -> clusterspace::scene::Scene {
    clusterspace::scene::load_scene(root().join("scenes").join(file))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A small valid scene (two omnibots, one post, waypoints) that the error and absurd-input
/// tests edit.
pub const SMALL_SCENE: &str = r#"// A small valid scene for the error tests.
Scene(
    name: "errors",
    duration_s: 5.0,
    world: (min: (0.0, 0.0), max: (10.0, 10.0)),
    obstacles: [
        (shape: Circle(radius_m: 0.5), position: (5.0, 5.0)),
    ],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 2.0, y: 6.0)),
        (name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),
        controller: (rate_hz: 2.0, gains: (d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.01, exponent: 2.0),
    )],
)
"#;

/// The embedded default scene (IV.B rotational), run for `duration_s` only.
pub fn default_scene_for(duration_s: f64) -> clusterspace::scene::Scene {
    let mut file = clusterspace::scene::parse_scene(clusterspace::scene::DEFAULT_SCENE, "default")
        .unwrap()
        .file;
    file.duration_s = duration_s;
    clusterspace::scene::check_scene_file(file, "default").unwrap()
}

/// The standard output of a command that must have succeeded (its output and errors in
/// the message if it did not).
pub fn stdout_of_success(output: &std::process::Output) -> String {
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
}

/// The names of the expectations `outcome` failed, in the scene's order.
pub fn failed_expectations(outcome: &clusterspace::runner::RunOutcome) -> Vec<&str> {
    outcome
        .report
        .expectations
        .iter()
        .filter(|e| !e.passed)
        .map(|e| e.name.as_str())
        .collect()
}

/// Asserts every expectation of `outcome`'s scene passed, naming the failures and
/// `context`.
pub fn assert_expectations_passed(outcome: &clusterspace::runner::RunOutcome, context: &str) {
    let failed: Vec<String> = outcome
        .report
        .expectations
        .iter()
        .filter(|e| !e.passed)
        .map(|e| format!("{} = {} (limit {})", e.name, e.value, e.limit))
        .collect();
    assert!(
        failed.is_empty(),
        "{}: {failed:?} {context}",
        outcome.report.scene
    );
}
