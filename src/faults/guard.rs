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

/// Whether every number a robot's guard checks is finite, without naming them.
fn robot_is_finite(
    (_, _, transform, velocity, command, wheels): &<RobotItem as bevy::ecs::query::QueryData>::Item<
        '_,
        '_,
    >,
) -> bool {
    let c = command.0;
    transform.translation.is_finite()
        && transform.rotation.is_finite()
        && velocity.is_none_or(|v| v.linear.is_finite() && v.angular.is_finite())
        && [c.forward_m_s, c.lateral_m_s, c.yaw_rate_rad_s]
            .iter()
            .chain(&wheels.spin_rad_s)
            .chain(&wheels.torque_command_n_m)
            .chain([
                &wheels.ground.force_n.x,
                &wheels.ground.force_n.y,
                &wheels.ground.torque_n_m,
            ])
            .all(|x| x.is_finite())
}

/// Whether every number a cluster's guard checks is finite, without naming them.
fn cluster_is_finite(estimate: &ClusterEstimate, state: &ClusterControlState) -> bool {
    estimate
        .pose
        .iter()
        .flat_map(|p| &p.0)
        .chain(&state.proportional.0)
        .chain(&state.command.0)
        .chain([&state.command_scale])
        .all(|x| x.is_finite())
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
    let mut bad_robots: Vec<_> = robots.iter().filter(|r| !robot_is_finite(r)).collect();
    bad_robots.sort_by_key(|r| r.0);
    if let Some(robot) = bad_robots.first() {
        halt.0 = found(
            robot.0,
            label("robot", robot.0, robot.1),
            robot_quantities(robot),
        );
        return;
    }
    let mut bad_clusters: Vec<_> = clusters
        .iter()
        .filter(|(_, _, _, estimate, state)| !cluster_is_finite(estimate, state))
        .filter_map(|(entity, name, cluster, estimate, state)| {
            found(
                entity,
                label("cluster", entity, name),
                cluster_quantities(cluster, estimate, state),
            )
        })
        .collect();
    bad_clusters.sort_by_key(|v| v.entity);
    halt.0 = bad_clusters.into_iter().next();
}
