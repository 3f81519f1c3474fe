//! The chassis systems: wheel-speed loops and wheel-ground forces.

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use super::{Chassis, CommandWatchdog, DriveCommand, Floor, WheelStates};
use crate::math::BodyVelocity;
use crate::sim::{RobotParallelism, heading_rad, state_time_s};

/// Runs each robot's wheel-speed loops when their period has elapsed
/// ([`WheelStates::run_speed_loops`]), on its drive command, or on a stop when its
/// [`CommandWatchdog`] has seen no new command for its timeout.
pub fn run_wheel_speed_loops(
    time: Res<Time>,
    parallelism: Res<RobotParallelism>,
    mut robots: Query<(
        &Chassis,
        Ref<DriveCommand>,
        &mut WheelStates,
        Option<&mut CommandWatchdog>,
    )>,
) {
    let now_s = state_time_s(&time);
    parallelism.for_each(
        &mut robots,
        |(Chassis(model), command, mut wheels, watchdog)| {
            let follow = watchdog.is_none_or(|mut w| w.allows(command.is_changed(), now_s));
            let command = if follow {
                command.0
            } else {
                BodyVelocity::default()
            };
            wheels.run_speed_loops(model, &command, now_s);
        },
    );
}

/// Applies each robot's motor torques to its wheels, solves the wheel-ground contacts and
/// writes the net ground force and torque on the body into its [`ExternalForce`]
/// ([`WheelStates::push_on_ground`]).
pub fn apply_wheel_ground_forces(
    time: Res<Time>,
    parallelism: Res<RobotParallelism>,
    floor: Res<Floor>,
    mut robots: Query<(
        &Chassis,
        &Transform,
        &Velocity,
        &mut WheelStates,
        &mut ExternalForce,
    )>,
) {
    let dt_s = time.delta_secs_f64();
    if dt_s <= 0.0 {
        return;
    }
    parallelism.for_each(
        &mut robots,
        |(Chassis(model), transform, velocity, mut wheels, mut external)| {
            let (force, torque) = wheels.push_on_ground(
                model,
                &floor,
                heading_rad(transform),
                velocity.linear,
                velocity.angular,
                dt_s,
            );
            external.force = force;
            external.torque = torque;
        },
    );
}
