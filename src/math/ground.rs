//! The wheel-ground contact model: traction from slip, side friction, Coulomb limits.
//!
//! Each physics step, for a chassis of mass m and yaw inertia I whose wheels i sit at r_i
//! (body frame, from the centre of mass) with rolling direction e_i, lateral direction
//! n_i = e_i turned +90 deg, radius R_i, spin w_i and spin inertia J_i:
//!
//! | quantity | formula | unit |
//! |---|---|---|
//! | contact point velocity | `v_ci = v + omega k x r_i` | m/s |
//! | longitudinal slip | `s_i = R_i w_i - v_ci . e_i` | m/s |
//! | side slip | `q_i = v_ci . n_i` | m/s |
//! | normal load | `N_i` (from m g, shared with casters) | N |
//! | traction limit (friction circle, standard wheel) | `sqrt(F_long² + F_lat²) <= mu N_i` | N |
//! | omniwheel limits | `abs(F_long) <= mu N_i`, `abs(F_lat) <= mu_roller N_i` | N |
//! | wheel spin | `J_i dw_i/dt = tau_i - b_i w_i - R_i F_long,i` | N m |
//!
//! Below the limits the contact is stiff: the forces are those that bring slip and side
//! slip to zero by the end of the step (an implicit, velocity-level friction constraint
//! solved by projected Gauss-Seidel over all wheels of the body, with the coupling through
//! the body's mass and inertia and each wheel's spin inertia). At the limits they saturate
//! at the Coulomb bound, and the wheel slips, spins up or locks as the torques dictate.
//! Being implicit, the model is stable at any physics rate.

use nalgebra::Vector2;
use smallvec::SmallVec;

use super::wheels::{Wheel, WheelKind};

/// Most projected Gauss-Seidel sweeps over a body's wheel contacts per step.
pub const CONTACT_SOLVER_ITERATIONS: usize = 24;

/// A sweep that changes no wheel's impulse by more than this, N s, ends the solve early.
pub const CONTACT_SOLVER_TOLERANCE_N_S: f64 = 1e-9;

/// Mass properties of a chassis body, at its centre of mass.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
pub struct BodyInertia {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Yaw moment of inertia about the centre of mass, kg m².
    pub yaw_inertia_kg_m2: f64,
}

/// Motion of a chassis body, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
pub struct BodyMotion {
    /// Velocity of the centre of mass in the body frame (x forward, y left), m/s.
    pub velocity_m_s: Vector2<f64>,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub yaw_rate_rad_s: f64,
}

/// What one wheel's contact did in a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct WheelContact {
    /// Force on the body along the rolling direction, N.
    pub longitudinal_n: f64,
    /// Force on the body along the lateral direction, N.
    pub lateral_n: f64,
    /// Wheel surface speed minus ground speed along the rolling direction at the end of
    /// the step, m/s (positive: spinning faster than the ground goes by).
    pub slip_m_s: f64,
    /// Sideways speed of the contact point at the end of the step, m/s.
    pub side_slip_m_s: f64,
}

/// Net ground force on a chassis for one step, in the body frame, and each wheel's part.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct GroundForces {
    /// Net force on the body, body frame, N.
    pub force_n: Vector2<f64>,
    /// Net yaw torque on the body about its centre of mass, N m.
    pub torque_n_m: f64,
    /// Per wheel, in the order of the wheel list.
    pub wheels: Vec<WheelContact>,
}

fn perp(r: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-r.y, r.x)
}

/// One wheel's contact row in the solve: what stays the same through its iterations.
struct ContactRow {
    /// The wheel's lateral direction.
    lateral: Vector2<f64>,
    /// Its position turned a quarter turn: the contact velocity per unit yaw rate.
    perp_position: Vector2<f64>,
    /// The largest friction impulse, N s (the friction circle of a standard wheel, the
    /// rolling direction of an omni wheel).
    limit: f64,
    /// An omni wheel's largest impulse across its rollers, N s (`None`: a standard wheel).
    side_limit: Option<f64>,
    /// Effective mass along the rolling direction, wheel spin included, kg: the impulse
    /// that cancels a unit of slip.
    mass_long_kg: f64,
    /// Effective mass along the lateral direction, kg.
    mass_lat_kg: f64,
    /// Change of wheel spin per unit rolling impulse, rad/s per N s (R / J).
    spin_per_impulse: f64,
}

impl ContactRow {
    fn new(w: &Wheel, load_n: f64, mu: f64, dt_s: f64, inv_m: f64, inv_i: f64) -> Self {
        let e = w.rolling_direction;
        let n = w.lateral_direction();
        let r = w.position_m;
        Self {
            lateral: n,
            perp_position: perp(&r),
            limit: mu * load_n * dt_s,
            side_limit: match w.kind {
                WheelKind::Standard => None,
                WheelKind::Omni { roller_friction } => Some(roller_friction * load_n * dt_s),
            },
            mass_long_kg: 1.0
                / (inv_m
                    + r.perp(&e).powi(2) * inv_i
                    + w.radius_m * w.radius_m / w.motor.spin_inertia_kg_m2),
            mass_lat_kg: 1.0 / (inv_m + r.perp(&n).powi(2) * inv_i),
            spin_per_impulse: w.radius_m / w.motor.spin_inertia_kg_m2,
        }
    }

    /// Applies a change `delta` (rolling, lateral; N s) of `wheel`'s contact impulse to the
    /// body's `motion` (inverse mass and yaw inertia `inv_m_i`) and to the wheel's `spin`.
    fn push(
        &self,
        wheel: &Wheel,
        delta: Vector2<f64>,
        (inv_m, inv_i): (f64, f64),
        motion: &mut BodyMotion,
        spin: &mut f64,
    ) {
        let impulse = wheel.rolling_direction * delta.x + self.lateral * delta.y;
        motion.velocity_m_s += impulse * inv_m;
        motion.yaw_rate_rad_s += wheel.position_m.perp(&impulse) * inv_i;
        *spin -= self.spin_per_impulse * delta.x;
    }

    /// The impulse (rolling, lateral; N s) held to the wheel's friction limits.
    fn project(&self, mut impulse: Vector2<f64>) -> Vector2<f64> {
        match self.side_limit {
            None => {
                let norm = impulse.norm();
                if norm > self.limit {
                    impulse *= self.limit / norm;
                }
            }
            Some(side_limit) => {
                impulse.x = impulse.x.clamp(-self.limit, self.limit);
                impulse.y = impulse.y.clamp(-side_limit, side_limit);
            }
        }
        impulse
    }
}

/// The inputs of one step of the wheels on the ground; slices are in the order of `wheels`.
#[derive(Debug, Clone, Copy)]
pub struct WheelGroundStep<'a> {
    /// The body the wheels carry.
    pub body: &'a BodyInertia,
    /// The body's motion at the start of the step.
    pub motion: &'a BodyMotion,
    /// The driven wheels.
    pub wheels: &'a [Wheel],
    /// Each wheel's share of the weight, N.
    pub normal_load_n: &'a [f64],
    /// Ground friction coefficient mu, dimensionless.
    pub mu: f64,
    /// Torque each motor delivers this step, N m (see [`super::Motor::available_torque`]).
    pub motor_torque_n_m: &'a [f64],
    /// Step length, s.
    pub dt_s: f64,
}

/// Advances the wheels one step and writes into `out` the ground forces to apply to the
/// body over that step. `spin_rad_s` (in, out) is each wheel's spin, rad/s.
///
/// The solve starts from the forces already in `out` when it holds one contact per wheel
/// (the last step's, held to this step's friction limits: a warm start, so that a steady
/// drive converges in a sweep or two), and from zero otherwise. Either start ends at the
/// same solution within [`CONTACT_SOLVER_TOLERANCE_N_S`].
pub fn step_wheels_on_ground(
    step: &WheelGroundStep<'_>,
    spin_rad_s: &mut [f64],
    out: &mut GroundForces,
) {
    let WheelGroundStep {
        body,
        motion,
        wheels,
        normal_load_n,
        mu,
        motor_torque_n_m,
        dt_s,
    } = *step;
    // Motor torque and viscous loss, the loss taken implicitly.
    for ((w, spin), torque) in wheels
        .iter()
        .zip(spin_rad_s.iter_mut())
        .zip(motor_torque_n_m)
    {
        let j = w.motor.spin_inertia_kg_m2;
        *spin = (*spin + dt_s * torque / j) / (1.0 + dt_s * w.motor.viscous_loss_n_m_s / j);
    }

    let inv_m = 1.0 / body.mass_kg;
    let inv_i = 1.0 / body.yaw_inertia_kg_m2;
    let mut now = *motion;
    // What each wheel's contact row keeps through the iterations.
    let rows: SmallVec<[ContactRow; 4]> = wheels
        .iter()
        .zip(normal_load_n)
        .map(|(w, load)| ContactRow::new(w, *load, mu, dt_s, inv_m, inv_i))
        .collect();
    // Accumulated impulses (N s) live in out.wheels' force fields until the end. They start
    // from the last step's (warm start), held to this step's limits, and applied.
    if out.wheels.len() == wheels.len() {
        for ((w, row), (contact, spin)) in wheels
            .iter()
            .zip(&rows)
            .zip(out.wheels.iter_mut().zip(spin_rad_s.iter_mut()))
        {
            let start = row.project(Vector2::new(
                contact.longitudinal_n * dt_s,
                contact.lateral_n * dt_s,
            ));
            row.push(w, start, (inv_m, inv_i), &mut now, spin);
            contact.longitudinal_n = start.x;
            contact.lateral_n = start.y;
        }
    } else {
        out.wheels.clear();
        out.wheels.resize(wheels.len(), WheelContact::default());
    }
    for _ in 0..CONTACT_SOLVER_ITERATIONS {
        let mut largest_change: f64 = 0.0;
        for (i, (w, row)) in wheels.iter().zip(&rows).enumerate() {
            let e = w.rolling_direction;
            let n = row.lateral;
            let contact_velocity = now.velocity_m_s + row.perp_position * now.yaw_rate_rad_s;
            let slip = w.radius_m * spin_rad_s[i] - contact_velocity.dot(&e);
            let side_slip = contact_velocity.dot(&n);
            let old = Vector2::new(out.wheels[i].longitudinal_n, out.wheels[i].lateral_n);
            let new = row
                .project(old + Vector2::new(slip * row.mass_long_kg, -side_slip * row.mass_lat_kg));
            let delta = new - old;
            largest_change = largest_change.max(delta.amax());
            row.push(w, delta, (inv_m, inv_i), &mut now, &mut spin_rad_s[i]);
            out.wheels[i].longitudinal_n = new.x;
            out.wheels[i].lateral_n = new.y;
        }
        if largest_change <= CONTACT_SOLVER_TOLERANCE_N_S {
            break;
        }
    }

    out.force_n = Vector2::zeros();
    out.torque_n_m = 0.0;
    for (w, (contact, spin)) in wheels
        .iter()
        .zip(out.wheels.iter_mut().zip(spin_rad_s.iter()))
    {
        contact.longitudinal_n /= dt_s;
        contact.lateral_n /= dt_s;
        let force = w.rolling_direction * contact.longitudinal_n
            + w.lateral_direction() * contact.lateral_n;
        out.force_n += force;
        out.torque_n_m += w.position_m.perp(&force);
        let contact_velocity = now.velocity_m_s + perp(&w.position_m) * now.yaw_rate_rad_s;
        contact.slip_m_s = w.radius_m * spin - contact_velocity.dot(&w.rolling_direction);
        contact.side_slip_m_s = contact_velocity.dot(&w.lateral_direction());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Motor;

    fn diff_drive() -> Vec<Wheel> {
        let motor = Motor {
            spin_inertia_kg_m2: 5e-4,
            stall_torque_n_m: 0.5,
            no_load_speed_rad_s: 25.0,
            viscous_loss_n_m_s: 0.0,
        };
        [0.12, -0.12]
            .into_iter()
            .map(|y| Wheel {
                position_m: Vector2::new(0.0, y),
                rolling_direction: Vector2::x(),
                radius_m: 0.05,
                kind: WheelKind::Standard,
                motor,
            })
            .collect()
    }

    const BODY: BodyInertia = BodyInertia {
        mass_kg: 3.6,
        yaw_inertia_kg_m2: 0.06,
    };

    /// A 240 Hz step of two wheels with equal load and no motor torque.
    fn step<'a>(
        wheels: &'a [Wheel],
        motion: &'a BodyMotion,
        loads_n: &'a [f64; 2],
        mu: f64,
    ) -> WheelGroundStep<'a> {
        WheelGroundStep {
            body: &BODY,
            motion,
            wheels,
            normal_load_n: loads_n,
            mu,
            motor_torque_n_m: &[0.0, 0.0],
            dt_s: 1.0 / 240.0,
        }
    }

    #[test]
    fn grip_matches_wheel_and_ground_speed_in_one_step() {
        let wheels = diff_drive();
        // Small enough to stay inside the friction limit (about 4 N of 12 N).
        let mut spin = vec![2.0, 2.0];
        let mut out = GroundForces::default();
        step_wheels_on_ground(
            &step(&wheels, &BodyMotion::default(), &[15.0; 2], 0.8),
            &mut spin,
            &mut out,
        );
        for c in &out.wheels {
            assert!(
                c.slip_m_s.abs() < 1e-9,
                "stiff contact leaves no slip: {c:?}"
            );
        }
        // Momentum is shared: body speed after the step equals wheel surface speed.
        let body_speed = out.force_n.x / 240.0 / BODY.mass_kg;
        assert!((body_speed - 0.05 * spin[0]).abs() < 1e-9);
        assert!(out.force_n.y.abs() < 1e-9 && out.torque_n_m.abs() < 1e-9);
    }

    #[test]
    fn traction_saturates_at_mu_n_and_the_wheel_slips() {
        let wheels = diff_drive();
        let mut spin = vec![20.0, 20.0];
        let mut out = GroundForces::default();
        let (mu, load) = (0.1, 15.0);
        step_wheels_on_ground(
            &step(&wheels, &BodyMotion::default(), &[load; 2], mu),
            &mut spin,
            &mut out,
        );
        for c in &out.wheels {
            assert!((c.longitudinal_n - mu * load).abs() < 1e-9, "{c:?}");
            assert!(
                c.slip_m_s > 0.5,
                "wheel still spins faster than the ground: {c:?}"
            );
        }
    }

    #[test]
    fn side_slip_is_resisted_by_standard_wheels() {
        let wheels = diff_drive();
        let mut spin = vec![0.0, 0.0];
        let mut out = GroundForces::default();
        let motion = BodyMotion {
            velocity_m_s: Vector2::new(0.0, 0.01),
            yaw_rate_rad_s: 0.0,
        };
        step_wheels_on_ground(
            &step(&wheels, &motion, &[15.0; 2], 0.8),
            &mut spin,
            &mut out,
        );
        for c in &out.wheels {
            assert!(c.side_slip_m_s.abs() < 1e-9, "{c:?}");
        }
        assert!(out.force_n.y < 0.0);
    }

    #[test]
    fn warm_start_ends_at_the_cold_start_solution() {
        let wheels = diff_drive();
        let motion = BodyMotion {
            velocity_m_s: Vector2::new(0.3, 0.02),
            yaw_rate_rad_s: 0.4,
        };
        let mut step = step(&wheels, &motion, &[15.0; 2], 0.8);
        step.motor_torque_n_m = &[0.05, -0.02];
        let (mut cold_spin, mut warm_spin) = (vec![5.0, 7.0], vec![5.0, 7.0]);
        let mut cold = GroundForces::default();
        // A warm start far from the answer, with one force beyond the friction limit.
        let mut warm = GroundForces {
            wheels: vec![
                WheelContact {
                    longitudinal_n: 40.0,
                    lateral_n: -3.0,
                    ..Default::default()
                },
                WheelContact {
                    longitudinal_n: -2.0,
                    lateral_n: 1.0,
                    ..Default::default()
                },
            ],
            ..Default::default()
        };
        step_wheels_on_ground(&step, &mut cold_spin, &mut cold);
        step_wheels_on_ground(&step, &mut warm_spin, &mut warm);
        for (c, w) in cold.wheels.iter().zip(&warm.wheels) {
            assert!(
                (c.longitudinal_n - w.longitudinal_n).abs() < 1e-5,
                "{c:?} {w:?}"
            );
            assert!((c.lateral_n - w.lateral_n).abs() < 1e-5, "{c:?} {w:?}");
        }
        for (c, w) in cold_spin.iter().zip(&warm_spin) {
            assert!((c - w).abs() < 1e-7, "spins {cold_spin:?} {warm_spin:?}");
        }
    }
}
