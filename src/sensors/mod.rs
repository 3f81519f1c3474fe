//! Sensors as systems in [`TickSystems::Sense`], each at its own rate, with its own noise
//! and failures; the estimator and the avoidance law read what they write. Ground truth
//! (the bodies' transforms) stays available for metrics.
//!
//! | sensor | configure with | reads out | set |
//! |---|---|---|---|
//! | sonar ring (IV.A) | [`SonarRing`] on a robot | [`SonarReadings`], [`SonarDebugRays`] (its sampling state apart, [`SonarSampler`]) | [`SensorSystems::Sonar`] |
//! | overhead vision tracker (IV.B) | [`OverheadTracker`] resource, [`VisionTarget`] on robots and obstacles | [`VisionFix`] | [`SensorSystems::Vision`] |
//! | GPS (IV.A) | [`GpsReceiver`] on a robot, [`GpsCommonError`] resource | [`GpsFix`] (its sampling state apart, [`GpsSampler`]) | [`SensorSystems::Gps`] |
//! | compass (IV.A) | [`Compass`] on a robot | [`CompassReading`] (its sampling state apart, [`CompassSampler`]) | [`SensorSystems::Compass`] |
//!
//! Each configuration has a `ground_truth` switch: exact values, every tick. Each
//! sensor obeys its fault switch in [`SensorFaults`] (out, or frozen at its last reading). All noise
//! comes from [`NoiseStream`]s keyed by the scene's [`SensorSeed`], the sensor kind and the
//! robot's [`Name`] (or entity index), so that no sensor's settings change another's noise.
//!
//! [`TickSystems::Sense`]: crate::sim::TickSystems::Sense

mod gnss;
mod health;
mod plugin;
mod sonar;
mod vision;

pub use gnss::*;
pub use health::*;
pub use plugin::*;
pub use sonar::*;
pub use vision::*;

use std::collections::VecDeque;

use bevy::prelude::*;

use crate::math::NoiseStream;

/// Measurements on their way through a sensor's latency, in the order they were taken.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DelayLine<T> {
    in_flight: VecDeque<(f64, T)>,
}

impl<T> Default for DelayLine<T> {
    fn default() -> Self {
        Self {
            in_flight: VecDeque::new(),
        }
    }
}

impl<T> DelayLine<T> {
    /// Sends `measurement`, to arrive at `delivered_at_s` (state time), s. Measurements
    /// must be sent in order of arrival.
    pub fn send(&mut self, delivered_at_s: f64, measurement: T) {
        self.in_flight.push_back((delivered_at_s, measurement));
    }

    /// Removes and returns, oldest first, every measurement that has arrived by `now_s`.
    pub fn arrived(&mut self, now_s: f64) -> impl Iterator<Item = T> + '_ {
        // A tolerance of 1 ns so that a latency of a whole number of ticks arrives on time.
        let due = self
            .in_flight
            .iter()
            .take_while(|(at, _)| *at <= now_s + 1e-9)
            .count();
        self.in_flight.drain(..due).map(|(_, m)| m)
    }

    /// The measurements in flight with their arrival times, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &(f64, T)> + '_ {
        self.in_flight.iter()
    }

    /// Measurements still in flight.
    pub fn len(&self) -> usize {
        self.in_flight.len()
    }

    /// Whether nothing is in flight.
    pub fn is_empty(&self) -> bool {
        self.in_flight.is_empty()
    }
}

/// The scene's seed for all sensor noise.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
#[reflect(Resource)]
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_delay_line_delivers_in_order_once_the_latency_has_passed() {
        let mut line = DelayLine::default();
        line.send(0.5, "a");
        line.send(0.75, "b");
        line.send(1.0, "c");
        assert_eq!(line.arrived(0.4).count(), 0);
        assert_eq!(line.arrived(0.75).collect::<Vec<_>>(), ["a", "b"]);
        assert_eq!(line.len(), 1);
        assert_eq!(line.arrived(2.0).collect::<Vec<_>>(), ["c"]);
        assert!(line.is_empty());
    }

    #[test]
    fn defaults_are_valid() {
        SonarRing::amigobot().validate().unwrap();
        OverheadTracker::default().validate().unwrap();
        GpsReceiver::default().validate().unwrap();
        GpsCommonError::default().validate().unwrap();
        Compass::default().validate().unwrap();
    }

    #[test]
    fn impossible_sensor_settings_are_refused_with_the_parameter_named() {
        let message = |r: crate::math::MathResult<()>| r.unwrap_err().to_string();
        let mut ring = SonarRing::amigobot();
        ring.transducers[3].max_range_m = 0.1;
        assert!(message(ring.validate()).contains("sonar maximum range"));
        let mut ring = SonarRing::amigobot();
        ring.effects.dropout_probability = 1.5;
        assert!(message(ring.validate()).contains("dropout probability is 1.5"));
        let mut ring = SonarRing::amigobot();
        ring.rays_per_beam = 0;
        assert!(message(ring.validate()).contains("rays per beam"));
        let tracker = OverheadTracker {
            frame_rate_hz: 0.0,
            ..Default::default()
        };
        assert!(message(tracker.validate()).contains("frame rate"));
        let tracker = OverheadTracker {
            footprint_max_m: Vec2::new(-1.0, 3.0),
            ..Default::default()
        };
        assert!(message(tracker.validate()).contains("footprint"));
        let gps = GpsReceiver {
            sigma_m: -1.0,
            ..Default::default()
        };
        assert!(message(gps.validate()).contains("GPS sigma"));
        let compass = Compass {
            rate_hz: f64::NAN,
            ..Default::default()
        };
        assert!(message(compass.validate()).contains("compass rate"));
        let gps = GpsReceiver {
            latency_s: -0.1,
            ..Default::default()
        };
        assert!(message(gps.validate()).contains("GPS latency"));
        let compass = Compass {
            latency_s: f64::INFINITY,
            ..Default::default()
        };
        assert!(message(compass.validate()).contains("compass latency"));
    }
}
