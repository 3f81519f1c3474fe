//! An extended Kalman filter over a robot's planar pose (beyond the paper): wheel odometry
//! is the motion model; GPS fixes, compass readings and a tracker's poses are the
//! measurements. A measurement that arrives late is applied at the time it was taken: the
//! filter keeps a short history of its steps and re-propagates from there.
//!
//! The state is `(x, y, heading)`, world frame, m, and rad counter-clockwise from +x.
//! Odometry's error grows with the distance and the turn it measures (its variance is
//! proportional to each, as for errors that add up independently along the path), plus a
//! slow random walk in time for what the wheels do not see (a push, a slide).

use std::collections::VecDeque;

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use smallvec::SmallVec;

use super::error::{ParamCheck, first_error};
use super::{BodyDisplacement, MathResult, ParamError, RobotPose, wrap_angle};

/// The filter's settings (a scene's `sensing.estimator: Ekf(...)`): the odometry's error
/// model, the history kept for late measurements, and the position uncertainty beyond
/// which the robot's pose is not trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Ekf", deny_unknown_fields)
)]
pub struct EkfParams {
    /// Odometry's error along and across the path: its standard deviation over a
    /// distance s is this times sqrt(s), m per sqrt(m).
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_distance_sigma_m_per_sqrt_m",
            skip_serializing_if = "is_default_distance_sigma_m_per_sqrt_m"
        )
    )]
    pub distance_sigma_m_per_sqrt_m: f64,
    /// Odometry's heading error over a turn of angle a: this times sqrt(a), rad per
    /// sqrt(rad).
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_turn_sigma_rad_per_sqrt_rad",
            skip_serializing_if = "is_default_turn_sigma_rad_per_sqrt_rad"
        )
    )]
    pub turn_sigma_rad_per_sqrt_rad: f64,
    /// Odometry's heading error over a distance s, straight or not: this times sqrt(s),
    /// rad per sqrt(m).
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_heading_sigma_rad_per_sqrt_m",
            skip_serializing_if = "is_default_heading_sigma_rad_per_sqrt_m"
        )
    )]
    pub heading_sigma_rad_per_sqrt_m: f64,
    /// The random walk of the position in time that odometry does not see (a push, a
    /// slide), m per sqrt(s).
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_position_sigma_m_per_sqrt_s",
            skip_serializing_if = "is_default_position_sigma_m_per_sqrt_s"
        )
    )]
    pub position_sigma_m_per_sqrt_s: f64,
    /// How far back the filter keeps its steps, s: a measurement taken earlier than this
    /// before the latest odometry reading is dropped. Longer than the slowest sensor's
    /// latency.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_history_s",
            skip_serializing_if = "is_default_history_s"
        )
    )]
    pub history_s: f64,
    /// The position uncertainty (the standard deviation along the error ellipse's major
    /// axis) beyond which the pose is not used and the cluster stops, m.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_max_position_sigma_m",
            skip_serializing_if = "is_default_max_position_sigma_m"
        )
    )]
    pub max_position_sigma_m: f64,
}

#[cfg(feature = "sim")]
serde_f64_default!(
    default_distance_sigma_m_per_sqrt_m,
    is_default_distance_sigma_m_per_sqrt_m,
    EkfParams::DEFAULT.distance_sigma_m_per_sqrt_m
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_turn_sigma_rad_per_sqrt_rad,
    is_default_turn_sigma_rad_per_sqrt_rad,
    EkfParams::DEFAULT.turn_sigma_rad_per_sqrt_rad
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_heading_sigma_rad_per_sqrt_m,
    is_default_heading_sigma_rad_per_sqrt_m,
    EkfParams::DEFAULT.heading_sigma_rad_per_sqrt_m
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_position_sigma_m_per_sqrt_s,
    is_default_position_sigma_m_per_sqrt_s,
    EkfParams::DEFAULT.position_sigma_m_per_sqrt_s
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_history_s,
    is_default_history_s,
    EkfParams::DEFAULT.history_s
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_max_position_sigma_m,
    is_default_max_position_sigma_m,
    EkfParams::DEFAULT.max_position_sigma_m
);

impl EkfParams {
    /// The defaults, at or above the simulated chassis' error on grip: an odometry error of
    /// 2 mm per sqrt(m) along and across the path, 0.005 rad per sqrt(rad) of turn and
    /// 0.0005 rad per sqrt(m) of travel, 0.5 mm per sqrt(s) in time, 1 s of history and a
    /// 0.5 m limit on the position uncertainty. A real robot's odometry is worse: raise
    /// them.
    pub const DEFAULT: Self = Self {
        distance_sigma_m_per_sqrt_m: 0.002,
        turn_sigma_rad_per_sqrt_rad: 0.005,
        heading_sigma_rad_per_sqrt_m: 0.0005,
        position_sigma_m_per_sqrt_s: 0.0005,
        history_s: 1.0,
        max_position_sigma_m: 0.5,
    };

    /// Every parameter out of range, at its field (named as a scene's `Ekf` names it).
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive(
            "distance_sigma_m_per_sqrt_m",
            "odometry distance sigma (m per sqrt m)",
            self.distance_sigma_m_per_sqrt_m,
            true,
        );
        c.positive(
            "turn_sigma_rad_per_sqrt_rad",
            "odometry turn sigma (rad per sqrt rad)",
            self.turn_sigma_rad_per_sqrt_rad,
            true,
        );
        c.positive(
            "heading_sigma_rad_per_sqrt_m",
            "odometry heading sigma (rad per sqrt m)",
            self.heading_sigma_rad_per_sqrt_m,
            true,
        );
        c.positive(
            "position_sigma_m_per_sqrt_s",
            "position random walk (m per sqrt s)",
            self.position_sigma_m_per_sqrt_s,
            true,
        );
        c.positive("history_s", "filter history (s)", self.history_s, false);
        c.positive(
            "max_position_sigma_m",
            "position uncertainty limit (m)",
            self.max_position_sigma_m,
            false,
        );
        c.done()
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }
}

impl Default for EkfParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What a measurement saw, with its noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub enum PoseObservation {
    /// A position (a GPS fix), world frame, m, with its standard deviation per axis, m.
    Position {
        /// The measured position (x, y), m.
        position_m: [f64; 2],
        /// Standard deviation per axis, m.
        sigma_m: f64,
    },
    /// A heading (a compass), rad counter-clockwise from +x, with its standard deviation.
    Heading {
        /// The measured heading, rad.
        heading_rad: f64,
        /// Standard deviation, rad.
        sigma_rad: f64,
    },
    /// A whole pose (a tracker's), with its position and heading standard deviations.
    Pose {
        /// The measured position (x, y), m.
        position_m: [f64; 2],
        /// The measured heading, rad.
        heading_rad: f64,
        /// Standard deviation per axis, m.
        position_sigma_m: f64,
        /// Standard deviation of the heading, rad.
        heading_sigma_rad: f64,
    },
}

impl PoseObservation {
    /// The measured position and its sigma per axis, m, if it measures one.
    pub fn position(&self) -> Option<([f64; 2], f64)> {
        match *self {
            Self::Position {
                position_m,
                sigma_m,
            } => Some((position_m, sigma_m)),
            Self::Pose {
                position_m,
                position_sigma_m,
                ..
            } => Some((position_m, position_sigma_m)),
            Self::Heading { .. } => None,
        }
    }

    /// The measured heading and its sigma, rad, if it measures one.
    pub fn heading(&self) -> Option<(f64, f64)> {
        match *self {
            Self::Heading {
                heading_rad,
                sigma_rad,
            } => Some((heading_rad, sigma_rad)),
            Self::Pose {
                heading_rad,
                heading_sigma_rad,
                ..
            } => Some((heading_rad, heading_sigma_rad)),
            Self::Position { .. } => None,
        }
    }
}

/// A measurement and when it was taken (state time, s).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct TimedObservation {
    /// When the measurement was taken, s.
    pub time_s: f64,
    /// What it saw.
    pub observation: PoseObservation,
}

/// The filter's belief at one time: the mean `(x, y, heading)` and its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct PoseBelief {
    /// When, state time, s.
    pub time_s: f64,
    /// The mean: x, m; y, m; heading, rad counter-clockwise from +x, in (-pi, pi].
    pub mean: Vector3<f64>,
    /// Its covariance, in m², m rad and rad².
    pub covariance: Matrix3<f64>,
}

impl PoseBelief {
    /// The mean as a robot pose.
    pub fn pose(&self) -> RobotPose {
        RobotPose::from_heading(self.mean.x, self.mean.y, self.mean.z)
    }

    /// The position uncertainty: the standard deviation along the major axis of the
    /// position's error ellipse, m.
    pub fn position_sigma_m(&self) -> f64 {
        let p = self.covariance.fixed_view::<2, 2>(0, 0);
        let (a, b, c) = (p[(0, 0)], p[(0, 1)], p[(1, 1)]);
        let half_trace = 0.5 * (a + c);
        let spread = (0.25 * (a - c) * (a - c) + b * b).sqrt();
        (half_trace + spread).max(0.0).sqrt()
    }

    /// The heading's standard deviation, rad.
    pub fn heading_sigma_rad(&self) -> f64 {
        self.covariance[(2, 2)].max(0.0).sqrt()
    }

    /// The normalised estimation error squared of this belief against the `truth`: the
    /// error weighted by the inverse covariance, chi-squared with 3 degrees of freedom for
    /// a consistent filter. `None` when the covariance is singular.
    pub fn nees(&self, truth: &RobotPose) -> Option<f64> {
        let error = Vector3::new(
            truth.position_m.x - self.mean.x,
            truth.position_m.y - self.mean.y,
            wrap_angle(truth.heading_rad() - self.mean.z),
        );
        let inverse = self.covariance.try_inverse()?;
        Some((error.transpose() * inverse * error)[(0, 0)])
    }
}

/// One odometry reading's step of the filter, the measurements applied at its time, and
/// the belief after both.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
struct FilterStep {
    displacement: BodyDisplacement,
    /// Held in place: a step rarely has more than a fix and a reading.
    observations: SmallVec<[PoseObservation; 2]>,
    after: PoseBelief,
}

/// An extended Kalman filter over a robot's pose, with its history for late measurements.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct PoseFilter {
    params: EkfParams,
    /// The belief before the oldest step kept.
    base: PoseBelief,
    steps: VecDeque<FilterStep>,
    /// Measurements dropped because they were taken before the history kept.
    pub dropped: u64,
}

impl PoseFilter {
    /// A filter starting from `belief`.
    pub fn new(params: EkfParams, belief: PoseBelief) -> Self {
        Self {
            params,
            base: belief,
            steps: VecDeque::new(),
            dropped: 0,
        }
    }

    /// A filter started from a position and a heading measurement, at the later one's
    /// time, with their noise as its covariance.
    pub fn from_measurements(
        params: EkfParams,
        time_s: f64,
        position_m: [f64; 2],
        position_sigma_m: f64,
        heading_rad: f64,
        heading_sigma_rad: f64,
    ) -> Self {
        let p = position_sigma_m * position_sigma_m;
        let h = heading_sigma_rad * heading_sigma_rad;
        Self::new(
            params,
            PoseBelief {
                time_s,
                mean: Vector3::new(position_m[0], position_m[1], wrap_angle(heading_rad)),
                covariance: Matrix3::from_diagonal(&Vector3::new(p, p, h)),
            },
        )
    }

    /// The settings.
    pub fn params(&self) -> &EkfParams {
        &self.params
    }

    /// The latest belief.
    pub fn belief(&self) -> &PoseBelief {
        self.steps.back().map_or(&self.base, |s| &s.after)
    }

    /// Whether the position uncertainty is within [`EkfParams::max_position_sigma_m`].
    pub fn trusted(&self) -> bool {
        self.belief().position_sigma_m() <= self.params.max_position_sigma_m
    }

    /// The belief before step `k`: the base's for the oldest step, else step `k - 1`'s.
    fn belief_before(&self, k: usize) -> PoseBelief {
        match k {
            0 => self.base,
            _ => self.steps[k - 1].after,
        }
    }

    /// Moves the belief by an odometry reading taken at `time_s` (after the last one):
    /// the body's `displacement` since the last reading.
    pub fn predict(&mut self, time_s: f64, displacement: BodyDisplacement) {
        let after = predicted(&self.params, self.belief(), time_s, &displacement);
        self.steps.push_back(FilterStep {
            displacement,
            observations: SmallVec::new(),
            after,
        });
        while self
            .steps
            .front()
            .is_some_and(|s| s.after.time_s < time_s - self.params.history_s)
        {
            if let Some(oldest) = self.steps.pop_front() {
                self.base = oldest.after;
            }
        }
    }

    /// Applies a measurement at the time it was taken: the odometry step it falls inside is
    /// split there (each part taking its share of the step's displacement), or at the
    /// latest step for a measurement taken after it; the later steps are then
    /// re-propagated. A measurement taken before the history kept is dropped, and counted.
    pub fn update(&mut self, measurement: TimedObservation) {
        let t = measurement.time_s;
        if t < self.base.time_s - 1e-9 {
            self.dropped += 1;
            return;
        }
        // Where the measurement goes: `at` is 0 for the base and k + 1 for step k. Inside
        // a step, the step is split at the measurement's time, each part taking its share
        // of the step's displacement (a constant twist over the step), and the measurement
        // goes with the first part.
        let later = self.steps.iter().position(|s| s.after.time_s > t + 1e-9);
        let at = match later {
            None => self.steps.len(),
            Some(k) => {
                let start_s = self.belief_before(k).time_s;
                if t <= start_s + 1e-9 {
                    k
                } else {
                    let step = &mut self.steps[k];
                    let share = (t - start_s) / (step.after.time_s - start_s);
                    let part = |d: &BodyDisplacement, f: f64| BodyDisplacement {
                        forward_m: d.forward_m * f,
                        lateral_m: d.lateral_m * f,
                        yaw_rad: d.yaw_rad * f,
                    };
                    let first = FilterStep {
                        displacement: part(&step.displacement, share),
                        observations: SmallVec::new(),
                        after: PoseBelief {
                            time_s: t,
                            ..step.after
                        },
                    };
                    step.displacement = part(&step.displacement, 1.0 - share);
                    self.steps.insert(k, first);
                    let before = self.belief_before(k);
                    let first = &mut self.steps[k];
                    first.after = predicted(&self.params, &before, t, &first.displacement);
                    k + 1
                }
            }
        };
        if at == 0 {
            corrected(&mut self.base, &measurement.observation);
        } else {
            let step = &mut self.steps[at - 1];
            step.observations.push(measurement.observation);
            corrected(&mut step.after, &measurement.observation);
        }
        for k in at..self.steps.len() {
            let before = self.belief_before(k);
            let step = &mut self.steps[k];
            let mut after = predicted(&self.params, &before, step.after.time_s, &step.displacement);
            for o in &step.observations {
                corrected(&mut after, o);
            }
            step.after = after;
        }
    }
}

/// `belief` moved by `d` to `time_s`, its covariance grown by the odometry's error model.
fn predicted(
    params: &EkfParams,
    belief: &PoseBelief,
    time_s: f64,
    d: &BodyDisplacement,
) -> PoseBelief {
    let heading = belief.mean.z;
    let (s, c) = heading.sin_cos();
    let moved = belief.pose().moved_by(d);
    // The displacement in the body frame at the start, as `moved_by` integrates it.
    let local = Vector2::new(
        c * (moved.position_m.x - belief.mean.x) + s * (moved.position_m.y - belief.mean.y),
        -s * (moved.position_m.x - belief.mean.x) + c * (moved.position_m.y - belief.mean.y),
    );
    let rotation = Matrix2::new(c, -s, s, c);
    let f = Matrix3::new(
        1.0,
        0.0,
        -(s * local.x + c * local.y),
        0.0,
        1.0,
        c * local.x - s * local.y,
        0.0,
        0.0,
        1.0,
    );
    // The displacement's own noise, mapped into the world (small-turn Jacobian).
    let mut g = SMatrix::<f64, 3, 3>::zeros();
    g.fixed_view_mut::<2, 2>(0, 0).copy_from(&rotation);
    let turn_column = rotation * Vector2::new(-0.5 * d.lateral_m, 0.5 * d.forward_m);
    g[(0, 2)] = turn_column.x;
    g[(1, 2)] = turn_column.y;
    g[(2, 2)] = 1.0;
    let distance = d.forward_m.hypot(d.lateral_m);
    let along = params.distance_sigma_m_per_sqrt_m.powi(2) * distance;
    let turn = params.turn_sigma_rad_per_sqrt_rad.powi(2) * d.yaw_rad.abs()
        + params.heading_sigma_rad_per_sqrt_m.powi(2) * distance;
    let odometry_noise = Matrix3::from_diagonal(&Vector3::new(along, along, turn));
    let dt = (time_s - belief.time_s).max(0.0);
    let walk = params.position_sigma_m_per_sqrt_s.powi(2) * dt;
    let time_noise = Matrix3::from_diagonal(&Vector3::new(walk, walk, 0.0));
    let covariance =
        f * belief.covariance * f.transpose() + g * odometry_noise * g.transpose() + time_noise;
    PoseBelief {
        time_s,
        mean: Vector3::new(moved.position_m.x, moved.position_m.y, moved.heading_rad()),
        covariance: symmetric(covariance),
    }
}

/// `belief` corrected by `observation` (the Joseph form, which keeps the covariance
/// positive).
fn corrected(belief: &mut PoseBelief, observation: &PoseObservation) {
    match *observation {
        PoseObservation::Position {
            position_m,
            sigma_m,
        } => {
            let h = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
            let innovation =
                Vector2::new(position_m[0] - belief.mean.x, position_m[1] - belief.mean.y);
            let r = Matrix2::identity() * (sigma_m * sigma_m);
            kalman_update(belief, &h, &innovation, &r);
        }
        PoseObservation::Heading {
            heading_rad,
            sigma_rad,
        } => {
            let h = SMatrix::<f64, 1, 3>::new(0.0, 0.0, 1.0);
            let innovation = SMatrix::<f64, 1, 1>::new(wrap_angle(heading_rad - belief.mean.z));
            let r = SMatrix::<f64, 1, 1>::new(sigma_rad * sigma_rad);
            kalman_update(belief, &h, &innovation, &r);
        }
        PoseObservation::Pose {
            position_m,
            heading_rad,
            position_sigma_m,
            heading_sigma_rad,
        } => {
            let innovation = Vector3::new(
                position_m[0] - belief.mean.x,
                position_m[1] - belief.mean.y,
                wrap_angle(heading_rad - belief.mean.z),
            );
            let p = position_sigma_m * position_sigma_m;
            let r = Matrix3::from_diagonal(&Vector3::new(p, p, heading_sigma_rad.powi(2)));
            kalman_update(belief, &Matrix3::identity(), &innovation, &r);
        }
    }
}

/// The Kalman update of `belief` by a linear measurement `h` with `innovation` (measured
/// minus predicted) and noise covariance `r`.
fn kalman_update<const M: usize>(
    belief: &mut PoseBelief,
    h: &SMatrix<f64, M, 3>,
    innovation: &SMatrix<f64, M, 1>,
    r: &SMatrix<f64, M, M>,
) {
    let p = belief.covariance;
    let s = h * p * h.transpose() + r;
    let Some(s_inverse) = s.try_inverse() else {
        return;
    };
    let gain = p * h.transpose() * s_inverse;
    let mut mean = belief.mean + gain * innovation;
    mean.z = wrap_angle(mean.z);
    let keep = Matrix3::identity() - gain * h;
    belief.mean = mean;
    belief.covariance = symmetric(keep * p * keep.transpose() + gain * r * gain.transpose());
}

/// `m` made exactly symmetric (its rounding would otherwise build up).
fn symmetric(m: Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::NoiseStream;

    fn start(sigma_m: f64) -> PoseFilter {
        PoseFilter::from_measurements(EkfParams::DEFAULT, 0.0, [0.0, 0.0], sigma_m, 0.0, 0.05)
    }

    fn forward(m: f64) -> BodyDisplacement {
        BodyDisplacement {
            forward_m: m,
            lateral_m: 0.0,
            yaw_rad: 0.0,
        }
    }

    #[test]
    fn odometry_moves_the_belief_and_grows_it_along_the_path() {
        let params = EkfParams {
            distance_sigma_m_per_sqrt_m: 0.03,
            position_sigma_m_per_sqrt_s: 0.01,
            ..EkfParams::DEFAULT
        };
        let mut filter = PoseFilter::from_measurements(params, 0.0, [0.0, 0.0], 0.01, 0.0, 0.05);
        for k in 1..=10 {
            filter.predict(0.1 * f64::from(k), forward(0.1));
        }
        let b = filter.belief();
        assert!((b.mean.x - 1.0).abs() < 1e-12 && b.mean.y.abs() < 1e-12);
        // Along the path: the start's 1 cm, 3 cm over 1 m of odometry and 1 cm over 1 s.
        let along = 0.01f64.powi(2) + 0.03f64.powi(2) + 0.01f64.powi(2);
        assert!(
            (b.covariance[(0, 0)] - along).abs() < 1e-9,
            "{}",
            b.covariance[(0, 0)]
        );
        // Across it, more: the heading's own doubt (0.05 rad at the start) swings the path.
        assert!(b.covariance[(1, 1)] > along + 0.04f64.powi(2));
        assert!(b.position_sigma_m() > 0.05);
    }

    #[test]
    fn a_heading_measurement_through_a_turn_wraps_at_pi() {
        let mut filter =
            PoseFilter::from_measurements(EkfParams::DEFAULT, 0.0, [0.0, 0.0], 0.1, 3.1, 0.1);
        filter.update(TimedObservation {
            time_s: 0.0,
            observation: PoseObservation::Heading {
                heading_rad: -3.1,
                sigma_rad: 0.1,
            },
        });
        let h = filter.belief().mean.z;
        assert!(h.abs() > 3.1, "the mean went the short way round: {h}");
        assert!(filter.belief().heading_sigma_rad() < 0.1);
    }

    #[test]
    fn repeated_fixes_average_their_noise_down() {
        let mut noise = NoiseStream::new(7, "test", 0);
        let mut filter = start(1.0);
        for k in 1..=400 {
            let t = 0.1 * f64::from(k);
            filter.predict(t, forward(0.0));
            if k % 10 == 0 {
                filter.update(TimedObservation {
                    time_s: t,
                    observation: PoseObservation::Position {
                        position_m: [noise.normal(0.5), noise.normal(0.5)],
                        sigma_m: 0.5,
                    },
                });
            }
        }
        let b = filter.belief();
        // 40 fixes of 0.5 m: about 0.08 m, with the random walk's share.
        assert!(b.position_sigma_m() < 0.12, "{}", b.position_sigma_m());
        assert!(b.mean.xy().norm() < 0.3, "{}", b.mean.xy().norm());
    }

    /// The root mean square of the filter's cross-track error, m, and heading error, rad,
    /// after 200 s of the IV.A sensors (fixes of 0.5 m at 1 Hz, 0.325 s late; compass
    /// readings of 2.55 deg at 10 Hz, 0.1 s late; exact odometry at 10 Hz) over `trials`
    /// runs of a robot weaving +-`weave_rad` every 40 s at 1/6 m/s.
    fn rms_errors_after_200_s(params: EkfParams, weave_rad: f64, trials: u64) -> (f64, f64) {
        let (v, gps_sigma, compass_sigma) = (1.0 / 6.0, 0.5, (5.0f64 / 1.96).to_radians());
        let heading = |t: f64| weave_rad * (std::f64::consts::TAU * t / 40.0).sin();
        let (mut cross_track, mut heading_error) = (0.0, 0.0);
        for trial in 0..trials {
            let mut noise = NoiseStream::new(11, "filter efficiency", trial);
            let mut filter = PoseFilter::from_measurements(
                params,
                0.0,
                [noise.normal(gps_sigma), noise.normal(gps_sigma)],
                gps_sigma,
                noise.normal(compass_sigma),
                compass_sigma,
            );
            // The true poses at every odometry reading, 0.1 s apart.
            let mut truth = vec![RobotPose::from_heading(0.0, 0.0, 0.0)];
            let at = |truth: &[RobotPose], t: f64| {
                let k = (t / 0.1).floor() as usize;
                let (a, b) = (truth[k], truth[(k + 1).min(truth.len() - 1)]);
                let w = t / 0.1 - k as f64;
                let lerp = |p: f64, q: f64| p + (q - p) * w;
                let turn = wrap_angle(b.heading_rad() - a.heading_rad());
                RobotPose::from_heading(
                    lerp(a.position_m.x, b.position_m.x),
                    lerp(a.position_m.y, b.position_m.y),
                    a.heading_rad() + turn * w,
                )
            };
            for k in 1..=2000 {
                let t = 0.1 * f64::from(k);
                let yaw_rad = heading(t) - heading(t - 0.1);
                // An arc of 0.1 v m turning `yaw_rad`, in the body frame at its start.
                let (forward_m, lateral_m) = if yaw_rad.abs() < 1e-12 {
                    (0.1 * v, 0.0)
                } else {
                    let radius = 0.1 * v / yaw_rad;
                    (radius * yaw_rad.sin(), radius * (1.0 - yaw_rad.cos()))
                };
                let step = BodyDisplacement {
                    forward_m,
                    lateral_m,
                    yaw_rad,
                };
                truth.push(truth[truth.len() - 1].moved_by(&step));
                filter.predict(t, step);
                let taken = t - 0.1;
                filter.update(TimedObservation {
                    time_s: taken,
                    observation: PoseObservation::Heading {
                        heading_rad: at(&truth, taken).heading_rad() + noise.normal(compass_sigma),
                        sigma_rad: compass_sigma,
                    },
                });
                if k % 10 == 0 {
                    let taken = t - 0.325;
                    let p = at(&truth, taken).position_m;
                    filter.update(TimedObservation {
                        time_s: taken,
                        observation: PoseObservation::Position {
                            position_m: [
                                p.x + noise.normal(gps_sigma),
                                p.y + noise.normal(gps_sigma),
                            ],
                            sigma_m: gps_sigma,
                        },
                    });
                }
            }
            let (b, now) = (filter.belief(), truth[truth.len() - 1]);
            cross_track += (b.mean.y - now.position_m.y).powi(2);
            heading_error += wrap_angle(b.mean.z - now.heading_rad()).powi(2);
        }
        let n = trials as f64;
        ((cross_track / n).sqrt(), (heading_error / n).sqrt())
    }

    #[test]
    fn a_filter_on_exact_odometry_is_as_good_as_averaging_every_reading() {
        // Averaging all 200 fixes gives 0.5 / sqrt(200) = 0.035 m, all 2,000 compass
        // readings 2.55 / sqrt(2000) = 0.057 deg: the most the readings hold.
        let (fix_mean, reading_mean) = (
            0.5 / 200f64.sqrt(),
            (5.0f64 / 1.96).to_radians() / 2000f64.sqrt(),
        );
        let (cross_track, heading) = rms_errors_after_200_s(EkfParams::DEFAULT, 0.0, 200);
        assert!(
            cross_track < 1.2 * fix_mean && heading < 1.35 * reading_mean,
            "{cross_track} m, {} deg",
            heading.to_degrees()
        );
        // Weaving +-14 deg (5 rad of turns in 200 s), with turn noise as small as the
        // simulated chassis' (a turn 0.08 % off) the compass's readings are still averaged
        // over minutes; the default turn noise, five times that, shortens the average and
        // leaves the heading some 1.8 times as far off.
        let exact_turns = EkfParams {
            turn_sigma_rad_per_sqrt_rad: 0.001,
            ..EkfParams::DEFAULT
        };
        let (cross_track, heading) = rms_errors_after_200_s(exact_turns, 0.25, 200);
        assert!(
            cross_track < 1.2 * fix_mean && heading < 1.6 * reading_mean,
            "weaving: {cross_track} m, {} deg",
            heading.to_degrees()
        );
        let (_, default_heading) = rms_errors_after_200_s(EkfParams::DEFAULT, 0.25, 200);
        assert!(
            default_heading > 1.5 * heading,
            "{} deg",
            default_heading.to_degrees()
        );
    }

    #[test]
    fn a_late_fix_is_applied_where_it_was_taken_and_carried_forward() {
        // A robot drives +x at 1 m/s; the filter believes it started at x = -0.5. A fix of
        // x = 0 taken at t = 0 arrives at t = 0.3: the correction must carry along the
        // path, so the belief at t = 0.3 is near 0.3, not near the fix's 0.
        let driven_then_fixed_at = |fix_s: f64| {
            let mut filter =
                PoseFilter::from_measurements(EkfParams::DEFAULT, 0.0, [-0.5, 0.0], 1.0, 0.0, 0.01);
            for k in 1..=3 {
                filter.predict(0.1 * f64::from(k), forward(0.1));
            }
            filter.update(TimedObservation {
                time_s: fix_s,
                observation: PoseObservation::Position {
                    position_m: [0.0, 0.0],
                    sigma_m: 0.01,
                },
            });
            filter
        };
        let x = driven_then_fixed_at(0.0).belief().mean.x;
        assert!((x - 0.3).abs() < 0.01, "x = {x}");
        // Applied at its arrival instead (as if taken now), it would pull the belief back.
        let naive = driven_then_fixed_at(0.3);
        assert!(naive.belief().mean.x.abs() < 0.01);
    }

    #[test]
    fn a_fix_between_two_odometry_readings_is_applied_at_its_own_time() {
        // The robot drives +x at 1 m/s, read every 0.1 s; an exact fix of x = 0.15 taken
        // at t = 0.15 splits the second reading's step: the belief at t = 0.3 is 0.3, where
        // attaching the fix to a reading's time would leave it 0.05 m off either way.
        let mut filter =
            PoseFilter::from_measurements(EkfParams::DEFAULT, 0.0, [-0.5, 0.0], 1.0, 0.0, 0.01);
        for k in 1..=3 {
            filter.predict(0.1 * f64::from(k), forward(0.1));
        }
        filter.update(TimedObservation {
            time_s: 0.15,
            observation: PoseObservation::Position {
                position_m: [0.15, 0.0],
                sigma_m: 0.001,
            },
        });
        let x = filter.belief().mean.x;
        assert!((x - 0.3).abs() < 0.002, "x = {x}");
        assert_eq!(filter.steps.len(), 4, "the step was split in two");
        assert!((filter.steps[1].after.time_s - 0.15).abs() < 1e-12);
        assert!((filter.steps[2].displacement.forward_m - 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_measurement_older_than_the_history_is_dropped() {
        let mut filter = start(0.1);
        for k in 1..=30 {
            filter.predict(0.1 * f64::from(k), forward(0.01));
        }
        let before = *filter.belief();
        filter.update(TimedObservation {
            time_s: 0.5,
            observation: PoseObservation::Position {
                position_m: [5.0, 5.0],
                sigma_m: 0.1,
            },
        });
        assert_eq!(filter.dropped, 1);
        assert_eq!(*filter.belief(), before);
    }

    #[test]
    fn the_nees_of_a_belief_is_its_error_over_its_covariance() {
        let b = PoseBelief {
            time_s: 0.0,
            mean: Vector3::new(1.0, 0.0, 0.0),
            covariance: Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.01)),
        };
        let truth = RobotPose::from_heading(1.5, 0.0, 0.1);
        let nees = b.nees(&truth).unwrap();
        assert!((nees - (1.0 + 1.0)).abs() < 1e-9, "{nees}");
    }

    #[test]
    fn impossible_settings_are_refused_with_the_field_named() {
        let params = EkfParams {
            history_s: 0.0,
            distance_sigma_m_per_sqrt_m: -1.0,
            ..EkfParams::DEFAULT
        };
        let errors = params.check();
        assert_eq!(errors.len(), 2);
        assert_eq!(errors[0].field, ["distance_sigma_m_per_sqrt_m"]);
        assert_eq!(errors[1].field, ["history_s"]);
        assert!(
            params
                .validate()
                .unwrap_err()
                .to_string()
                .contains("odometry distance sigma")
        );
    }
}
