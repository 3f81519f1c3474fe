//! The plugin's headless tick against a raw rapier2d loop doing the same physical work:
//! the same bodies and colliders (copied from the plugin's world), the same wheel-speed
//! loops and wheel-ground model (`WheelStates`), the same integration parameters and rate.
//! The raw loop holds each robot's drive command where the plugin's controller had put it;
//! the plugin's tick also senses, estimates, controls, avoids and records, which is the
//! overhead measured. `cargo bench --bench tick` prints both and their ratio, and the
//! plugin's tick run as whole frames of the app (`HeadlessSim::update`, how `HeadlessSim`
//! stepped before it ran the fixed schedules alone).
//!
//! Cases: the paper's IV.B rotational scene (two omnibots, vision, 240 Hz) and crowds of
//! two-robot clusters (ground truth, a 1 m detection radius) of 10, 100, 1,000 and 10,000
//! robots; the table gives each as nanoseconds per robot per step and robot-steps per
//! second too. The divan benchmarks after it are IV.B, the 1,000-robot crowd, an empty
//! world, and the floor under it: an app with bevy_rapier's own physics systems and nothing
//! else. One sample is one simulated second (240 ticks) after a one-second warm-up;
//! `cargo bench --bench tick -- NAME` runs the benchmarks NAME matches, without the table.

#[path = "support/crowd.rs"]
mod crowd;

use std::path::Path;
use std::time::Instant;

use bevy::app::FixedMainScheduleOrder;
use bevy::ecs::schedule::SingleThreadedExecutor;
use bevy::prelude::*;
use bevy_rapier2d::prelude::{Collider, NoUserData, RapierPhysicsPlugin, Velocity};
use bevy_rapier2d::rapier::prelude as rapier;
use clusterspace::chassis::{Chassis, DriveCommand, Floor, WheelStates};
use clusterspace::control::Obstacle;
use clusterspace::math::BodyVelocity;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::SensingSpec;
use clusterspace::scene::load_scene;
use clusterspace::sim::heading_rad;
use divan::Bencher;

fn main() {
    // `cargo bench --bench tick -- NAME` runs the benchmarks NAME matches, without the table.
    if !std::env::args().skip(1).any(|arg| !arg.starts_with('-')) {
        print_ratios();
    }
    divan::main();
}

/// Ticks per sample: one simulated second at 240 Hz.
const TICKS: u64 = 240;

/// The IV.B rotational scene after a one-second warm-up.
fn paper_scene() -> HeadlessSim {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_iv_b_rotational.ron");
    let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.set_seed(scene.file.seed);
    sim.run_for(1.0);
    sim
}

/// One robot of the raw loop.
struct RawRobot {
    body: rapier::RigidBodyHandle,
    chassis: Chassis,
    command: BodyVelocity,
    wheels: WheelStates,
}

/// What collision events the raw loop gathers, as bevy_rapier's event queue does.
#[derive(Default)]
struct Events(std::sync::Mutex<Vec<rapier::CollisionEvent>>);

impl rapier::EventHandler for Events {
    fn handle_collision_event(
        &self,
        _bodies: &rapier::RigidBodySet,
        _colliders: &rapier::ColliderSet,
        event: rapier::CollisionEvent,
        _contact_pair: Option<&rapier::ContactPair>,
    ) {
        self.0.lock().unwrap().push(event);
    }

    fn handle_contact_force_event(
        &self,
        _dt: rapier::Real,
        _bodies: &rapier::RigidBodySet,
        _colliders: &rapier::ColliderSet,
        _contact_pair: &rapier::ContactPair,
        _total_force_magnitude: rapier::Real,
    ) {
    }
}

/// A rapier2d world built directly, without Bevy, with the plugin world's bodies.
struct RawWorld {
    robots: Vec<RawRobot>,
    floor: Floor,
    time_s: f64,
    bodies: rapier::RigidBodySet,
    colliders: rapier::ColliderSet,
    impulse_joints: rapier::ImpulseJointSet,
    multibody_joints: rapier::MultibodyJointSet,
    pipeline: rapier::PhysicsPipeline,
    broad_phase: rapier::BroadPhaseBvh,
    narrow_phase: rapier::NarrowPhase,
    islands: rapier::IslandManager,
    ccd: rapier::CCDSolver,
    parameters: rapier::IntegrationParameters,
    events: Events,
}

/// The isometry of a planar `transform`.
fn pose_of(transform: &Transform) -> rapier::Pose {
    rapier::Pose::new(
        transform.translation.truncate(),
        heading_rad(transform) as f32,
    )
}

impl RawWorld {
    /// The robots (pose, velocity, chassis, wheels, held command) and obstacles of `sim`'s
    /// world, with the same collider shapes, mass properties, friction and CCD.
    fn from_sim(sim: &mut HeadlessSim) -> Self {
        let world = sim.world_mut();
        let floor = *world.resource::<Floor>();
        let time_s = world.resource::<Time<Fixed>>().elapsed_secs_f64();
        let mut bodies = rapier::RigidBodySet::new();
        let mut colliders = rapier::ColliderSet::new();
        let mut robots = Vec::new();
        let mut query = world.query::<(
            &Chassis,
            &DriveCommand,
            &WheelStates,
            &Transform,
            &Velocity,
            &Collider,
        )>();
        for (chassis, command, wheels, transform, velocity, collider) in query.iter(world) {
            let model = &chassis.0;
            let body = rapier::RigidBodyBuilder::dynamic()
                .pose(pose_of(transform))
                .linvel(velocity.linear)
                .angvel(velocity.angular)
                .gravity_scale(0.0)
                .ccd_enabled(true)
                .can_sleep(false)
                .build();
            let body = bodies.insert(body);
            let shape = rapier::ColliderBuilder::new(collider.raw.clone())
                .mass_properties(rapier::MassProperties::new(
                    Vec2::ZERO,
                    model.body.mass_kg as f32,
                    model.body.yaw_inertia_kg_m2 as f32,
                ))
                .friction(model.body_friction as f32)
                .friction_combine_rule(rapier::CoefficientCombineRule::Min)
                .restitution(0.0)
                .active_events(rapier::ActiveEvents::COLLISION_EVENTS);
            colliders.insert_with_parent(shape, body, &mut bodies);
            robots.push(RawRobot {
                body,
                chassis: chassis.clone(),
                command: command.0,
                wheels: wheels.clone(),
            });
        }
        let mut obstacles = world.query_filtered::<(&Transform, &Collider), With<Obstacle>>();
        for (transform, collider) in obstacles.iter(world) {
            let body = bodies.insert(rapier::RigidBodyBuilder::fixed().pose(pose_of(transform)));
            colliders.insert_with_parent(
                rapier::ColliderBuilder::new(collider.raw.clone()),
                body,
                &mut bodies,
            );
        }
        let dt = world.resource::<Time<Fixed>>().timestep().as_secs_f32();
        Self {
            robots,
            floor,
            time_s,
            bodies,
            colliders,
            impulse_joints: rapier::ImpulseJointSet::new(),
            multibody_joints: rapier::MultibodyJointSet::new(),
            pipeline: rapier::PhysicsPipeline::new(),
            broad_phase: rapier::BroadPhaseBvh::new(),
            narrow_phase: rapier::NarrowPhase::new(),
            islands: rapier::IslandManager::new(),
            ccd: rapier::CCDSolver::new(),
            parameters: rapier::IntegrationParameters {
                dt,
                ..Default::default()
            },
            events: Events::default(),
        }
    }

    /// One tick: each robot's wheel loops and wheel-ground forces on its body, then one
    /// Rapier step.
    fn tick(&mut self) {
        let dt_s = f64::from(self.parameters.dt);
        for robot in &mut self.robots {
            let body = &mut self.bodies[robot.body];
            let model = &robot.chassis.0;
            robot
                .wheels
                .run_speed_loops(model, &robot.command, self.time_s);
            let (force, torque) = robot.wheels.push_on_ground(
                model,
                &self.floor,
                f64::from(body.rotation().angle()),
                body.linvel(),
                body.angvel(),
                dt_s,
            );
            body.reset_forces(true);
            body.reset_torques(true);
            body.add_force(force, true);
            body.add_torque(torque, true);
        }
        self.pipeline.step(
            Vec2::ZERO,
            &self.parameters,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.ccd,
            &(),
            &self.events,
        );
        self.events.0.lock().unwrap().clear();
        self.time_s += dt_s;
    }
}

/// Wall time per tick, s: the fastest of `samples` samples of [`TICKS`] ticks.
fn per_tick_s(samples: usize, mut run: impl FnMut()) -> f64 {
    (0..samples)
        .map(|_| {
            let started = Instant::now();
            run();
            started.elapsed().as_secs_f64() / TICKS as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// A case of the table: its name, its samples and how its world is made.
type Case = (&'static str, usize, Box<dyn Fn() -> HeadlessSim>);

/// Prints, for each case, the raw loop's and the plugin's cost per tick and their ratio,
/// and both as nanoseconds per robot per step and robot-steps per second (navground's
/// measure), as a Markdown table for BENCHMARKS.md.
fn print_ratios() {
    println!("plugin tick against the raw rapier2d loop (fastest of N samples of {TICKS} ticks):");
    println!();
    println!(
        "| case | N | raw loop per tick | plugin per tick | ratio | whole frames | \
         raw ns / robot-step | plugin ns / robot-step | plugin robot-steps / s | \
         plugin / real time |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let crowd_of = |clusters: usize| move || crowd::crowd(clusters, &SensingSpec::default());
    let cases: [Case; 5] = [
        ("IV.B rotational (2 robots)", 5, Box::new(paper_scene)),
        ("crowd (10 robots)", 5, Box::new(crowd_of(5))),
        ("crowd (100 robots)", 5, Box::new(crowd_of(50))),
        ("crowd (1,000 robots)", 5, Box::new(crowd_of(500))),
        ("crowd (10,000 robots)", 2, Box::new(crowd_of(5000))),
    ];
    for (name, samples, make) in cases {
        let mut sim = make();
        let mut raw = RawWorld::from_sim(&mut sim);
        let robots = raw.robots.len() as f64;
        let rate_hz = 1.0 / f64::from(raw.parameters.dt);
        let raw_s = per_tick_s(samples, || (0..TICKS).for_each(|_| raw.tick()));
        let plugin_s = per_tick_s(samples, || sim.step(TICKS));
        let frames_s = per_tick_s(samples, || (0..TICKS).for_each(|_| sim.update()));
        println!(
            "| {name} | {samples} | {:.2} us | {:.2} us | {:.2} | {:.2} us | {:.0} | {:.0} | \
             {:.2e} | {:.2}x |",
            raw_s * 1e6,
            plugin_s * 1e6,
            plugin_s / raw_s,
            frames_s * 1e6,
            raw_s * 1e9 / robots,
            plugin_s * 1e9 / robots,
            robots / plugin_s,
            1.0 / (plugin_s * rate_hz),
        );
    }
    println!();
}

#[divan::bench(sample_count = 10)]
fn paper_raw_rapier(bencher: Bencher) {
    let mut raw = RawWorld::from_sim(&mut paper_scene());
    bencher.bench_local(|| (0..TICKS).for_each(|_| raw.tick()));
}

#[divan::bench(sample_count = 10)]
fn paper_plugin(bencher: Bencher) {
    let mut sim = paper_scene();
    bencher.bench_local(|| sim.step(TICKS));
}

#[divan::bench(sample_count = 5)]
fn crowd_1000_raw_rapier(bencher: Bencher) {
    let mut raw = RawWorld::from_sim(&mut crowd::crowd(500, &SensingSpec::default()));
    bencher.bench_local(|| (0..TICKS).for_each(|_| raw.tick()));
}

#[divan::bench(sample_count = 5)]
fn crowd_1000_plugin(bencher: Bencher) {
    let mut sim = crowd::crowd(500, &SensingSpec::default());
    bencher.bench_local(|| sim.step(TICKS));
}

/// The tick of a world with nothing in it: the schedule's own cost (every system of the
/// tick with empty queries, and Rapier's step of an empty world), per 240 ticks.
#[divan::bench(sample_count = 10)]
fn empty_world_plugin(bencher: Bencher) {
    let mut sim = HeadlessSim::new(240.0);
    sim.step(TICKS);
    bencher.bench_local(|| sim.step(TICKS));
}

/// The floor under [`empty_world_plugin`]: a Bevy app with nothing but its time and task
/// pools and bevy_rapier's default physics systems in the fixed schedule, its fixed
/// schedules (those it has) run in order once a tick on one thread, as `HeadlessSim` runs
/// them, per 240 ticks.
#[divan::bench(sample_count = 10)]
fn empty_world_bare_bevy_rapier(bencher: Bencher) {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        TransformPlugin,
        RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
    ));
    app.finish();
    app.cleanup();
    app.update();
    let schedules = app.world().resource::<Schedules>();
    let labels: Vec<_> = (app
        .world()
        .resource::<FixedMainScheduleOrder>()
        .labels
        .iter())
    .filter(|label| schedules.contains(**label))
    .copied()
    .collect();
    for label in &labels {
        app.edit_schedule(*label, |schedule| {
            schedule.set_executor(SingleThreadedExecutor::new());
        });
    }
    let mut tick = move || {
        for label in &labels {
            app.world_mut().run_schedule(*label);
        }
        app.world_mut().clear_trackers();
    };
    (0..TICKS).for_each(|_| tick());
    bencher.bench_local(|| (0..TICKS).for_each(|_| tick()));
}
