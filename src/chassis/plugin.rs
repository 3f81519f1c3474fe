//! [`ChassisPlugin`] and its system sets.

use bevy::prelude::*;

use super::systems::{
    apply_wheel_ground_forces, push_ground_forces_into_bodies, run_wheel_speed_loops,
};
use super::{
    Chassis, CommandWatchdog, DriveCommand, Floor, OdometryReading, OdometrySampler, WheelOdometry,
    WheelStates, guard_robots, read_wheel_odometry,
};
use crate::sim::{RobotParallelism, TickSystems, tick_schedule};

/// The chassis phases inside [`TickSystems::Actuate`], in order, and the odometry in
/// [`TickSystems::Sense`].
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChassisSystems {
    /// Wheel-speed loops, at each chassis's loop rate.
    WheelSpeedControl,
    /// Motor torque, wheel spin and wheel-ground forces, every tick.
    GroundForces,
    /// The ground forces into Rapier's bodies, the last of the tick before Rapier's sync.
    IntoBodies,
    /// Wheel encoders and the odometry dead-reckoned from them, with the sensors
    /// ([`TickSystems::Sense`]).
    Odometry,
}

/// Robot chassis driven by wheel forces; needs [`crate::sim::SimulationPlugin`].
#[derive(Debug, Default, Clone, Copy)]
pub struct ChassisPlugin;

impl Plugin for ChassisPlugin {
    fn build(&self, app: &mut App) {
        let schedule = tick_schedule(app);
        app.register_type::<Floor>()
            .register_type::<Chassis>()
            .register_type::<DriveCommand>()
            .register_type::<CommandWatchdog>()
            .register_type::<WheelStates>()
            .register_type::<RobotParallelism>()
            .register_type::<WheelOdometry>()
            .register_type::<OdometryReading>()
            .register_type::<OdometrySampler>()
            .init_resource::<Floor>()
            .init_resource::<RobotParallelism>()
            .configure_sets(
                schedule,
                (
                    ChassisSystems::WheelSpeedControl,
                    ChassisSystems::GroundForces,
                    ChassisSystems::IntoBodies,
                )
                    .chain()
                    .in_set(TickSystems::Actuate),
            )
            .configure_sets(
                schedule,
                ChassisSystems::Odometry.in_set(TickSystems::Sense),
            )
            .add_systems(
                schedule,
                (
                    run_wheel_speed_loops.in_set(ChassisSystems::WheelSpeedControl),
                    apply_wheel_ground_forces.in_set(ChassisSystems::GroundForces),
                    push_ground_forces_into_bodies.in_set(ChassisSystems::IntoBodies),
                    read_wheel_odometry.in_set(ChassisSystems::Odometry),
                    guard_robots.in_set(TickSystems::Guard),
                ),
            );
    }
}
