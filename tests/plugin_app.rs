//! Tests for `ClusterSpacePlugins` in a user's own app: it adds and configures Rapier by
//! default, or uses the app's Rapier and leaves its gravity and clock alone, and it runs
//! the tick in the schedule the app chooses.
#![cfg(feature = "sim")]

use std::time::Duration;

use bevy::ecs::schedule::ScheduleLabel;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_rapier2d::prelude::*;
use bevy_rapier2d::rapier::dynamics::IntegrationParameters;
use clusterspace::ClusterSpacePlugins;
use clusterspace::chassis::{DriveCommand, chassis_bundle, omnibot};
use clusterspace::math::BodyVelocity;

const APP_GRAVITY: Vec2 = Vec2::new(0.0, -9.81);

/// Spawns an omnibot at the origin asked to drive forward (+x) at 0.3 m/s.
fn driving_robot(app: &mut App) -> Entity {
    let robot = app
        .world_mut()
        .spawn(chassis_bundle(omnibot(), Vec2::ZERO, 0.0))
        .id();
    app.world_mut().get_mut::<DriveCommand>(robot).unwrap().0 = BodyVelocity {
        forward_m_s: 0.3,
        ..default()
    };
    robot
}

fn position(app: &App, robot: Entity) -> Vec2 {
    app.world()
        .get::<Transform>(robot)
        .unwrap()
        .translation
        .truncate()
}

fn gravity(app: &mut App) -> Vec2 {
    let mut configs = app.world_mut().query::<&RapierConfiguration>();
    let all: Vec<Vec2> = configs.iter(app.world()).map(|c| c.gravity).collect();
    assert_eq!(all.len(), 1, "one Rapier context: {all:?}");
    all[0]
}

fn finish(app: &mut App) {
    app.finish();
    app.cleanup();
    app.update();
}

#[test]
fn the_group_brings_a_planar_rapier_and_its_own_clock_by_default() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, ClusterSpacePlugins::default()))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 240.0,
        )));
    finish(&mut app);
    let robot = driving_robot(&mut app);
    for _ in 0..240 {
        app.update();
    }
    assert_eq!(gravity(&mut app), Vec2::ZERO);
    assert_eq!(
        app.world().resource::<Time<Fixed>>().timestep(),
        Duration::from_secs_f64(1.0 / 240.0)
    );
    let p = position(&app, robot);
    assert!(p.x > 0.15 && p.y.abs() < 0.02, "drove to {p}");
}

#[test]
fn with_the_apps_rapier_the_apps_gravity_and_clock_are_kept() {
    let mut app = App::new();
    let with_gravity = RapierContextInitialization::InitializeDefaultRapierContext {
        integration_parameters: IntegrationParameters::default(),
        rapier_configuration: RapierConfiguration {
            gravity: APP_GRAVITY,
            ..RapierConfiguration::new(1.0)
        },
    };
    app.add_plugins((
        MinimalPlugins,
        RapierPhysicsPlugin::<NoUserData>::default()
            .in_fixed_schedule()
            .with_custom_initialization(with_gravity),
    ))
    .insert_resource(Time::<Fixed>::from_hz(60.0))
    .insert_resource(TimestepMode::Fixed {
        dt: 1.0 / 60.0,
        substeps: 1,
    })
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / 60.0,
    )))
    .add_plugins(ClusterSpacePlugins::default().with_app_rapier());
    finish(&mut app);
    // A falling box of the app's own, beside the robot.
    let crate_box = app
        .world_mut()
        .spawn((
            RigidBody::Dynamic,
            Collider::cuboid(0.1, 0.1),
            Transform::from_xyz(5.0, 5.0, 0.0),
        ))
        .id();
    let robot = driving_robot(&mut app);
    for _ in 0..60 {
        app.update();
    }
    assert_eq!(gravity(&mut app), APP_GRAVITY, "the app's gravity is kept");
    assert_eq!(
        app.world().resource::<Time<Fixed>>().timestep(),
        Duration::from_secs_f64(1.0 / 60.0),
        "the app's fixed clock is kept"
    );
    assert_eq!(
        *app.world().resource::<TimestepMode>(),
        TimestepMode::Fixed {
            dt: 1.0 / 60.0,
            substeps: 1
        }
    );
    let fell = 5.0 - position(&app, crate_box).y;
    assert!(
        fell > 3.0,
        "the app's box falls under its gravity: {fell} m in 1 s"
    );
    let p = position(&app, robot);
    assert!(
        p.x > 0.15 && p.y.abs() < 0.02,
        "the robot drives on its floor, unmoved by gravity (4.9 m in 1 s): {p}"
    );
}

#[test]
#[should_panic(expected = "the app has no RapierPhysicsPlugin")]
fn asking_for_the_apps_rapier_without_one_says_so() {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        ClusterSpacePlugins::default().with_app_rapier(),
    ));
    app.finish();
}

#[test]
#[should_panic(expected = "steps in PostUpdate, not in the tick's schedule (FixedUpdate)")]
fn an_apps_rapier_outside_the_ticks_schedule_is_refused_with_the_fix() {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        // bevy_rapier's default schedule is PostUpdate; the tick runs in FixedUpdate.
        RapierPhysicsPlugin::<NoUserData>::default(),
        ClusterSpacePlugins::default().with_app_rapier(),
    ));
    app.finish();
}

#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
struct StepRobots;

#[test]
fn the_tick_runs_in_the_schedule_the_app_chooses() {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        ClusterSpacePlugins::default().in_schedule(StepRobots),
    ))
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / 240.0,
    )));
    app.init_schedule(StepRobots);
    finish(&mut app);
    let robot = driving_robot(&mut app);
    for _ in 0..100 {
        app.update();
    }
    assert_eq!(
        position(&app, robot),
        Vec2::ZERO,
        "nothing runs the tick yet"
    );
    // The app runs its schedule once a frame, after its own Update systems.
    app.add_systems(PostUpdate, |world: &mut World| {
        world.run_schedule(StepRobots)
    });
    for _ in 0..240 {
        app.update();
    }
    let p = position(&app, robot);
    assert!(p.x > 0.15, "240 runs of the app's schedule drove it to {p}");
}

#[test]
fn components_and_resources_are_registered_for_reflection() {
    use bevy::ecs::reflect::{ReflectComponent, ReflectResource};
    use bevy::reflect::GetPath;
    use std::any::TypeId;
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, ClusterSpacePlugins::default()));
    finish(&mut app);
    let robot = driving_robot(&mut app);
    let registry = app.world().resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let components = [
        TypeId::of::<clusterspace::chassis::Chassis>(),
        TypeId::of::<DriveCommand>(),
        TypeId::of::<clusterspace::chassis::WheelStates>(),
        TypeId::of::<clusterspace::control::Cluster>(),
        TypeId::of::<clusterspace::control::ClusterEstimate>(),
        TypeId::of::<clusterspace::control::ControllerClock>(),
        TypeId::of::<clusterspace::control::ClusterDesired>(),
        TypeId::of::<clusterspace::control::NominalCommand>(),
        TypeId::of::<clusterspace::control::SeenObstacles>(),
        TypeId::of::<clusterspace::control::ClusterAvoidance>(),
        TypeId::of::<clusterspace::control::ClusterEscape>(),
        TypeId::of::<clusterspace::control::ClusterCommand>(),
        TypeId::of::<clusterspace::control::ControlStatus>(),
        TypeId::of::<clusterspace::control::PilotInput>(),
        TypeId::of::<clusterspace::control::Obstacle>(),
        TypeId::of::<clusterspace::control::PoseSensing>(),
        TypeId::of::<clusterspace::control::ControllerRate>(),
        TypeId::of::<clusterspace::control::ProportionalLaw>(),
        TypeId::of::<clusterspace::control::PointOffset>(),
        TypeId::of::<clusterspace::control::ObstacleSensing>(),
        TypeId::of::<clusterspace::control::AvoidanceLaw>(),
        TypeId::of::<clusterspace::control::AvoidanceMethod>(),
        TypeId::of::<clusterspace::control::Escape>(),
        TypeId::of::<clusterspace::control::SafetyLayer>(),
        TypeId::of::<clusterspace::sensors::SonarRing>(),
        TypeId::of::<clusterspace::sensors::SonarReadings>(),
        TypeId::of::<clusterspace::sensors::SonarSampler>(),
        TypeId::of::<clusterspace::sensors::GpsReceiver>(),
        TypeId::of::<clusterspace::sensors::GpsFix>(),
        TypeId::of::<clusterspace::sensors::GpsSampler>(),
        TypeId::of::<clusterspace::sensors::Compass>(),
        TypeId::of::<clusterspace::sensors::CompassReading>(),
        TypeId::of::<clusterspace::sensors::CompassSampler>(),
        TypeId::of::<clusterspace::sensors::VisionTarget>(),
        TypeId::of::<clusterspace::sensors::VisionFix>(),
    ];
    for id in components {
        let registration = registry.get(id).expect("registered");
        assert!(
            registration.data::<ReflectComponent>().is_some(),
            "{} has no ReflectComponent",
            registration.type_info().type_path()
        );
    }
    let resources = [
        TypeId::of::<clusterspace::chassis::Floor>(),
        TypeId::of::<clusterspace::metrics::RunMetrics>(),
        TypeId::of::<clusterspace::sensors::OverheadTracker>(),
        TypeId::of::<clusterspace::sensors::GpsCommonError>(),
        TypeId::of::<clusterspace::sensors::SensorSeed>(),
    ];
    for id in resources {
        let registration = registry.get(id).expect("registered");
        assert!(
            registration.data::<ReflectResource>().is_some(),
            "{} has no ReflectResource",
            registration.type_info().type_path()
        );
    }
    // An inspector's view: the robot's command, read by field path.
    let reflect_command = registry
        .get(TypeId::of::<DriveCommand>())
        .unwrap()
        .data::<ReflectComponent>()
        .unwrap();
    let command = reflect_command
        .reflect(app.world().entity(robot))
        .expect("the robot has a DriveCommand");
    let forward = *command.path::<f64>(".0.forward_m_s").unwrap();
    assert_eq!(forward, 0.3);
}

#[test]
fn the_reset_schedule_returns_each_plugins_state_to_a_fresh_run() {
    use clusterspace::metrics::{RunMetrics, RunSeries};
    use clusterspace::runner::HeadlessSim;
    use clusterspace::sensors::GpsCommonBias;
    use clusterspace::sim::ResetSimulation;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_iv_a_diffdrive.ron");
    let scene = clusterspace::scene::load_scene(&path).unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(5.0);
    assert!(sim.metrics().steps > 0 && !sim.series().clusters.is_empty());
    assert_ne!(sim.world().resource::<GpsCommonBias>().value_m, Vec2::ZERO);
    sim.world_mut().run_schedule(ResetSimulation);
    assert_eq!(*sim.metrics(), RunMetrics::default());
    assert_eq!(*sim.series(), RunSeries::default());
    assert_eq!(sim.world().resource::<GpsCommonBias>().value_m, Vec2::ZERO);
}
