//! What `Sim` and `VecSim` share: a scene from a path or its text, a world's robots and
//! cluster variables read out, and a pilot cluster's reference rates set.

use std::path::Path;

use bevy::prelude::{Entity, Name, Transform, World};
use bevy_rapier2d::prelude::Velocity;
use clusterspace::control::{Cluster, ClusterEstimate, ClusterReference, PilotInput};
use clusterspace::math::{ClusterVector, RobotPose};
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{Scene, SceneErrors, load_scene, parse_scene};
use clusterspace::sim::{heading_rad, robot_pose};

/// Where a scene given as text is said to come from in its errors.
const TEXT_ORIGIN: &str = "<scene text>";

/// The scene `scene` names: a scene file's path (`.ron`) or a scene's text, checked.
pub fn scene_of(scene: &str) -> Result<Scene, SceneErrors> {
    let path = Path::new(scene);
    if path.is_file() {
        load_scene(path)
    } else {
        parse_scene(scene, TEXT_ORIGIN)
    }
}

/// A world's robots now, in scene order: names, and three numbers a robot for the pose
/// (x, y in m, heading in rad) and the velocity (vx, vy in m/s, yaw rate in rad/s).
pub struct RobotStates {
    /// The robots' names.
    pub names: Vec<String>,
    /// x, y, heading of each robot, one after the other.
    pub poses: Vec<f64>,
    /// vx, vy, yaw rate of each robot, one after the other.
    pub velocities: Vec<f64>,
}

impl RobotStates {
    /// The states of `robots` in `world`.
    pub fn of(world: &World, robots: &[Entity]) -> Self {
        let mut states = Self {
            names: Vec::with_capacity(robots.len()),
            poses: Vec::with_capacity(3 * robots.len()),
            velocities: Vec::with_capacity(3 * robots.len()),
        };
        for robot in robots {
            let transform = world.get::<Transform>(*robot).copied().unwrap_or_default();
            let velocity = world.get::<Velocity>(*robot).copied().unwrap_or_default();
            states.names.push(
                world
                    .get::<Name>(*robot)
                    .map_or_else(String::new, |n| n.to_string()),
            );
            states.poses.extend([
                f64::from(transform.translation.x),
                f64::from(transform.translation.y),
                heading_rad(&transform),
            ]);
            states.velocities.extend([
                f64::from(velocity.linear.x),
                f64::from(velocity.linear.y),
                f64::from(velocity.angular),
            ]);
        }
        states
    }
}

/// The cluster variables of `cluster` from its robots' true poses (`None` when a robot is
/// gone or the poses are singular).
pub fn true_variables(world: &World, cluster: &Cluster) -> Option<ClusterVector> {
    let truth: Option<Vec<RobotPose>> = cluster
        .robots
        .iter()
        .map(|r| world.get::<Transform>(*r).map(robot_pose))
        .collect();
    truth.and_then(|t| cluster.kind.forward_kinematics(&t).ok())
}

/// The cluster variables of `cluster` from its sensed poses (`None` while the sensors have
/// nothing to give).
pub fn measured_variables(world: &World, cluster: Entity) -> Option<&ClusterVector> {
    world
        .get::<ClusterEstimate>(cluster)
        .and_then(|e| e.pose.as_ref())
}

/// The names of `cluster`'s variables, in its kind's order.
pub fn variable_names(cluster: &Cluster) -> Vec<String> {
    cluster
        .kind
        .variables()
        .into_iter()
        .map(|v| v.name)
        .collect()
}

/// Whether `cluster` follows a pilot's reference (`mission: Pilot`).
pub fn is_pilot(cluster: &Cluster) -> bool {
    matches!(cluster.reference, ClusterReference::Pilot { .. })
}

/// Sets a pilot cluster's reference rates, held until set again (no check: the caller
/// has checked the cluster and the rates).
pub fn set_pilot_rates(sim: &mut HeadlessSim, cluster: Entity, rates: &[f64]) {
    if let Some(mut pilot) = sim.world_mut().get_mut::<PilotInput>(cluster) {
        pilot.0 = ClusterVector(rates.iter().copied().collect());
    }
}

/// The name of `entity`, empty without one.
pub fn name_of(world: &World, entity: Entity) -> String {
    world
        .get::<Name>(entity)
        .map_or_else(String::new, |n| n.to_string())
}
