//! GPS and compass, as on the paper's AmigoBots (IV.A): a WAAS GPS receiver (Garmin 18)
//! and a digital compass (Devantech CMPS03). Each reading reaches the controller after its
//! sensor's latency; ground truth has none.

use bevy::prelude::*;

use super::{DelayLine, SensorSeed, noise_stream};
use super::{FaultSensor, SensorFaults, SensorHealth, sensor_health};
use crate::math::{GaussMarkov, MathResult, NoiseStream, positive, wrap_angle};
use crate::sim::{SampleClock, heading_rad, state_time_s};

/// A GPS receiver on a robot. Its error is the scene's common error ([`GpsCommonError`],
/// shared by every receiver) plus an independent white part of its own.
#[derive(Component, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Component)]
#[require(GpsFix, GpsSampler)]
pub struct GpsReceiver {
    /// Fixes per second, Hz.
    pub rate_hz: f64,
    /// Standard deviation of this receiver's own error, per axis, m.
    pub sigma_m: f64,
    /// Time from a fix's epoch to its arrival at the controller, s.
    pub latency_s: f64,
    /// Ground truth: the exact position every tick, no error of any kind, no latency.
    pub ground_truth: bool,
}

/// Latency of a Garmin GPS 18 fix at its factory settings, s: the data of a burst refer to
/// the pulse-per-second epoch before it, and its first two sentences (GPRMC, 74
/// characters, and GPGGA, 82) take 156 / 480 s at 4800 baud (GPS 18 Technical
/// Specifications, section 4.2, tables 2 and 3).
pub const GARMIN_18_LATENCY_S: f64 = (74.0 + 82.0) / 480.0;

/// Latency of a Devantech CMPS03 reading, s: its PWM cycle is 65 ms low plus a 1 to 37 ms
/// pulse (CMPS03 documentation), so a decoded bearing is up to about 0.1 s old.
pub const CMPS03_LATENCY_S: f64 = 0.1;

impl Default for GpsReceiver {
    /// 1 fix/s (the Garmin 18's default output rate), 0.5 m of independent error per axis
    /// (with [`GpsCommonError`]'s default the total is the paper's +-3 m, 95 %), and
    /// [`GARMIN_18_LATENCY_S`].
    fn default() -> Self {
        Self {
            rate_hz: 1.0,
            sigma_m: 0.5,
            latency_s: GARMIN_18_LATENCY_S,
            ground_truth: false,
        }
    }
}

impl GpsReceiver {
    /// Age beyond which a fix is stale and not used, s: its latency plus two fix periods
    /// (a fix has been missed).
    pub fn stale_after_s(&self) -> f64 {
        self.latency_s + 2.0 / self.rate_hz
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        positive("GPS rate (Hz)", self.rate_hz, false)?;
        positive("GPS sigma (m)", self.sigma_m, true)?;
        positive("GPS latency (s)", self.latency_s, true)?;
        Ok(())
    }
}

impl GpsCommonError {
    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        positive("GPS common bias sigma (m)", self.sigma_m, true)?;
        positive(
            "GPS common bias correlation time (s)",
            self.correlation_time_s,
            false,
        )?;
        Ok(())
    }
}

impl Compass {
    /// Age beyond which a reading is stale and not used, s: its latency plus two reading
    /// periods.
    pub fn stale_after_s(&self) -> f64 {
        self.latency_s + 2.0 / self.rate_hz
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        positive("compass rate (Hz)", self.rate_hz, false)?;
        positive("compass sigma (rad)", self.sigma_rad, true)?;
        positive("compass latency (s)", self.latency_s, true)?;
        Ok(())
    }
}

/// The part of the GPS error that receivers a few metres apart share (same satellites,
/// same atmosphere): a Gauss-Markov bias per axis, drifting over minutes (`docs/sensors.md`).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct GpsCommonError {
    /// Whether the shared bias is applied.
    pub enabled: bool,
    /// Stationary standard deviation of the bias, per axis, m.
    pub sigma_m: f64,
    /// Correlation time of the bias, s.
    pub correlation_time_s: f64,
}

impl Default for GpsCommonError {
    /// The paper's +-3 m as a 95 % bound is sigma = 3 / 1.96 = 1.53 m in all; with 0.5 m
    /// independent per receiver, the shared part is sqrt(1.53² - 0.5²) = 1.45 m, with a
    /// 5-minute correlation time.
    fn default() -> Self {
        let total = 3.0 / 1.96f64;
        let independent = GpsReceiver::default().sigma_m;
        Self {
            enabled: true,
            sigma_m: (total * total - independent * independent).sqrt(),
            correlation_time_s: 300.0,
        }
    }
}

/// The shared bias's current value and its noise stream.
#[derive(
    Resource, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Resource)]
pub struct GpsCommonBias {
    axes: Option<[GaussMarkov; 2]>,
    stream: Option<NoiseStream>,
    /// The bias now, world frame, m.
    #[serde(with = "crate::sim::serde_vec2")]
    pub value_m: Vec2,
}

/// A GPS fix.
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
pub struct GpsMeasurement {
    /// Measured position, world frame, m.
    #[serde(with = "crate::sim::serde_vec2")]
    pub position_m: Vec2,
    /// When it was taken (state time), s.
    pub time_s: f64,
}

/// A receiver's latest fix to have arrived.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct GpsFix {
    /// The latest fix that has arrived, `None` before the first.
    pub latest: Option<GpsMeasurement>,
    /// True when `latest` is older than the receiver's [`GpsReceiver::stale_after_s`], or
    /// missing.
    pub stale: bool,
}

/// A receiver's sampling state, apart from its settings ([`GpsReceiver`]) and its output
/// ([`GpsFix`]): the fixes still on their way, when the next fix is due and its noise
/// stream. Saved and restored whole with the fix, so that a restored run draws as the
/// saved one would.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct GpsSampler {
    /// Fixes taken whose latency has not yet passed.
    #[reflect(ignore)]
    in_flight: DelayLine<GpsMeasurement>,
    /// When the next fix is due (from the first tick the receiver is seen).
    clock: Option<SampleClock>,
    /// The receiver's own noise (taken at its first fix).
    stream: Option<NoiseStream>,
}

/// A digital compass on a robot.
#[derive(Component, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Component)]
#[require(CompassReading, CompassSampler)]
pub struct Compass {
    /// Readings per second, Hz.
    pub rate_hz: f64,
    /// Standard deviation of the heading error, rad.
    pub sigma_rad: f64,
    /// Time from a reading to its arrival at the controller, s.
    pub latency_s: f64,
    /// Ground truth: the exact heading every tick, no latency.
    pub ground_truth: bool,
}

impl Default for Compass {
    /// The paper's +-5 deg as a 95 % bound: sigma = 5 / 1.96 = 2.55 deg; 10 readings/s;
    /// [`CMPS03_LATENCY_S`].
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            sigma_rad: (5.0 / 1.96f64).to_radians(),
            latency_s: CMPS03_LATENCY_S,
            ground_truth: false,
        }
    }
}

/// A compass reading.
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
pub struct CompassMeasurement {
    /// Measured heading, rad, counter-clockwise from world +x.
    pub heading_rad: f64,
    /// When it was taken (state time), s.
    pub time_s: f64,
}

/// A compass's latest reading to have arrived.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct CompassReading {
    /// The latest reading that has arrived, `None` before the first.
    pub latest: Option<CompassMeasurement>,
    /// True when `latest` is older than the compass's [`Compass::stale_after_s`], or
    /// missing.
    pub stale: bool,
}

/// A compass's sampling state, apart from its settings ([`Compass`]) and its output
/// ([`CompassReading`]): the readings still on their way, when the next one is due and
/// its noise stream. Saved and restored whole with the reading.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct CompassSampler {
    /// Readings taken whose latency has not yet passed.
    #[reflect(ignore)]
    in_flight: DelayLine<CompassMeasurement>,
    /// When the next reading is due (from the first tick the compass is seen).
    clock: Option<SampleClock>,
    /// The compass's noise (taken at its first reading).
    stream: Option<NoiseStream>,
}

/// Advances the shared GPS bias by one tick.
pub fn drift_gps_common_bias(
    time: Res<Time>,
    seed: Res<SensorSeed>,
    config: Res<GpsCommonError>,
    mut bias: ResMut<GpsCommonBias>,
) {
    if !config.enabled {
        bias.value_m = Vec2::ZERO;
        return;
    }
    let bias = &mut *bias;
    let stream = bias
        .stream
        .get_or_insert_with(|| NoiseStream::new(seed.0, "gps-common", 0));
    let axes = bias.axes.get_or_insert_with(|| {
        [0, 1].map(|_| GaussMarkov::new(config.sigma_m, config.correlation_time_s, stream))
    });
    let dt_s = time.delta_secs_f64();
    let x = axes[0].step(dt_s, stream);
    let y = axes[1].step(dt_s, stream);
    bias.value_m = Vec2::new(x as f32, y as f32);
}

/// What [`take_gps_fixes`] reads and writes of each receiver.
type GpsReceiverItem = (
    Entity,
    Option<&'static Name>,
    &'static GpsReceiver,
    &'static Transform,
    &'static mut GpsFix,
    &'static mut GpsSampler,
    Option<&'static SensorFaults>,
);

/// What [`read_compasses`] reads and writes of each compass.
type CompassItem = (
    Entity,
    Option<&'static Name>,
    &'static Compass,
    &'static Transform,
    &'static mut CompassReading,
    &'static mut CompassSampler,
    Option<&'static SensorFaults>,
);

/// What a receiver or compass reports now of `value`, given its health: the value, the
/// last reported one again (frozen), or nothing (blackout).
fn as_reported<T: Copy>(health: SensorHealth, value: T, last: Option<T>) -> Option<T> {
    match health {
        SensorHealth::Working => Some(value),
        SensorHealth::Frozen => Some(last.unwrap_or(value)),
        SensorHealth::Blackout => None,
    }
}

/// Whether a measurement taken at `taken_s` (none: never) is stale at `now_s`.
fn is_stale(taken_s: Option<f64>, now_s: f64, stale_after_s: f64) -> bool {
    taken_s.is_none_or(|t| now_s - t > stale_after_s + 1e-9)
}

/// Takes a fix on every receiver that is due, delivers the fixes whose latency has
/// passed, and marks old ones stale; a receiver in a blackout takes none, a frozen one
/// repeats its last position ([`SensorFaults`]).
pub fn take_gps_fixes(
    time: Res<Time>,
    seed: Res<SensorSeed>,
    bias: Res<GpsCommonBias>,
    mut receivers: Query<GpsReceiverItem>,
) {
    let now_s = state_time_s(&time);
    for (entity, name, receiver, pose, mut fix, mut sampler, faults) in &mut receivers {
        let sampler = &mut *sampler;
        let health = sensor_health(faults, FaultSensor::Gps);
        let last = fix.latest.map(|m| m.position_m);
        let truth = pose.translation.truncate();
        let clock = sampler
            .clock
            .get_or_insert_with(|| SampleClock::new(receiver.rate_hz, now_s));
        if receiver.ground_truth {
            if let Some(position_m) = as_reported(health, truth, last) {
                fix.latest = Some(GpsMeasurement {
                    position_m,
                    time_s: now_s,
                });
            }
        } else {
            if clock.due(now_s) {
                let stream = sampler
                    .stream
                    .get_or_insert_with(|| noise_stream(&seed, "gps", entity, name));
                let own = Vec2::new(
                    stream.normal(receiver.sigma_m) as f32,
                    stream.normal(receiver.sigma_m) as f32,
                );
                if let Some(position_m) = as_reported(health, truth + bias.value_m + own, last) {
                    sampler.in_flight.send(
                        now_s + receiver.latency_s,
                        GpsMeasurement {
                            position_m,
                            time_s: now_s,
                        },
                    );
                }
            }
            if let Some(arrived) = sampler.in_flight.arrived(now_s).last() {
                fix.latest = Some(arrived);
            }
        }
        let stale = is_stale(
            fix.latest.map(|m| m.time_s),
            now_s,
            receiver.stale_after_s(),
        );
        if fix.stale != stale {
            fix.stale = stale;
        }
    }
}

/// Takes a reading on every compass that is due, delivers the readings whose latency has
/// passed, and marks old ones stale; a compass in a blackout takes none, a frozen one
/// repeats its last heading ([`SensorFaults`]).
pub fn read_compasses(time: Res<Time>, seed: Res<SensorSeed>, mut compasses: Query<CompassItem>) {
    let now_s = state_time_s(&time);
    for (entity, name, compass, pose, mut reading, mut sampler, faults) in &mut compasses {
        let sampler = &mut *sampler;
        let health = sensor_health(faults, FaultSensor::Compass);
        let last = reading.latest.map(|m| m.heading_rad);
        let truth = heading_rad(pose);
        let clock = sampler
            .clock
            .get_or_insert_with(|| SampleClock::new(compass.rate_hz, now_s));
        if compass.ground_truth {
            if let Some(heading_rad) = as_reported(health, truth, last) {
                reading.latest = Some(CompassMeasurement {
                    heading_rad,
                    time_s: now_s,
                });
            }
        } else {
            if clock.due(now_s) {
                let noise = sampler
                    .stream
                    .get_or_insert_with(|| noise_stream(&seed, "compass", entity, name))
                    .normal(compass.sigma_rad);
                if let Some(heading_rad) = as_reported(health, wrap_angle(truth + noise), last) {
                    sampler.in_flight.send(
                        now_s + compass.latency_s,
                        CompassMeasurement {
                            heading_rad,
                            time_s: now_s,
                        },
                    );
                }
            }
            if let Some(arrived) = sampler.in_flight.arrived(now_s).last() {
                reading.latest = Some(arrived);
            }
        }
        let stale = is_stale(
            reading.latest.map(|m| m.time_s),
            now_s,
            compass.stale_after_s(),
        );
        if reading.stale != stale {
            reading.stale = stale;
        }
    }
}
