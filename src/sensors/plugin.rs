//! [`SensorPlugin`] and its system sets.

use bevy::prelude::*;

use super::{
    Compass, CompassReading, CompassSampler, GpsCommonBias, GpsCommonError, GpsFix, GpsReceiver,
    GpsSampler, OverheadTracker, SensorFaults, SensorSeed, SonarDebugRays, SonarReadings,
    SonarRing, SonarSampler, TrackerState, VisionFix, VisionTarget, drift_gps_common_bias,
    fire_sonar_rings, read_compasses, run_overhead_tracker, take_gps_fixes,
};
use crate::sim::{ResetSimulation, TickSystems, tick_schedule};

/// The sensors inside [`TickSystems::Sense`]. They read the world, not each other, so
/// their order only fixes when in the tick each one samples.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SensorSystems {
    /// Sonar rings.
    Sonar,
    /// The overhead vision tracker.
    Vision,
    /// The shared GPS bias, then each receiver's fix.
    Gps,
    /// Compasses.
    Compass,
}

/// Forgets the tracker's frames in flight and the shared GPS bias, for a fresh run.
fn reset_sensor_state(mut commands: Commands) {
    commands.insert_resource(TrackerState::default());
    commands.insert_resource(GpsCommonBias::default());
}

/// Sonar, vision, GPS and compass systems; needs [`crate::sim::SimulationPlugin`].
#[derive(Debug, Default, Clone, Copy)]
pub struct SensorPlugin;

impl Plugin for SensorPlugin {
    fn build(&self, app: &mut App) {
        let schedule = tick_schedule(app);
        app.register_type::<SensorFaults>()
            .register_type::<SonarRing>()
            .register_type::<SonarReadings>()
            .register_type::<SonarSampler>()
            .register_type::<SonarDebugRays>()
            .register_type::<GpsReceiver>()
            .register_type::<GpsCommonError>()
            .register_type::<GpsCommonBias>()
            .register_type::<GpsFix>()
            .register_type::<GpsSampler>()
            .register_type::<Compass>()
            .register_type::<CompassReading>()
            .register_type::<CompassSampler>()
            .register_type::<SensorSeed>()
            .register_type::<OverheadTracker>()
            .register_type::<VisionTarget>()
            .register_type::<VisionFix>()
            .register_type::<TrackerState>()
            .init_resource::<SensorSeed>()
            .init_resource::<OverheadTracker>()
            .init_resource::<TrackerState>()
            .init_resource::<GpsCommonError>()
            .init_resource::<GpsCommonBias>()
            .add_systems(ResetSimulation, reset_sensor_state)
            .configure_sets(
                schedule,
                (
                    SensorSystems::Sonar,
                    SensorSystems::Vision,
                    SensorSystems::Gps,
                    SensorSystems::Compass,
                )
                    .chain()
                    .in_set(TickSystems::Sense),
            )
            .add_systems(
                schedule,
                (
                    fire_sonar_rings.in_set(SensorSystems::Sonar),
                    run_overhead_tracker.in_set(SensorSystems::Vision),
                    (drift_gps_common_bias, take_gps_fixes)
                        .chain()
                        .in_set(SensorSystems::Gps),
                    read_compasses.in_set(SensorSystems::Compass),
                ),
            );
    }
}
