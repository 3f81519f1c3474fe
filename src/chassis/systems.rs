//! The chassis systems: wheel-speed loops and wheel-ground forces.

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;
use nalgebra::Vector2;

use super::{Chassis, DriveCommand, Floor, WheelStates};
use crate::math::{
    BodyMotion, WheelGroundStep, step_wheels_on_ground, wheel_speed_targets, world_to_body,
};
use crate::sim::{heading_rad, state_time_s};

/// Runs each robot's wheel-speed loops when their period has elapsed: inverse wheel
/// kinematics of the held [`DriveCommand`], then PI on the encoder speeds.
pub fn run_wheel_speed_loops(
    time: Res<Time>,
    mut robots: Query<(&Chassis, &DriveCommand, &mut WheelStates)>,
) {
    let now_s = state_time_s(&time);
    for (Chassis(model), DriveCommand(command), mut wheels) in &mut robots {
        let wheels = &mut *wheels;
        let previous_s = wheels.loop_clock.last_sample_s;
        if !wheels.loop_clock.due(now_s) {
            continue;
        }
        let loop_dt_s = previous_s.map_or(wheels.loop_clock.period_s, |p| now_s - p);
        wheel_speed_targets(
            &model.wheels,
            command,
            model.max_wheel_speed_rad_s,
            &mut wheels.target_rad_s,
        );
        for (i, wheel) in model.wheels.iter().enumerate() {
            wheels.torque_command_n_m[i] = wheels.loops[i].update(
                &model.wheel_speed_gains,
                wheels.target_rad_s[i],
                wheels.spin_rad_s[i],
                wheel.motor.stall_torque_n_m,
                loop_dt_s,
            );
        }
    }
}

/// Applies each robot's motor torques to its wheels, solves the wheel-ground contacts and
/// writes the net ground force and torque on the body into its [`ExternalForce`].
pub fn apply_wheel_ground_forces(
    time: Res<Time>,
    floor: Res<Floor>,
    mut robots: Query<(
        &Chassis,
        &Transform,
        &Velocity,
        &mut WheelStates,
        &mut ExternalForce,
    )>,
    mut normal_load_n: Local<Vec<f64>>,
) {
    let dt_s = time.delta_secs_f64();
    if dt_s <= 0.0 {
        return;
    }
    for (Chassis(model), transform, velocity, mut wheels, mut external) in &mut robots {
        let wheels = &mut *wheels;
        let heading = heading_rad(transform);
        let (sin_h, cos_h) = heading.sin_cos();
        let world_velocity =
            Vector2::new(f64::from(velocity.linear.x), f64::from(velocity.linear.y));
        let motion = BodyMotion {
            velocity_m_s: world_to_body(world_velocity, heading),
            yaw_rate_rad_s: f64::from(velocity.angular),
        };
        for (i, wheel) in model.wheels.iter().enumerate() {
            wheels.delivered_torque_n_m[i] = wheel
                .motor
                .available_torque(wheels.torque_command_n_m[i], wheels.spin_rad_s[i]);
        }
        normal_load_n.clear();
        normal_load_n.resize(
            model.wheels.len(),
            model.wheel_normal_load_n(floor.gravity_m_s2),
        );
        let step = WheelGroundStep {
            body: &model.body,
            motion: &motion,
            wheels: &model.wheels,
            normal_load_n: &normal_load_n,
            mu: floor.friction_coefficient,
            motor_torque_n_m: &wheels.delivered_torque_n_m,
            dt_s,
        };
        step_wheels_on_ground(&step, &mut wheels.spin_rad_s, &mut wheels.ground);
        let f = wheels.ground.force_n;
        external.force = Vec2::new(
            (cos_h * f.x - sin_h * f.y) as f32,
            (sin_h * f.x + cos_h * f.y) as f32,
        );
        external.torque = wheels.ground.torque_n_m as f32;
    }
}
