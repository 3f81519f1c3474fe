//! [`SimState`]: everything a scene's world carries from one tick to the next, saved
//! ([`capture_state`]) and put back into a fresh spawn of the same scene
//! ([`restore_state`]), so that the run goes on from that tick as it went the first time.

use std::time::Duration;

use bevy::prelude::*;
use bevy_rapier2d::parry::math::{Pose, Rotation};
use bevy_rapier2d::plugin::RapierContextEntityLink;
use bevy_rapier2d::plugin::context::RapierRigidBodySet;
use bevy_rapier2d::prelude::{RapierRigidBodyHandle, Velocity};
use serde::{Deserialize, Serialize};

use clusterspace::chassis::{
    CommandWatchdog, DriveCommand, OdometryReading, OdometrySampler, WheelStates,
};
use clusterspace::control::{
    ClusterAvoidance, ClusterCommand, ClusterDesired, ClusterEscape, ClusterEstimate,
    ControlStatus, ControllerClock, EscapeState, NominalCommand, PilotInput, RobotFilter,
    RobotPath, RobotRate, SeenObstacles,
};
use clusterspace::faults::{FaultAction, FaultSchedule, appearing_obstacle, reapply_fault_states};
use clusterspace::math::{ClusterRepulsion, ClusterVector, ObstaclePoint, ProgressMonitor};
use clusterspace::scene::SceneEntities;
use clusterspace::sensors::{
    CompassReading, CompassSampler, GpsCommonBias, GpsFix, GpsSampler, SavedTracker, SonarReadings,
    SonarSampler, TrackerState, VisionFix,
};

/// The state of a scene's world after a tick: the robots' bodies, wheel loops, drive
/// commands and watchdogs, every sensor's clock, noise stream and measurements in flight,
/// each controller's hold, clock and estimate, the faults' progress and the fixed clock.
/// Robots, obstacles and clusters are listed in scene order. Rapier's contact caches
/// are not saved (they only matter while bodies touch), nor are the metrics: a restored
/// run's metrics count from the tick it was restored at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    /// Simulated time after the tick, ns (the fixed clock's elapsed time, exactly).
    pub elapsed_ns: u64,
    /// The robots, in scene order.
    pub robots: Vec<RobotState>,
    /// The clusters, in scene order.
    pub clusters: Vec<ClusterState>,
    /// Each scene obstacle's latest tracker measurement, in scene order.
    pub obstacles: Vec<Option<VisionFix>>,
    /// Each fault's progress, in scene order.
    pub faults: Vec<FaultProgress>,
    /// The overhead tracker's clock, noise and measurements in flight.
    pub tracker: SavedTracker<TargetKey>,
    /// The GPS error all receivers share.
    pub gps_common_bias: GpsCommonBias,
}

/// One robot's saved state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Its name, checked against the scene's on restore.
    pub name: String,
    /// Position, world frame, m (the body's, as Rapier's writeback left it).
    pub translation_m: [f32; 2],
    /// Rotation about z as the quaternion's (z, w).
    pub rotation_zw: [f32; 2],
    /// Rotation as Rapier holds it, (cos, sin), when the body was in Rapier's world:
    /// the quaternion's angle would put it back an ulp away.
    pub body_rotation_cos_sin: Option<[f32; 2]>,
    /// Velocity, world frame, m/s.
    pub linear_velocity_m_s: [f32; 2],
    /// Yaw rate, rad/s.
    pub angular_velocity_rad_s: f32,
    /// Wheel spins, speed loops and their clock.
    pub wheels: WheelStates,
    /// The velocity its own controller holds.
    pub drive: DriveCommand,
    /// Its command watchdog, if it has one.
    pub watchdog: Option<CommandWatchdog>,
    /// Its sonar's readings, clock and noise, if it has a ring.
    pub sonar: Option<SavedSonar>,
    /// Its GPS receiver's fix, clock, noise and fixes in flight.
    pub gps: Option<SavedGps>,
    /// Its compass's reading, clock, noise and readings in flight.
    pub compass: Option<SavedCompass>,
    /// The tracker's latest measurement of it.
    pub vision: Option<VisionFix>,
    /// The next point of its own path, if it drives one.
    pub path_next: Option<usize>,
    /// Its wheel odometry's angles, counts, clock and dead reckoning (absent from records
    /// made before odometry).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry: Option<SavedOdometry>,
    /// Its pose filter, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<RobotFilter>,
}

/// A sensor's state in a [`RobotState`]: its output component and its sampling state, as
/// one JSON object with both components' fields (the shape records have always had, the
/// sampler's fields after the output's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "O: Serialize, S: Serialize",
    deserialize = "O: Deserialize<'de>, S: Deserialize<'de>"
))]
pub struct SavedSensor<O, S> {
    /// What the sensor last gave (its readings, fix or counts).
    #[serde(flatten)]
    pub output: O,
    /// Its clock, noise and what is in flight or between readings.
    #[serde(flatten)]
    pub sampler: S,
}

impl<O: Component + Clone, S: Component + Clone> SavedSensor<O, S> {
    /// The sensor's state on `e`, if it has the sensor.
    fn of(e: &EntityRef) -> Option<Self> {
        e.get::<O>()
            .zip(e.get::<S>())
            .map(|(output, sampler)| Self {
                output: output.clone(),
                sampler: sampler.clone(),
            })
    }

    /// Puts the sensor's state back on `e`.
    fn restore(&self, e: &mut EntityWorldMut) {
        e.insert((self.output.clone(), self.sampler.clone()));
    }
}

/// A sonar ring's readings and sampling state.
pub type SavedSonar = SavedSensor<SonarReadings, SonarSampler>;
/// A GPS receiver's fix and sampling state.
pub type SavedGps = SavedSensor<GpsFix, GpsSampler>;
/// A compass's reading and sampling state.
pub type SavedCompass = SavedSensor<CompassReading, CompassSampler>;
/// A robot's odometry reading and its state between readings (the wheel angles, which
/// records made before wrote first, now follow the reading's fields; a JSON object's order
/// does not matter to the reader).
pub type SavedOdometry = SavedSensor<OdometryReading, OdometrySampler>;

/// One cluster's saved state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClusterState {
    /// Its name, checked against the scene's on restore.
    pub name: String,
    /// The controller: its clock, the command it holds and what it computed last.
    pub control: SavedController,
    /// The estimate the controller last formed.
    pub estimate: ClusterEstimate,
    /// The pilot's rates.
    pub pilot: PilotInput,
}

/// A cluster controller's saved state: each control step's component in one flat record,
/// the layout keyframes have had since records began, so that older records still read
/// (the fields added later read as empty from records made before them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedController {
    /// When the controller runs.
    #[serde(flatten)]
    pub clock: ControllerClock,
    /// Why it did what it did.
    pub status: ControlStatus,
    /// C_des.
    pub desired: ClusterVector,
    /// C_dot_des.
    pub desired_rate: ClusterVector,
    /// The nominal law's output.
    pub proportional: ClusterVector,
    /// The cluster-level law's repulsion.
    pub avoidance: Option<ClusterRepulsion>,
    /// A robot-level method's velocity per robot, (x, y) m/s.
    #[serde(default)]
    pub robot_avoidance_m_s: Vec<[f64; 2]>,
    /// The escape that is on.
    #[serde(default)]
    pub escape: Option<EscapeState>,
    /// Escapes started so far.
    #[serde(default)]
    pub escapes: u64,
    /// The controller's progress monitor.
    #[serde(default)]
    pub progress: Option<ProgressMonitor>,
    /// Robot commands the safety layer changed so far.
    #[serde(default)]
    pub safety_interventions: u64,
    /// The command's scale.
    pub command_scale: f64,
    /// The total command.
    pub command: ClusterVector,
    /// Each robot's commanded velocity.
    pub robot_velocity: Vec<RobotRate>,
    /// Updates whose command was scaled down.
    pub scaled_updates: u64,
    /// The obstacle points each robot saw.
    pub obstacle_points: Vec<Vec<ObstaclePoint>>,
    /// Whether a robot's sonar had gone quiet.
    pub obstacle_sensing_lost: bool,
}

impl SavedController {
    /// The controller's components of the cluster `e`.
    pub fn of(e: EntityRef) -> Self {
        let desired = e.get::<ClusterDesired>().cloned().unwrap_or_default();
        let avoidance = e.get::<ClusterAvoidance>().cloned().unwrap_or_default();
        let escape = e.get::<ClusterEscape>().cloned().unwrap_or_default();
        let command = e.get::<ClusterCommand>().cloned().unwrap_or_default();
        let seen = e.get::<SeenObstacles>().cloned().unwrap_or_default();
        Self {
            clock: e.get::<ControllerClock>().cloned().unwrap_or_default(),
            status: e.get::<ControlStatus>().copied().unwrap_or_default(),
            desired: desired.pose,
            desired_rate: desired.rate,
            proportional: e
                .get::<NominalCommand>()
                .map(|n| n.0.clone())
                .unwrap_or_default(),
            avoidance: avoidance.repulsion,
            robot_avoidance_m_s: avoidance.robot_velocity_m_s,
            escape: escape.current,
            escapes: escape.escapes,
            progress: escape.progress,
            safety_interventions: command.safety_interventions,
            command_scale: command.scale,
            command: command.total,
            robot_velocity: command.robot_velocity,
            scaled_updates: command.scaled_updates,
            obstacle_points: seen.points,
            obstacle_sensing_lost: seen.sensing_lost,
        }
    }

    /// The controller's components as saved; the mission's schedule is timed again.
    pub fn components(&self) -> impl Bundle + use<> {
        (
            self.clock.clone(),
            self.status,
            ClusterDesired {
                pose: self.desired.clone(),
                rate: self.desired_rate.clone(),
                schedule: None,
            },
            NominalCommand(self.proportional.clone()),
            SeenObstacles {
                points: self.obstacle_points.clone(),
                sensing_lost: self.obstacle_sensing_lost,
            },
            ClusterAvoidance {
                repulsion: self.avoidance.clone(),
                robot_velocity_m_s: self.robot_avoidance_m_s.clone(),
            },
            ClusterEscape {
                current: self.escape,
                escapes: self.escapes,
                progress: self.progress.clone(),
            },
            ClusterCommand {
                scale: self.command_scale,
                total: self.command.clone(),
                robot_velocity: self.robot_velocity.clone(),
                scaled_updates: self.scaled_updates,
                safety_interventions: self.safety_interventions,
            },
        )
    }
}

/// What happened to one fault of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultProgress {
    /// When it started, s.
    pub fired_at_s: Option<f64>,
    /// When it ended, s.
    pub ended_at_s: Option<f64>,
    /// For an obstacle that is in the world now, the tracker's latest measurement of it.
    pub obstacle_vision: Option<VisionFix>,
}

/// A target of the overhead tracker, by its place in the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TargetKey {
    /// The scene's robot k.
    Robot(usize),
    /// The scene's obstacle k.
    Obstacle(usize),
    /// The obstacle that fault k brought.
    FaultObstacle(usize),
}

/// A body's pose as Rapier held it when its state was saved, for
/// [`place_restored_bodies`] to set once Rapier has the body.
#[derive(Component, Debug, Clone, Copy)]
pub struct RestoredBody(pub Pose);

/// Sets each [`RestoredBody`]'s pose in Rapier's world, after Rapier's sync (which
/// creates the body, or moves it to its `Transform`) and before its step; then forgets it.
pub fn place_restored_bodies(
    mut commands: Commands,
    restored: Query<(
        Entity,
        &RestoredBody,
        &RapierRigidBodyHandle,
        &RapierContextEntityLink,
    )>,
    mut sets: Query<&mut RapierRigidBodySet>,
) {
    for (entity, pose, handle, link) in &restored {
        if let Ok(mut set) = sets.get_mut(link.0)
            && let Some(body) = set.bodies.get_mut(handle.0)
        {
            body.set_position(pose.0, true);
        }
        commands.entity(entity).remove::<RestoredBody>();
    }
}

/// Why a saved state does not fit a world.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the saved state does not fit this scene: {0}")]
pub struct StateMismatch(pub String);

/// The state of the scene in `world` after its last tick, or `None` where no scene was
/// spawned ([`SceneEntities`]).
pub fn capture_state(world: &mut World) -> Option<SimState> {
    let entities = world.get_resource::<SceneEntities>()?.clone();
    let schedule = world.resource::<FaultSchedule>().clone();
    let fault_obstacle = |k: usize| match &schedule.0[k].action {
        FaultAction::Obstacle { spawned, .. } => *spawned,
        _ => None,
    };
    let key = |entity: Entity| {
        let find = |list: &[Entity]| list.iter().position(|e| *e == entity);
        find(&entities.robots)
            .map(TargetKey::Robot)
            .or_else(|| find(&entities.obstacles).map(TargetKey::Obstacle))
            .or_else(|| {
                (0..schedule.0.len())
                    .find(|k| fault_obstacle(*k) == Some(entity))
                    .map(TargetKey::FaultObstacle)
            })
    };
    let robots = entities
        .robots
        .iter()
        .map(|&robot| {
            let e = world.entity(robot);
            let transform = e.get::<Transform>().copied().unwrap_or_default();
            let velocity = e.get::<Velocity>().copied().unwrap_or_default();
            let body_rotation = match (
                e.get::<RapierRigidBodyHandle>(),
                e.get::<RapierContextEntityLink>(),
            ) {
                (Some(handle), Some(link)) => world
                    .get::<RapierRigidBodySet>(link.0)
                    .and_then(|set| set.bodies.get(handle.0))
                    .map(|body| {
                        let r = body.position().rotation;
                        [r.re, r.im]
                    }),
                _ => None,
            };
            RobotState {
                name: e.get::<Name>().map_or_else(String::new, |n| n.to_string()),
                translation_m: [transform.translation.x, transform.translation.y],
                rotation_zw: [transform.rotation.z, transform.rotation.w],
                body_rotation_cos_sin: body_rotation,
                linear_velocity_m_s: velocity.linear.to_array(),
                angular_velocity_rad_s: velocity.angular,
                wheels: e.get::<WheelStates>().cloned().expect("a robot has wheels"),
                drive: e.get::<DriveCommand>().copied().unwrap_or_default(),
                watchdog: e.get::<CommandWatchdog>().copied(),
                sonar: SavedSensor::of(&e),
                gps: SavedSensor::of(&e),
                compass: SavedSensor::of(&e),
                vision: e.get::<VisionFix>().copied(),
                path_next: e.get::<RobotPath>().map(|p| p.next),
                odometry: SavedSensor::of(&e),
                filter: e.get::<RobotFilter>().cloned(),
            }
        })
        .collect();
    let clusters = entities
        .clusters
        .iter()
        .map(|&cluster| {
            let e = world.entity(cluster);
            ClusterState {
                name: e.get::<Name>().map_or_else(String::new, |n| n.to_string()),
                control: SavedController::of(e),
                estimate: e.get::<ClusterEstimate>().cloned().unwrap_or_default(),
                pilot: e.get::<PilotInput>().cloned().unwrap_or_default(),
            }
        })
        .collect();
    let obstacles = entities
        .obstacles
        .iter()
        .map(|o| world.get::<VisionFix>(*o).copied())
        .collect();
    let faults = (0..schedule.0.len())
        .map(|k| FaultProgress {
            fired_at_s: schedule.0[k].fired_at_s,
            ended_at_s: schedule.0[k].ended_at_s,
            obstacle_vision: fault_obstacle(k).and_then(|o| world.get::<VisionFix>(o).copied()),
        })
        .collect();
    Some(SimState {
        elapsed_ns: world.resource::<Time<Fixed>>().elapsed().as_nanos() as u64,
        robots,
        clusters,
        obstacles,
        faults,
        tracker: world.resource::<TrackerState>().save(key),
        gps_common_bias: world.resource::<GpsCommonBias>().clone(),
    })
}

/// Puts `state` into `world`, a fresh spawn of the scene it was saved from (with any
/// changes to its parameters) that has not ticked yet: the next tick is the one after the
/// saved tick. Every robot, cluster and fault must be there, with the same names.
pub fn restore_state(world: &mut World, state: &SimState) -> Result<(), StateMismatch> {
    let entities = world
        .get_resource::<SceneEntities>()
        .cloned()
        .ok_or_else(|| StateMismatch("the world has no scene spawned".into()))?;
    check_same_world(world, state, &entities)?;
    let timestep = world.resource::<Time<Fixed>>().timestep();
    let mut fixed = Time::<Fixed>::from_duration(timestep);
    fixed.advance_by(Duration::from_nanos(state.elapsed_ns));
    world.insert_resource(fixed);
    for (saved, &robot) in state.robots.iter().zip(&entities.robots) {
        restore_robot(&mut world.entity_mut(robot), saved);
    }
    for (saved, &cluster) in state.clusters.iter().zip(&entities.clusters) {
        world.entity_mut(cluster).insert((
            saved.control.components(),
            saved.estimate.clone(),
            saved.pilot.clone(),
        ));
    }
    for (vision, &obstacle) in state.obstacles.iter().zip(&entities.obstacles) {
        if let Some(vision) = vision {
            world.entity_mut(obstacle).insert(*vision);
        }
    }
    let schedule = restore_faults(world, state);
    let tracker = TrackerState::restore(&state.tracker, |key| match *key {
        TargetKey::Robot(k) => entities.robots.get(k).copied(),
        TargetKey::Obstacle(k) => entities.obstacles.get(k).copied(),
        TargetKey::FaultObstacle(k) => match schedule.0.get(k).map(|f| &f.action) {
            Some(FaultAction::Obstacle { spawned, .. }) => *spawned,
            _ => None,
        },
    });
    world.insert_resource(schedule);
    world.insert_resource(tracker);
    world.insert_resource(state.gps_common_bias.clone());
    reapply_fault_states(world, state.elapsed_ns as f64 * 1e-9);
    Ok(())
}

/// Refuses a `state` saved from another world than `entities`: other counts of robots,
/// clusters, obstacles or faults, or a robot or cluster of another name.
fn check_same_world(
    world: &World,
    state: &SimState,
    entities: &SceneEntities,
) -> Result<(), StateMismatch> {
    let count = |what: &str, saved: usize, here: usize| {
        if saved == here {
            Ok(())
        } else {
            Err(StateMismatch(format!(
                "it has {saved} {what}, the scene {here}"
            )))
        }
    };
    count("robots", state.robots.len(), entities.robots.len())?;
    count("clusters", state.clusters.len(), entities.clusters.len())?;
    count("obstacles", state.obstacles.len(), entities.obstacles.len())?;
    let fault_count = world.resource::<FaultSchedule>().0.len();
    count("faults", state.faults.len(), fault_count)?;
    let same_name = |world: &World, entity: Entity, saved: &str, what: &str| {
        let name = world.get::<Name>(entity).map_or("", |n| n.as_str());
        if name == saved {
            Ok(())
        } else {
            Err(StateMismatch(format!(
                "its {what} \"{saved}\" is \"{name}\" in the scene"
            )))
        }
    };
    for (saved, &robot) in state.robots.iter().zip(&entities.robots) {
        same_name(world, robot, &saved.name, "robot")?;
    }
    for (saved, &cluster) in state.clusters.iter().zip(&entities.clusters) {
        same_name(world, cluster, &saved.name, "cluster")?;
    }
    Ok(())
}

/// Puts a robot's saved state `saved` on its entity `e`: its pose, velocities, wheels
/// and drive, its body's exact rotation, and each sensor's and filter's state it has.
fn restore_robot(e: &mut EntityWorldMut, saved: &RobotState) {
    let [x, y] = saved.translation_m;
    let [z, w] = saved.rotation_zw;
    let transform = Transform::from_xyz(x, y, 0.0).with_rotation(Quat::from_xyzw(0.0, 0.0, z, w));
    e.insert((
        transform,
        GlobalTransform::from(transform),
        Velocity {
            linear: Vec2::from_array(saved.linear_velocity_m_s),
            angular: saved.angular_velocity_rad_s,
        },
        saved.wheels.clone(),
        saved.drive,
    ));
    if let Some([cos, sin]) = saved.body_rotation_cos_sin {
        e.insert(RestoredBody(Pose::from_parts(
            Vec2::new(x, y),
            Rotation::from_cos_sin_unchecked(cos, sin),
        )));
    }
    if let Some(watchdog) = saved.watchdog {
        e.insert(watchdog);
    }
    if let Some(sonar) = &saved.sonar {
        sonar.restore(e);
    }
    if let Some(gps) = &saved.gps {
        gps.restore(e);
    }
    if let Some(compass) = &saved.compass {
        compass.restore(e);
    }
    if let Some(vision) = saved.vision {
        e.insert(vision);
    }
    if let Some(odometry) = &saved.odometry {
        odometry.restore(e);
    }
    if let Some(filter) = &saved.filter {
        e.insert(filter.clone());
    }
    if let (Some(next), Some(mut path)) = (saved.path_next, e.get_mut::<RobotPath>()) {
        path.next = next;
    }
}

/// Each fault's progress from `state`, with the obstacles of faults that are in the world
/// at the saved tick spawned (and those of the fresh spawn despawned): the schedule to
/// insert.
fn restore_faults(world: &mut World, state: &SimState) -> FaultSchedule {
    let mut schedule = world.resource::<FaultSchedule>().clone();
    for (fault, saved) in schedule.0.iter_mut().zip(&state.faults) {
        fault.fired_at_s = saved.fired_at_s;
        fault.ended_at_s = saved.ended_at_s;
        if let FaultAction::Obstacle { obstacle, spawned } = &mut fault.action {
            if let Some(old) = spawned.take() {
                world.despawn(old);
            }
            if saved.fired_at_s.is_some() && saved.ended_at_s.is_none() {
                let mut e = world.spawn(appearing_obstacle(obstacle));
                if let Some(vision) = saved.obstacle_vision {
                    e.insert(vision);
                }
                *spawned = Some(e.id());
            }
        }
    }
    schedule
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sonar_keyframe_keeps_one_object_for_the_readings_and_the_sampler() {
        // A ring's state as records wrote it when readings and sampling state were one
        // component: the sampler's fields beside `latest`.
        let written = r#"{"latest": [null, null], "next_transducer": 1,
            "clock": {"period_s": 0.04, "next_due_s": 2.04, "last_sample_s": 2.0},
            "stream": null}"#;
        let sonar: SavedSonar = serde_json::from_str(written).unwrap();
        assert_eq!(sonar.output.latest.len(), 2);
        let again = serde_json::to_value(&sonar).unwrap();
        assert_eq!(again["next_transducer"], 1, "{again}");
        assert_eq!(again["clock"]["next_due_s"], 2.04, "{again}");
        assert_eq!(
            serde_json::from_value::<SavedSonar>(again).unwrap(),
            sonar,
            "it reads back as it was saved"
        );
    }

    #[test]
    fn a_gps_and_a_compass_keyframe_keep_one_object_each_for_the_output_and_the_sampler() {
        // A receiver's and a compass's state as records wrote them when the output and
        // the sampling state were one component each.
        let gps = r#"{"latest": {"position_m": [1.5, -2.0], "time_s": 3.0}, "stale": false,
            "in_flight": {"in_flight": [[3.4, {"position_m": [1.6, -2.1], "time_s": 4.0}]]},
            "clock": {"period_s": 1.0, "next_due_s": 5.0, "last_sample_s": 4.0},
            "stream": null}"#;
        let saved: SavedGps = serde_json::from_str(gps).unwrap();
        assert_eq!(saved.output.latest.unwrap().time_s, 3.0);
        let again = serde_json::to_value(&saved).unwrap();
        assert_eq!(again["in_flight"]["in_flight"][0][0], 3.4, "{again}");
        assert_eq!(again["clock"]["next_due_s"], 5.0, "{again}");
        assert_eq!(serde_json::from_value::<SavedGps>(again).unwrap(), saved);
        let compass = r#"{"latest": null, "stale": true, "in_flight": {"in_flight": []},
            "clock": null, "stream": null}"#;
        let saved: SavedCompass = serde_json::from_str(compass).unwrap();
        assert!(saved.output.stale && saved.output.latest.is_none());
        let written = serde_json::to_string(&saved).unwrap();
        assert_eq!(
            written,
            r#"{"latest":null,"stale":true,"in_flight":{"in_flight":[]},"clock":null,"stream":null}"#,
            "the fields in the order records have always had"
        );
    }

    #[test]
    fn an_odometry_keyframe_with_the_wheel_angles_first_reads_as_one_object() {
        // As records wrote it when the reading and the state between readings were one
        // component: the wheel angles first.
        let displacement =
            serde_json::to_string(&clusterspace::math::BodyDisplacement::default()).unwrap();
        let written = format!(
            r#"{{"wheel_angle_rad": [0.5, -0.25], "counts": [159, -80],
                "displacement": {displacement}, "pose": null, "time_s": 1.5,
                "clock": null, "odometer": null}}"#
        );
        let saved: SavedOdometry = serde_json::from_str(&written).unwrap();
        assert_eq!(saved.sampler.wheel_angle_rad, [0.5, -0.25]);
        assert_eq!(saved.output.counts, [159, -80]);
        assert_eq!(saved.output.time_s, Some(1.5));
        let again = serde_json::to_string(&saved).unwrap();
        assert_eq!(
            serde_json::from_str::<SavedOdometry>(&again).unwrap(),
            saved
        );
    }

    /// A cluster's keyframe as records made before the escape and the safety layer wrote
    /// it: the controller's state flat, without their fields.
    const OLD_KEYFRAME: &str = r#"{
        "clock": {"period_s": 0.5, "next_due_s": 3.5, "last_sample_s": 3.0},
        "started_at_s": 0.0, "updated_at_s": 3.0, "updates": 7, "due": false,
        "status": "Tracking",
        "desired": [1.0, 2.0, 0.3, 0.0, 0.0, 0.0],
        "desired_rate": [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
        "proportional": [0.12, 0.0, 0.01, 0.0, 0.0, 0.0],
        "avoidance": null,
        "command_scale": 0.8,
        "command": [0.096, 0.0, 0.008, 0.0, 0.0, 0.0],
        "robot_velocity": [{"velocity_m_s": [0.1, 0.0], "yaw_rate_rad_s": 0.0}],
        "scaled_updates": 2,
        "obstacle_points": [[], []],
        "obstacle_sensing_lost": false
    }"#;

    #[test]
    fn a_keyframe_from_before_the_escape_and_safety_fields_still_reads() {
        let old: SavedController = serde_json::from_str(OLD_KEYFRAME).unwrap();
        assert_eq!((old.clock.updates, old.scaled_updates), (7, 2));
        assert_eq!(old.status, ControlStatus::Tracking);
        assert_eq!(old.desired_rate[0], 0.1);
        assert_eq!((old.escapes, old.safety_interventions), (0, 0));
        assert_eq!((old.escape, old.progress), (None, None));
        assert!(old.robot_avoidance_m_s.is_empty());
    }

    #[test]
    fn a_controllers_components_come_back_as_they_were_saved() {
        let mut world = World::new();
        let saved: SavedController = serde_json::from_str(OLD_KEYFRAME).unwrap();
        let mut escape = ClusterEscape {
            escapes: 3,
            ..Default::default()
        };
        escape.progress = Some(ProgressMonitor::default());
        let mut with_escape = saved.clone();
        (with_escape.escapes, with_escape.progress) = (escape.escapes, escape.progress.clone());
        with_escape.safety_interventions = 5;
        let first = world.spawn(with_escape.components()).id();
        let json = serde_json::to_string(&SavedController::of(world.entity(first))).unwrap();
        let again: SavedController = serde_json::from_str(&json).unwrap();
        assert_eq!(again, with_escape);
        let second = world.spawn(again.components()).id();
        let e = world.entity(second);
        assert_eq!(e.get::<ClusterEscape>(), Some(&escape));
        assert_eq!(e.get::<ClusterCommand>().unwrap().safety_interventions, 5);
        assert_eq!(e.get::<ClusterCommand>().unwrap().scale, 0.8);
        assert_eq!(e.get::<ControllerClock>().unwrap().updates, 7);
        assert_eq!(e.get::<ClusterDesired>().unwrap().pose[2], 0.3);
        assert_eq!(e.get::<SeenObstacles>().unwrap().points.len(), 2);
    }
}
