//! Robot-space and cluster-space poses and velocities of a two-robot cluster (paper eqs. 1, 2).
//!
//! Angles follow the paper: theta_c, the robot yaws theta_i and the relative yaws phi_i all
//! grow CLOCKWISE in the world frame {G} (x right, y up). Bevy and Rapier measure a body's
//! heading psi counter-clockwise from +x; [`theta_from_heading`] and [`heading_from_theta`]
//! convert (`theta_i = -psi_i`), and [`RobotSpacePose::from_headings`] builds R from
//! positions and headings.

use nalgebra::{Point2, Vector6};

use super::angle::{angle_difference, wrap_angle};
use super::error::{MathResult, finite};

/// Defines a six-component state type with named fields, its nalgebra vector form and a
/// finiteness check, so that the four state types share one implementation.
macro_rules! six_component_state {
    (
        $(#[$meta:meta])*
        $name:ident, $label:literal {
            $( $(#[$field_meta:meta])* $field:ident ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        #[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
        pub struct $name {
            $( $(#[$field_meta])* pub $field: f64, )+
        }

        impl $name {
            /// The components as a column vector, in the paper's order.
            pub fn to_vector(&self) -> Vector6<f64> {
                Vector6::new($(self.$field),+)
            }

            /// Builds the state from a column vector in the paper's order.
            pub fn from_vector(v: &Vector6<f64>) -> Self {
                let [$($field),+] = [v[0], v[1], v[2], v[3], v[4], v[5]];
                Self { $($field),+ }
            }

            /// Returns an error naming the first component that is NaN or infinite.
            pub fn check_finite(&self) -> MathResult<()> {
                $( finite(concat!($label, " field ", stringify!($field)), self.$field)?; )+
                Ok(())
            }
        }

        impl From<Vector6<f64>> for $name {
            fn from(v: Vector6<f64>) -> Self {
                Self::from_vector(&v)
            }
        }

        impl From<$name> for Vector6<f64> {
            fn from(s: $name) -> Self {
                s.to_vector()
            }
        }
    };
}

six_component_state! {
    /// Robot-space pose R = (x1, x2, y1, y2, theta1, theta2), eq. (1), in the world frame {G}.
    RobotSpacePose, "robot-space pose" {
        /// Robot 1 position x, m.
        x1,
        /// Robot 2 position x, m.
        x2,
        /// Robot 1 position y, m.
        y1,
        /// Robot 2 position y, m.
        y2,
        /// Robot 1 yaw theta_1, rad, clockwise positive (theta_c's sense): minus its
        /// heading counter-clockwise from +x ([`theta_from_heading`]).
        theta1,
        /// Robot 2 yaw theta_2, rad, clockwise positive: minus its heading.
        theta2,
    }
}

six_component_state! {
    /// Cluster-space pose C = (xc, yc, d, theta_c, phi1, phi2), eq. (2).
    ///
    /// `theta_c = atan2(x1 - x2, y1 - y2)` is measured from +y and grows clockwise in {G};
    /// `d` is HALF the separation between the robots.
    ClusterSpacePose, "cluster-space pose" {
        /// Centroid x, m.
        xc,
        /// Centroid y, m.
        yc,
        /// Half of the separation between the robots, m.
        d,
        /// Cluster heading, rad, from +y, clockwise positive.
        theta_c,
        /// Robot 1 yaw in the cluster frame, rad, clockwise positive:
        /// `theta1 - theta_c = -(psi1 + theta_c)` with psi1 its heading counter-clockwise
        /// from +x. A rigid rotation of the pair leaves it unchanged.
        phi1,
        /// Robot 2 yaw in the cluster frame, rad: `theta2 - theta_c = -(psi2 + theta_c)`.
        phi2,
    }
}

six_component_state! {
    /// Robot-space velocity R_dot, in the order of [`RobotSpacePose`].
    RobotSpaceVelocity, "robot-space velocity" {
        /// Robot 1 velocity x, m/s.
        x1_dot,
        /// Robot 2 velocity x, m/s.
        x2_dot,
        /// Robot 1 velocity y, m/s.
        y1_dot,
        /// Robot 2 velocity y, m/s.
        y2_dot,
        /// Robot 1 yaw rate theta_1_dot, rad/s, clockwise positive (minus the body's
        /// counter-clockwise yaw rate).
        theta1_dot,
        /// Robot 2 yaw rate theta_2_dot, rad/s, clockwise positive.
        theta2_dot,
    }
}

six_component_state! {
    /// Cluster-space velocity C_dot, in the order of [`ClusterSpacePose`].
    ClusterSpaceVelocity, "cluster-space velocity" {
        /// Centroid velocity x, m/s.
        xc_dot,
        /// Centroid velocity y, m/s.
        yc_dot,
        /// Rate of the half-separation, m/s.
        d_dot,
        /// Cluster heading rate, rad/s, clockwise positive.
        theta_c_dot,
        /// Rate of robot 1's relative yaw, rad/s.
        phi1_dot,
        /// Rate of robot 2's relative yaw, rad/s.
        phi2_dot,
    }
}

/// The paper's robot yaw theta_i, rad, clockwise positive, of a body whose heading is
/// `heading_rad` counter-clockwise from +x (as Bevy and Rapier measure it):
/// `theta_i = -psi_i`, wrapped to (-pi, pi].
pub fn theta_from_heading(heading_rad: f64) -> f64 {
    wrap_angle(-heading_rad)
}

/// The heading, rad, counter-clockwise from +x, of a robot whose paper yaw is `theta_rad`
/// (clockwise positive): `psi_i = -theta_i`, wrapped to (-pi, pi].
pub fn heading_from_theta(theta_rad: f64) -> f64 {
    wrap_angle(-theta_rad)
}

impl RobotSpacePose {
    /// R from each robot's position, m, and heading, rad, counter-clockwise from +x (Bevy's
    /// and Rapier's sense); the headings become the paper's clockwise yaws.
    pub fn from_headings(positions_m: [Point2<f64>; 2], headings_rad: [f64; 2]) -> Self {
        let [p1, p2] = positions_m;
        Self {
            x1: p1.x,
            x2: p2.x,
            y1: p1.y,
            y2: p2.y,
            theta1: theta_from_heading(headings_rad[0]),
            theta2: theta_from_heading(headings_rad[1]),
        }
    }

    /// Each robot's heading, rad, counter-clockwise from +x: `[-theta1, -theta2]`.
    pub fn headings_rad(&self) -> [f64; 2] {
        [
            heading_from_theta(self.theta1),
            heading_from_theta(self.theta2),
        ]
    }
}

impl RobotSpaceVelocity {
    /// Each robot's yaw rate, rad/s, counter-clockwise positive (a body's angular
    /// velocity in Bevy and Rapier): `[-theta1_dot, -theta2_dot]`.
    pub fn yaw_rates_rad_s(&self) -> [f64; 2] {
        [-self.theta1_dot, -self.theta2_dot]
    }
}

impl ClusterSpacePose {
    /// `self - from`, component-wise, with theta_c, phi1 and phi2 differenced the short
    /// way round (wrapped to (-pi, pi]).
    pub fn difference(&self, from: &ClusterSpacePose) -> Vector6<f64> {
        Vector6::new(
            self.xc - from.xc,
            self.yc - from.yc,
            self.d - from.d,
            angle_difference(self.theta_c, from.theta_c),
            angle_difference(self.phi1, from.phi1),
            angle_difference(self.phi2, from.phi2),
        )
    }
}

impl std::ops::Add for ClusterSpaceVelocity {
    type Output = Self;

    fn add(self, rhs: Self) -> Self {
        Self::from_vector(&(self.to_vector() + rhs.to_vector()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_form_keeps_the_papers_order() {
        let r = RobotSpacePose {
            x1: 1.0,
            x2: 2.0,
            y1: 3.0,
            y2: 4.0,
            theta1: 5.0,
            theta2: 6.0,
        };
        assert_eq!(r.to_vector(), Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        assert_eq!(RobotSpacePose::from(r.to_vector()), r);
    }

    #[test]
    fn check_finite_names_the_field() {
        let c = ClusterSpacePose {
            d: f64::NAN,
            ..Default::default()
        };
        let message = c.check_finite().unwrap_err().to_string();
        assert!(message.contains("cluster-space pose field d"), "{message}");
    }

    #[test]
    fn headings_and_paper_yaws_have_opposite_senses() {
        use std::f64::consts::{FRAC_PI_2, PI};
        assert_eq!(theta_from_heading(FRAC_PI_2), -FRAC_PI_2);
        assert_eq!(heading_from_theta(theta_from_heading(0.3)), 0.3);
        assert_eq!(theta_from_heading(-PI), PI, "wrapped to (-pi, pi]");
        let r = RobotSpacePose::from_headings(
            [Point2::new(1.0, 2.0), Point2::new(-1.0, 0.5)],
            [0.25, -1.0],
        );
        assert_eq!((r.x1, r.y1, r.x2, r.y2), (1.0, 2.0, -1.0, 0.5));
        assert_eq!((r.theta1, r.theta2), (-0.25, 1.0));
        assert_eq!(r.headings_rad(), [0.25, -1.0]);
        let v = RobotSpaceVelocity {
            theta1_dot: 0.5,
            theta2_dot: -0.1,
            ..Default::default()
        };
        assert_eq!(v.yaw_rates_rad_s(), [-0.5, 0.1]);
    }

    #[test]
    fn velocities_add_component_wise() {
        let a = ClusterSpaceVelocity {
            xc_dot: 1.0,
            theta_c_dot: 0.5,
            ..Default::default()
        };
        let b = ClusterSpaceVelocity {
            xc_dot: 2.0,
            d_dot: -1.0,
            ..Default::default()
        };
        let s = a + b;
        assert_eq!((s.xc_dot, s.d_dot, s.theta_c_dot), (3.0, -1.0, 0.5));
    }
}
