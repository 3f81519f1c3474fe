//! A user's own Bevy game with cluster-space robots in it: the game has its own window,
//! camera and Rapier set-up (its physics rate, zero gravity for a top-down world), adds
//! `ClusterSpacePlugins` on top of that Rapier, builds an obstacle course in code, and lets
//! the player drive a two-robot cluster through it; the avoidance law assists.
//!
//! Keys: `W A S D` or the arrows move the cluster, `Q`/`E` turn it, `Z`/`X` shrink or grow
//! it. `--screenshot FILE.png` saves a picture after a few seconds and exits (CI does).
//!
//! ```sh
//! cargo run --release --features render --example game
//! ```

use std::path::PathBuf;

use bevy::camera::ScalingMode;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy::window::{PrimaryWindow, WindowResolution};
use bevy_rapier2d::prelude::*;
use clusterspace::ClusterSpacePlugins;
use clusterspace::chassis::Chassis;
use clusterspace::control::AvoidanceLaw;
use clusterspace::control::{Cluster, Obstacle, PilotInput};
use clusterspace::math::{ClusterSpacePose, ClusterSpaceVelocity, Shape};
use clusterspace::scene::{ClusterBlueprint, ObstacleSpec, SpawnClusterExt};
use clusterspace::sim::heading_rad;

/// The game's physics rate, Hz (the game's choice; the plugins keep it).
const PHYSICS_HZ: f64 = 120.0;
/// The pilot's full-stick speed, m/s, turn rate, rad/s, and growth rate of d, m/s.
const STICK_SPEED_M_S: f64 = 0.25;
const STICK_TURN_RAD_S: f64 = 0.8;
const STICK_GROWTH_M_S: f64 = 0.05;

/// Frames to render before a `--screenshot`, and where to save it.
#[derive(Resource)]
struct ScreenshotPlan {
    path: PathBuf,
    frames: u32,
    requested_at: Option<u32>,
}

fn main() -> AppExit {
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: "clusterspace: the game".into(),
            resolution: WindowResolution::new(1280, 800),
            ..default()
        }),
        ..default()
    }))
    .insert_resource(ClearColor(Color::srgb(0.08, 0.09, 0.11)))
    // The game's own Rapier, in FixedUpdate at its own rate, gravity off (top-down).
    .insert_resource(Time::<Fixed>::from_hz(PHYSICS_HZ))
    .insert_resource(TimestepMode::Fixed {
        dt: (1.0 / PHYSICS_HZ) as f32,
        substeps: 1,
    })
    .add_plugins(
        RapierPhysicsPlugin::<NoUserData>::default()
            .in_fixed_schedule()
            .with_custom_initialization(
                RapierContextInitialization::InitializeDefaultRapierContext {
                    integration_parameters: Default::default(),
                    rapier_configuration: RapierConfiguration {
                        gravity: Vec2::ZERO,
                        ..RapierConfiguration::new(1.0)
                    },
                },
            ),
    )
    // The robots, on the game's Rapier.
    .add_plugins(ClusterSpacePlugins::default().with_app_rapier())
    .add_systems(Startup, (setup_camera, build_course))
    .add_systems(Update, (drive_from_keyboard, draw_course, draw_robots));
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if arg == "--screenshot" {
            let path = args.next().expect("--screenshot needs a file name");
            app.insert_resource(ScreenshotPlan {
                path: path.into(),
                frames: 240,
                requested_at: None,
            })
            .add_systems(Last, take_screenshot);
        }
    }
    app.run()
}

fn setup_camera(mut commands: Commands) {
    commands.spawn((
        Camera2d,
        Projection::Orthographic(OrthographicProjection {
            scaling_mode: ScalingMode::AutoMin {
                min_width: 7.0,
                min_height: 4.6,
            },
            ..OrthographicProjection::default_2d()
        }),
        Transform::from_xyz(3.0, 0.0, 0.0),
    ));
}

/// A slalom of posts between two walls, and the player's pair at the start.
fn build_course(mut commands: Commands) {
    let mut course = vec![
        ObstacleSpec::wall((-0.3, 2.0), (6.3, 2.0)).named("north wall"),
        ObstacleSpec::wall((-0.3, -2.0), (6.3, -2.0)).named("south wall"),
    ];
    for (k, x) in [1.5, 2.5, 3.5, 4.5, 5.5].into_iter().enumerate() {
        let y = if k % 2 == 0 { 0.6 } else { -0.6 };
        course.push(ObstacleSpec::post((x, y), 0.12));
    }
    course.push(ObstacleSpec::post((3.0, 1.55), 0.08));
    course.push(ObstacleSpec::post((4.0, -1.55), 0.08));
    for obstacle in &course {
        commands
            .spawn_obstacle(obstacle)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let player = ClusterBlueprint {
        avoidance: Some(AvoidanceLaw::normalised_r2(0.03, 0.8)),
        ..ClusterBlueprint::pair(
            "player",
            "omnibot",
            ClusterSpacePose {
                xc: 0.3,
                d: 0.3,
                ..Default::default()
            },
        )
    };
    commands
        .spawn_cluster(&player)
        .unwrap_or_else(|e| panic!("{e}"));
}

/// The game's input system drives the cluster in cluster space: it writes the cluster's
/// `PilotInput`, the controller and the avoidance law do the rest.
fn drive_from_keyboard(keys: Res<ButtonInput<KeyCode>>, mut pilots: Query<&mut PilotInput>) {
    let axis = |plus: &[KeyCode], minus: &[KeyCode]| {
        f64::from(u8::from(keys.any_pressed(plus.iter().copied())))
            - f64::from(u8::from(keys.any_pressed(minus.iter().copied())))
    };
    let rates = ClusterSpaceVelocity {
        xc_dot: STICK_SPEED_M_S
            * axis(
                &[KeyCode::KeyD, KeyCode::ArrowRight],
                &[KeyCode::KeyA, KeyCode::ArrowLeft],
            ),
        yc_dot: STICK_SPEED_M_S
            * axis(
                &[KeyCode::KeyW, KeyCode::ArrowUp],
                &[KeyCode::KeyS, KeyCode::ArrowDown],
            ),
        theta_c_dot: STICK_TURN_RAD_S * axis(&[KeyCode::KeyE], &[KeyCode::KeyQ]),
        d_dot: STICK_GROWTH_M_S * axis(&[KeyCode::KeyX], &[KeyCode::KeyZ]),
        ..Default::default()
    };
    for mut pilot in &mut pilots {
        pilot.0 = rates.into();
    }
}

fn draw_course(obstacles: Query<&Obstacle>, mut gizmos: Gizmos) {
    let amber = Color::srgb(0.9, 0.67, 0.08);
    for obstacle in &obstacles {
        let o = &obstacle.outline;
        let at = Vec2::new(o.position_m.x as f32, o.position_m.y as f32);
        match &o.shape {
            Shape::Circle { radius_m } => {
                gizmos.circle_2d(at, *radius_m as f32, amber);
            }
            Shape::Segment { a_m, b_m } => {
                let p = |v: &nalgebra::Point2<f64>| at + Vec2::new(v.x as f32, v.y as f32);
                gizmos.line_2d(p(a_m), p(b_m), amber);
            }
            Shape::Box { .. } | Shape::ConvexPolygon { .. } => {}
        }
    }
}

fn draw_robots(
    robots: Query<(&Transform, &Chassis)>,
    clusters: Query<&Cluster>,
    transforms: Query<&Transform>,
    mut gizmos: Gizmos,
) {
    for (transform, chassis) in &robots {
        let p = transform.translation.truncate();
        let reach = chassis.0.bounding_radius_m() as f32;
        gizmos.circle_2d(p, reach, Color::srgb(0.3, 0.6, 1.0));
        let heading = Vec2::from_angle(heading_rad(transform) as f32);
        gizmos.line_2d(p, p + heading * reach * 1.4, Color::WHITE);
    }
    for cluster in &clusters {
        let points = cluster
            .robots
            .iter()
            .filter_map(|r| transforms.get(*r).ok())
            .map(|t| t.translation.truncate());
        gizmos.linestrip_2d(points, Color::srgb(0.7, 0.7, 0.7));
    }
}

fn take_screenshot(
    mut commands: Commands,
    mut plan: ResMut<ScreenshotPlan>,
    mut rendered: Local<u32>,
    mut exit: MessageWriter<AppExit>,
    window: Query<(), With<PrimaryWindow>>,
) {
    *rendered += 1;
    if window.is_empty() {
        return;
    }
    match plan.requested_at {
        None if *rendered >= plan.frames => {
            commands
                .spawn(Screenshot::primary_window())
                .observe(save_to_disk(plan.path.clone()));
            plan.requested_at = Some(*rendered);
        }
        Some(at) if *rendered >= at + 10 && plan.path.exists() => {
            exit.write(AppExit::Success);
        }
        Some(at) if *rendered > at + 600 => {
            error!("the screenshot {} was never written", plan.path.display());
            exit.write(AppExit::from_code(1));
        }
        _ => {}
    }
}
