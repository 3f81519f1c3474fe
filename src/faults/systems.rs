//! [`apply_faults`]: starts and ends the scheduled faults.

use bevy::ecs::system::SystemState;
use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use super::{FaultAction, FaultSchedule};
use crate::chassis::WheelStates;
use crate::control::{ControllerLost, PlacedObstacle};
use crate::sensors::{Compass, GpsReceiver, SonarRing, VisionTarget};
use crate::sensors::{FaultSensor, SensorFaults};
use crate::sim::state_time_s;

/// What [`apply_faults`] reads of the entities a sensor fault with no robot acts on.
type SensorCarrier = (
    Entity,
    Has<GpsReceiver>,
    Has<Compass>,
    Has<SonarRing>,
    Has<VisionTarget>,
);

/// [`crate::sim::TickSystems::Faults`]: starts the faults whose window opens at this
/// tick (a shove's impulse, an obstacle's entity) and ends those whose window has closed
/// (the obstacle goes); whenever one starts or ends, every motor's torque share, every
/// sensor's health and every lost controller is set again from the faults acting now.
pub fn apply_faults(
    time: Res<Time>,
    mut schedule: ResMut<FaultSchedule>,
    mut commands: Commands,
    mut wheels: Query<&mut WheelStates>,
    carriers: Query<SensorCarrier>,
) {
    if schedule.0.is_empty() {
        return;
    }
    let now_s = state_time_s(&time);
    let mut changed = false;
    for fault in &mut schedule.0 {
        let acting = fault.acts_at(now_s);
        if acting && fault.fired_at_s.is_none() {
            fault.fired_at_s = Some(now_s);
            changed = true;
            match &mut fault.action {
                FaultAction::Shove {
                    robot,
                    impulse_n_s,
                    angular_impulse_n_m_s,
                } => {
                    commands.entity(*robot).try_insert(ExternalImpulse {
                        impulse: *impulse_n_s,
                        torque_impulse: *angular_impulse_n_m_s,
                    });
                    fault.ended_at_s = Some(now_s);
                }
                FaultAction::Obstacle { obstacle, spawned } => {
                    *spawned = Some(commands.spawn(appearing_obstacle(obstacle)).id());
                }
                _ => {}
            }
        } else if !acting && fault.fired_at_s.is_some() && fault.ended_at_s.is_none() {
            fault.ended_at_s = Some(now_s);
            changed = true;
            if let FaultAction::Obstacle { spawned, .. } = &mut fault.action
                && let Some(entity) = spawned.take()
            {
                commands.entity(entity).despawn();
            }
        }
    }
    if changed {
        set_fault_states(&schedule, now_s, &mut commands, &mut wheels, &carriers);
    }
}

/// The entity of an obstacle that a fault brings: the scene's obstacle, tracked by the
/// overhead camera.
pub fn appearing_obstacle(obstacle: &PlacedObstacle) -> impl Bundle {
    (
        obstacle.bundle("appearing obstacle"),
        VisionTarget::Obstacle,
    )
}

/// What [`set_fault_states`] reads and writes, as one system parameter.
type FaultStateParams = (
    Res<'static, FaultSchedule>,
    Commands<'static, 'static>,
    Query<'static, 'static, &'static mut WheelStates>,
    Query<'static, 'static, SensorCarrier>,
);

/// Sets every motor's torque share, every sensor's health and every lost controller again
/// from the faults of [`FaultSchedule`] acting at `now_s`, as [`apply_faults`] does when
/// one starts or ends: for a world whose faults' progress was set from saved state.
pub fn reapply_fault_states(world: &mut World, now_s: f64) {
    let mut state: SystemState<FaultStateParams> = SystemState::new(world);
    let Ok((schedule, mut commands, mut wheels, carriers)) = state.get_mut(world) else {
        return;
    };
    set_fault_states(&schedule, now_s, &mut commands, &mut wheels, &carriers);
    state.apply(world);
}

/// Sets every motor's torque share, every sensor's health and every lost controller that
/// a fault of `schedule` touches, from the faults acting at `now_s`.
fn set_fault_states(
    schedule: &FaultSchedule,
    now_s: f64,
    commands: &mut Commands,
    wheels: &mut Query<&mut WheelStates>,
    carriers: &Query<SensorCarrier>,
) {
    let mut sensors: Vec<(Entity, SensorFaults)> = Vec::new();
    fn sensors_of(sensors: &mut Vec<(Entity, SensorFaults)>, entity: Entity) -> &mut SensorFaults {
        let k = sensors
            .iter()
            .position(|(e, _)| *e == entity)
            .unwrap_or_else(|| {
                sensors.push((entity, SensorFaults::default()));
                sensors.len() - 1
            });
        &mut sensors[k].1
    }
    for fault in &schedule.0 {
        match &fault.action {
            FaultAction::Motor { robot, .. } => {
                if let Ok(mut w) = wheels.get_mut(*robot) {
                    w.motor_torque_fraction.fill(1.0);
                }
            }
            FaultAction::Sensor { sensor, robot, .. } => {
                for (entity, ..) in carriers_of(carriers, *sensor, *robot) {
                    sensors_of(&mut sensors, entity);
                }
            }
            FaultAction::LostController { cluster } => {
                commands.entity(*cluster).try_remove::<ControllerLost>();
            }
            FaultAction::Shove { .. } | FaultAction::Obstacle { .. } => {}
        }
    }
    for fault in schedule.0.iter().filter(|f| f.acts_at(now_s)) {
        match &fault.action {
            FaultAction::Motor {
                robot,
                wheel,
                torque_fraction,
            } => {
                if let Ok(mut w) = wheels.get_mut(*robot)
                    && let Some(share) = w.motor_torque_fraction.get_mut(*wheel)
                {
                    *share *= torque_fraction;
                }
            }
            FaultAction::Sensor {
                sensor,
                robot,
                health,
            } => {
                for (entity, ..) in carriers_of(carriers, *sensor, *robot) {
                    sensors_of(&mut sensors, entity).set(*sensor, *health);
                }
            }
            FaultAction::LostController { cluster } => {
                commands.entity(*cluster).try_insert(ControllerLost);
            }
            FaultAction::Shove { .. } | FaultAction::Obstacle { .. } => {}
        }
    }
    // `try_insert`: an obstacle that leaves in this tick is still in the query.
    for (entity, faults) in sensors {
        commands.entity(entity).try_insert(faults);
    }
}

/// The entities a sensor fault on `robot` acts on: that robot, or with none every entity
/// with the sensor (every tracked target for vision).
fn carriers_of<'a>(
    carriers: &'a Query<SensorCarrier>,
    sensor: FaultSensor,
    robot: Option<Entity>,
) -> impl Iterator<Item = (Entity, bool, bool, bool, bool)> + 'a {
    carriers
        .iter()
        .filter(move |(entity, gps, compass, sonar, vision)| {
            robot.is_none_or(|r| r == *entity)
                && match sensor {
                    FaultSensor::Gps => *gps,
                    FaultSensor::Compass => *compass,
                    FaultSensor::Sonar => *sonar,
                    FaultSensor::Vision => *vision,
                }
        })
}
