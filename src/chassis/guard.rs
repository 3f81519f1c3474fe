//! The chassis' part of the guard against numbers that are not finite: every robot's
//! pose, velocity, drive command and wheels, after each physics step.

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use super::{DriveCommand, WheelStates};
use crate::sim::{SimulationHalt, all_finite, halt_at_non_finite};

/// What the guard reads of each robot.
#[derive(QueryData)]
pub struct GuardedRobot {
    entity: Entity,
    name: Option<&'static Name>,
    transform: &'static Transform,
    velocity: Option<&'static Velocity>,
    command: &'static DriveCommand,
    wheels: &'static WheelStates,
}

/// A robot's checked quantities, with their names and units, in the order they are
/// reported.
fn robot_quantities(robot: &GuardedRobotItem<'_, '_>) -> Vec<(String, f64)> {
    let (transform, velocity, wheels) = (robot.transform, robot.velocity, robot.wheels);
    let mut q = vec![
        ("x (m)".to_string(), f64::from(transform.translation.x)),
        ("y (m)".to_string(), f64::from(transform.translation.y)),
        ("z (m)".to_string(), f64::from(transform.translation.z)),
        (
            "rotation quaternion x".to_string(),
            f64::from(transform.rotation.x),
        ),
        (
            "rotation quaternion y".to_string(),
            f64::from(transform.rotation.y),
        ),
        (
            "rotation quaternion z".to_string(),
            f64::from(transform.rotation.z),
        ),
        (
            "rotation quaternion w".to_string(),
            f64::from(transform.rotation.w),
        ),
    ];
    if let Some(v) = velocity {
        q.extend([
            ("velocity x (m/s)".to_string(), f64::from(v.linear.x)),
            ("velocity y (m/s)".to_string(), f64::from(v.linear.y)),
            ("yaw rate (rad/s)".to_string(), f64::from(v.angular)),
        ]);
    }
    let c = robot.command.0;
    q.extend([
        (
            "drive command forward speed (m/s)".to_string(),
            c.forward_m_s,
        ),
        (
            "drive command lateral speed (m/s)".to_string(),
            c.lateral_m_s,
        ),
        (
            "drive command yaw rate (rad/s)".to_string(),
            c.yaw_rate_rad_s,
        ),
    ]);
    for (i, spin) in wheels.spin_rad_s.iter().enumerate() {
        q.push((format!("wheel {i} spin (rad/s)"), *spin));
    }
    for (i, torque) in wheels.torque_command_n_m.iter().enumerate() {
        q.push((format!("wheel {i} torque command (N m)"), *torque));
    }
    q.extend([
        ("ground force x (N)".to_string(), wheels.ground.force_n.x),
        ("ground force y (N)".to_string(), wheels.ground.force_n.y),
        ("ground torque (N m)".to_string(), wheels.ground.torque_n_m),
    ]);
    q
}

/// Whether every number a robot's guard checks is finite, without naming them.
fn robot_is_finite(robot: &GuardedRobotItem<'_, '_>) -> bool {
    let (transform, velocity, wheels) = (robot.transform, robot.velocity, robot.wheels);
    let c = robot.command.0;
    let g = &wheels.ground;
    transform.translation.is_finite()
        && transform.rotation.is_finite()
        && velocity.is_none_or(|v| v.linear.is_finite() && v.angular.is_finite())
        && all_finite(&[
            c.forward_m_s,
            c.lateral_m_s,
            c.yaw_rate_rad_s,
            g.force_n.x,
            g.force_n.y,
            g.torque_n_m,
        ])
        && all_finite(&wheels.spin_rad_s)
        && all_finite(&wheels.torque_command_n_m)
}

/// [`crate::sim::TickSystems::Guard`], first: halts the run at the first robot (in entity
/// order, so that the message does not depend on the query's) holding a number that is
/// not finite, naming the robot, the quantity and the tick.
pub fn guard_robots(
    time: Res<Time>,
    mut halt: ResMut<SimulationHalt>,
    robots: Query<GuardedRobot>,
) {
    if halt.halted() {
        return;
    }
    let bad = robots
        .iter()
        .filter(|robot| !robot_is_finite(robot))
        .map(|robot| robot.entity)
        .min();
    if let Some(robot) = bad.and_then(|e| robots.get(e).ok()) {
        halt_at_non_finite(
            &mut halt,
            &time,
            ("robot", robot.entity, robot.name),
            robot_quantities(&robot),
        );
    }
}
