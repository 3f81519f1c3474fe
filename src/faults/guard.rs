//! The guard against numbers that are not finite: after each physics step, every robot's
//! and cluster's state and command is checked, and the first NaN or infinity halts the run
//! ([`SimulationHalt`]) with where it was found.

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use crate::chassis::{DriveCommand, WheelStates};
use crate::control::{Cluster, ClusterControlState, ClusterEstimate, ClusterReadItem};
use crate::math::ClusterVector;
use crate::sim::{NonFiniteValue, SimulationHalt};

/// What the guard reads of each robot.
type RobotItem = (
    Entity,
    Option<&'static Name>,
    &'static Transform,
    Option<&'static Velocity>,
    &'static DriveCommand,
    &'static WheelStates,
);

/// A robot's checked quantities, with their names and units, in the order they are
/// reported.
fn robot_quantities(
    (_, _, transform, velocity, command, wheels): &<RobotItem as bevy::ecs::query::QueryData>::Item<
        '_,
        '_,
    >,
) -> Vec<(String, f64)> {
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
    let c = command.0;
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

/// A cluster's checked quantities: its estimate and its commands, by variable name.
fn cluster_quantities(
    cluster: &Cluster,
    estimate: &ClusterEstimate,
    state: &ClusterControlState,
) -> Vec<(String, f64)> {
    let names: Vec<String> = cluster
        .kind
        .variables()
        .into_iter()
        .map(|v| v.name)
        .collect();
    let vector = |what: &str, v: &ClusterVector| -> Vec<(String, f64)> {
        v.0.iter()
            .enumerate()
            .map(|(k, x)| {
                let name = names.get(k).map_or("?", String::as_str);
                (format!("{what} {name}"), *x)
            })
            .collect()
    };
    let mut q = Vec::new();
    if let Some(pose) = &estimate.pose {
        q.extend(vector("estimate", pose));
    }
    q.extend(vector("P law command", &state.proportional));
    q.extend(vector("total command", &state.command));
    q.push(("command scale".to_string(), state.command_scale));
    q
}

/// Whether every value is finite, without a branch per value: `x * 0` is 0 for a finite
/// `x` and NaN for an infinity or a NaN, and a NaN stays in the sum.
fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().fold(0.0, |sum, x| sum + x * 0.0) == 0.0
}

/// Whether every number a robot's guard checks is finite, without naming them.
fn robot_is_finite(
    (_, _, transform, velocity, command, wheels): &<RobotItem as bevy::ecs::query::QueryData>::Item<
        '_,
        '_,
    >,
) -> bool {
    let c = command.0;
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

/// Whether every number a cluster's guard checks is finite, without naming them.
fn cluster_is_finite(estimate: &ClusterEstimate, state: &ClusterControlState) -> bool {
    estimate.pose.as_ref().is_none_or(|p| all_finite(&p.0))
        && all_finite(&state.proportional.0)
        && all_finite(&state.command.0)
        && state.command_scale.is_finite()
}

/// `TickSystems::Guard`: halts the run at the first robot or cluster holding a number
/// that is not finite (robots first, each in entity order), naming the entity, the
/// quantity and the tick.
pub fn guard_non_finite(
    time: Res<Time>,
    mut halt: ResMut<SimulationHalt>,
    robots: Query<RobotItem>,
    clusters: Query<ClusterReadItem>,
) {
    if halt.halted() {
        return;
    }
    let time_s = time.elapsed_secs_f64();
    let dt_s = time.delta_secs_f64();
    let tick = if dt_s > 0.0 {
        (time_s / dt_s).round() as u64
    } else {
        0
    };
    let found = |entity: Entity, holder: String, quantities: Vec<(String, f64)>| {
        quantities
            .into_iter()
            .find(|(_, v)| !v.is_finite())
            .map(|(quantity, value)| NonFiniteValue {
                tick,
                time_s,
                entity,
                holder,
                quantity,
                value,
            })
    };
    let label = |kind: &str, entity: Entity, name: Option<&Name>| {
        name.map_or_else(
            || format!("{kind} {entity}"),
            |n| format!("{kind} {:?}", n.as_str()),
        )
    };
    // The first in entity order, so that the message does not depend on query order.
    let first_bad =
        |bad: Option<Entity>, entity: Entity| Some(bad.map_or(entity, |b| b.min(entity)));
    let mut bad_robot = None;
    for robot in &robots {
        if !robot_is_finite(&robot) {
            bad_robot = first_bad(bad_robot, robot.0);
        }
    }
    if let Some(robot) = bad_robot.and_then(|e| robots.get(e).ok()) {
        halt.0 = found(
            robot.0,
            label("robot", robot.0, robot.1),
            robot_quantities(&robot),
        );
        return;
    }
    let mut bad_cluster = None;
    for (entity, _, _, estimate, state) in &clusters {
        if !cluster_is_finite(estimate, state) {
            bad_cluster = first_bad(bad_cluster, entity);
        }
    }
    if let Some((entity, name, cluster, estimate, state)) =
        bad_cluster.and_then(|e| clusters.get(e).ok())
    {
        halt.0 = found(
            entity,
            label("cluster", entity, name),
            cluster_quantities(cluster, estimate, state),
        );
    }
}
