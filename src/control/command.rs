//! [`super::ControlSystems::Command`]: the cluster command through the inverse Jacobian to
//! each robot's rates, scaled to the wheels' limits, as drive commands.

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use nalgebra::Vector2;

use super::robots::{RobotActuatorItem, RobotRate, robot_rates};
use super::safety::{SafetyLayer, apply_safety_layer};
use super::{
    Cluster, ClusterAvoidance, ClusterDesired, ClusterEscape, ClusterEstimate, ControllerClock,
    NominalCommand, ProportionalLaw, SeenObstacles,
};
use crate::chassis::DriveKind;
use crate::math::{
    BodyVelocity, ClusterVector, ParamCheck, ParamError, Settling, holonomic_command,
    settling_command, wheel_speed_headroom,
};

/// A differential drive settles on its target ([`settling_command`]) while its cluster's
/// reference holds still (C_dot_des = 0) and its demand is below the law's largest gain
/// times this share of the point offset: within about half
/// the offset of the target, beyond the circle of about sqrt(b l) the point-offset mapping
/// would leave it on (b the axle's offset from the body origin, l the look-ahead).
const SETTLING_REACH_PER_OFFSET: f64 = 0.5;

/// Settling with the axle at the body origin: the heading's gain towards the demand over
/// the law's largest gain, above 1 so that the heading turns faster than the robot closes
/// on its target; 2 for a margin over the controller's sampling.
const SETTLING_HEADING_GAIN_PER_GAIN: f64 = 2.0;

/// The look-ahead of the point-offset mapping a cluster's differential drives are steered
/// by (`math::point_offset_command`): every [`Cluster`] has one, 0.2 m unless set.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct PointOffset {
    /// The controlled point's distance ahead of the robot's origin, m.
    pub offset_m: f64,
}

impl Default for PointOffset {
    /// 0.2 m.
    fn default() -> Self {
        Self { offset_m: 0.2 }
    }
}

impl PointOffset {
    /// Every parameter out of range, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive("offset_m", "point offset (m)", self.offset_m, false);
        c.done()
    }
}

/// The total command at a cluster's last controller update, and how often it was scaled
/// down or changed by the safety layer ([`ControlSystems::Command`] writes it).
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
#[derive(Component, Debug, Clone, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[reflect(Component)]
pub struct ClusterCommand {
    /// The factor in (0, 1] the sum of the nominal law and avoidance was multiplied by so
    /// that every robot's wheels stay within their speed limit (1: not scaled).
    pub scale: f64,
    /// The total cluster-space command: `scale * (nominal + avoidance)`.
    pub total: ClusterVector,
    /// Each robot's velocity from the inverse Jacobian for `total` (plus, for a rigid
    /// formation, the pull to its slot, and a robot-level method's velocity), scaled with
    /// it.
    pub robot_velocity: Vec<RobotRate>,
    /// Controller updates whose command was scaled down (`scale < 1`).
    pub scaled_updates: u64,
    /// Robot commands the safety layer changed so far (one per robot and update).
    pub safety_interventions: u64,
}

impl Default for ClusterCommand {
    /// Not run yet: no command, scale 1.
    fn default() -> Self {
        Self {
            scale: 1.0,
            total: ClusterVector::default(),
            robot_velocity: Vec::new(),
            scaled_updates: 0,
            safety_interventions: 0,
        }
    }
}

/// Why the controller last did what it did ([`ControlSystems::Command`] writes it).
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
#[derive(
    Component,
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    Reflect,
    serde::Serialize,
    serde::Deserialize,
)]
#[reflect(Component)]
pub enum ControlStatus {
    /// Not run yet.
    #[default]
    Idle,
    /// Commanded normally.
    Tracking,
    /// No estimate of the cluster: the robots were told to stop.
    NoEstimate,
    /// The estimate is at a singular configuration of the cluster's kind (coincident
    /// robots, a triangle's robot 1 at its centroid): the robots were told to stop.
    Singular,
    /// A robot's sonar ring has not pinged for a whole cycle, so the cluster cannot see
    /// obstacles: the robots were told to stop.
    ObstaclesUnseen,
}

/// What [`command_cluster_robots`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct CommandItem {
    cluster: &'static Cluster,
    law: &'static ProportionalLaw,
    offset: &'static PointOffset,
    safety: Option<&'static SafetyLayer>,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    desired: &'static ClusterDesired,
    nominal: &'static NominalCommand,
    seen: &'static SeenObstacles,
    avoidance: &'static ClusterAvoidance,
    escape: &'static ClusterEscape,
    command: &'static mut ClusterCommand,
    status: &'static mut ControlStatus,
}

/// [`ControlSystems::Command`]: for every due cluster, the law's output plus the
/// avoidance, scaled as one to the wheels' limits, through the inverse Jacobian to each
/// robot's [`DriveCommand`](crate::chassis::DriveCommand), held until the next update; robots of a cluster without an
/// estimate, or whose sonar has gone quiet, are told to stop.
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
pub fn command_cluster_robots(
    mut clusters: Query<CommandItem>,
    mut robots: Query<RobotActuatorItem>,
) {
    for item in &mut clusters {
        let CommandItemItem {
            cluster,
            law,
            offset,
            safety,
            estimate,
            clock,
            desired,
            nominal,
            seen,
            avoidance,
            escape,
            mut command,
            mut status,
        } = item;
        if !clock.due {
            continue;
        }
        let command = &mut *command;
        let kind = &cluster.kind;
        let formation_gain_per_s = law.formation_gain_per_s;
        let rates = estimate
            .pose
            .as_ref()
            .ok_or(ControlStatus::NoEstimate)
            .and_then(|measured| {
                if seen.sensing_lost {
                    return Err(ControlStatus::ObstaclesUnseen);
                }
                let mut unscaled = match &avoidance.repulsion {
                    Some(a) => nominal.0.plus(&a.to_cluster_vector(kind)),
                    None => nominal.0.clone(),
                };
                if let Some(escape) = &escape.current {
                    let [x, y, theta_rate] = escape.velocity;
                    unscaled[0] += x;
                    unscaled[1] += y;
                    unscaled[kind.theta_c_index()] += theta_rate;
                }
                let mut rates =
                    robot_rates(cluster, formation_gain_per_s, estimate, measured, &unscaled)
                        .ok_or(ControlStatus::Singular)?;
                for (rate, [x, y]) in rates.iter_mut().zip(&avoidance.robot_velocity_m_s) {
                    rate.velocity_m_s[0] += x;
                    rate.velocity_m_s[1] += y;
                }
                if let Some(safety) = safety {
                    command.safety_interventions +=
                        apply_safety_layer(&safety.0, cluster, estimate, seen, &robots, &mut rates);
                }
                Ok((unscaled, rates))
            });
        let (unscaled, rates) = match rates {
            Ok(ok) => ok,
            Err(stopped) => {
                *status = stopped;
                for robot in &cluster.robots {
                    if let Ok(mut robot) = robots.get_mut(*robot) {
                        robot.drive.0 = Default::default();
                    }
                }
                continue;
            }
        };
        let holding_still = desired.rate.0.iter().all(|rate| *rate == 0.0);
        let mapping = DriveMapping {
            gain_per_s: law.law.largest_gain_per_s(),
            offset_m: offset.offset_m,
            holding_still,
        };
        let (drives, scale) = drive_commands(&rates, estimate, cluster, &mapping, &robots);
        command.scale = scale;
        if scale < 1.0 {
            command.scaled_updates += 1;
        }
        command.total = unscaled.scaled(scale);
        command.robot_velocity = rates
            .iter()
            .map(|r| RobotRate {
                velocity_m_s: [r.velocity_m_s[0] * scale, r.velocity_m_s[1] * scale],
                yaw_rate_rad_s: r.yaw_rate_rad_s * scale,
            })
            .collect();
        *status = ControlStatus::Tracking;
        for (robot, drive) in cluster.robots.iter().zip(drives) {
            if let Ok(mut robot) = robots.get_mut(*robot) {
                robot.drive.0 = drive.scaled(scale);
            }
        }
    }
}

/// How a cluster's velocities become its differential drives' commands: the P law's
/// largest gain, 1/s, the point offset, m, and whether the reference holds still.
pub(super) struct DriveMapping {
    pub(super) gain_per_s: f64,
    pub(super) offset_m: f64,
    pub(super) holding_still: bool,
}

/// Each robot's body-frame command for its velocity in `rates` (omniwheels directly,
/// differential drives by the point-offset mapping, settling on their targets while the
/// reference holds still, per `mapping`), and the factor in (0, 1] that keeps
/// every robot's wheels within their speed limit. Every command is linear in the rates,
/// so multiplying them all by that one factor keeps the cluster's shape while the
/// fastest wheel is at its limit.
pub(super) fn drive_commands(
    rates: &[RobotRate],
    estimate: &ClusterEstimate,
    cluster: &Cluster,
    mapping: &DriveMapping,
    robots: &Query<RobotActuatorItem>,
) -> (Vec<BodyVelocity>, f64) {
    let mut drives = vec![BodyVelocity::default(); rates.len()];
    let mut scale: f64 = 1.0;
    let (gain_per_s, offset_m) = (mapping.gain_per_s, mapping.offset_m);
    let settle_below_m_s = if mapping.holding_still {
        SETTLING_REACH_PER_OFFSET * gain_per_s * offset_m
    } else {
        0.0
    };
    for (i, rate) in rates.iter().enumerate() {
        let velocity = Vector2::new(rate.velocity_m_s[0], rate.velocity_m_s[1]);
        let yaw_rate = rate.yaw_rate_rad_s;
        let Ok(robot) = robots.get(cluster.robots[i]) else {
            continue;
        };
        let model = &robot.chassis.0;
        let heading = estimate
            .robots
            .get(i)
            .copied()
            .flatten()
            .map_or(0.0, |r| r.heading_rad);
        drives[i] = match model.drive {
            DriveKind::Omni => holonomic_command(velocity, yaw_rate, heading),
            DriveKind::Differential => {
                let settling = Settling {
                    below_speed_m_s: settle_below_m_s,
                    axle_ahead_m: model.drive_axle_ahead_m(),
                    heading_gain_per_s: SETTLING_HEADING_GAIN_PER_GAIN * gain_per_s,
                };
                settling_command(velocity, heading, offset_m, &settling)
            }
        };
        scale = scale.min(wheel_speed_headroom(
            &model.wheels,
            &drives[i],
            model.max_wheel_speed_rad_s,
        ));
    }
    (drives, scale)
}
