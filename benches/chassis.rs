//! Per-tick cost of the chassis systems plus the Rapier step, for 2, 100 and 1,000 robots
//! driving in circles on a grid (half AmigoBots, half omnibots, 1.5 m apart so that they do
//! not touch).

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use clusterspace::chassis::{ChassisPlugin, DriveCommand, amigobot, chassis_bundle, omnibot};
use clusterspace::math::BodyVelocity;
use clusterspace::sim::{DEFAULT_PHYSICS_RATE_HZ, SimulationPlugin};
use divan::Bencher;

fn main() {
    divan::main();
}

/// A headless app with `robots` robots, warmed up by one second of simulated time; with
/// `chassis` false the chassis systems are left out (Rapier alone, bodies coasting).
fn app_with_robots(robots: usize, chassis: bool) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, SimulationPlugin::default()));
    if chassis {
        app.add_plugins(ChassisPlugin);
    }
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / DEFAULT_PHYSICS_RATE_HZ,
    )));
    app.finish();
    app.cleanup();
    let columns = (robots as f64).sqrt().ceil() as usize;
    for i in 0..robots {
        let position = Vec2::new((i % columns) as f32, (i / columns) as f32) * 1.5;
        let model = if i % 2 == 0 { amigobot() } else { omnibot() };
        app.world_mut()
            .spawn(chassis_bundle(model, position, 0.0))
            .insert(DriveCommand(BodyVelocity {
                forward_m_s: 0.3,
                lateral_m_s: 0.0,
                yaw_rate_rad_s: 1.0,
            }));
    }
    for _ in 0..=DEFAULT_PHYSICS_RATE_HZ as usize {
        app.update();
    }
    app
}

#[divan::bench(args = [2, 100, 1000], sample_count = 30)]
fn chassis_and_rapier_step(bencher: Bencher, robots: usize) {
    let mut app = app_with_robots(robots, true);
    bencher.bench_local(|| app.update());
}

/// The same bodies without the chassis systems: the baseline cost of Bevy and Rapier.
#[divan::bench(args = [2, 100, 1000], sample_count = 30)]
fn rapier_step_only(bencher: Bencher, robots: usize) {
    let mut app = app_with_robots(robots, false);
    bencher.bench_local(|| app.update());
}
