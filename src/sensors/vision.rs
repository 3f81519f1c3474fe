//! The overhead vision tracker of paper IV.B: a camera over the workspace that reports
//! robot poses and obstacle positions, with noise, latency and dropouts.

use bevy::prelude::*;

use super::{DelayLine, SensorSeed};
use super::{FaultSensor, SensorFaults, SensorHealth, sensor_health};
use crate::math::{MathError, MathResult, NoiseStream, positive, probability};
use crate::sim::{SampleClock, heading_rad, state_time_s};

/// The tracker's camera and image processing, for the whole workspace.
#[derive(Resource, Debug, Clone, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct OverheadTracker {
    /// Lower-left corner of the camera's footprint on the floor, world frame, m.
    pub footprint_min_m: Vec2,
    /// Upper-right corner of the footprint, m.
    pub footprint_max_m: Vec2,
    /// Frames per second, Hz.
    pub frame_rate_hz: f64,
    /// Time from a frame's capture to its measurements' delivery, s.
    pub latency_s: f64,
    /// Standard deviation of each position coordinate, m.
    pub position_sigma_m: f64,
    /// Standard deviation of robot headings, rad.
    pub heading_sigma_rad: f64,
    /// Probability that a target is missed in a frame.
    pub dropout_probability: f64,
    /// A measurement older than this (since capture) is marked stale, s.
    pub stale_after_s: f64,
    /// Ground truth: every target every tick, exact, no latency.
    pub ground_truth: bool,
}

impl Default for OverheadTracker {
    /// The paper's tracker (IV.B): a 15 ft x 15 ft workspace with its lower-left corner at
    /// the origin; position noise from "better than 0.5 in, 95 %" as sigma = 0.5 in / 1.96
    /// (6.5 mm, the 95 % bound read as 1.96 sigma); 15 frames/s, 0.1 s latency, 1 deg heading noise and 1 %
    /// dropouts are estimates for a student-built system. Stale after two frames past
    /// the latency.
    fn default() -> Self {
        let side_m = 15.0 * 0.3048;
        let frame_rate_hz = 15.0;
        let latency_s = 0.1;
        Self {
            footprint_min_m: Vec2::ZERO,
            footprint_max_m: Vec2::splat(side_m),
            frame_rate_hz,
            latency_s,
            position_sigma_m: 0.5 * 0.0254 / 1.96,
            heading_sigma_rad: 1f64.to_radians(),
            dropout_probability: 0.01,
            stale_after_s: latency_s + 2.0 / frame_rate_hz,
            ground_truth: false,
        }
    }
}

impl OverheadTracker {
    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        let (min, max) = (self.footprint_min_m, self.footprint_max_m);
        for (low, high) in [(min.x, max.x), (min.y, max.y)] {
            if !(low.is_finite() && high.is_finite() && high > low) {
                return Err(MathError::OutOfRange {
                    quantity: "tracker footprint size (m)",
                    value: f64::from(high - low),
                    allowed: "> 0 along x and y (max corner above and right of min)",
                });
            }
        }
        positive("tracker frame rate (Hz)", self.frame_rate_hz, false)?;
        positive("tracker latency (s)", self.latency_s, true)?;
        positive("tracker position sigma (m)", self.position_sigma_m, true)?;
        positive("tracker heading sigma (rad)", self.heading_sigma_rad, true)?;
        probability("tracker dropout probability", self.dropout_probability)?;
        positive("tracker stale-after time (s)", self.stale_after_s, false)?;
        Ok(())
    }

    /// Whether a world point lies in the camera's footprint.
    pub fn sees(&self, point_m: Vec2) -> bool {
        point_m.cmpge(self.footprint_min_m).all() && point_m.cmple(self.footprint_max_m).all()
    }
}

/// What the tracker is to measure on an entity.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Reflect)]
#[reflect(Component)]
#[require(VisionFix)]
pub enum VisionTarget {
    /// A robot: position and heading.
    Robot,
    /// An obstacle: position only (its shape is known from the scene).
    Obstacle,
}

/// One measurement of a target.
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
pub struct VisionMeasurement {
    /// Measured position, world frame, m.
    #[serde(with = "crate::sim::serde_vec2")]
    pub position_m: Vec2,
    /// Measured heading, rad (robots only).
    pub heading_rad: Option<f64>,
    /// When the frame was captured (state time), s.
    pub captured_at_s: f64,
    /// When the measurement reached the controller, s.
    pub delivered_at_s: f64,
}

/// The tracker's latest measurement of this target.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct VisionFix {
    /// The latest delivered measurement, `None` until one arrives.
    pub latest: Option<VisionMeasurement>,
    /// True when `latest` is older than the tracker's `stale_after_s`, or missing.
    pub stale: bool,
}

/// A measurement on its way through the tracker's latency.
#[derive(Debug, Clone, Copy, PartialEq, Reflect)]
struct InFlight {
    target: Entity,
    measurement: VisionMeasurement,
}

/// The tracker's frame clock, noise stream and measurements in flight.
#[derive(Resource, Debug, Default, Reflect)]
#[reflect(Resource)]
pub struct TrackerState {
    clock: Option<SampleClock>,
    stream: Option<NoiseStream>,
    #[reflect(ignore)]
    in_flight: DelayLine<InFlight>,
}

/// [`TrackerState`] as saved with a simulation's state (`replay::SimState`): each
/// measurement in flight names its target by a key `K` that outlives the entity.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct SavedTracker<K> {
    clock: Option<SampleClock>,
    stream: Option<NoiseStream>,
    /// The measurements in flight: when each arrives, s, its target and the measurement.
    in_flight: Vec<(f64, K, VisionMeasurement)>,
}

impl TrackerState {
    /// The state with each target named by `key`; measurements of a target `key` does
    /// not name are left out.
    pub fn save<K>(&self, key: impl Fn(Entity) -> Option<K>) -> SavedTracker<K> {
        SavedTracker {
            clock: self.clock,
            stream: self.stream.clone(),
            in_flight: self
                .in_flight
                .iter()
                .filter_map(|(at, f)| key(f.target).map(|k| (*at, k, f.measurement)))
                .collect(),
        }
    }

    /// The state `saved` holds, its targets found by `entity`; measurements of a target
    /// that is not found are left out.
    pub fn restore<K>(saved: &SavedTracker<K>, entity: impl Fn(&K) -> Option<Entity>) -> Self {
        let mut in_flight = DelayLine::default();
        for (at, key, measurement) in &saved.in_flight {
            if let Some(target) = entity(key) {
                in_flight.send(
                    *at,
                    InFlight {
                        target,
                        measurement: *measurement,
                    },
                );
            }
        }
        Self {
            clock: saved.clock,
            stream: saved.stream.clone(),
            in_flight,
        }
    }
}

/// A target as a frame sees it: its entity, kind, pose, the tracker's health and its last
/// measurement (position, heading), kept from frame to frame so that a frame allocates
/// nothing.
type FrameTarget = (
    Entity,
    VisionTarget,
    Transform,
    SensorHealth,
    Option<(Vec2, Option<f64>)>,
);

/// Captures a frame when one is due, delivers measurements whose latency has passed,
/// and marks old ones stale.
pub fn run_overhead_tracker(
    time: Res<Time>,
    seed: Res<SensorSeed>,
    tracker: Res<OverheadTracker>,
    mut state: ResMut<TrackerState>,
    mut order: Local<Vec<FrameTarget>>,
    mut targets: Query<(
        Entity,
        &VisionTarget,
        &Transform,
        &mut VisionFix,
        Option<&SensorFaults>,
    )>,
) {
    let now_s = state_time_s(&time);
    let state = &mut *state;
    let clock = state
        .clock
        .get_or_insert_with(|| SampleClock::new(tracker.frame_rate_hz, now_s));
    let frame_due = tracker.ground_truth || clock.due(now_s);
    if frame_due {
        let latency_s = if tracker.ground_truth {
            0.0
        } else {
            tracker.latency_s
        };
        let stream = state
            .stream
            .get_or_insert_with(|| NoiseStream::new(seed.0, "vision", 0));
        order.clear();
        order.extend(targets.iter().map(|(e, t, p, fix, faults)| {
            let last = fix.latest.map(|m| (m.position_m, m.heading_rad));
            (e, *t, *p, sensor_health(faults, FaultSensor::Vision), last)
        }));
        // Frame order follows entity order, so that the noise drawn for a target does not
        // depend on query iteration order.
        order.sort_unstable_by_key(|(e, ..)| *e);
        for &(entity, target, ref pose, health, last) in order.iter() {
            let truth = pose.translation.truncate();
            // Draw for every target every frame, seen or not, so that one target leaving the
            // footprint does not change another's noise.
            let missed = stream.chance(tracker.dropout_probability);
            let noise = Vec2::new(
                stream.normal(tracker.position_sigma_m) as f32,
                stream.normal(tracker.position_sigma_m) as f32,
            );
            let heading_noise = stream.normal(tracker.heading_sigma_rad);
            if health == SensorHealth::Blackout
                || !tracker.sees(truth)
                || (missed && !tracker.ground_truth)
            {
                continue;
            }
            let exact = tracker.ground_truth;
            let heading = heading_rad(pose);
            let measured = (
                if exact { truth } else { truth + noise },
                (target == VisionTarget::Robot).then(|| {
                    crate::math::wrap_angle(if exact {
                        heading
                    } else {
                        heading + heading_noise
                    })
                }),
            );
            // A frozen view repeats the target's last measurement as a fresh one.
            let (position_m, heading_rad) = match (health, last) {
                (SensorHealth::Frozen, Some(last)) => last,
                _ => measured,
            };
            state.in_flight.send(
                now_s + latency_s,
                InFlight {
                    target: entity,
                    measurement: VisionMeasurement {
                        position_m,
                        heading_rad,
                        captured_at_s: now_s,
                        delivered_at_s: now_s + latency_s,
                    },
                },
            );
        }
    }
    for next in state.in_flight.arrived(now_s) {
        if let Ok((_, _, _, mut fix, _)) = targets.get_mut(next.target) {
            fix.latest = Some(next.measurement);
        }
    }
    for (_, _, _, mut fix, _) in &mut targets {
        let stale = fix
            .latest
            .is_none_or(|m| now_s - m.captured_at_s > tracker.stale_after_s + 1e-9);
        if fix.stale != stale {
            fix.stale = stale;
        }
    }
}
