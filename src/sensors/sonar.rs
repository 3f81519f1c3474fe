//! Sonar rings: transducers fired in sequence, each beam a cone sampled by ray casts.

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;
use bevy_rapier2d::rapier::dynamics::RigidBodyHandle;
use bevy_rapier2d::rapier::math::Pose;
use bevy_rapier2d::rapier::parry::bounding_volume::Aabb;
use bevy_rapier2d::rapier::parry::query::{Ray, RayIntersection};
use bevy_rapier2d::rapier::parry::shape::Shape;
use smallvec::SmallVec;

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
#[require(SonarReadings, SonarDebugRays)]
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
}

impl SonarRing {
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
}

/// The latest reading of each transducer, and the sonar's sampling state.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct SonarReadings {
    /// Per transducer, its latest reading (`None` before it first fires).
    pub latest: Vec<Option<SonarReading>>,
    next_transducer: usize,
    clock: Option<SampleClock>,
    stream: Option<NoiseStream>,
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

/// The nearest echo across one transducer's cone, before noise: (range, body-frame
/// axis), with every ray drawn into `debug`. The colliders of `own_body` (the robot's)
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
) -> Option<f64> {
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
            }
        })
        .collect();
    let mut nearest: Option<f64> = None;
    for dir in directions {
        let ray = Ray::new(origin, dir);
        let mut hit: Option<RayIntersection> = None;
        for candidate in &candidates {
            let best = hit.map_or(max_range, |h| h.time_of_impact);
            if !candidate.may_meet(origin, dir, best) {
                continue;
            }
            if let Some(h) = candidate
                .shape
                .cast_ray_and_get_normal(candidate.pose, &ray, best, false)
                .filter(|h| h.time_of_impact < best)
            {
                hit = Some(h);
            }
        }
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
        if let Some(range) = echo {
            nearest = Some(nearest.map_or(range, |n| n.min(range)));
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
type SonarRingItem = (
    Entity,
    Option<&'static Name>,
    &'static SonarRing,
    &'static Transform,
    Option<&'static RapierRigidBodyHandle>,
    &'static mut SonarReadings,
    &'static mut SonarDebugRays,
    Option<&'static SensorFaults>,
);

/// Fires each ring's transducers on schedule (all of them every tick in ground-truth
/// mode) and records their readings and rays; a ring in a blackout does not fire, a frozen
/// one repeats each transducer's last reading with a fresh time ([`SensorFaults`]).
pub fn fire_sonar_rings(
    time: Res<Time>,
    seed: Res<SensorSeed>,
    context: ReadRapierContext,
    mut rings: Query<SonarRingItem>,
) -> Result {
    let context = context.single()?;
    let now_s = state_time_s(&time);
    // One query pipeline a tick for every ring; each ring leaves out its own body's
    // colliders when it gathers a cone's candidates.
    context.with_query_pipeline(QueryFilter::default().exclude_sensors(), |pipeline| {
        for (entity, name, ring, pose, body, mut readings, mut debug, faults) in &mut rings {
            let readings = &mut *readings;
            let count = ring.transducers.len();
            readings.latest.resize(count, None);
            let clock = readings
                .clock
                .get_or_insert_with(|| SampleClock::new(1.0 / ring.firing_interval_s, now_s));
            let firing = if ring.ground_truth {
                0..count
            } else if clock.due(now_s) {
                let index = readings.next_transducer % count;
                readings.next_transducer = (index + 1) % count;
                index..index + 1
            } else {
                continue;
            };
            let health = sensor_health(faults, FaultSensor::Sonar);
            if health == SensorHealth::Blackout {
                debug.0.clear();
                continue;
            }
            if health == SensorHealth::Frozen {
                for index in firing {
                    if let Some(reading) = &mut readings.latest[index] {
                        reading.time_s = now_s;
                    }
                }
                continue;
            }
            let stream = readings
                .stream
                .get_or_insert_with(|| noise_stream(&seed, "sonar", entity, name));
            let own_body = body.map(|handle| handle.0);
            debug.0.clear();
            for index in firing {
                let transducer = &ring.transducers[index];
                let truth = cast_cone(ring, transducer, pose, own_body, &pipeline, &mut debug.0);
                let range = if ring.ground_truth {
                    truth
                } else {
                    apply_effects(&ring.effects, transducer, truth, stream)
                };
                let axis = Vec2::from_angle(transducer.azimuth_rad);
                let echo_body = range.map(|r| transducer.position_m + axis * r as f32);
                readings.latest[index] = Some(SonarReading {
                    transducer: index,
                    time_s: now_s,
                    range_m: range,
                    echo_body_m: echo_body,
                    echo_world_m: echo_body.map(|p| pose.transform_point(p.extend(0.0)).truncate()),
                });
            }
        }
    });
    Ok(())
}
