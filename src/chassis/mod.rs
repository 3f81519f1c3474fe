//! Chassis dynamics: robots move because their wheels push on the ground.
//!
//! Each robot is a dynamic Rapier body with a collider of its footprint and the mass
//! properties of its [`ChassisModel`]. Every physics tick, in [`TickSystems::Actuate`]:
//!
//! | system set | does |
//! |---|---|
//! | [`ChassisSystems::WheelSpeedControl`] | at the wheel loop rate: [`DriveCommand`] -> inverse wheel kinematics -> wheel-speed targets -> PI -> motor torque commands |
//! | [`ChassisSystems::GroundForces`] | every tick: DC motor limits, wheel spin, slip and side friction against the floor (`math::step_wheels_on_ground`) -> the net force and torque on the body, held (untracked) in its [`ExternalForce`] |
//! | [`ChassisSystems::IntoBodies`] | every tick: that force and torque straight into the robot's Rapier body, with wake-up |
//! | [`ChassisSystems::Odometry`] | every tick, with the sensors: each wheel's spin into its angle; at a [`WheelOdometry`]'s rate, the encoder counts and the pose dead-reckoned from them ([`OdometryReading`]; its state between readings apart, [`OdometrySampler`]) |
//!
//! Then Rapier integrates the body with those forces and its contacts. The model and its
//! equations are in `docs/chassis.md`.
//!
//! [`TickSystems::Actuate`]: crate::sim::TickSystems::Actuate

mod guard;
mod model;
mod odometry;
mod plugin;
mod presets;
mod systems;

pub use guard::*;
pub use model::*;
pub use odometry::*;
pub use plugin::*;
pub use presets::*;

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;

use nalgebra::Vector2;

use crate::math::{
    BodyMotion, BodyVelocity, GroundForces, WheelGroundStep, WheelSpeedLoop, step_wheels_on_ground,
    wheel_speed_targets, world_to_body,
};
use crate::sim::SampleClock;

/// The floor every wheel stands on.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct Floor {
    /// Tyre-floor friction coefficient mu, dimensionless.
    pub friction_coefficient: f64,
    /// Gravity, m/s², pressing the robots onto the floor.
    pub gravity_m_s2: f64,
}

/// Tyre-floor friction of rubber tyres on a dry indoor floor or pavement, the default.
pub const DEFAULT_FLOOR_FRICTION: f64 = 0.8;

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY_M_S2: f64 = 9.81;

impl Default for Floor {
    /// [`DEFAULT_FLOOR_FRICTION`] and [`STANDARD_GRAVITY_M_S2`].
    fn default() -> Self {
        Self {
            friction_coefficient: DEFAULT_FLOOR_FRICTION,
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
        }
    }
}

/// A robot's chassis model.
#[derive(Component, Debug, Clone, PartialEq, Reflect)]
#[reflect(Component)]
pub struct Chassis(pub ChassisModel);

/// The body-frame velocity the robot's own controller is asked to hold.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct DriveCommand(pub BodyVelocity);

/// A robot's watchdog on its drive command, as on the robots' own boards (ARCOS stops an
/// AmigoBot whose client has been silent for its watchdog time): when no new
/// [`DriveCommand`] has been written for `timeout_s`, the wheel-speed loops aim at zero
/// until one is. A cluster's robots get one of three controller periods.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct CommandWatchdog {
    /// Longest time a command is held without a new one, s.
    pub timeout_s: f64,
    /// When the last new command was seen (state time), s; `None` before the first.
    pub last_command_s: Option<f64>,
    /// Whether the watchdog is stopping the robot now.
    pub tripped: bool,
}

impl CommandWatchdog {
    /// A watchdog that stops the robot `timeout_s` after its last command.
    pub fn new(timeout_s: f64) -> Self {
        Self {
            timeout_s,
            last_command_s: None,
            tripped: false,
        }
    }

    /// Notes a new command at `now_s` if `fresh`, and returns whether the command may
    /// still be followed (else the robot is to stop).
    pub fn allows(&mut self, fresh: bool, now_s: f64) -> bool {
        if fresh {
            self.last_command_s = Some(now_s);
        }
        self.tripped = self
            .last_command_s
            .is_some_and(|t| now_s - t > self.timeout_s + 1e-9);
        !self.tripped
    }
}

/// The state of a robot's wheels and their speed loops; the slices follow the model's
/// wheel order.
#[derive(Component, Debug, Clone, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[reflect(Component)]
pub struct WheelStates {
    /// Wheel spin, rad/s; the encoders read it exactly.
    pub spin_rad_s: Vec<f64>,
    /// Wheel-speed targets from the last loop update, rad/s.
    pub target_rad_s: Vec<f64>,
    /// Torque the speed loops ask of the motors, N m (held between loop updates).
    pub torque_command_n_m: Vec<f64>,
    /// Torque the motors delivered in the last tick, N m.
    pub delivered_torque_n_m: Vec<f64>,
    /// Each wheel's PI state.
    pub loops: Vec<WheelSpeedLoop>,
    /// When the speed loops run next, at the model's wheel loop rate.
    pub loop_clock: SampleClock,
    /// The ground forces of the last tick, body frame.
    pub ground: GroundForces,
    /// Each wheel's normal load in the last tick, N.
    pub normal_load_n: Vec<f64>,
    /// The share of each motor's available torque that reaches its wheel: 1 healthy, 0 a
    /// motor that is off (the wheel rolls freely); set by `faults`.
    pub motor_torque_fraction: Vec<f64>,
}

impl WheelStates {
    /// The wheels of `model` at rest, their speed loops due at once.
    pub fn at_rest(model: &ChassisModel) -> Self {
        let wheel_count = model.wheels.len();
        Self {
            spin_rad_s: vec![0.0; wheel_count],
            target_rad_s: vec![0.0; wheel_count],
            torque_command_n_m: vec![0.0; wheel_count],
            delivered_torque_n_m: vec![0.0; wheel_count],
            loops: vec![WheelSpeedLoop::default(); wheel_count],
            loop_clock: SampleClock::new(model.wheel_loop_rate_hz, 0.0),
            ground: GroundForces::default(),
            normal_load_n: vec![0.0; wheel_count],
            motor_torque_fraction: vec![1.0; wheel_count],
        }
    }

    /// At simulated time `now_s`, if the loop clock is due: inverse wheel kinematics of
    /// `command` to wheel-speed targets, then each wheel's PI on its encoder speed to a
    /// motor torque command, held until the next loop update.
    pub fn run_speed_loops(&mut self, model: &ChassisModel, command: &BodyVelocity, now_s: f64) {
        let previous_s = self.loop_clock.last_sample_s;
        if !self.loop_clock.due(now_s) {
            return;
        }
        let loop_dt_s = previous_s.map_or(self.loop_clock.period_s, |p| now_s - p);
        wheel_speed_targets(
            &model.wheels,
            command,
            model.max_wheel_speed_rad_s,
            &mut self.target_rad_s,
        );
        for (i, wheel) in model.wheels.iter().enumerate() {
            self.torque_command_n_m[i] = self.loops[i].update(
                &model.wheel_speed_gains,
                self.target_rad_s[i],
                self.spin_rad_s[i],
                wheel.motor.stall_torque_n_m,
                loop_dt_s,
            );
        }
    }

    /// One tick of `dt_s` of the wheels on `floor` for a body heading `heading_rad` with
    /// world velocity `linear_m_s` and yaw rate `angular_rad_s`: the motors deliver what
    /// their limits allow of the torque commands, the wheels spin up and slip, and the net
    /// ground force (world frame, N) and torque (N m) on the body are returned.
    pub fn push_on_ground(
        &mut self,
        model: &ChassisModel,
        floor: &Floor,
        heading_rad: f64,
        linear_m_s: Vec2,
        angular_rad_s: f32,
        dt_s: f64,
    ) -> (Vec2, f32) {
        let (sin_h, cos_h) = heading_rad.sin_cos();
        let world_velocity = Vector2::new(f64::from(linear_m_s.x), f64::from(linear_m_s.y));
        let motion = BodyMotion {
            velocity_m_s: world_to_body(world_velocity, heading_rad),
            yaw_rate_rad_s: f64::from(angular_rad_s),
        };
        for (i, wheel) in model.wheels.iter().enumerate() {
            self.delivered_torque_n_m[i] = wheel
                .motor
                .available_torque(self.torque_command_n_m[i], self.spin_rad_s[i])
                * self.motor_torque_fraction[i];
        }
        self.normal_load_n.clear();
        self.normal_load_n.resize(
            model.wheels.len(),
            model.wheel_normal_load_n(floor.gravity_m_s2),
        );
        let step = WheelGroundStep {
            body: &model.body,
            motion: &motion,
            wheels: &model.wheels,
            normal_load_n: &self.normal_load_n,
            mu: floor.friction_coefficient,
            motor_torque_n_m: &self.delivered_torque_n_m,
            dt_s,
        };
        step_wheels_on_ground(&step, &mut self.spin_rad_s, &mut self.ground);
        let f = self.ground.force_n;
        let force = Vec2::new(
            (cos_h * f.x - sin_h * f.y) as f32,
            (sin_h * f.x + cos_h * f.y) as f32,
        );
        (force, self.ground.torque_n_m as f32)
    }
}

/// The components of a robot with chassis `model`, at `position_m` heading `heading_rad`
/// (counter-clockwise from +x), at rest. Panics if the model fails
/// [`ChassisModel::validate`]; scenes validate before they spawn.
pub fn chassis_bundle(model: ChassisModel, position_m: Vec2, heading_rad: f32) -> impl Bundle {
    if let Err(error) = model.validate() {
        panic!("chassis {:?} is invalid: {error}", model.name);
    }
    let collider = model.footprint.collider();
    let mass = ColliderMassProperties::MassProperties(MassProperties {
        local_center_of_mass: Vec2::ZERO,
        mass: model.body.mass_kg as f32,
        principal_inertia: model.body.yaw_inertia_kg_m2 as f32,
    });
    let friction = Friction {
        coefficient: model.body_friction as f32,
        combine_rule: CoefficientCombineRule::Min,
    };
    let wheels = WheelStates::at_rest(&model);
    (
        (
            RigidBody::Dynamic,
            collider,
            mass,
            friction,
            Restitution::coefficient(0.0),
            Velocity::zero(),
            ExternalForce::default(),
            Sleeping::disabled(),
            Ccd::enabled(),
            // Gravity points into the floor of this top-down plane; the wheel model carries it.
            GravityScale(0.0),
        ),
        Transform::from_translation(position_m.extend(0.0))
            .with_rotation(Quat::from_rotation_z(heading_rad)),
        Chassis(model),
        DriveCommand::default(),
        wheels,
    )
}
