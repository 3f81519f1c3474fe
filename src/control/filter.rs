//! Each robot's pose filter ([`PoseEstimator::Ekf`]), first in
//! [`crate::sim::TickSystems::Estimate`]: its wheel odometry moves the belief, and every
//! new GPS fix, compass reading or tracker pose corrects it at the time it was taken
//! ([`crate::math::PoseFilter`]). The cluster estimate then reads the filtered poses.

use std::collections::VecDeque;

use bevy::prelude::*;

use super::PoseSensing;
use crate::chassis::OdometryReading;
use crate::math::{BodyDisplacement, EkfParams, PoseFilter, PoseObservation, TimedObservation};
use crate::sensors::{Compass, CompassReading, GpsFix, GpsReceiver, OverheadTracker, VisionFix};

/// How a robot's pose is estimated from its sensors (a scene's `sensing.estimator`:
/// `Raw`, or `Ekf(...)` with any of [`EkfParams`]' fields, the others at their defaults).
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
#[require(RobotFilter)]
pub enum PoseEstimator {
    /// The latest readings as they are, as the paper's controller uses them; a stale one
    /// stops the cluster.
    #[default]
    Raw,
    /// An extended Kalman filter over odometry and the readings; the cluster stops while
    /// the position uncertainty is beyond the limit.
    Ekf(EkfParams),
}

impl PoseEstimator {
    /// Whether this is the default, [`PoseEstimator::Raw`].
    pub fn is_raw(&self) -> bool {
        *self == Self::Raw
    }
}

/// The smallest measurement noise the filter assumes, m or rad: a ground-truth sensor's
/// zero would make its gain exactly one and its covariance singular.
pub const MIN_MEASUREMENT_SIGMA: f64 = 1e-4;

/// A robot's pose filter and what it has used of its sensors.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct RobotFilter {
    /// The filter, once a position and a heading have been measured.
    #[reflect(ignore)]
    pub filter: Option<PoseFilter>,
    /// Odometry readings not yet in a filter (before it starts), with their times, s.
    #[reflect(ignore)]
    waiting_odometry: VecDeque<(f64, BodyDisplacement)>,
    /// The time of the last odometry reading used, s.
    odometry_s: Option<f64>,
    /// The times of the last GPS fix, compass reading and tracker pose used, s.
    gps_s: Option<f64>,
    compass_s: Option<f64>,
    vision_s: Option<f64>,
    /// The latest position and heading measured before the filter starts.
    #[reflect(ignore)]
    first_position: Option<TimedObservation>,
    #[reflect(ignore)]
    first_heading: Option<TimedObservation>,
}

impl RobotFilter {
    /// Moves the filter by an odometry reading; before it starts, keeps the reading for
    /// `history_s`.
    fn odometry(&mut self, time_s: f64, displacement: BodyDisplacement, history_s: f64) {
        match &mut self.filter {
            Some(filter) => filter.predict(time_s, displacement),
            None => {
                self.waiting_odometry.push_back((time_s, displacement));
                while self
                    .waiting_odometry
                    .front()
                    .is_some_and(|(t, _)| *t < time_s - history_s)
                {
                    self.waiting_odometry.pop_front();
                }
            }
        }
    }

    /// Applies a measurement; before the filter starts, a position and a heading start it
    /// at the later one's time, and the odometry read since moves it on.
    fn measure(&mut self, params: &EkfParams, m: TimedObservation) {
        if let Some(filter) = &mut self.filter {
            filter.update(m);
            return;
        }
        if m.observation.position().is_some() {
            self.first_position = Some(m);
        }
        if m.observation.heading().is_some() {
            self.first_heading = Some(m);
        }
        let (Some(p), Some(h)) = (self.first_position, self.first_heading) else {
            return;
        };
        let (Some((position_m, position_sigma_m)), Some((heading_rad, heading_sigma_rad))) =
            (p.observation.position(), h.observation.heading())
        else {
            return;
        };
        let start_s = p.time_s.max(h.time_s);
        let mut filter = PoseFilter::from_measurements(
            *params,
            start_s,
            position_m,
            position_sigma_m,
            heading_rad,
            heading_sigma_rad,
        );
        for (t, d) in self.waiting_odometry.drain(..) {
            if t > start_s {
                filter.predict(t, d);
            }
        }
        self.filter = Some(filter);
    }
}

/// What [`filter_robot_poses`] reads of each filtered robot.
type FilterItem = (
    &'static PoseEstimator,
    &'static mut RobotFilter,
    Option<&'static PoseSensing>,
    Option<&'static OdometryReading>,
    (Option<&'static GpsReceiver>, Option<&'static GpsFix>),
    (Option<&'static Compass>, Option<&'static CompassReading>),
    Option<&'static VisionFix>,
);

/// Runs each [`PoseEstimator::Ekf`] robot's filter: the new odometry reading, then every
/// new measurement of the sensors its [`PoseSensing`] names, each at its own time.
pub fn filter_robot_poses(tracker: Res<OverheadTracker>, mut robots: Query<FilterItem>) {
    for (estimator, mut state, sensing, odometry, (receiver, gps), (compass, heading), vision) in
        &mut robots
    {
        let PoseEstimator::Ekf(params) = estimator else {
            continue;
        };
        let state = &mut *state;
        if let Some(reading) = odometry
            && let Some(t) = reading.time_s
            && state.odometry_s.is_none_or(|last| t > last)
        {
            state.odometry_s = Some(t);
            state.odometry(t, reading.displacement, params.history_s);
        }
        let fresh = |last: &mut Option<f64>, t: f64| {
            let new = last.is_none_or(|l| t > l);
            if new {
                *last = Some(t);
            }
            new
        };
        match sensing.copied().unwrap_or_default() {
            PoseSensing::GroundTruth => {}
            PoseSensing::GpsCompass => {
                if let (Some(receiver), Some(fix)) = (receiver, gps.and_then(|g| g.latest))
                    && fresh(&mut state.gps_s, fix.time_s)
                {
                    let observation = PoseObservation::Position {
                        position_m: [f64::from(fix.position_m.x), f64::from(fix.position_m.y)],
                        sigma_m: receiver.sigma_m.max(MIN_MEASUREMENT_SIGMA),
                    };
                    state.measure(params, timed(fix.time_s, observation));
                }
                if let (Some(compass), Some(reading)) = (compass, heading.and_then(|c| c.latest))
                    && fresh(&mut state.compass_s, reading.time_s)
                {
                    let observation = PoseObservation::Heading {
                        heading_rad: reading.heading_rad,
                        sigma_rad: compass.sigma_rad.max(MIN_MEASUREMENT_SIGMA),
                    };
                    state.measure(params, timed(reading.time_s, observation));
                }
            }
            PoseSensing::Vision => {
                if let Some(m) = vision.and_then(|v| v.latest)
                    && fresh(&mut state.vision_s, m.captured_at_s)
                {
                    let position_m = [f64::from(m.position_m.x), f64::from(m.position_m.y)];
                    let position_sigma_m = tracker.position_sigma_m.max(MIN_MEASUREMENT_SIGMA);
                    let observation = match m.heading_rad {
                        Some(heading_rad) => PoseObservation::Pose {
                            position_m,
                            heading_rad,
                            position_sigma_m,
                            heading_sigma_rad: tracker.heading_sigma_rad.max(MIN_MEASUREMENT_SIGMA),
                        },
                        None => PoseObservation::Position {
                            position_m,
                            sigma_m: position_sigma_m,
                        },
                    };
                    state.measure(params, timed(m.captured_at_s, observation));
                }
            }
        }
    }
}

fn timed(time_s: f64, observation: PoseObservation) -> TimedObservation {
    TimedObservation {
        time_s,
        observation,
    }
}
