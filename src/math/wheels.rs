//! Wheels on a chassis: mounts, inverse wheel kinematics, the DC motor and the PI
//! wheel-speed loop. Body frame: x forward, y left, origin at the centre of mass.

use nalgebra::Vector2;

use super::error::{MathError, MathResult, finite, positive};

/// How a wheel meets the ground sideways.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub enum WheelKind {
    /// A conventional wheel: side slip is resisted by friction up to mu * N (shared with
    /// traction on the friction circle).
    Standard,
    /// An omniwheel: free rollers across the rim, so sideways motion meets only the
    /// rollers' own friction, `roller_friction` * N.
    Omni {
        /// Coefficient of the rollers' resistance across the wheel, dimensionless.
        roller_friction: f64,
    },
}

/// A driven wheel's DC motor and drivetrain, referred to the wheel axle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct Motor {
    /// Spin inertia of wheel, gears and rotor about the axle, kg m².
    pub spin_inertia_kg_m2: f64,
    /// Torque at stall and full voltage (also the current limit), N m.
    pub stall_torque_n_m: f64,
    /// Wheel speed at full voltage and no load, rad/s.
    pub no_load_speed_rad_s: f64,
    /// Viscous loss in bearings and gears, N m s/rad.
    pub viscous_loss_n_m_s: f64,
}

impl Motor {
    /// The torque the motor delivers, N m, when `commanded_n_m` is asked for at wheel speed
    /// `spin_rad_s`: the linear torque-speed curve of a voltage-limited DC motor,
    /// `tau = tau_stall (u - w / w_no_load)` with |u| <= 1, and the current limit
    /// |tau| <= tau_stall.
    pub fn available_torque(&self, commanded_n_m: f64, spin_rad_s: f64) -> f64 {
        let back_emf = spin_rad_s / self.no_load_speed_rad_s;
        let upper = self.stall_torque_n_m * (1.0 - back_emf);
        let lower = self.stall_torque_n_m * (-1.0 - back_emf);
        commanded_n_m
            .clamp(lower, upper)
            .clamp(-self.stall_torque_n_m, self.stall_torque_n_m)
    }

    fn validate(&self) -> MathResult<()> {
        positive(
            "motor spin inertia (kg m^2)",
            self.spin_inertia_kg_m2,
            false,
        )?;
        positive("motor stall torque (N m)", self.stall_torque_n_m, false)?;
        positive(
            "motor no-load speed (rad/s)",
            self.no_load_speed_rad_s,
            false,
        )?;
        positive(
            "motor viscous loss (N m s/rad)",
            self.viscous_loss_n_m_s,
            true,
        )?;
        Ok(())
    }
}

/// A driven wheel on the chassis.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
pub struct Wheel {
    /// Contact point in the body frame, m.
    pub position_m: Vector2<f64>,
    /// Unit rolling direction in the body frame: a positive spin rolls the wheel, and
    /// the body with it, along this direction.
    pub rolling_direction: Vector2<f64>,
    /// Rolling radius, m.
    pub radius_m: f64,
    /// Standard or omni.
    pub kind: WheelKind,
    /// Motor and drivetrain.
    pub motor: Motor,
}

impl Wheel {
    /// Unit lateral direction in the body frame: the rolling direction turned +90 deg.
    pub fn lateral_direction(&self) -> Vector2<f64> {
        Vector2::new(-self.rolling_direction.y, self.rolling_direction.x)
    }

    /// Checks the geometry and the motor, naming the first bad value.
    pub fn validate(&self) -> MathResult<()> {
        finite("wheel position x (m)", self.position_m.x)?;
        finite("wheel position y (m)", self.position_m.y)?;
        let norm = self.rolling_direction.norm();
        if !norm.is_finite() || (norm - 1.0).abs() > 1e-9 {
            return Err(MathError::OutOfRange {
                quantity: "wheel rolling direction length",
                value: norm,
                allowed: "1 (a unit vector)",
            });
        }
        positive("wheel radius (m)", self.radius_m, false)?;
        if let WheelKind::Omni { roller_friction } = self.kind {
            positive("omniwheel roller friction", roller_friction, true)?;
        }
        self.motor.validate()
    }
}

/// A body-frame velocity command: forward and leftward speed of the centre of mass and
/// yaw rate. A differential drive cannot follow `lateral_m_s`; its wheels simply ignore it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct BodyVelocity {
    /// Forward speed (body x), m/s.
    pub forward_m_s: f64,
    /// Leftward speed (body y), m/s.
    pub lateral_m_s: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub yaw_rate_rad_s: f64,
}

impl BodyVelocity {
    /// Every component multiplied by `factor`.
    pub fn scaled(self, factor: f64) -> Self {
        Self {
            forward_m_s: self.forward_m_s * factor,
            lateral_m_s: self.lateral_m_s * factor,
            yaw_rate_rad_s: self.yaw_rate_rad_s * factor,
        }
    }
}

/// The spin, rad/s, at which `wheel` rolls without slip under the body velocity `command`:
/// `w = (e . v + omega (r x e)) / R`.
fn no_slip_spin_rad_s(wheel: &Wheel, command: &BodyVelocity) -> f64 {
    let v = Vector2::new(command.forward_m_s, command.lateral_m_s);
    let ground_speed = wheel.rolling_direction.dot(&v)
        + command.yaw_rate_rad_s * wheel.position_m.perp(&wheel.rolling_direction);
    ground_speed / wheel.radius_m
}

/// Inverse wheel kinematics: the spin of each wheel, rad/s, that rolls without slip for
/// the body velocity `command`: `w_i = (e_i . v + omega (r_i x e_i)) / R_i`.
///
/// If any wheel would exceed `speed_limit_rad_s`, all targets are scaled down by the same
/// factor, which keeps the commanded path's curvature.
pub fn wheel_speed_targets(
    wheels: &[Wheel],
    command: &BodyVelocity,
    speed_limit_rad_s: f64,
    targets: &mut Vec<f64>,
) {
    targets.clear();
    targets.extend(wheels.iter().map(|w| no_slip_spin_rad_s(w, command)));
    let fastest = targets.iter().fold(0.0f64, |m, t| m.max(t.abs()));
    if fastest > speed_limit_rad_s {
        let scale = speed_limit_rad_s / fastest;
        targets.iter_mut().for_each(|t| *t *= scale);
    }
}

/// The factor in (0, 1] by which `command` must be multiplied so that no wheel's no-slip
/// spin exceeds `speed_limit_rad_s`: 1 when the command is already within the limit.
///
/// Wheel spins are linear in the command, so the scaled command just reaches the limit.
pub fn wheel_speed_headroom(
    wheels: &[Wheel],
    command: &BodyVelocity,
    speed_limit_rad_s: f64,
) -> f64 {
    let fastest = wheels
        .iter()
        .map(|w| no_slip_spin_rad_s(w, command).abs())
        .fold(0.0f64, f64::max);
    if fastest > speed_limit_rad_s {
        speed_limit_rad_s / fastest
    } else {
        1.0
    }
}

/// Gains of a wheel's PI speed loop.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct WheelSpeedGains {
    /// Proportional gain, N m per rad/s.
    pub kp_n_m_s_per_rad: f64,
    /// Integral gain, N m per rad.
    pub ki_n_m_per_rad: f64,
}

/// A PI wheel-speed controller with anti-windup (the integrator holds while the output
/// saturates in the direction of the error).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct WheelSpeedLoop {
    /// Integral of the speed error, rad.
    pub integral_rad: f64,
}

impl WheelSpeedLoop {
    /// One update of period `dt_s`: the torque to ask of the motor, N m, limited to
    /// +-`torque_limit_n_m`.
    pub fn update(
        &mut self,
        gains: &WheelSpeedGains,
        target_rad_s: f64,
        measured_rad_s: f64,
        torque_limit_n_m: f64,
        dt_s: f64,
    ) -> f64 {
        let error = target_rad_s - measured_rad_s;
        let candidate = self.integral_rad + error * dt_s;
        let unclamped = gains.kp_n_m_s_per_rad * error + gains.ki_n_m_per_rad * candidate;
        let torque = unclamped.clamp(-torque_limit_n_m, torque_limit_n_m);
        let saturated_along_error = torque != unclamped && torque.signum() == error.signum();
        if !saturated_along_error {
            self.integral_rad = candidate;
        }
        torque
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motor() -> Motor {
        Motor {
            spin_inertia_kg_m2: 1e-3,
            stall_torque_n_m: 1.0,
            no_load_speed_rad_s: 10.0,
            viscous_loss_n_m_s: 0.0,
        }
    }

    fn wheel(x: f64, y: f64, heading: f64) -> Wheel {
        Wheel {
            position_m: Vector2::new(x, y),
            rolling_direction: Vector2::new(heading.cos(), heading.sin()),
            radius_m: 0.05,
            kind: WheelKind::Standard,
            motor: motor(),
        }
    }

    #[test]
    fn differential_drive_wheels_follow_v_and_omega() {
        let wheels = [wheel(0.0, 0.1, 0.0), wheel(0.0, -0.1, 0.0)];
        let mut t = Vec::new();
        let cmd = BodyVelocity {
            forward_m_s: 0.5,
            yaw_rate_rad_s: 1.0,
            ..Default::default()
        };
        wheel_speed_targets(&wheels, &cmd, 100.0, &mut t);
        // Left wheel (y = +0.1): (0.5 - 0.1) / 0.05; right: (0.5 + 0.1) / 0.05.
        assert!(
            (t[0] - 8.0).abs() < 1e-12 && (t[1] - 12.0).abs() < 1e-12,
            "{t:?}"
        );
        let sideways = BodyVelocity {
            lateral_m_s: 0.5,
            ..Default::default()
        };
        wheel_speed_targets(&wheels, &sideways, 100.0, &mut t);
        assert_eq!(
            t,
            vec![0.0, 0.0],
            "a differential drive cannot roll sideways"
        );
    }

    #[test]
    fn speed_limit_scales_all_wheels_alike() {
        let wheels = [wheel(0.0, 0.1, 0.0), wheel(0.0, -0.1, 0.0)];
        let mut t = Vec::new();
        let cmd = BodyVelocity {
            forward_m_s: 1.0,
            yaw_rate_rad_s: 2.0,
            ..Default::default()
        };
        wheel_speed_targets(&wheels, &cmd, 12.0, &mut t);
        assert!((t[1] - 12.0).abs() < 1e-12, "{t:?}");
        assert!(
            (t[0] / t[1] - 16.0 / 24.0).abs() < 1e-12,
            "ratio kept: {t:?}"
        );
    }

    #[test]
    fn headroom_is_the_factor_that_brings_the_fastest_wheel_to_the_limit() {
        let wheels = [wheel(0.0, 0.1, 0.0), wheel(0.0, -0.1, 0.0)];
        let cmd = BodyVelocity {
            forward_m_s: 1.0,
            yaw_rate_rad_s: 2.0,
            ..Default::default()
        };
        // Fastest wheel: (1.0 + 0.2) / 0.05 = 24 rad/s.
        assert!((wheel_speed_headroom(&wheels, &cmd, 12.0) - 0.5).abs() < 1e-12);
        assert_eq!(wheel_speed_headroom(&wheels, &cmd, 30.0), 1.0);
        let reverse = BodyVelocity {
            forward_m_s: -1.0,
            yaw_rate_rad_s: -2.0,
            ..Default::default()
        };
        assert!((wheel_speed_headroom(&wheels, &reverse, 12.0) - 0.5).abs() < 1e-12);
        assert_eq!(
            wheel_speed_headroom(&wheels, &BodyVelocity::default(), 12.0),
            1.0
        );
    }

    #[test]
    fn motor_torque_falls_with_speed_and_respects_stall() {
        let m = motor();
        assert_eq!(m.available_torque(5.0, 0.0), 1.0);
        assert!((m.available_torque(5.0, 5.0) - 0.5).abs() < 1e-12);
        assert_eq!(
            m.available_torque(5.0, 10.0),
            0.0,
            "no torque at no-load speed"
        );
        assert_eq!(
            m.available_torque(-5.0, 5.0),
            -1.0,
            "braking is current-limited"
        );
        assert_eq!(m.available_torque(0.2, 3.0), 0.2, "inside the envelope");
    }

    #[test]
    fn pi_loop_integrates_and_holds_when_saturated() {
        let gains = WheelSpeedGains {
            kp_n_m_s_per_rad: 0.1,
            ki_n_m_per_rad: 1.0,
        };
        let mut pi = WheelSpeedLoop::default();
        let tau = pi.update(&gains, 2.0, 1.0, 10.0, 0.01);
        assert!((tau - (0.1 + 0.01)).abs() < 1e-12, "{tau}");
        assert!((pi.integral_rad - 0.01).abs() < 1e-12);
        let tau = pi.update(&gains, 100.0, 0.0, 0.5, 0.01);
        assert_eq!(tau, 0.5);
        assert!(
            (pi.integral_rad - 0.01).abs() < 1e-12,
            "anti-windup held the integral"
        );
    }

    #[test]
    fn bad_wheels_are_named() {
        let mut w = wheel(0.0, 0.0, 0.0);
        w.rolling_direction = Vector2::new(2.0, 0.0);
        assert!(
            w.validate()
                .unwrap_err()
                .to_string()
                .contains("rolling direction")
        );
        let mut w = wheel(0.0, 0.0, 0.0);
        w.motor.stall_torque_n_m = 0.0;
        assert!(
            w.validate()
                .unwrap_err()
                .to_string()
                .contains("stall torque")
        );
    }
}
