//! Sonar cost: nanoseconds per ray against 100, 1,000 and 10,000 static obstacles, and the
//! per-tick cost of a full eight-transducer ring (every transducer firing) for 2 and 1,000
//! robots. The sonar system runs on its own, as a registered system, after Rapier has
//! registered the colliders.

use std::time::Duration;

use bevy::ecs::system::SystemId;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_rapier2d::prelude::*;
use clusterspace::math::NoiseStream;
use clusterspace::sensors::{SensorPlugin, SonarRing, fire_sonar_rings};
use clusterspace::sim::{DEFAULT_PHYSICS_RATE_HZ, SimulationPlugin};
use divan::{Bencher, counter::ItemsCount};

fn main() {
    divan::main();
}

/// Side of the square world the obstacles and robots are scattered over, m.
const WORLD_SIDE_M: f32 = 100.0;

/// An app with `obstacles` round posts and `robots` AmigoBot-ringed bodies (every
/// transducer every tick), ready to fire.
fn sonar_world(obstacles: usize, robots: usize) -> (App, SystemId<(), Result>) {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, SimulationPlugin::default(), SensorPlugin))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / DEFAULT_PHYSICS_RATE_HZ,
        )));
    app.finish();
    app.cleanup();
    let mut place = NoiseStream::new(1, "bench", 0);
    let mut point = move || {
        Vec2::new(
            place.uniform_in(0.0, f64::from(WORLD_SIDE_M)) as f32,
            place.uniform_in(0.0, f64::from(WORLD_SIDE_M)) as f32,
        )
    };
    for _ in 0..obstacles {
        app.world_mut().spawn((
            RigidBody::Fixed,
            Collider::ball(0.1),
            Transform::from_translation(point().extend(0.0)),
        ));
    }
    let ring = SonarRing {
        ground_truth: true,
        ..SonarRing::amigobot()
    };
    for _ in 0..robots {
        app.world_mut().spawn((
            RigidBody::Fixed,
            Collider::ball(0.15),
            Transform::from_translation(point().extend(0.0)),
            ring.clone(),
        ));
    }
    for _ in 0..3 {
        app.update();
    }
    let system = app.world_mut().register_system(fire_sonar_rings);
    (app, system)
}

/// Rays one ground-truth AmigoBot ring casts per tick.
fn rays_per_ring() -> usize {
    let ring = SonarRing::amigobot();
    ring.transducers.len() * ring.rays_per_beam
}

#[divan::bench(args = [100, 1000, 10000], sample_count = 50)]
fn sonar_ray_against_static_obstacles(bencher: Bencher, obstacles: usize) {
    let (mut app, system) = sonar_world(obstacles, 1);
    bencher
        .counter(ItemsCount::new(rays_per_ring()))
        .bench_local(|| app.world_mut().run_system(system).unwrap().unwrap());
}

#[divan::bench(args = [2, 1000], sample_count = 30)]
fn full_ring_per_tick(bencher: Bencher, robots: usize) {
    let (mut app, system) = sonar_world(1000, robots);
    bencher
        .counter(ItemsCount::new(robots))
        .bench_local(|| app.world_mut().run_system(system).unwrap().unwrap());
}
