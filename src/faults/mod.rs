//! Faults a scene injects, driving the concepts they break through those concepts' own
//! switches.
//!
//! A scene's `faults` (scenes/README.md, "Faults") become a [`FaultSchedule`]; each tick,
//! first of all ([`crate::sim::TickSystems::Faults`]), [`apply_faults`] starts the faults
//! whose window opens and ends those whose window closes:
//!
//! | fault | acts on | effect |
//! |---|---|---|
//! | dead wheel, weak wheel | [`crate::chassis::WheelStates::motor_torque_fraction`] | the motor delivers that share of its torque (0: off, the wheel rolls freely) |
//! | blackout, frozen sensor | [`crate::sensors::SensorFaults`] on robots (and obstacles, for the camera) | no new readings, or the last reading again with a fresh timestamp |
//! | shove | the body's `ExternalImpulse` | an impulse at the window's start |
//! | appearing obstacle | a new obstacle entity | there from the window's start to its end |
//! | lost controller | [`crate::control::ControllerLost`] on the cluster | no commands; each robot's [`crate::chassis::CommandWatchdog`] stops it |

mod systems;

pub use systems::*;

use bevy::prelude::*;

use crate::control::PlacedObstacle;
use crate::sensors::{FaultSensor, SensorHealth};
use crate::sim::TickSystems;

/// What a fault does, to robots and clusters named by `T`: indices into a scene's lists
/// while it is planned, entities once spawned.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultAction<T> {
    /// A wheel's motor delivers `torque_fraction` of its torque (0: dead).
    Motor {
        /// The robot.
        robot: T,
        /// The wheel, an index into its chassis's wheels.
        wheel: usize,
        /// The share of the torque that reaches the wheel, in [0, 1].
        torque_fraction: f64,
    },
    /// A sensor is out or frozen.
    Sensor {
        /// Which sensor.
        sensor: FaultSensor,
        /// The robot (`None`: every robot with that sensor; for vision, every target).
        robot: Option<T>,
        /// Out or frozen.
        health: SensorHealth,
    },
    /// An impulse on a robot at the window's start.
    Shove {
        /// The robot.
        robot: T,
        /// The impulse, world frame, N s.
        impulse_n_s: Vec2,
        /// The angular impulse, N m s, counter-clockwise positive.
        angular_impulse_n_m_s: f32,
    },
    /// An obstacle present during the window.
    Obstacle {
        /// The obstacle.
        obstacle: PlacedObstacle,
        /// Its entity while it is there.
        spawned: Option<Entity>,
    },
    /// A cluster's controller sends nothing during the window.
    LostController {
        /// The cluster.
        cluster: T,
    },
}

impl<T: Copy> FaultAction<T> {
    /// The same action with its robots and clusters mapped by `f`.
    pub fn map<U>(&self, f: impl Fn(T) -> U) -> FaultAction<U> {
        match self {
            Self::Motor {
                robot,
                wheel,
                torque_fraction,
            } => FaultAction::Motor {
                robot: f(*robot),
                wheel: *wheel,
                torque_fraction: *torque_fraction,
            },
            Self::Sensor {
                sensor,
                robot,
                health,
            } => FaultAction::Sensor {
                sensor: *sensor,
                robot: robot.map(&f),
                health: *health,
            },
            Self::Shove {
                robot,
                impulse_n_s,
                angular_impulse_n_m_s,
            } => FaultAction::Shove {
                robot: f(*robot),
                impulse_n_s: *impulse_n_s,
                angular_impulse_n_m_s: *angular_impulse_n_m_s,
            },
            Self::Obstacle { obstacle, spawned } => FaultAction::Obstacle {
                obstacle: obstacle.clone(),
                spawned: *spawned,
            },
            Self::LostController { cluster } => FaultAction::LostController {
                cluster: f(*cluster),
            },
        }
    }
}

/// A fault with its window and what happened to it, acting on `T` (see [`FaultAction`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Fault<T> {
    /// What it is, for reports: `dead wheel 0 of robot "left"`.
    pub label: String,
    /// Its kind as in the scene file: `DeadWheel`, `Blackout`, ...
    pub kind: &'static str,
    /// What it does.
    pub action: FaultAction<T>,
    /// When it starts (state time), s.
    pub from_s: f64,
    /// When it ends, s (`None`: at the end of the run).
    pub until_s: Option<f64>,
    /// When it started, s; `None` until it has.
    pub fired_at_s: Option<f64>,
    /// When it ended, s; `None` until it has.
    pub ended_at_s: Option<f64>,
}

impl<T: Copy> Fault<T> {
    /// The same fault with its robots and clusters mapped by `f`.
    pub fn map<U>(&self, f: impl Fn(T) -> U) -> Fault<U> {
        Fault {
            label: self.label.clone(),
            kind: self.kind,
            action: self.action.map(f),
            from_s: self.from_s,
            until_s: self.until_s,
            fired_at_s: self.fired_at_s,
            ended_at_s: self.ended_at_s,
        }
    }

    /// Whether its window holds `now_s` (a shove: only its first tick).
    pub fn acts_at(&self, now_s: f64) -> bool {
        const SLACK_S: f64 = 1e-9;
        now_s + SLACK_S >= self.from_s && self.until_s.is_none_or(|u| now_s + SLACK_S < u)
    }
}

/// The run's faults, in the scene's order, with when each fired and ended.
#[derive(Resource, Debug, Clone, PartialEq, Default)]
pub struct FaultSchedule(pub Vec<Fault<Entity>>);

/// Forgets the run's faults, despawning the obstacles they brought, for a fresh run.
fn clear_faults(mut faults: ResMut<FaultSchedule>, mut commands: Commands) {
    for fault in faults.0.drain(..) {
        if let FaultAction::Obstacle {
            spawned: Some(entity),
            ..
        } = fault.action
        {
            commands.entity(entity).despawn();
        }
    }
}

/// The scene's faults: [`apply_faults`] in [`TickSystems::Faults`].
#[derive(Debug, Default, Clone, Copy)]
pub struct FaultPlugin;

impl Plugin for FaultPlugin {
    fn build(&self, app: &mut App) {
        let schedule = crate::sim::tick_schedule(app);
        app.init_resource::<FaultSchedule>()
            .add_systems(crate::sim::ResetSimulation, clear_faults)
            .add_systems(schedule, apply_faults.in_set(TickSystems::Faults));
    }
}
