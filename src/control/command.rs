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

/// What [`sum_cluster_commands`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct CommandSumItem {
    cluster: &'static Cluster,
    law: &'static ProportionalLaw,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    nominal: &'static NominalCommand,
    seen: &'static SeenObstacles,
    avoidance: &'static ClusterAvoidance,
    escape: &'static ClusterEscape,
    command: &'static mut ClusterCommand,
    status: &'static mut ControlStatus,
}

/// [`ControlSystems::Command`], first: for every due cluster, the law's output plus the
/// avoidance and any escape ([`ClusterCommand::total`], not yet scaled), through the
/// inverse Jacobian to each robot's velocity, a robot-level method's added
/// ([`ClusterCommand::robot_velocity`]), and [`ControlStatus::Tracking`]; robots of a
/// cluster without an estimate, at a singular configuration, or whose sonar has gone
/// quiet, are told to stop, with the reason as the status.
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
pub fn sum_cluster_commands(
    mut clusters: Query<CommandSumItem>,
    mut robots: Query<RobotActuatorItem>,
) {
    for item in &mut clusters {
        let CommandSumItemItem {
            cluster,
            law,
            estimate,
            clock,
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
        let kind = &cluster.kind;
        let summed = estimate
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
                let gain = law.formation_gain_per_s;
                let mut rates = robot_rates(cluster, gain, estimate, measured, &unscaled)
                    .ok_or(ControlStatus::Singular)?;
                for (rate, [x, y]) in rates.iter_mut().zip(&avoidance.robot_velocity_m_s) {
                    rate.velocity_m_s[0] += x;
                    rate.velocity_m_s[1] += y;
                }
                Ok((unscaled, rates))
            });
        match summed {
            Ok((unscaled, rates)) => {
                let command = &mut *command;
                command.total = unscaled;
                command.robot_velocity = rates;
                *status = ControlStatus::Tracking;
            }
            Err(stopped) => {
                *status = stopped;
                for robot in &cluster.robots {
                    if let Ok(mut robot) = robots.get_mut(*robot) {
                        robot.drive.0 = Default::default();
                    }
                }
            }
        }
    }
}

/// What [`apply_safety_layers`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct SafetyItem {
    cluster: &'static Cluster,
    safety: &'static SafetyLayer,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    seen: &'static SeenObstacles,
    status: &'static ControlStatus,
    command: &'static mut ClusterCommand,
}

/// [`ControlSystems::Command`], second: each robot's velocity of every due cluster that
/// has a [`SafetyLayer`] and is tracking, through the barrier filter against the points
/// it saw and the cluster's other robots ([`ClusterCommand::safety_interventions`] counts
/// the robots it changed).
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
pub fn apply_safety_layers(mut clusters: Query<SafetyItem>, robots: Query<RobotActuatorItem>) {
    for item in &mut clusters {
        let SafetyItemItem {
            cluster,
            safety,
            estimate,
            clock,
            seen,
            status,
            mut command,
        } = item;
        if !clock.due || *status != ControlStatus::Tracking {
            continue;
        }
        let command = &mut *command;
        command.safety_interventions += apply_safety_layer(
            &safety.0,
            cluster,
            estimate,
            seen,
            &robots,
            &mut command.robot_velocity,
        );
    }
}

/// What [`drive_cluster_robots`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DriveItem {
    cluster: &'static Cluster,
    law: &'static ProportionalLaw,
    offset: &'static PointOffset,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    desired: &'static ClusterDesired,
    status: &'static ControlStatus,
    command: &'static mut ClusterCommand,
}

/// [`ControlSystems::Command`], last: every due, tracking cluster's robot velocities as
/// each robot's [`DriveCommand`](crate::chassis::DriveCommand), all scaled by one factor
/// to the wheels' limits ([`ClusterCommand::scale`], applied to the command too), held
/// until the next update.
///
/// [`ControlSystems::Command`]: super::ControlSystems::Command
pub fn drive_cluster_robots(mut clusters: Query<DriveItem>, mut robots: Query<RobotActuatorItem>) {
    for item in &mut clusters {
        let DriveItemItem {
            cluster,
            law,
            offset,
            estimate,
            clock,
            desired,
            status,
            mut command,
        } = item;
        if !clock.due || *status != ControlStatus::Tracking {
            continue;
        }
        let command = &mut *command;
        let mapping = DriveMapping {
            gain_per_s: law.law.largest_gain_per_s(),
            offset_m: offset.offset_m,
            holding_still: desired.rate.0.iter().all(|rate| *rate == 0.0),
        };
        let rates = &command.robot_velocity;
        let (drives, scale) = drive_commands(rates, estimate, cluster, &mapping, &robots);
        command.scale = scale;
        if scale < 1.0 {
            command.scaled_updates += 1;
        }
        command.total = command.total.scaled(scale);
        command.robot_velocity = rates
            .iter()
            .map(|r| RobotRate {
                velocity_m_s: [r.velocity_m_s[0] * scale, r.velocity_m_s[1] * scale],
                yaw_rate_rad_s: r.yaw_rate_rad_s * scale,
            })
            .collect();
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
