//! [`ClusterSpacePlugins`]: the whole simulator as one plugin group for an app.

use bevy::app::{PluginGroup, PluginGroupBuilder};
use bevy::ecs::schedule::ScheduleLabel;

use crate::chassis::ChassisPlugin;
use crate::control::ControlPlugin;
use crate::faults::FaultPlugin;
use crate::metrics::MetricsPlugin;
use crate::sensors::SensorPlugin;
use crate::sim::{BodyWriteback, RapierSetup, SimulationPlugin};

/// Cluster-space robots in a Bevy app: the tick and its phases, chassis dynamics on Rapier,
/// sensors, the cluster-space controller with avoidance, and the run's metrics.
///
/// | plugin | responsibility |
/// |---|---|
/// | [`SimulationPlugin`] | the tick's schedule and phases ([`crate::sim::TickSystems`]) around Rapier's step; Rapier itself unless the app brings its own; the halt at a number that is not finite |
/// | [`ChassisPlugin`] | wheel-speed loops and wheel-ground forces ([`crate::sim::TickSystems::Actuate`]); the robots' guard ([`crate::sim::TickSystems::Guard`]) |
/// | [`SensorPlugin`] | sonar, overhead tracker, GPS, compass ([`crate::sim::TickSystems::Sense`]), each obeying its fault switch |
/// | [`ControlPlugin`] | estimator and controller ([`crate::sim::TickSystems::Estimate`], [`crate::sim::TickSystems::Control`]); the clusters' guard, after the robots' |
/// | [`FaultPlugin`] | the scene's faults ([`crate::sim::TickSystems::Faults`]), through the switches of the sensors, wheels and controllers |
/// | [`MetricsPlugin`] | collisions, clearance, cluster errors ([`crate::sim::TickSystems::Record`]) |
///
/// By default the tick runs in `FixedUpdate` at 240 Hz and the group adds Rapier with zero
/// gravity. [`ClusterSpacePlugins::with_app_rapier`] uses the app's own
/// `RapierPhysicsPlugin` instead, leaving its gravity and clock alone; members can be
/// disabled or replaced as in any plugin group.
///
/// The smallest app (README.md, "Use it in your own Bevy app"), which runs 30 simulated
/// seconds as fast as the machine allows and fails unless its pair has passed its post
/// without a contact:
///
/// ```
/// use std::time::Duration;
///
/// use bevy::prelude::*;
/// use bevy::time::TimeUpdateStrategy;
/// use clusterspace::prelude::*;
///
/// fn main() -> AppExit {
///     App::new()
///         .add_plugins((MinimalPlugins, ClusterSpacePlugins::default()))
///         // Each update is one 1/240 s tick, as fast as the machine runs it.
///         .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
///             1.0 / 240.0,
///         )))
///         .add_systems(Startup, spawn)
///         .add_systems(FixedUpdate, judge_at_30_s.after(TickSystems::Record))
///         .run()
/// }
///
/// fn spawn(mut commands: Commands) {
///     commands
///         .spawn_obstacle(&ObstacleSpec::post((1.5, 0.3), 0.05))
///         .unwrap();
///     // Two omnibots 0.5 m apart about the origin, driving +x at 0.1 m/s; a pair's
///     // defaults avoid the post in robot 1's path.
///     let pair = ClusterBlueprint {
///         mission: MissionSpec::pair_velocity((0.1, 0.0), 0.25),
///         ..default()
///     };
///     commands.spawn_cluster(&pair).unwrap();
/// }
///
/// /// At 30 s: the pair is past its post without a contact, or the app fails.
/// fn judge_at_30_s(time: Res<Time>, metrics: Res<RunMetrics>, mut exit: MessageWriter<AppExit>) {
///     if time.elapsed_secs_f64() < 30.0 {
///         return;
///     }
///     let x_m = metrics.clusters[0].final_centroid_m[0];
///     println!(
///         "x = {x_m:.2} m, {} contacts, {:.3} m clear",
///         metrics.collisions, metrics.min_clearance_m
///     );
///     let passed = metrics.collisions == 0 && x_m > 2.0;
///     exit.write(if passed { AppExit::Success } else { AppExit::error() });
/// }
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClusterSpacePlugins {
    simulation: SimulationPlugin,
}

impl ClusterSpacePlugins {
    /// Runs the tick in `schedule` instead of `FixedUpdate`.
    pub fn in_schedule(mut self, schedule: impl ScheduleLabel) -> Self {
        self.simulation.schedule = schedule.intern();
        self
    }

    /// Ticks at `physics_rate_hz` (with the group's own Rapier; default 240 Hz).
    pub fn with_physics_rate_hz(mut self, physics_rate_hz: f64) -> Self {
        self.simulation.physics_rate_hz = physics_rate_hz;
        self
    }

    /// Writes the bodies back from the group's own Rapier as `writeback` says (default
    /// [`BodyWriteback::Tracked`]; `runner::HeadlessSim` uses
    /// [`BodyWriteback::Untracked`], which is cheaper where nothing draws).
    pub fn with_body_writeback(mut self, writeback: BodyWriteback) -> Self {
        self.simulation.writeback = writeback;
        self
    }

    /// Uses the `RapierPhysicsPlugin` the app adds, in the tick's schedule, instead of
    /// adding one: the app's gravity, `Time<Fixed>` and Rapier settings are kept. The app
    /// finishing without a Rapier, or with one that steps in another schedule (bevy_rapier's
    /// default is `PostUpdate`), panics with the fix.
    pub fn with_app_rapier(mut self) -> Self {
        self.simulation.rapier = RapierSetup::App;
        self
    }
}

impl PluginGroup for ClusterSpacePlugins {
    fn build(self) -> PluginGroupBuilder {
        PluginGroupBuilder::start::<Self>()
            .add(self.simulation)
            .add(ChassisPlugin)
            .add(SensorPlugin)
            .add(ControlPlugin)
            .add(FaultPlugin)
            .add(MetricsPlugin)
    }
}
