//! Shared helpers for the headless integration tests: an app with a fixed timestep that
//! advances exactly one physics tick per `update()`.

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use clusterspace::sim::SimulationPlugin;

/// A headless app at `physics_rate_hz`, already past the first update (which runs no
/// fixed tick), so that each later `update()` runs exactly one fixed tick.
pub fn test_app(physics_rate_hz: f64) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, SimulationPlugin { physics_rate_hz }))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / physics_rate_hz,
        )));
    app.finish();
    app.cleanup();
    app.update();
    app
}

/// Runs `ticks` fixed ticks.
pub fn step(app: &mut App, ticks: usize) {
    for _ in 0..ticks {
        app.update();
    }
}
