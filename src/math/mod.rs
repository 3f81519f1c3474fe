//! Bevy-free cluster-space math on nalgebra: poses, kinematics, Jacobians, the avoidance
//! law and the cluster-space P controller. Conventions are those of `docs/conventions.md`: SI units,
//! {G} with x right and y up, `theta_c = atan2(x1 - x2, y1 - y2)` growing clockwise, `d`
//! half the separation.
//!
//! | item | paper |
//! |---|---|
//! | [`RobotSpacePose`], [`ClusterSpacePose`] | eqs. (1), (2) |
//! | [`ClusterKind`]: pair, triangle, rigid formation | eq. (2) for n robots: kinematics and Jacobians of any cluster |
//! | [`forward_kinematics`], [`inverse_kinematics`] | appendix |
//! | [`inverse_jacobian`], [`forward_jacobian`] | appendix |
//! | [`robot_repulsion`], [`cluster_repulsion`] | eqs. (3) to (5) |
//! | [`ClusterController`] | Fig. 1, proportional compensation |
//! | [`barrier_filter`], [`orca_velocity`] | robot-level baselines and the safety layer (beyond the paper) |
//! | [`ProgressMonitor`], [`EscapeParams`] | deadlock detection and local-minimum escape (the paper's section V) |
//! | [`Mission`] | regulation and waypoint references C_des(t) |
//! | [`plan_cluster_path`] | a reference path planned in cluster space for the whole footprint (beyond the paper) |
//! | [`wheel_speed_targets`], [`Motor`], [`WheelSpeedLoop`] | the robots' own velocity control |
//! | [`step_wheels_on_ground`] | wheel friction and slip (docs/chassis.md) |
//! | [`NoiseStream`], [`GaussMarkov`] | seeded sensor noise |
//! | [`PoseFilter`], [`EkfParams`] | an extended Kalman filter over a robot's pose: odometry as its motion model, late measurements applied when they were taken (beyond the paper) |
//! | [`WheelEncoder`], [`Odometer`] | wheel odometry: encoder counts and the body's motion dead-reckoned from them (beyond the paper) |
//! | [`PlacedShape`] | obstacle outlines: nearest surface points, distances, ray casts |
//! | [`OccupancyGrid`] | a cluster's log-odds map of what its robots sensed, fading with time (beyond the paper) |
//! | [`holonomic_command`], [`point_offset_command`], [`settling_command`] | robot velocities to chassis commands |

/// Serde's default and skip-when-default functions for an `f64` field of a scene's
/// parameters whose default is `$value`.
#[cfg(feature = "sim")]
macro_rules! serde_f64_default {
    ($default:ident, $is_default:ident, $value:expr) => {
        fn $default() -> f64 {
            $value
        }

        fn $is_default(value: &f64) -> bool {
            *value == $value
        }
    };
}

mod angle;
mod avoidance;
mod baselines;
mod cluster_kind;
mod control;
mod error;
mod estimator;
mod geometry;
mod ground;
mod kinematics;
mod mission;
mod noise;
mod occupancy;
mod odometry;
mod planner;
mod pose;
mod progress;
mod robot_command;
mod wheels;

pub use angle::*;
pub use avoidance::*;
pub use baselines::*;
pub use cluster_kind::*;
pub use control::*;
pub use error::{MathError, MathResult, ParamError};
#[cfg(feature = "sim")]
pub(crate) use error::{ParamCheck, positive, probability};
pub use estimator::*;
pub use geometry::*;
pub use ground::*;
pub use kinematics::*;
pub use mission::*;
pub use noise::*;
pub use occupancy::*;
pub use odometry::*;
pub use planner::*;
pub use pose::*;
pub use progress::*;
pub use robot_command::*;
pub use wheels::*;
