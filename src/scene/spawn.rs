//! Building a Bevy world from checked scenes and clusters: obstacles, robots with their
//! sensors, and cluster entities, tagged for the controller, the metrics and the viewer.

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use super::{ClusterPlan, ClusterSensing, Scene, SceneObstacle, SceneRobot};
use crate::chassis::chassis_bundle;
use crate::control::{Cluster, Obstacle, ObstacleSensing, PoseSensing};
use crate::sensors::{SensorSeed, VisionTarget};
use crate::shapes::obstacle_collider;

/// The entities a scene spawned.
#[derive(Resource, Debug, Clone, PartialEq, Eq, Reflect)]
#[reflect(Resource)]
pub struct SceneEntities {
    /// The robots, in scene order.
    pub robots: Vec<Entity>,
    /// The obstacles, in scene order.
    pub obstacles: Vec<Entity>,
    /// The cluster.
    pub cluster: Entity,
}

/// The entities of one spawned cluster.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClusterEntities {
    /// The cluster entity (with [`Cluster`] and its state).
    pub cluster: Entity,
    /// Robot 1 and robot 2.
    pub robots: [Entity; 2],
}

/// The components of an obstacle called `name`: its outline for the controller, and a
/// fixed Rapier body and collider.
pub fn obstacle_bundle(obstacle: &SceneObstacle, name: String) -> impl Bundle {
    let o = &obstacle.outline;
    (
        Name::new(name),
        Obstacle {
            outline: o.clone(),
            gain: obstacle.gain,
        },
        RigidBody::Fixed,
        obstacle_collider(o),
        Transform::from_xyz(o.position_m.x as f32, o.position_m.y as f32, 0.0)
            .with_rotation(Quat::from_rotation_z(o.rotation_rad as f32)),
    )
}

/// Spawns a robot at its start pose with the sensors `sensing` gives it (none for a robot
/// outside any cluster), reporting its contacts for the metrics.
fn spawn_robot(world: &mut World, robot: &SceneRobot, sensing: Option<&ClusterSensing>) -> Entity {
    let position = Vec2::new(robot.position_m.0 as f32, robot.position_m.1 as f32);
    let mut entity = world.spawn((
        chassis_bundle(robot.model.clone(), position, robot.heading_rad as f32),
        Name::new(robot.name.clone()),
        ActiveEvents::COLLISION_EVENTS,
    ));
    if let Some(sensing) = sensing {
        entity.insert(sensing.robots);
        if let Some(ring) = &sensing.sonar {
            entity.insert(ring.clone());
        }
        if let Some((gps, compass)) = sensing.gps_compass {
            entity.insert((gps, compass));
        }
        if sensing.robots == PoseSensing::Vision {
            entity.insert(VisionTarget::Robot);
        }
    }
    entity.id()
}

/// Sets the world-wide parts of a cluster's sensing: the overhead tracker and the GPS
/// error shared by every receiver.
fn insert_world_sensing(world: &mut World, sensing: &ClusterSensing) {
    world.insert_resource(sensing.tracker.clone());
    world.insert_resource(sensing.gps_common);
}

/// Makes `cluster` the cluster entity of `plan` over its two robots.
fn insert_cluster(world: &mut World, plan: &ClusterPlan, cluster: Entity, robots: [Entity; 2]) {
    world.entity_mut(cluster).insert((
        Name::new(plan.name.clone()),
        Cluster {
            robots,
            reference: plan.reference.clone(),
            controller: plan.controller.clone(),
        },
    ));
}

/// Spawns a checked cluster into `world`: its two robots with their sensors and the
/// cluster entity; sets the tracker and the shared GPS error it senses with.
pub fn spawn_cluster(world: &mut World, plan: &ClusterPlan) -> ClusterEntities {
    let cluster = world.spawn_empty().id();
    spawn_cluster_as(world, plan, cluster)
}

/// [`spawn_cluster`] into the (empty) entity `cluster`, reserved earlier.
pub(crate) fn spawn_cluster_as(
    world: &mut World,
    plan: &ClusterPlan,
    cluster: Entity,
) -> ClusterEntities {
    insert_world_sensing(world, &plan.sensing);
    let robots = plan
        .robots
        .each_ref()
        .map(|r| spawn_robot(world, r, Some(&plan.sensing)));
    insert_cluster(world, plan, cluster, robots);
    ClusterEntities { cluster, robots }
}

/// Spawns `scene` into `world`: its floor, sensor settings, obstacles, robots with their
/// sensors and the cluster; records the entities in a [`SceneEntities`] resource.
pub fn spawn_scene(world: &mut World, scene: &Scene) -> SceneEntities {
    world.insert_resource(scene.floor);
    world.insert_resource(SensorSeed(scene.file.seed));
    let plan = &scene.cluster;
    insert_world_sensing(world, &plan.sensing);
    let tracked = plan.sensing.obstacles == ObstacleSensing::Vision;
    let obstacles = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(j, o)| {
            let name = o.name.clone().unwrap_or_else(|| format!("obstacle{j}"));
            let mut entity = world.spawn(obstacle_bundle(o, name));
            if tracked {
                entity.insert(VisionTarget::Obstacle);
            }
            entity.id()
        })
        .collect();
    let robots: Vec<Entity> = scene
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let in_cluster = scene.cluster_robots.contains(&i);
            spawn_robot(world, r, in_cluster.then_some(&plan.sensing))
        })
        .collect();
    let cluster = world.spawn_empty().id();
    insert_cluster(
        world,
        plan,
        cluster,
        scene.cluster_robots.map(|i| robots[i]),
    );
    let entities = SceneEntities {
        robots,
        obstacles,
        cluster,
    };
    if let Some(registry) = world.get_resource::<AppTypeRegistry>() {
        registry.write().register::<SceneEntities>();
    }
    world.insert_resource(entities.clone());
    entities
}
