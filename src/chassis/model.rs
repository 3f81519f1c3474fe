//! A chassis as plain data: footprint, mass properties, wheels and their speed loops.

use bevy::reflect::Reflect;
use nalgebra::Vector2;

use crate::math::{BodyInertia, MathError, MathResult, Wheel, WheelSpeedGains, positive};
pub use crate::shapes::Footprint;

/// Which kind of drive a chassis has; the wheels decide the physics, this names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Reflect)]
pub enum DriveKind {
    /// Two driven wheels on one axle plus casters: non-holonomic.
    Differential,
    /// Three or four omniwheels: holonomic.
    Omni,
}

/// Everything the simulator needs to know about one robot's chassis.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ChassisModel {
    /// Preset or user name, for messages and reports.
    pub name: String,
    /// Differential or omni.
    pub drive: DriveKind,
    /// Collider outline.
    pub footprint: Footprint,
    /// Mass and yaw inertia about the centre of mass.
    pub body: BodyInertia,
    /// The driven wheels (casters are not listed: they carry load but no force).
    pub wheels: Vec<Wheel>,
    /// Share of the weight on the driven wheels, (0, 1]; the rest rests on casters.
    pub driven_load_fraction: f64,
    /// PI gains of every wheel's speed loop.
    pub wheel_speed_gains: WheelSpeedGains,
    /// Rate of the wheel-speed loops, Hz (at most once per physics tick).
    pub wheel_loop_rate_hz: f64,
    /// Wheel-speed targets are scaled down together so that none exceeds this, rad/s.
    pub max_wheel_speed_rad_s: f64,
    /// Coulomb friction of the body against obstacles and other robots.
    pub body_friction: f64,
}

impl ChassisModel {
    /// Each driven wheel's normal load, N, under gravity `gravity_m_s2`.
    pub fn wheel_normal_load_n(&self, gravity_m_s2: f64) -> f64 {
        self.body.mass_kg * gravity_m_s2 * self.driven_load_fraction / self.wheels.len() as f64
    }

    /// How far the driven wheels' axle is ahead of the body origin (the centre of mass),
    /// m: the mean of their contact points' forward coordinates (0 with no wheels).
    pub fn drive_axle_ahead_m(&self) -> f64 {
        match self.wheels.len() {
            0 => 0.0,
            n => self.wheels.iter().map(|w| w.position_m.x).sum::<f64>() / n as f64,
        }
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        positive("chassis mass (kg)", self.body.mass_kg, false)?;
        positive(
            "chassis yaw inertia (kg m^2)",
            self.body.yaw_inertia_kg_m2,
            false,
        )?;
        match self.footprint {
            Footprint::Box { length_m, width_m } => {
                positive("footprint length (m)", length_m, false)?;
                positive("footprint width (m)", width_m, false)?;
            }
            Footprint::Circle { radius_m } => {
                positive("footprint radius (m)", radius_m, false)?;
            }
        }
        let wheel_count = self.wheels.len() as f64;
        let (min, max) = match self.drive {
            DriveKind::Differential => (2.0, 2.0),
            DriveKind::Omni => (3.0, 4.0),
        };
        if wheel_count < min || wheel_count > max {
            return Err(MathError::OutOfRange {
                quantity: "number of driven wheels",
                value: wheel_count,
                allowed: match self.drive {
                    DriveKind::Differential => "2 for a differential drive",
                    DriveKind::Omni => "3 or 4 for an omni drive",
                },
            });
        }
        for wheel in &self.wheels {
            wheel.validate()?;
        }
        if !(self.driven_load_fraction > 0.0 && self.driven_load_fraction <= 1.0) {
            return Err(MathError::OutOfRange {
                quantity: "driven load fraction",
                value: self.driven_load_fraction,
                allowed: "in (0, 1]",
            });
        }
        positive("wheel loop rate (Hz)", self.wheel_loop_rate_hz, false)?;
        positive("max wheel speed (rad/s)", self.max_wheel_speed_rad_s, false)?;
        positive(
            "wheel PI gain kp",
            self.wheel_speed_gains.kp_n_m_s_per_rad,
            false,
        )?;
        positive(
            "wheel PI gain ki",
            self.wheel_speed_gains.ki_n_m_per_rad,
            true,
        )?;
        positive("body friction", self.body_friction, true)?;
        Ok(())
    }

    /// Radius of the smallest circle about the centre of mass that holds the footprint, m.
    pub fn bounding_radius_m(&self) -> f64 {
        self.footprint.bounding_radius_m()
    }

    /// The body-frame ground speed, m/s, at which the fastest wheel reaches
    /// `max_wheel_speed_rad_s` driving straight ahead.
    pub fn top_speed_m_s(&self) -> f64 {
        let forward = Vector2::x();
        self.wheels
            .iter()
            .map(|w| {
                let along = w.rolling_direction.dot(&forward).abs();
                if along > 0.0 {
                    self.max_wheel_speed_rad_s * w.radius_m / along
                } else {
                    f64::INFINITY
                }
            })
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use crate::chassis::{amigobot, omnibot};

    #[test]
    fn impossible_chassis_are_refused_with_the_parameter_named() {
        let mut m = amigobot();
        m.wheels.push(m.wheels[0]);
        let message = m.validate().unwrap_err().to_string();
        assert!(message.contains("number of driven wheels"), "{message}");
        let mut m = omnibot();
        m.driven_load_fraction = 1.5;
        let message = m.validate().unwrap_err().to_string();
        assert!(message.contains("driven load fraction is 1.5"), "{message}");
        let mut m = omnibot();
        m.body.mass_kg = f64::NAN;
        let message = m.validate().unwrap_err().to_string();
        assert!(message.contains("chassis mass"), "{message}");
        let mut m = amigobot();
        m.wheel_loop_rate_hz = 0.0;
        assert!(m.validate().is_err());
    }
}
