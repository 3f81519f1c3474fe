//! The Bevy app's backbone: one fixed-rate tick in `FixedUpdate`, its phases as system
//! sets around Rapier's step, and a Rapier world in the plane (no gravity: the floor is
//! implicit and wheel forces come from the chassis model).
//!
//! ```text
//! FixedUpdate: Sense -> Estimate -> Control -> Actuate -> [Rapier: SyncBackend ->
//!              StepSimulation -> Writeback] -> Record
//! ```

mod clock;

pub use clock::*;

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;
use bevy_rapier2d::rapier::dynamics::IntegrationParameters;

/// Heading of a body rotated about z, rad, counter-clockwise from +x.
pub fn heading_rad(transform: &Transform) -> f64 {
    let q = transform.rotation;
    2.0 * f64::from(q.z).atan2(f64::from(q.w))
}

/// Default fixed tick (physics) rate, Hz.
pub const DEFAULT_PHYSICS_RATE_HZ: f64 = 240.0;

/// The phases of one fixed tick, in the order they run (`docs/conventions.md`, "The tick").
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TickSystems {
    /// Sensors take measurements (sonar, vision tracker, GPS, compass).
    Sense,
    /// Measured robot poses become the cluster state by forward kinematics.
    Estimate,
    /// The cluster-space controller and the avoidance law, at the controller's own rate.
    Control,
    /// Robot-level velocity control: wheel-speed loops and wheel forces on the bodies.
    Actuate,
    /// After Rapier's step: ground truth, measurements and metrics are recorded.
    Record,
}

/// Starts the fixed tick afresh at `physics_rate_hz` (elapsed time zero) with Rapier
/// stepping `1 / physics_rate_hz` s per tick: at start-up, and when a viewer respawns a
/// scene, which may ask for another rate.
pub fn restart_clock(world: &mut World, physics_rate_hz: f64) {
    world.insert_resource(Time::<Fixed>::from_hz(physics_rate_hz));
    world.insert_resource(TimestepMode::Fixed {
        dt: (1.0 / physics_rate_hz) as f32,
        substeps: 1,
    });
}

/// Sets up the fixed tick at `physics_rate_hz`, Rapier in `FixedUpdate` with zero
/// gravity, and the order of [`TickSystems`] around Rapier's [`PhysicsSet`]s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationPlugin {
    /// Fixed tick rate, Hz; Rapier takes one step of `1 / physics_rate_hz` s per tick.
    pub physics_rate_hz: f64,
}

impl Default for SimulationPlugin {
    fn default() -> Self {
        Self {
            physics_rate_hz: DEFAULT_PHYSICS_RATE_HZ,
        }
    }
}

impl Plugin for SimulationPlugin {
    fn build(&self, app: &mut App) {
        assert!(
            self.physics_rate_hz.is_finite() && self.physics_rate_hz > 0.0,
            "SimulationPlugin: physics_rate_hz = {} must be a positive number of ticks per second",
            self.physics_rate_hz
        );
        if !app.is_plugin_added::<TransformPlugin>() {
            app.add_plugins(TransformPlugin);
        }
        let planar_world = RapierContextInitialization::InitializeDefaultRapierContext {
            integration_parameters: IntegrationParameters::default(),
            rapier_configuration: RapierConfiguration {
                gravity: Vec2::ZERO,
                ..RapierConfiguration::new(1.0)
            },
        };
        restart_clock(app.world_mut(), self.physics_rate_hz);
        app.add_plugins(
            RapierPhysicsPlugin::<NoUserData>::default()
                .in_fixed_schedule()
                .with_custom_initialization(planar_world),
        )
        .configure_sets(
            FixedUpdate,
            (
                TickSystems::Sense,
                TickSystems::Estimate,
                TickSystems::Control,
                TickSystems::Actuate,
            )
                .chain()
                .before(PhysicsSet::SyncBackend),
        )
        .configure_sets(
            FixedUpdate,
            TickSystems::Record.after(PhysicsSet::Writeback),
        );
    }
}
