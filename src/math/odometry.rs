//! Wheel odometry: encoder counts from each wheel's spin angle, and the body's motion
//! dead-reckoned from the counts through the wheels' no-slip kinematics.
//!
//! | step | model |
//! |---|---|
//! | encoder | `counts = floor(phi / 2 pi * counts_per_rev)` of the wheel's accumulated spin angle phi: a quadrature encoder's count, quantised, with no other noise (slip is the error a real odometer has, and the chassis model makes it) |
//! | body motion | the least-squares solution of `R_i dphi_i = e_i . d + dtheta (r_i x e_i)` over the wheels (the inverse of [`wheel_speed_targets`]), the minimum-norm one where the wheels leave a motion free: a differential drive's sideways slide is taken as zero |
//! | pose | the displacement (forward, left, yaw) integrated on SE(2) as a constant twist over the interval |
//!
//! [`wheel_speed_targets`]: super::wheels::wheel_speed_targets

use nalgebra::{Matrix3, SVD, U3, Vector2, Vector3};
use smallvec::SmallVec;

use super::cluster_kind::RobotPose;
use super::error::{MathError, MathResult};
use super::wheels::Wheel;

/// A wheel's incremental encoder.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct WheelEncoder {
    /// Counts per wheel revolution (after any gearbox), at least 1.
    pub counts_per_rev: u32,
}

impl WheelEncoder {
    /// The count the encoder shows after the wheel has turned `angle_rad` from zero.
    pub fn counts(&self, angle_rad: f64) -> i64 {
        (angle_rad / std::f64::consts::TAU * f64::from(self.counts_per_rev)).floor() as i64
    }

    /// The wheel angle `counts` stand for, rad.
    pub fn angle_rad(&self, counts: i64) -> f64 {
        counts as f64 * std::f64::consts::TAU / f64::from(self.counts_per_rev)
    }

    /// Checks the resolution.
    pub fn validate(&self) -> MathResult<()> {
        if self.counts_per_rev == 0 {
            return Err(MathError::OutOfRange {
                quantity: "encoder counts_per_rev",
                value: 0.0,
                allowed: "an integer of at least 1",
            });
        }
        Ok(())
    }
}

/// The body's displacement over an interval, in the body frame at its start: forward
/// (body x) and left (body y), m, and the yaw turned, rad, counter-clockwise positive.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct BodyDisplacement {
    /// Forward, m.
    pub forward_m: f64,
    /// Leftward, m.
    pub lateral_m: f64,
    /// Yaw turned, rad, counter-clockwise positive.
    pub yaw_rad: f64,
}

/// The body displacement that rolls each wheel by `wheel_turn_rad` without slip, in the
/// least-squares sense over the wheels (minimum norm where they leave a motion free, as a
/// differential drive's sideways slide). An error when the counts of wheels and turns
/// differ or a turn is not finite.
pub fn body_displacement(wheels: &[Wheel], wheel_turn_rad: &[f64]) -> MathResult<BodyDisplacement> {
    check_turns(wheels, wheel_turn_rad)?;
    WheelSolver::new(wheels).solve(wheels, wheel_turn_rad)
}

/// An error when the counts of wheels and turns differ or a turn is not finite.
fn check_turns(wheels: &[Wheel], wheel_turn_rad: &[f64]) -> MathResult<()> {
    if wheels.len() != wheel_turn_rad.len() {
        return Err(MathError::WrongWheelCount {
            quantity: "wheel turns",
            found: wheel_turn_rad.len(),
            expected: wheels.len(),
        });
    }
    if let Some(&value) = wheel_turn_rad.iter().find(|t| !t.is_finite()) {
        return Err(MathError::NonFinite {
            quantity: "wheel turn",
            value,
        });
    }
    Ok(())
}

/// A wheel set's least-squares solver of body displacements from wheel rolls: the SVD of
/// its normal matrix, which depends only on where the wheels are and which way they roll,
/// so an odometer decomposes it once rather than at every reading.
#[derive(Debug, Clone)]
struct WheelSolver {
    /// Each wheel's rolling direction and position (x, y, x, y): what the SVD is of.
    geometry: SmallVec<[[f64; 4]; 8]>,
    /// The SVD of N = sum a a^T over the wheels' rows a = (e_x, e_y, p x e).
    svd: SVD<f64, U3, U3>,
    /// Singular values at or below this are taken as zero (a motion the wheels leave free).
    tolerance: f64,
}

impl WheelSolver {
    fn new(wheels: &[Wheel]) -> Self {
        // The normal equations, on the stack: N = sum a a^T, r = sum a b over the wheels'
        // rows a and rolls b; N's pseudo-inverse gives the least-squares solution of least
        // norm, as A's would.
        let mut normal = Matrix3::zeros();
        for w in wheels {
            let row = Self::row(w);
            normal += row * row.transpose();
        }
        let svd = normal.svd(true, true);
        let tolerance = 1e-12 * svd.singular_values.max().max(f64::MIN_POSITIVE);
        Self {
            geometry: wheels.iter().map(Self::key).collect(),
            svd,
            tolerance,
        }
    }

    fn row(w: &Wheel) -> Vector3<f64> {
        let e = w.rolling_direction;
        Vector3::new(e.x, e.y, cross(w.position_m, e))
    }

    fn key(w: &Wheel) -> [f64; 4] {
        let (e, p) = (w.rolling_direction, w.position_m);
        [e.x, e.y, p.x, p.y]
    }

    /// Whether this is the solver of `wheels`.
    fn fits(&self, wheels: &[Wheel]) -> bool {
        self.geometry.len() == wheels.len()
            && self
                .geometry
                .iter()
                .zip(wheels)
                .all(|(k, w)| *k == Self::key(w))
    }

    /// The displacement for turns already checked against `wheels`, this solver's.
    fn solve(&self, wheels: &[Wheel], wheel_turn_rad: &[f64]) -> MathResult<BodyDisplacement> {
        if wheels.is_empty() {
            return Ok(BodyDisplacement::default());
        }
        let mut right = Vector3::zeros();
        for (w, turn) in wheels.iter().zip(wheel_turn_rad) {
            right += Self::row(w) * (w.radius_m * turn);
        }
        let solution =
            self.svd
                .solve(&right, self.tolerance)
                .map_err(|why| MathError::SingularCluster {
                    kind: "wheel set",
                    why: why.to_string(),
                })?;
        Ok(BodyDisplacement {
            forward_m: solution[0],
            lateral_m: solution[1],
            yaw_rad: solution[2],
        })
    }
}

/// An odometer's solver, kept with it but not part of its state: equal whatever it holds,
/// and not saved (it is made again at the next reading).
#[derive(Debug, Clone, Default)]
struct CachedSolver(Option<WheelSolver>);

impl PartialEq for CachedSolver {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// `a x b`, the z of the 3D cross product.
fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

impl RobotPose {
    /// This pose moved by `d`, a displacement in its own body frame taken as a constant
    /// twist (the exact SE(2) exponential: an arc, or a straight line without yaw).
    pub fn moved_by(&self, d: &BodyDisplacement) -> Self {
        let w = d.yaw_rad;
        // sin(w)/w and (1 - cos(w))/w, by their series near zero.
        let (a, b) = if w.abs() < 1e-6 {
            (1.0 - w * w / 6.0, w / 2.0)
        } else {
            (w.sin() / w, (1.0 - w.cos()) / w)
        };
        let local = Vector2::new(
            a * d.forward_m - b * d.lateral_m,
            b * d.forward_m + a * d.lateral_m,
        );
        let heading_rad = self.heading_rad();
        let (s, c) = heading_rad.sin_cos();
        Self::from_heading(
            self.position_m.x + c * local.x - s * local.y,
            self.position_m.y + s * local.x + c * local.y,
            heading_rad + w,
        )
    }
}

/// A dead-reckoning odometer: the pose integrated from each reading of the wheels'
/// encoder counts.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct Odometer {
    /// The encoder on every wheel.
    pub encoder: WheelEncoder,
    /// The counts at the last reading, wheel by wheel.
    last_counts: Vec<i64>,
    /// The dead-reckoned pose.
    pub pose: RobotPose,
    /// The wheels' least-squares solver, from the last reading.
    #[cfg_attr(feature = "sim", serde(skip))]
    solver: CachedSolver,
}

impl Odometer {
    /// An odometer at `pose` whose wheels' encoders read `counts`.
    pub fn new(encoder: WheelEncoder, counts: &[i64], pose: RobotPose) -> Self {
        Self {
            encoder,
            last_counts: counts.to_vec(),
            pose,
            solver: CachedSolver::default(),
        }
    }

    /// Takes a reading of `counts` on `wheels`: the displacement since the last reading
    /// (also added to the pose).
    pub fn read(&mut self, wheels: &[Wheel], counts: &[i64]) -> MathResult<BodyDisplacement> {
        if counts.len() != self.last_counts.len() {
            return Err(MathError::WrongWheelCount {
                quantity: "encoder counts",
                found: counts.len(),
                expected: self.last_counts.len(),
            });
        }
        let turns: SmallVec<[f64; 8]> = counts
            .iter()
            .zip(&self.last_counts)
            .map(|(now, then)| self.encoder.angle_rad(now - then))
            .collect();
        check_turns(wheels, &turns)?;
        let solver = match &mut self.solver.0 {
            Some(solver) if solver.fits(wheels) => solver,
            slot => slot.insert(WheelSolver::new(wheels)),
        };
        let d = solver.solve(wheels, &turns)?;
        self.last_counts.copy_from_slice(counts);
        self.pose = self.pose.moved_by(&d);
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Motor, WheelKind, wrap_angle};
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    fn motor() -> Motor {
        Motor {
            spin_inertia_kg_m2: 1e-4,
            stall_torque_n_m: 0.5,
            no_load_speed_rad_s: 20.0,
            viscous_loss_n_m_s: 0.0,
        }
    }

    /// Two standard wheels `track_m` apart, rolling along +x.
    fn differential(track_m: f64, radius_m: f64) -> Vec<Wheel> {
        [0.5, -0.5]
            .into_iter()
            .map(|side| Wheel {
                position_m: Vector2::new(0.0, side * track_m),
                rolling_direction: Vector2::x(),
                radius_m,
                kind: WheelKind::Standard,
                motor: motor(),
            })
            .collect()
    }

    /// Three omniwheels at 90, 210 and 330 deg, `mount_m` from the centre.
    fn omni(mount_m: f64, radius_m: f64) -> Vec<Wheel> {
        [90.0f64, 210.0, 330.0]
            .into_iter()
            .map(|deg| {
                let a = deg.to_radians();
                Wheel {
                    position_m: Vector2::new(a.cos(), a.sin()) * mount_m,
                    rolling_direction: Vector2::new(-a.sin(), a.cos()),
                    radius_m,
                    kind: WheelKind::Omni {
                        roller_friction: 0.03,
                    },
                    motor: motor(),
                }
            })
            .collect()
    }

    /// Each wheel's no-slip turn for body displacement `d` (the inverse kinematics).
    fn turns_for(wheels: &[Wheel], d: &BodyDisplacement) -> Vec<f64> {
        wheels
            .iter()
            .map(|w| {
                let e = w.rolling_direction;
                (e.x * d.forward_m + e.y * d.lateral_m + d.yaw_rad * cross(w.position_m, e))
                    / w.radius_m
            })
            .collect()
    }

    #[test]
    fn an_encoder_counts_whole_steps_of_its_resolution() {
        let e = WheelEncoder {
            counts_per_rev: 1000,
        };
        assert_eq!(e.counts(TAU), 1000);
        assert_eq!(e.counts(TAU * 0.0019), 1);
        assert_eq!(e.counts(TAU * 0.00099), 0);
        assert_eq!(e.counts(-TAU * 0.0001), -1, "a step back shows at once");
        assert!((e.angle_rad(250) - FRAC_PI_2).abs() < 1e-12);
        assert!(WheelEncoder { counts_per_rev: 0 }.validate().is_err());
    }

    #[test]
    fn the_wheels_no_slip_turns_give_back_the_body_motion() {
        let omni = omni(0.12, 0.03);
        let d = BodyDisplacement {
            forward_m: 0.02,
            lateral_m: -0.015,
            yaw_rad: 0.1,
        };
        let back = body_displacement(&omni, &turns_for(&omni, &d)).unwrap();
        for (a, b) in [
            (back.forward_m, d.forward_m),
            (back.lateral_m, d.lateral_m),
            (back.yaw_rad, d.yaw_rad),
        ] {
            assert!((a - b).abs() < 1e-12, "{back:?} against {d:?}");
        }
        // A differential drive cannot slide: its odometry reads forward and yaw only.
        let diff = differential(0.28, 0.05);
        let d = BodyDisplacement {
            forward_m: 0.03,
            lateral_m: 0.0,
            yaw_rad: -0.2,
        };
        let back = body_displacement(&diff, &turns_for(&diff, &d)).unwrap();
        assert!((back.forward_m - 0.03).abs() < 1e-12);
        assert!(back.lateral_m.abs() < 1e-12);
        assert!((back.yaw_rad + 0.2).abs() < 1e-12);
        assert!(body_displacement(&diff, &[0.1]).is_err());
        assert!(body_displacement(&diff, &[0.1, f64::NAN]).is_err());
    }

    #[test]
    fn a_constant_twist_moves_the_pose_along_its_arc() {
        // A quarter turn of radius 1 m to the left, from the origin facing +x.
        let start = RobotPose::default();
        let d = BodyDisplacement {
            forward_m: FRAC_PI_2,
            lateral_m: 0.0,
            yaw_rad: FRAC_PI_2,
        };
        let end = start.moved_by(&d);
        let at = end.position_m;
        assert!((at.x - 1.0).abs() < 1e-12 && (at.y - 1.0).abs() < 1e-12);
        assert!((end.heading_rad() - FRAC_PI_2).abs() < 1e-12);
        // In four steps of an eighth each, the same arc.
        let eighth = BodyDisplacement {
            forward_m: PI / 8.0,
            lateral_m: 0.0,
            yaw_rad: PI / 8.0,
        };
        let mut stepped = start;
        for _ in 0..4 {
            stepped = stepped.moved_by(&eighth);
        }
        let at = stepped.position_m;
        assert!((at.x - 1.0).abs() < 1e-12 && (at.y - 1.0).abs() < 1e-12);
        // Straight ahead with no yaw.
        let ahead = RobotPose::from_heading(0.0, 0.0, FRAC_PI_2).moved_by(&BodyDisplacement {
            forward_m: 2.0,
            ..Default::default()
        });
        let at = ahead.position_m;
        assert!(at.x.abs() < 1e-12 && (at.y - 2.0).abs() < 1e-12);
    }

    #[test]
    fn an_odometer_dead_reckons_a_circle_to_within_its_quantisation() {
        // A differential drive on a circle of radius 1 m at 0.2 m/s, read at 10 Hz with
        // 500 counts per revolution: after a lap it is where the circle puts it, to about a
        // count's travel.
        let wheels = differential(0.3, 0.05);
        let encoder = WheelEncoder {
            counts_per_rev: 500,
        };
        let (v, omega, dt) = (0.2, 0.2, 0.1);
        let steps = (TAU / omega / dt).round() as usize;
        let mut angle = vec![0.0; 2];
        let counts = |angle: &[f64]| angle.iter().map(|a| encoder.counts(*a)).collect::<Vec<_>>();
        let mut odometer = Odometer::new(encoder, &counts(&angle), RobotPose::default());
        let step = BodyDisplacement {
            forward_m: v * dt,
            lateral_m: 0.0,
            yaw_rad: omega * dt,
        };
        for _ in 0..steps {
            for (a, t) in angle.iter_mut().zip(turns_for(&wheels, &step)) {
                *a += t;
            }
            odometer.read(&wheels, &counts(&angle)).unwrap();
        }
        let turned = steps as f64 * omega * dt;
        let (x, y) = (turned.sin(), 1.0 - turned.cos());
        let p = odometer.pose;
        let count_m = TAU * 0.05 / 500.0;
        assert!(
            (p.position_m.x - x).hypot(p.position_m.y - y) < count_m,
            "{p:?} against ({x}, {y}); a count is {count_m} m"
        );
        assert!(wrap_angle(p.heading_rad() - turned).abs() < 2.0 * count_m / 0.3);
        assert!(
            odometer.read(&wheels, &[0, 0, 0]).is_err(),
            "three counts for two wheels"
        );
    }

    #[test]
    fn an_odometers_kept_solver_reads_as_a_fresh_one_and_follows_new_wheels() {
        // Readings through the solver kept from the first equal, to the bit, the
        // displacement solved afresh; wheels moved on the robot get a solver of their own.
        let encoder = WheelEncoder {
            counts_per_rev: 2048,
        };
        let mut odometer = Odometer::new(encoder, &[0, 0, 0], RobotPose::default());
        let step = BodyDisplacement {
            forward_m: 0.01,
            lateral_m: -0.004,
            yaw_rad: 0.02,
        };
        let mut angle = [0.0; 3];
        let mut last = vec![0; 3];
        for mount_m in [0.12, 0.12, 0.12, 0.2, 0.2] {
            let wheels = omni(mount_m, 0.03);
            for (a, t) in angle.iter_mut().zip(turns_for(&wheels, &step)) {
                *a += t;
            }
            let counts: Vec<i64> = angle.iter().map(|a| encoder.counts(*a)).collect();
            let turns: Vec<f64> = counts
                .iter()
                .zip(&last)
                .map(|(now, then)| encoder.angle_rad(now - then))
                .collect();
            let fresh = body_displacement(&wheels, &turns).unwrap();
            assert_eq!(odometer.read(&wheels, &counts).unwrap(), fresh);
            last = counts;
        }
    }
}
