//! Wheel odometry ([`super::ChassisSystems::Odometry`]): each driven wheel's encoder counts
//! the wheel's own spin from the chassis model, so that slip on the floor shows up as
//! odometry error, as on a real robot; at its rate the counts are read and the robot's
//! pose is dead-reckoned from them ([`crate::math::Odometer`]).

use bevy::prelude::*;

use super::{Chassis, WheelStates};
use crate::math::{BodyDisplacement, MathResult, Odometer, RobotPose, WheelEncoder, positive};
use crate::sim::{SampleClock, robot_pose, state_time_s};

/// A robot's wheel encoders: one on every driven wheel, read at `rate_hz`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Component)]
#[require(OdometryReading, OdometrySampler)]
pub struct WheelOdometry {
    /// The encoder on each driven wheel.
    pub encoder: WheelEncoder,
    /// Readings per second, Hz.
    pub rate_hz: f64,
}

impl WheelOdometry {
    /// The encoders of the chassis preset called `name` (estimates; a scene's
    /// `sensing.odometry` overrides them):
    ///
    /// | preset | counts per wheel revolution | readings per second |
    /// |---|---|---|
    /// | `amigobot` | 2000 | 10 (its controller reports the wheels in a 100 ms information packet) |
    /// | `omnibot`, any other | 2000 | 50 |
    pub fn for_chassis(name: &str) -> Self {
        let encoder = WheelEncoder {
            counts_per_rev: 2000,
        };
        let rate_hz = if name == "amigobot" { 10.0 } else { 50.0 };
        Self { encoder, rate_hz }
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        self.encoder.validate()?;
        positive("odometry rate (Hz)", self.rate_hz, false)?;
        Ok(())
    }
}

/// What a robot's wheel odometry has read: the counts, the displacement between the last
/// two readings and the pose dead-reckoned from where the robot started.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct OdometryReading {
    /// Each wheel's count at the last reading.
    pub counts: Vec<i64>,
    /// The body's displacement between the last two readings, in its frame at the first.
    pub displacement: BodyDisplacement,
    /// The pose dead-reckoned from the start, once a reading has been taken.
    pub pose: Option<RobotPose>,
    /// When the last reading was taken, state time, s.
    pub time_s: Option<f64>,
}

/// A robot's odometry between readings, apart from its settings ([`WheelOdometry`]) and
/// its output ([`OdometryReading`]): each wheel's angle the encoders count, when the next
/// reading is due, and the dead reckoning. Saved and restored whole with the reading.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct OdometrySampler {
    /// Each wheel's spin angle since the start, rad: what the encoders count.
    pub wheel_angle_rad: Vec<f64>,
    /// When the next reading is due.
    #[reflect(ignore)]
    clock: Option<SampleClock>,
    /// The dead reckoning.
    #[reflect(ignore)]
    odometer: Option<Odometer>,
}

/// The robots [`read_wheel_odometry`] reads.
type OdometryItem = (
    &'static Chassis,
    &'static WheelStates,
    &'static Transform,
    &'static WheelOdometry,
    &'static mut OdometryReading,
    &'static mut OdometrySampler,
);

/// Adds each wheel's turn over the last tick to its angle, and at each robot's rate reads
/// the counts and dead-reckons the pose. The first reading is taken at the robot's true
/// pose, as a robot's odometry is started where it is placed.
pub fn read_wheel_odometry(time: Res<Time>, mut robots: Query<OdometryItem>) {
    let now_s = state_time_s(&time);
    let dt_s = time.delta_secs_f64();
    for (chassis, wheels, pose, odometry, mut reading, mut sampler) in &mut robots {
        let sampler = &mut *sampler;
        let model = &chassis.0;
        if sampler.wheel_angle_rad.len() != wheels.spin_rad_s.len() {
            sampler.wheel_angle_rad = vec![0.0; wheels.spin_rad_s.len()];
            sampler.odometer = None;
        } else {
            for (angle, spin) in sampler.wheel_angle_rad.iter_mut().zip(&wheels.spin_rad_s) {
                *angle += spin * dt_s;
            }
        }
        let clock = sampler
            .clock
            .get_or_insert_with(|| SampleClock::new(odometry.rate_hz, now_s));
        if !clock.due(now_s) {
            continue;
        }
        let reading = &mut *reading;
        let encoder = odometry.encoder;
        reading.counts.clear();
        reading.counts.extend(
            sampler
                .wheel_angle_rad
                .iter()
                .map(|angle| encoder.counts(*angle)),
        );
        let odometer = match &mut sampler.odometer {
            Some(odometer) => odometer,
            None => {
                sampler
                    .odometer
                    .insert(Odometer::new(encoder, &reading.counts, robot_pose(pose)))
            }
        };
        if let Ok(d) = odometer.read(&model.wheels, &reading.counts) {
            reading.displacement = d;
            reading.pose = Some(odometer.pose);
            reading.time_s = Some(now_s);
        }
    }
}
