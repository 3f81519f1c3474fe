//! How well each filtered robot ([`PoseEstimator::Ekf`]) knows its pose: the filter's
//! error against ground truth next to the raw readings', every tick, and the filter's
//! consistency (its normalised estimation error squared, NEES).

use bevy::prelude::*;

use nalgebra::Point2;

use crate::control::{PoseEstimator, RobotFilter, RobotSensors};
use crate::math::{RobotPose, wrap_angle};
use crate::sim::{robot_pose, state_time_s};

use super::{ErrorStats, RunMetrics};

/// The two-sided 95 % bounds of a chi-squared variable with 3 degrees of freedom: a
/// consistent filter's NEES over (x, y, heading) lies between them 95 % of the time.
pub const NEES_95_BOUNDS_3_DOF: (f64, f64) = (0.2158, 9.3484);

/// One filtered robot's estimation metrics.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct RobotEstimationMetrics {
    /// The robot's entity.
    pub entity: Entity,
    /// The robot's name.
    pub robot: String,
    /// The filter's position error, m.
    pub position_m: ErrorStats,
    /// The raw readings' position error, m (while they are fresh).
    pub raw_position_m: ErrorStats,
    /// The filter's heading error, rad.
    pub heading_rad: ErrorStats,
    /// The raw readings' heading error, rad.
    pub raw_heading_rad: ErrorStats,
    /// Ticks with a NEES.
    pub nees_samples: u64,
    /// Their sum.
    pub nees_sum: f64,
    /// Those within [`NEES_95_BOUNDS_3_DOF`].
    pub nees_within_95: u64,
}

impl RobotEstimationMetrics {
    /// Nothing recorded yet for `entity`, called `robot`.
    pub fn new(entity: Entity, robot: String) -> Self {
        Self {
            entity,
            robot,
            position_m: ErrorStats::default(),
            raw_position_m: ErrorStats::default(),
            heading_rad: ErrorStats::default(),
            raw_heading_rad: ErrorStats::default(),
            nees_samples: 0,
            nees_sum: 0.0,
            nees_within_95: 0,
        }
    }

    /// The mean NEES (3 for a consistent filter; 0 before the first sample).
    pub fn mean_nees(&self) -> f64 {
        self.nees_sum / self.nees_samples.max(1) as f64
    }

    /// The share of samples with the NEES within its 95 % bounds (0.95 for a consistent
    /// filter).
    pub fn share_within_95(&self) -> f64 {
        self.nees_within_95 as f64 / self.nees_samples.max(1) as f64
    }
}

/// The errors of a pose at `position_m` heading `heading_rad` against `truth`: position,
/// m, and heading, rad.
fn errors(position_m: Point2<f64>, heading_rad: f64, truth: &RobotPose) -> (f64, f64) {
    (
        (position_m - truth.position_m).norm(),
        wrap_angle(heading_rad - truth.heading_rad()),
    )
}

/// Records each filtered robot's errors against its true pose: the raw readings' every
/// tick, the filter's (and its NEES) on the ticks its odometry moved it, when its belief
/// and the truth are of the same time.
pub fn record_estimation(
    time: Res<Time>,
    robots: Query<(Entity, &Name, &Transform, &PoseEstimator, &RobotFilter)>,
    sensors: RobotSensors,
    mut metrics: ResMut<RunMetrics>,
) {
    for (entity, name, transform, estimator, filter) in &robots {
        if estimator.is_raw() {
            continue;
        }
        let metrics = &mut *metrics;
        let k = metrics.estimation_index.find(
            entity,
            &mut metrics.estimation,
            |m| m.entity,
            || RobotEstimationMetrics::new(entity, name.to_string()),
        );
        let m = &mut metrics.estimation[k];
        let truth = robot_pose(transform);
        if let Some(raw) = sensors.raw_pose(entity) {
            let (position, heading) = errors(raw.position_m, raw.heading_rad, &truth);
            m.raw_position_m.add(position);
            m.raw_heading_rad.add(heading);
        }
        let Some(belief) = filter.filter.as_ref().map(|f| f.belief()) else {
            continue;
        };
        if (belief.time_s - state_time_s(&time)).abs() > 1e-9 {
            continue;
        }
        let (position, heading) = errors(belief.mean.xy().into(), belief.mean.z, &truth);
        m.position_m.add(position);
        m.heading_rad.add(heading);
        if let Some(nees) = belief.nees(&truth) {
            m.nees_samples += 1;
            m.nees_sum += nees;
            let (low, high) = NEES_95_BOUNDS_3_DOF;
            if (low..=high).contains(&nees) {
                m.nees_within_95 += 1;
            }
        }
    }
}
