//! Building a Bevy world from checked scenes and clusters: obstacles, robots with their
//! sensors, and cluster entities, tagged for the controller, the metrics and the viewer.

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use super::{ClusterSensing, Scene, SceneCluster, SceneRobot};
use crate::chassis::{CommandWatchdog, chassis_bundle};
use crate::control::{Cluster, ClusterMap, ClusterMember, ObstacleSensing, PoseSensing};
use crate::faults::{FaultAction, FaultSchedule};
use crate::sensors::{SensorSeed, VisionTarget};

/// The entities a scene spawned.
#[derive(Resource, Debug, Clone, PartialEq, Eq, Reflect)]
#[reflect(Resource)]
pub struct SceneEntities {
    /// The robots, in scene order.
    pub robots: Vec<Entity>,
    /// The obstacles, in scene order.
    pub obstacles: Vec<Entity>,
    /// The clusters, in scene order.
    pub clusters: Vec<Entity>,
}

/// The entities of one spawned cluster.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClusterEntities {
    /// The cluster entity (with [`Cluster`] and its state).
    pub cluster: Entity,
    /// Its robots, robot 1 first.
    pub robots: Vec<Entity>,
}

/// Spawns a robot at its start pose with the sensors `sensing` gives it (none for a robot
/// outside any cluster), reporting its contacts for the metrics; `tracked` makes it a
/// target of the overhead tracker whatever its own sensing.
fn spawn_robot(
    world: &mut World,
    robot: &SceneRobot,
    sensing: Option<(&ClusterSensing, Slot)>,
    tracked: bool,
) -> Entity {
    let entity = world.spawn_empty().id();
    insert_robot(world, entity, robot, sensing, tracked);
    entity
}

/// A robot's place among its cluster's robots, robot 1 first: (index, count). A staggered
/// sonar schedule gives each its own slot.
type Slot = (usize, usize);

/// Makes the (empty) `entity` the robot of [`spawn_robot`].
fn insert_robot(
    world: &mut World,
    entity: Entity,
    robot: &SceneRobot,
    sensing: Option<(&ClusterSensing, Slot)>,
    tracked: bool,
) {
    let position = Vec2::new(robot.position_m.0 as f32, robot.position_m.1 as f32);
    let mut entity = world.entity_mut(entity);
    entity.insert((
        chassis_bundle(robot.model.clone(), position, robot.heading_rad as f32),
        Name::new(robot.name.clone()),
        ActiveEvents::COLLISION_EVENTS,
    ));
    if let Some((sensing, (slot, slots))) = sensing {
        entity.insert((
            sensing.robots,
            sensing.estimator,
            sensing.wheel_odometry(&robot.model.name),
        ));
        if let Some(ring) = sensing.sonar_ring(slot, slots) {
            entity.insert(ring);
        }
        if let Some((gps, compass)) = sensing.gps_compass {
            entity.insert((gps, compass));
        }
    }
    if let Some(path) = &robot.path {
        entity.insert(path.clone());
    }
    if tracked || sensing.is_some_and(|(s, _)| s.robots == PoseSensing::Vision) {
        entity.insert(VisionTarget::Robot);
    }
}

/// Controller periods a cluster's robot holds its last command for before its watchdog
/// stops it.
pub const WATCHDOG_CONTROLLER_PERIODS: f64 = 3.0;

/// Makes `cluster` the cluster entity of `plan` over its robots.
/// Each robot gets a [`CommandWatchdog`] of [`WATCHDOG_CONTROLLER_PERIODS`] of the
/// cluster's controller.
fn insert_cluster(world: &mut World, plan: &SceneCluster, cluster: Entity, robots: Vec<Entity>) {
    let timeout_s = WATCHDOG_CONTROLLER_PERIODS / plan.controller.rate.rate_hz;
    for robot in &robots {
        world
            .entity_mut(*robot)
            .insert((ClusterMember(cluster), CommandWatchdog::new(timeout_s)));
    }
    let mut entity = world.entity_mut(cluster);
    entity.insert((
        Name::new(plan.name.clone()),
        Cluster {
            kind: plan.kind.clone(),
            robots,
            reference: plan.reference.clone(),
        },
        plan.sensing.obstacles,
        ClusterMap::new(plan.map),
    ));
    plan.controller.insert_into(&mut entity);
    if let Some(scan) = plan.sensing.scan {
        entity.insert(scan);
    }
}

/// Spawns a checked cluster into `world`: its robots with their sensors and the
/// cluster entity. The tracker and the shared GPS error are the world's resources
/// (`OverheadTracker`, `GpsCommonError`).
pub fn spawn_cluster(world: &mut World, plan: &SceneCluster) -> ClusterEntities {
    let cluster = world.spawn_empty().id();
    let robots = plan
        .robots
        .iter()
        .map(|_| world.spawn_empty().id())
        .collect();
    let entities = ClusterEntities { cluster, robots };
    spawn_cluster_into(world, plan, &entities);
    entities
}

/// [`spawn_cluster`] into the (empty) entities `entities`, reserved earlier (by
/// `Commands`), one robot entity per robot of the plan.
pub(crate) fn spawn_cluster_into(
    world: &mut World,
    plan: &SceneCluster,
    entities: &ClusterEntities,
) {
    let slots = plan.robots.len();
    for (slot, (robot, &entity)) in plan.robots.iter().zip(&entities.robots).enumerate() {
        insert_robot(
            world,
            entity,
            robot,
            Some((&plan.sensing, (slot, slots))),
            true,
        );
    }
    insert_cluster(world, plan, entities.cluster, entities.robots.clone());
}

/// Spawns `scene` into `world`: its floor, tracker, shared GPS error and seed, the bounds
/// its planners keep to ([`crate::control::PlanningBounds`]), obstacles,
/// robots (in file order) with their clusters' sensors, and the clusters; schedules its
/// faults ([`FaultSchedule`]); records the entities in a [`SceneEntities`] resource.
pub fn spawn_scene(world: &mut World, scene: &Scene) -> SceneEntities {
    world.insert_resource(scene.floor);
    world.insert_resource(SensorSeed(scene.file.seed));
    world.insert_resource(scene.tracker.clone());
    world.insert_resource(scene.gps_common);
    // What the tracker sees: obstacles and every robot, when some cluster sees them by
    // vision.
    let tracked = scene
        .clusters
        .iter()
        .any(|p| p.sensing.obstacles == ObstacleSensing::Vision);
    let obstacles = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(j, o)| {
            let mut entity = world.spawn(o.bundle(&format!("obstacle{j}")));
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
            let sensing = scene
                .cluster_robots
                .iter()
                .enumerate()
                .find_map(|(k, members)| {
                    let slot = members.iter().position(|m| *m == i)?;
                    Some((&scene.clusters[k].sensing, (slot, members.len())))
                });
            spawn_robot(world, r, sensing, tracked)
        })
        .collect();
    let clusters: Vec<Entity> = scene
        .clusters
        .iter()
        .zip(&scene.cluster_robots)
        .map(|(plan, indices)| {
            let cluster = world.spawn_empty().id();
            insert_cluster(
                world,
                plan,
                cluster,
                indices.iter().map(|&i| robots[i]).collect(),
            );
            cluster
        })
        .collect();
    // After the scene's entities: a resource is an entity too, and a robot's entity index
    // keys its escape's dither (a new resource before the robots would move their draws).
    world.insert_resource(scene.planning_bounds());
    world.insert_resource(FaultSchedule(
        scene
            .faults
            .iter()
            .map(|fault| {
                fault.map(|i| match fault.action {
                    FaultAction::LostController { .. } => clusters[i],
                    _ => robots[i],
                })
            })
            .collect(),
    ));
    let entities = SceneEntities {
        robots,
        obstacles,
        clusters,
    };
    if let Some(registry) = world.get_resource::<AppTypeRegistry>() {
        registry.write().register::<SceneEntities>();
    }
    world.insert_resource(entities.clone());
    entities
}
