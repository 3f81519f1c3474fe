//! Building a Bevy world from a checked [`Scene`].

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use super::Scene;
use super::validate::obstacle_collider;
use crate::chassis::chassis_bundle;
use crate::control::{Cluster, Obstacle, ObstacleSensing, PoseSensing};
use crate::sensors::{SensorSeed, VisionTarget};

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

/// Marks a robot spawned from a scene.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Reflect)]
#[reflect(Component)]
pub struct SceneRobotMarker;

/// Spawns `scene` into `world`: its floor, sensor settings, obstacles, robots with their
/// sensors and the cluster; records the entities in a [`SceneEntities`] resource.
pub fn spawn_scene(world: &mut World, scene: &Scene) -> SceneEntities {
    world.insert_resource(scene.floor);
    world.insert_resource(SensorSeed(scene.file.seed));
    world.insert_resource(scene.tracker.clone());
    world.insert_resource(scene.gps_common);
    let vision_obstacles = scene.controller.obstacle_sensing == ObstacleSensing::Vision;
    let obstacles = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(j, o)| {
            let name = o.name.clone().unwrap_or_else(|| format!("obstacle{j}"));
            let mut entity = world.spawn((
                Name::new(name),
                Obstacle {
                    outline: o.outline.clone(),
                    gain: o.gain,
                },
                RigidBody::Fixed,
                obstacle_collider(&o.outline),
                Transform::from_xyz(
                    o.outline.position_m.x as f32,
                    o.outline.position_m.y as f32,
                    0.0,
                )
                .with_rotation(Quat::from_rotation_z(o.outline.rotation_rad as f32)),
            ));
            if vision_obstacles {
                entity.insert(VisionTarget::Obstacle);
            }
            entity.id()
        })
        .collect();
    let robots: Vec<Entity> = scene
        .robots
        .iter()
        .map(|r| {
            let position = Vec2::new(r.position_m.0 as f32, r.position_m.1 as f32);
            let mut entity = world.spawn((
                chassis_bundle(r.model.clone(), position, r.heading_rad as f32),
                Name::new(r.name.clone()),
                SceneRobotMarker,
                scene.pose_sensing,
                ActiveEvents::COLLISION_EVENTS,
            ));
            if let Some(ring) = &scene.sonar {
                entity.insert(ring.clone());
            }
            if let Some((gps, compass)) = scene.gps_compass {
                entity.insert((gps, compass));
            }
            if scene.pose_sensing == PoseSensing::Vision {
                entity.insert(VisionTarget::Robot);
            }
            entity.id()
        })
        .collect();
    let cluster = world
        .spawn((
            Name::new("cluster"),
            Cluster {
                robots: scene.cluster_robots.map(|i| robots[i]),
                reference: scene.reference.clone(),
                controller: scene.controller.clone(),
            },
        ))
        .id();
    let entities = SceneEntities {
        robots,
        obstacles,
        cluster,
    };
    world.insert_resource(entities.clone());
    entities
}
