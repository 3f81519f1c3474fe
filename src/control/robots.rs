//! What the control systems share about a cluster's robots: the query of their actuators,
//! the cluster command as each robot's velocity (the inverse Jacobian), and the robots at
//! their measured poses with their sizes. Below avoidance, the command and the safety
//! layer, which all read it.

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use nalgebra::Vector2;

use super::{Cluster, ClusterEstimate, MeasuredPose, robot_poses};
use crate::chassis::{Chassis, DriveCommand};
use crate::math::{ClusterKind, ClusterVector};
use crate::sensors::{SonarReadings, SonarRing};

/// One robot's commanded velocity in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize)]
pub struct RobotRate {
    /// Velocity (x, y), m/s.
    pub velocity_m_s: [f64; 2],
    /// Yaw rate, rad/s, counter-clockwise positive (a body's sense).
    pub yaw_rate_rad_s: f64,
}

/// What the control systems read and write of each robot.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct RobotActuatorItem {
    /// Its chassis.
    pub(super) chassis: &'static Chassis,
    /// Its sonar ring, if it has one.
    pub(super) ring: Option<&'static SonarRing>,
    /// That ring's readings.
    pub(super) readings: Option<&'static SonarReadings>,
    /// What the controller tells its wheels.
    pub(super) drive: &'static mut DriveCommand,
}

/// Each robot's velocity for the cluster-space command `c_dot` at the estimate
/// `measured`: the inverse Jacobian's, plus for a rigid formation the pull of each robot
/// to its slot at the formation gain. `None` at a singular configuration.
pub(super) fn robot_rates(
    cluster: &Cluster,
    formation_gain_per_s: f64,
    estimate: &ClusterEstimate,
    measured: &ClusterVector,
    c_dot: &ClusterVector,
) -> Option<Vec<RobotRate>> {
    let kind = &cluster.kind;
    let r_dot = kind.inverse_jacobian(measured).ok()? * c_dot.to_dvector();
    let residual = match kind {
        ClusterKind::Rigid(_) => kind
            .formation_residual(&robot_poses(&estimate.robots)?)
            .ok()?,
        _ => vec![Vector2::zeros(); kind.robot_count()],
    };
    let k = formation_gain_per_s;
    Some(
        residual
            .iter()
            .enumerate()
            .map(|(i, e)| RobotRate {
                velocity_m_s: [r_dot[3 * i] + k * e.x, r_dot[3 * i + 1] + k * e.y],
                // The paper's yaw rates are clockwise; a body turns counter-clockwise.
                yaw_rate_rad_s: -r_dot[3 * i + 2],
            })
            .collect(),
    )
}

/// Each robot of `cluster` at its measured pose, with its bounding radius, m.
pub(super) fn partner_poses(
    cluster: &Cluster,
    poses: &[MeasuredPose],
    robots: &Query<RobotActuatorItem>,
) -> Vec<(MeasuredPose, f64)> {
    cluster
        .robots
        .iter()
        .zip(poses)
        .map(|(r, pose)| {
            let radius = robots
                .get(*r)
                .map_or(0.0, |robot| robot.chassis.0.bounding_radius_m());
            (*pose, radius)
        })
        .collect()
}
