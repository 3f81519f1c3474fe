//! Sonar rings: transducers fired in sequence, each beam a cone sampled by ray casts.

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use bevy_rapier2d::prelude::*;
use bevy_rapier2d::rapier::dynamics::RigidBodyHandle;
use bevy_rapier2d::rapier::math::Pose;
use bevy_rapier2d::rapier::parry::bounding_volume::Aabb;
use bevy_rapier2d::rapier::parry::query::{Ray, RayIntersection};
use bevy_rapier2d::rapier::parry::shape::Shape;
use smallvec::SmallVec;
use std::collections::VecDeque;

use super::{FaultSensor, SensorFaults, SensorHealth, sensor_health};
use super::{SensorSeed, noise_stream};
use crate::math::{MathError, MathResult, NoiseStream, positive, probability};
use crate::sim::{SampleClock, heading_rad, state_time_s};

/// One transducer of a ring, in the body frame (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq, Reflect)]
pub struct Transducer {
    /// Position on the body, m.
    pub position_m: Vec2,
    /// Beam axis, rad, counter-clockwise from body x.
    pub azimuth_rad: f32,
    /// Full angle of the beam's cone, rad.
    pub aperture_rad: f64,
    /// Echoes closer than this are lost in the transducer's ring-down, m.
    pub min_range_m: f64,
    /// Nothing farther than this returns, m.
    pub max_range_m: f64,
}

impl Transducer {
    /// Directions of `rays` rays spread evenly across the cone, rad from the beam axis
    /// (one ray: the axis alone).
    pub fn ray_offsets_rad(&self, rays: usize) -> impl Iterator<Item = f64> + '_ {
        let n = rays.max(1);
        (0..n).map(move |i| {
            if n == 1 {
                0.0
            } else {
                self.aperture_rad * (i as f64 / (n - 1) as f64 - 0.5)
            }
        })
    }
}

/// The physical effects of a sonar, each on by default.
#[derive(Debug, Clone, Copy, PartialEq, Reflect)]
pub struct SonarEffects {
    /// Constant part of the range noise's standard deviation, m.
    pub range_sigma_m: f64,
    /// Part of the range noise's standard deviation proportional to range, m per m.
    pub range_sigma_per_m: f64,
    /// Probability that a ping returns nothing although something is in range.
    pub dropout_probability: f64,
    /// Probability that a ping returns a spurious range, uniform in [min, max].
    pub outlier_probability: f64,
    /// A ray meeting a surface at more than this angle from its normal is reflected away
    /// (specular loss), rad.
    pub max_incidence_rad: f64,
}

/// A ring of sonar transducers on a robot.
#[derive(Component, Debug, Clone, PartialEq, Reflect)]
#[reflect(Component)]
#[require(SonarReadings, SonarSampler, SonarDebugRays)]
pub struct SonarRing {
    /// The transducers, in firing order.
    pub transducers: Vec<Transducer>,
    /// Time between one transducer's ping and the next one's, s (a full cycle takes
    /// `transducers.len()` times this).
    pub firing_interval_s: f64,
    /// Rays cast across each cone (1: the axis alone).
    pub rays_per_beam: usize,
    /// Noise, dropouts, outliers and specular loss.
    pub effects: SonarEffects,
    /// Ground truth: every transducer every tick, the nearest surface in the cone, no
    /// effects.
    pub ground_truth: bool,
    /// Whether a transducer also hears other robots' pings, as rings on one frequency do
    /// (cross-talk): a ping fired towards it from inside its cone, arriving within its
    /// listening window, reads as an echo at the range its arrival time implies.
    pub crosstalk: bool,
    /// When the ring's first ping is, after the tick it first runs, s: its place in a
    /// staggered schedule ([`SonarRing::staggered`]).
    pub firing_offset_s: f64,
    /// How long a transducer listens after its ping, s (`None`: for an echo from its
    /// maximum range, 2 x range / [`SPEED_OF_SOUND_M_S`]); nothing later is heard.
    pub listening_s: Option<f64>,
}

/// The speed of sound in air at 20 deg C, m/s.
pub const SPEED_OF_SOUND_M_S: f64 = 343.0;

/// How long a ring remembers its pings for other rings to hear, s: twice the longest
/// listening window allowed ([`MAX_LISTENING_S`]).
pub const PING_MEMORY_S: f64 = 2.0 * MAX_LISTENING_S;

/// The longest listening window, s (an echo from 21 m).
pub const MAX_LISTENING_S: f64 = 0.125;

/// The share of its slot a staggered ring listens for ([`SonarRing::staggered`]): the rest
/// keeps the next ring's ping, a tick late at most, out of its window.
pub const STAGGERED_LISTENING_SHARE: f64 = 0.8;

impl SonarRing {
    /// How long `transducer` listens after its ping, s.
    pub fn listening_window_s(&self, transducer: &Transducer) -> f64 {
        self.listening_s
            .unwrap_or(2.0 * transducer.max_range_m / SPEED_OF_SOUND_M_S)
    }

    /// The ring in slot `slot` of `slots` rings sharing one frequency: its pings
    /// `slot / slots` of a firing interval after the first ring's, each transducer
    /// listening for [`STAGGERED_LISTENING_SHARE`] of a slot (or less, if its own window
    /// is shorter), so that no other ring's ping arrives while it listens. The price is
    /// range: nothing farther than the speed of sound times half the window is heard.
    pub fn staggered(&self, slot: usize, slots: usize) -> Self {
        let slots = slots.max(1);
        let slot_s = self.firing_interval_s / slots as f64;
        let own = self
            .transducers
            .iter()
            .map(|t| self.listening_window_s(t))
            .fold(f64::INFINITY, f64::min);
        Self {
            firing_offset_s: slot as f64 * slot_s,
            listening_s: Some((STAGGERED_LISTENING_SHARE * slot_s).min(own)),
            ..self.clone()
        }
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        if self.transducers.is_empty() {
            return Err(MathError::OutOfRange {
                quantity: "number of sonar transducers",
                value: 0.0,
                allowed: "at least 1",
            });
        }
        for t in &self.transducers {
            positive("sonar aperture (rad)", t.aperture_rad, false)?;
            if t.aperture_rad >= std::f64::consts::PI {
                return Err(MathError::OutOfRange {
                    quantity: "sonar aperture (rad)",
                    value: t.aperture_rad,
                    allowed: "below pi",
                });
            }
            positive("sonar minimum range (m)", t.min_range_m, true)?;
            positive("sonar maximum range (m)", t.max_range_m, false)?;
            if t.max_range_m <= t.min_range_m {
                return Err(MathError::OutOfRange {
                    quantity: "sonar maximum range (m)",
                    value: t.max_range_m,
                    allowed: "above the minimum range",
                });
            }
        }
        positive("sonar firing interval (s)", self.firing_interval_s, false)?;
        if self.rays_per_beam == 0 {
            return Err(MathError::OutOfRange {
                quantity: "sonar rays per beam",
                value: 0.0,
                allowed: "at least 1",
            });
        }
        let e = &self.effects;
        positive("sonar range sigma (m)", e.range_sigma_m, true)?;
        positive("sonar range sigma per metre", e.range_sigma_per_m, true)?;
        probability("sonar dropout probability", e.dropout_probability)?;
        probability("sonar outlier probability", e.outlier_probability)?;
        positive("sonar maximum incidence (rad)", e.max_incidence_rad, false)?;
        positive("sonar firing offset (s)", self.firing_offset_s, true)?;
        for t in &self.transducers {
            let window = positive(
                "sonar listening window (s)",
                self.listening_window_s(t),
                false,
            )?;
            if self.crosstalk && window > MAX_LISTENING_S {
                return Err(MathError::OutOfRange {
                    quantity: "sonar listening window (s)",
                    value: window,
                    allowed: "at most 0.125 with cross-talk (a maximum range of 21 m)",
                });
            }
        }
        Ok(())
    }

    /// The AmigoBot's ring: eight transducers, six facing forward and sideways, two rear.
    ///
    /// | parameter | value | source |
    /// |---|---|---|
    /// | transducer layout | (mm, deg): (73, 105, 90), (130, 78, 41), (154, 30, 15), (154, -30, -15), (130, -78, -41), (73, -105, -90), (-146, -60, -145), (-146, 60, 145) | after the layout of ARIA's AmigoBot parameter file; approximate |
    /// | range | 0.15 m to 5 m | AmigoBot spec sheet: about 15 cm to 5 m |
    /// | aperture | 25 deg | estimate: the sensing cones of mobile-robot sonars are roughly 20 to 30 deg wide |
    /// | firing interval | 40 ms (25 pings/s, a ring cycle of 0.32 s) | ActivMedia's default 25 Hz sonar polling |
    /// | range noise | 1 cm + 1 % of range (1 sigma) | estimate for time-of-flight sonar in air |
    /// | dropouts, outliers | 2 %, 1 % of pings | estimate |
    /// | specular loss | beyond 50 deg from the surface normal | estimate for smooth surfaces such as cardboard |
    /// | cross-talk | off; a schedule at offset 0, listening for an echo from 5 m (29 ms) | the AmigoBot's transducers share one frequency |
    pub fn amigobot() -> Self {
        let layout_mm_deg = [
            (73.0, 105.0, 90.0),
            (130.0, 78.0, 41.0),
            (154.0, 30.0, 15.0),
            (154.0, -30.0, -15.0),
            (130.0, -78.0, -41.0),
            (73.0, -105.0, -90.0),
            (-146.0, -60.0, -145.0),
            (-146.0, 60.0, 145.0),
        ];
        Self {
            transducers: layout_mm_deg
                .iter()
                .map(|&(x, y, deg): &(f32, f32, f32)| Transducer {
                    position_m: Vec2::new(x, y) / 1000.0,
                    azimuth_rad: deg.to_radians(),
                    aperture_rad: 25f64.to_radians(),
                    min_range_m: 0.15,
                    max_range_m: 5.0,
                })
                .collect(),
            firing_interval_s: 0.04,
            rays_per_beam: 7,
            effects: SonarEffects {
                range_sigma_m: 0.01,
                range_sigma_per_m: 0.01,
                dropout_probability: 0.02,
                outlier_probability: 0.01,
                max_incidence_rad: 50f64.to_radians(),
            },
            ground_truth: false,
            crosstalk: false,
            firing_offset_s: 0.0,
            listening_s: None,
        }
    }
}

/// One ping's result.
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
pub struct SonarReading {
    /// Which transducer, an index into [`SonarRing::transducers`].
    pub transducer: usize,
    /// When the ping was taken (state time), s.
    pub time_s: f64,
    /// Measured range, m; `None` when nothing returned.
    pub range_m: Option<f64>,
    /// The echo point on the beam axis at the measured range, body frame, m (the robot
    /// cannot tell where in the cone the echo came from).
    #[serde(with = "crate::sim::serde_vec2::option")]
    pub echo_body_m: Option<Vec2>,
    /// The same point in the world frame, m.
    #[serde(with = "crate::sim::serde_vec2::option")]
    pub echo_world_m: Option<Vec2>,
    /// Whether the echo came off a robot (the simulator's ground truth of what the nearest
    /// ray hit; a real robot would tell it by its own tracking of the others): a cluster's
    /// map leaves such echoes to the avoidance law between robots.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub robot_echo: bool,
}

/// A ring's output: the latest reading of each transducer.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct SonarReadings {
    /// Per transducer, its latest reading (`None` before it first fires).
    pub latest: Vec<Option<SonarReading>>,
}

/// A ring's sampling state, apart from its settings ([`SonarRing`]) and its output
/// ([`SonarReadings`]): whose turn it is, when the next ping is due, its noise stream, the
/// pings other rings may hear and those still listening. Saved and restored whole with
/// the readings, so that a restored run fires and draws as the saved one would.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct SonarSampler {
    /// The transducer that fires next, in firing order.
    next_transducer: usize,
    /// When the next transducer fires (from the first tick the ring is seen).
    clock: Option<SampleClock>,
    /// The ring's noise, drawn every ping (taken while the ring fires).
    stream: Option<NoiseStream>,
    /// The ring's pings of the last [`PING_MEMORY_S`], for other rings to hear.
    #[reflect(ignore)]
    #[serde(default)]
    pings: VecDeque<SonarPing>,
    /// Pings still listening (with cross-talk): each one's reading is published when its
    /// window closes.
    #[reflect(ignore)]
    #[serde(default)]
    listening: Vec<Listening>,
}

/// A ping as the world heard it: when, from where, in which direction, how wide.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SonarPing {
    /// When it was fired (state time), s.
    pub time_s: f64,
    /// The transducer, world frame, m.
    #[serde(with = "crate::sim::serde_vec2")]
    pub origin_m: Vec2,
    /// The beam axis, world frame, a unit vector.
    #[serde(with = "crate::sim::serde_vec2")]
    pub axis: Vec2,
    /// Half the cone's angle, rad.
    pub half_aperture_rad: f64,
}

impl SonarPing {
    /// Whether `point` is inside the ping's cone.
    fn covers(&self, point: Vec2) -> bool {
        let to = point - self.origin_m;
        let angle = f64::from(self.axis.angle_to(to)).abs();
        to.length_squared() > 0.0 && angle <= self.half_aperture_rad
    }
}

/// A transducer listening after its ping: its own echo so far, and its window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Listening {
    transducer: usize,
    ping: SonarPing,
    /// The window, s after the ping.
    window_s: f64,
    /// Its own echo's range with the sonar's effects, m.
    echo_range_m: Option<f64>,
    /// Whether a robot gave that echo.
    #[serde(default)]
    robot_echo: bool,
}

impl SonarReadings {
    /// Echo points, world frame, of readings taken at or after `since_s`.
    pub fn echoes_world_since(&self, since_s: f64) -> impl Iterator<Item = Vec2> + '_ {
        self.latest
            .iter()
            .flatten()
            .filter(move |r| r.time_s >= since_s)
            .filter_map(|r| r.echo_world_m)
    }
}

/// One ray of the last pings, for drawing.
#[derive(Debug, Clone, Copy, PartialEq, Reflect)]
pub struct DebugRay {
    /// Ray origin, world frame, m.
    pub origin_m: Vec2,
    /// Where the ray ended: its hit, or its full length, world frame, m.
    pub end_m: Vec2,
    /// Whether it hit a surface that returned an echo.
    pub echoed: bool,
}

/// The rays cast by the last tick's pings of a ring.
#[derive(Component, Debug, Clone, PartialEq, Default, Reflect)]
#[reflect(Component)]
pub struct SonarDebugRays(pub Vec<DebugRay>);

/// A collider that one of a cone's rays may hit, with the circle that bounds it.
struct ConeCandidate<'a> {
    pose: &'a Pose,
    shape: &'a dyn Shape,
    centre: Vec2,
    /// Bounding radius with a margin for rounding, m.
    radius: f32,
    /// Whether the collider is a robot's (on a dynamic body).
    robot: bool,
}

impl ConeCandidate<'_> {
    /// Whether the ray from `origin` along unit `dir` may meet the collider before
    /// `max_range`: the bounding circle's test, which never rejects a hit.
    fn may_meet(&self, origin: Vec2, dir: Vec2, max_range: f32) -> bool {
        let to_centre = self.centre - origin;
        let along = to_centre.dot(dir);
        let across = to_centre.perp_dot(dir);
        along >= -self.radius && along - self.radius <= max_range && across.abs() <= self.radius
    }
}

/// The nearest echo across one transducer's cone, before noise: its range, m, and
/// whether a robot gave it, with every ray drawn into `debug`. The colliders of `own_body` (the robot's)
/// are not seen.
///
/// The colliders whose boxes meet the box of the cone's rays are found once, in the query
/// pipeline's tree; each ray then tests the few of them its line passes near, nearest hit
/// first kept, as the pipeline's own ray cast does with the whole tree.
fn cast_cone(
    ring: &SonarRing,
    transducer: &Transducer,
    pose: &Transform,
    own_body: Option<RigidBodyHandle>,
    pipeline: &RapierQueryPipeline<'_>,
    debug: &mut Vec<DebugRay>,
) -> Option<(f64, bool)> {
    let origin = pose
        .transform_point(transducer.position_m.extend(0.0))
        .truncate();
    let heading = heading_rad(pose) as f32;
    let max_range = transducer.max_range_m as f32;
    let directions: SmallVec<[Vec2; 16]> = transducer
        .ray_offsets_rad(ring.rays_per_beam)
        .map(|offset| Vec2::from_angle(heading + transducer.azimuth_rad + offset as f32))
        .collect();
    let (mut mins, mut maxs) = (origin, origin);
    for dir in &directions {
        let end = origin + *dir * max_range;
        mins = mins.min(end);
        maxs = maxs.max(end);
    }
    let candidates: SmallVec<[ConeCandidate; 16]> = pipeline
        .query_pipeline
        .intersect_aabb_conservative(Aabb::new(mins, maxs))
        .filter(|(_, collider)| own_body.is_none() || collider.parent() != own_body)
        .map(|(_, collider)| {
            let bound = collider
                .shape()
                .compute_bounding_sphere(collider.position());
            ConeCandidate {
                pose: collider.position(),
                shape: collider.shape(),
                centre: bound.center,
                radius: bound.radius * (1.0 + 1e-4) + 1e-5,
                robot: collider.parent().is_some_and(|body| {
                    pipeline
                        .query_pipeline
                        .bodies
                        .get(body)
                        .is_some_and(|b| b.is_dynamic())
                }),
            }
        })
        .collect();
    let mut nearest: Option<(f64, bool)> = None;
    for dir in directions {
        let ray = Ray::new(origin, dir);
        let mut hit: Option<(RayIntersection, bool)> = None;
        for candidate in &candidates {
            let best = hit.map_or(max_range, |(h, _)| h.time_of_impact);
            if !candidate.may_meet(origin, dir, best) {
                continue;
            }
            if let Some(h) = candidate
                .shape
                .cast_ray_and_get_normal(candidate.pose, &ray, best, false)
                .filter(|h| h.time_of_impact < best)
            {
                hit = Some((h, candidate.robot));
            }
        }
        let robot = hit.is_some_and(|(_, robot)| robot);
        let hit = hit.map(|(h, _)| h);
        let echo = hit.and_then(|hit| {
            let incidence = f64::from((-dir).dot(hit.normal).clamp(-1.0, 1.0)).acos();
            let range = f64::from(hit.time_of_impact);
            let specular_loss = !ring.ground_truth && incidence > ring.effects.max_incidence_rad;
            (!specular_loss && range >= transducer.min_range_m).then_some(range)
        });
        let end = origin + dir * hit.map_or(max_range, |h| h.time_of_impact);
        debug.push(DebugRay {
            origin_m: origin,
            end_m: end,
            echoed: echo.is_some(),
        });
        if let Some(range) = echo
            && nearest.is_none_or(|(n, _)| range < n)
        {
            nearest = Some((range, robot));
        }
    }
    nearest
}

/// Applies dropouts, outliers and range noise to a true range.
fn apply_effects(
    effects: &SonarEffects,
    transducer: &Transducer,
    truth: Option<f64>,
    stream: &mut NoiseStream,
) -> Option<f64> {
    let (min, max) = (transducer.min_range_m, transducer.max_range_m);
    // Draw every random number every ping, so that the stream does not depend on the scene.
    let dropout = stream.chance(effects.dropout_probability);
    let outlier = stream.chance(effects.outlier_probability);
    let outlier_range = stream.uniform_in(min, max);
    let unit_noise = stream.standard_normal();
    if outlier {
        return Some(outlier_range);
    }
    let range = truth.filter(|_| !dropout)?;
    let noisy = range + unit_noise * (effects.range_sigma_m + effects.range_sigma_per_m * range);
    (noisy <= max).then_some(noisy.max(min))
}

/// What [`fire_sonar_rings`] reads and writes of each robot with a ring.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct SonarRingItem {
    entity: Entity,
    name: Option<&'static Name>,
    ring: &'static SonarRing,
    pose: &'static Transform,
    body: Option<&'static RapierRigidBodyHandle>,
    readings: &'static mut SonarReadings,
    sampler: &'static mut SonarSampler,
    debug: &'static mut SonarDebugRays,
    faults: Option<&'static SensorFaults>,
}

/// Fires each ring's transducers on schedule (all of them every tick in ground-truth
/// mode) and records their readings and rays; a ring in a blackout does not fire, a frozen
/// one repeats each transducer's last reading with a fresh time ([`SensorFaults`]). A
/// ring with cross-talk publishes each reading when its listening window closes, the
/// first of its own echo and any other ring's ping it heard. In steps: who is due, the
/// ring's faults, each transducer's cast with the sonar's effects, then the closed
/// windows' cross-talk.
pub fn fire_sonar_rings(
    time: Res<Time>,
    seed: Res<SensorSeed>,
    context: ReadRapierContext,
    mut rings: Query<SonarRingItem>,
    mut heard: Local<Vec<(Entity, Option<RigidBodyHandle>, SonarPing)>>,
) -> Result {
    let context = context.single()?;
    let now_s = state_time_s(&time);
    // One query pipeline a tick for every ring; each ring leaves out its own body's
    // colliders when it gathers a cone's candidates.
    context.with_query_pipeline(QueryFilter::default().exclude_sensors(), |pipeline| {
        for mut item in &mut rings {
            let (readings, sampler) = (&mut *item.readings, &mut *item.sampler);
            while sampler
                .pings
                .front()
                .is_some_and(|p| p.time_s < now_s - PING_MEMORY_S)
            {
                sampler.pings.pop_front();
            }
            let Some(firing) = due_transducers(item.ring, readings, sampler, now_s) else {
                continue;
            };
            match sensor_health(item.faults, FaultSensor::Sonar) {
                SensorHealth::Blackout => {
                    item.debug.0.clear();
                    continue;
                }
                SensorHealth::Frozen => {
                    for index in firing {
                        if let Some(reading) = &mut readings.latest[index] {
                            reading.time_s = now_s;
                        }
                    }
                    continue;
                }
                _ => {}
            }
            let mut stream = sampler
                .stream
                .take()
                .unwrap_or_else(|| noise_stream(&seed, "sonar", item.entity, item.name));
            item.debug.0.clear();
            for index in firing {
                let ring = Fired {
                    ring: item.ring,
                    pose: item.pose,
                    own_body: item.body.map(|handle| handle.0),
                    pipeline: &pipeline,
                };
                fire_transducer(
                    &ring,
                    index,
                    now_s,
                    (readings, sampler),
                    &mut stream,
                    &mut item.debug.0,
                );
            }
            sampler.stream = Some(stream);
        }
        if rings.iter().any(|r| !r.sampler.listening.is_empty()) {
            hear_crosstalk(&mut rings, &pipeline, now_s, &mut heard);
        }
    });
    Ok(())
}

/// The transducers of `ring` due to fire at `now_s`: every one in ground-truth mode, else
/// the next in turn when the ring's clock in `sampler` is due (`None` when it is not);
/// `readings` keeps a place for each transducer.
fn due_transducers(
    ring: &SonarRing,
    readings: &mut SonarReadings,
    sampler: &mut SonarSampler,
    now_s: f64,
) -> Option<std::ops::Range<usize>> {
    let count = ring.transducers.len();
    readings.latest.resize(count, None);
    let clock = sampler.clock.get_or_insert_with(|| {
        SampleClock::new(1.0 / ring.firing_interval_s, now_s + ring.firing_offset_s)
    });
    if ring.ground_truth {
        Some(0..count)
    } else if clock.due(now_s) {
        let index = sampler.next_transducer % count;
        sampler.next_transducer = (index + 1) % count;
        Some(index..index + 1)
    } else {
        None
    }
}

/// A ring as it fires: where it is and what it may hit.
struct Fired<'a, 'p> {
    ring: &'a SonarRing,
    pose: &'a Transform,
    own_body: Option<RigidBodyHandle>,
    pipeline: &'a RapierQueryPipeline<'p>,
}

/// Fires transducer `index` of `fired` at `now_s`: its cone cast (rays into `debug`),
/// the sonar's effects and listening window on the range, the ping kept for other rings
/// to hear, and the reading recorded, or, with cross-talk, left listening until its
/// window closes.
fn fire_transducer(
    fired: &Fired,
    index: usize,
    now_s: f64,
    (readings, sampler): (&mut SonarReadings, &mut SonarSampler),
    stream: &mut NoiseStream,
    debug: &mut Vec<DebugRay>,
) {
    let (ring, pose) = (fired.ring, fired.pose);
    let transducer = &ring.transducers[index];
    let truth = cast_cone(
        ring,
        transducer,
        pose,
        fired.own_body,
        fired.pipeline,
        debug,
    );
    let robot_echo = truth.is_some_and(|(_, robot)| robot);
    let truth = truth.map(|(range, _)| range);
    let range = if ring.ground_truth {
        truth
    } else {
        // Nothing arriving after the transducer stops listening is heard.
        let heard_m = 0.5 * SPEED_OF_SOUND_M_S * ring.listening_window_s(transducer);
        apply_effects(&ring.effects, transducer, truth, stream).filter(|r| *r <= heard_m + 1e-9)
    };
    if !ring.ground_truth {
        let ping = SonarPing {
            time_s: now_s,
            origin_m: pose
                .transform_point(transducer.position_m.extend(0.0))
                .truncate(),
            axis: Vec2::from_angle(heading_rad(pose) as f32 + transducer.azimuth_rad),
            half_aperture_rad: 0.5 * transducer.aperture_rad,
        };
        sampler.pings.push_back(ping);
        if ring.crosstalk {
            sampler.listening.push(Listening {
                transducer: index,
                ping,
                window_s: ring.listening_window_s(transducer),
                echo_range_m: range,
                robot_echo,
            });
            return;
        }
    }
    let axis = Vec2::from_angle(transducer.azimuth_rad);
    let echo_body = range.map(|r| transducer.position_m + axis * r as f32);
    readings.latest[index] = Some(SonarReading {
        transducer: index,
        time_s: now_s,
        range_m: range,
        echo_body_m: echo_body,
        echo_world_m: echo_body.map(|p| pose.transform_point(p.extend(0.0)).truncate()),
        robot_echo: robot_echo && range.is_some(),
    });
}

/// Cross-talk: every listening window that has closed by `now_s` hears, besides its own
/// echo, the other rings' pings that reached it while it listened (in sight of it), and
/// reads the first sound to arrive. `heard` is scratch space for every ring's pings.
fn hear_crosstalk(
    rings: &mut Query<SonarRingItem>,
    pipeline: &RapierQueryPipeline<'_>,
    now_s: f64,
    heard: &mut Vec<(Entity, Option<RigidBodyHandle>, SonarPing)>,
) {
    heard.clear();
    for r in rings.iter() {
        let body = r.body.map(|handle| handle.0);
        heard.extend(r.sampler.pings.iter().map(|p| (r.entity, body, *p)));
    }
    for mut item in rings.iter_mut() {
        let (readings, sampler) = (&mut *item.readings, &mut *item.sampler);
        let own_body = item.body.map(|handle| handle.0);
        let mut k = 0;
        while k < sampler.listening.len() {
            let l = sampler.listening[k];
            if now_s + 1e-9 < l.ping.time_s + l.window_s {
                k += 1;
                continue;
            }
            sampler.listening.remove(k);
            let transducer = &item.ring.transducers[l.transducer];
            let phantom = heard
                .iter()
                .filter(|(other, ..)| *other != item.entity)
                .filter_map(|(_, other_body, ping)| {
                    let range = crosstalk_range_m(&l, ping, transducer.min_range_m)?;
                    line_of_sight(
                        pipeline,
                        l.ping.origin_m,
                        ping.origin_m,
                        [own_body, *other_body],
                    )
                    .then_some(range)
                })
                .reduce(f64::min);
            // The first sound to arrive is what the transducer reads.
            let range = match (l.echo_range_m, phantom) {
                (Some(echo), Some(phantom)) => Some(echo.min(phantom)),
                (echo, phantom) => echo.or(phantom),
            };
            let robot_echo = l.robot_echo && l.echo_range_m.is_some() && range == l.echo_range_m;
            let axis = Vec2::from_angle(transducer.azimuth_rad);
            readings.latest[l.transducer] = Some(SonarReading {
                transducer: l.transducer,
                time_s: l.ping.time_s,
                range_m: range,
                echo_body_m: range.map(|r| transducer.position_m + axis * r as f32),
                echo_world_m: range.map(|r| l.ping.origin_m + l.ping.axis * r as f32),
                robot_echo,
            });
        }
    }
}

/// The range at which a transducer listening after its ping `l` reads another ring's
/// `ping`, if it hears it: each inside the other's cone, and the ping arriving within
/// `l`'s window, no sooner than an echo from `min_range_m`. The range is what the arrival
/// time implies: half the distance sound travels from `l`'s own ping to the arrival.
fn crosstalk_range_m(l: &Listening, ping: &SonarPing, min_range_m: f64) -> Option<f64> {
    if !(ping.covers(l.ping.origin_m) && l.ping.covers(ping.origin_m)) {
        return None;
    }
    let distance_m = f64::from(l.ping.origin_m.distance(ping.origin_m));
    let arrival_s = ping.time_s + distance_m / SPEED_OF_SOUND_M_S - l.ping.time_s;
    let earliest_s = 2.0 * min_range_m / SPEED_OF_SOUND_M_S;
    (earliest_s..=l.window_s + 1e-9)
        .contains(&arrival_s)
        .then_some(0.5 * SPEED_OF_SOUND_M_S * arrival_s)
}

/// Whether nothing but the `bodies` stands between `from` and `to`.
fn line_of_sight(
    pipeline: &RapierQueryPipeline<'_>,
    from: Vec2,
    to: Vec2,
    bodies: [Option<RigidBodyHandle>; 2],
) -> bool {
    let length = from.distance(to);
    if length <= 0.0 {
        return true;
    }
    let ray = Ray::new(from, (to - from) / length);
    !pipeline
        .query_pipeline
        .intersect_aabb_conservative(Aabb::new(from.min(to), from.max(to)))
        .filter(|(_, collider)| collider.parent().is_none() || !bodies.contains(&collider.parent()))
        .any(|(_, collider)| {
            collider
                .shape()
                .cast_ray(collider.position(), &ray, length, true)
                .is_some()
        })
}
