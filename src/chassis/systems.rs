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

/// What [`apply_wheel_ground_forces`] reads and writes of each robot.
type GroundForceItem = (
    &'static Chassis,
    &'static Transform,
    &'static Velocity,
    &'static mut WheelStates,
    &'static mut ExternalForce,
    Has<RapierRigidBodyHandle>,
);

/// Applies each robot's motor torques to its wheels, solves the wheel-ground contacts and
/// holds the net ground force and torque on the body in its [`ExternalForce`]
/// ([`WheelStates::push_on_ground`]). A robot Rapier already has a body for gets them
/// from [`push_ground_forces_into_bodies`], so the component is written without change
/// detection and bevy_rapier's sync passes it by; a robot spawned this tick gets them
/// through bevy_rapier, when its body is made.
pub fn apply_wheel_ground_forces(
    time: Res<Time>,
    parallelism: Res<RobotParallelism>,
    floor: Res<Floor>,
    mut robots: Query<GroundForceItem>,
) {
    let dt_s = time.delta_secs_f64();
    if dt_s <= 0.0 {
        return;
    }
    parallelism.for_each(
        &mut robots,
        |(Chassis(model), transform, velocity, mut wheels, mut external, has_body)| {
            let (force, torque) = wheels.push_on_ground(
                model,
                &floor,
                heading_rad(transform),
                velocity.linear,
                velocity.angular,
                dt_s,
            );
            let external = if has_body {
                external.bypass_change_detection()
            } else {
                &mut *external
            };
            external.force = force;
            external.torque = torque;
        },
    );
}

/// Each robot's ground force and torque ([`apply_wheel_ground_forces`]) straight into its
/// Rapier body, replacing the last tick's, with wake-up: what bevy_rapier's sync would do
/// for a changed [`ExternalForce`], without visiting the robots through change detection.
pub fn push_ground_forces_into_bodies(
    mut sets: Query<&mut RapierRigidBodySet>,
    robots: Query<
        (
            &ExternalForce,
            &RapierRigidBodyHandle,
            &RapierContextEntityLink,
        ),
        With<Chassis>,
    >,
) {
    for (external, handle, link) in &robots {
        let Ok(mut set) = sets.get_mut(link.0) else {
            continue;
        };
        if let Some(body) = set.bodies.get_mut(handle.0) {
            body.reset_forces(true);
            body.reset_torques(true);
            body.add_force(external.force, true);
            body.add_torque(external.torque, true);
        }
    }
}
