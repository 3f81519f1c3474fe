//! Sensors as systems in [`TickSystems::Sense`], each at its own rate, with its own noise
//! and failures; the estimator and the avoidance law read what they write. Ground truth
//! (the bodies' transforms) stays available for metrics.
//!
//! | sensor | configure with | reads out | set |
//! |---|---|---|---|
//! | sonar ring (IV.A) | [`SonarRing`] on a robot | [`SonarReadings`], [`SonarDebugRays`] | [`SensorSystems::Sonar`] |
//! | overhead vision tracker (IV.B) | [`OverheadTracker`] resource, [`VisionTarget`] on robots and obstacles | [`VisionFix`] | [`SensorSystems::Vision`] |
//! | GPS (IV.A) | [`GpsReceiver`] on a robot, [`GpsCommonError`] resource | [`GpsFix`] | [`SensorSystems::Gps`] |
//! | compass (IV.A) | [`Compass`] on a robot | [`CompassReading`] | [`SensorSystems::Compass`] |
//!
//! Each configuration has a `ground_truth` switch: exact values, every tick. All noise
//! comes from [`NoiseStream`]s keyed by the scene's [`SensorSeed`], the sensor kind and the
//! robot's [`Name`] (or entity index), so that no sensor's settings change another's noise.
//!
//! [`TickSystems::Sense`]: crate::sim::TickSystems::Sense

mod gnss;
mod plugin;
mod sonar;
mod vision;

pub use gnss::*;
pub use plugin::*;
pub use sonar::*;
pub use vision::*;

use bevy::prelude::*;

use crate::math::NoiseStream;

/// The scene's seed for all sensor noise.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorSeed(pub u64);

/// The noise stream of sensor `kind` on `entity`: keyed by its name when it has one, so
/// that spawn order does not matter, else by its entity index.
pub(crate) fn noise_stream(
    seed: &SensorSeed,
    kind: &str,
    entity: Entity,
    name: Option<&Name>,
) -> NoiseStream {
    match name {
        Some(name) => NoiseStream::new(seed.0, &format!("{kind}/{}", name.as_str()), 0),
        None => NoiseStream::new(seed.0, kind, u64::from(entity.index_u32())),
    }
}
