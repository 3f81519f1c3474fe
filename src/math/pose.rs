//! Robot-space and cluster-space poses and velocities of a two-robot cluster (paper eqs. 1, 2).

use nalgebra::Vector6;

use super::angle::angle_difference;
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
        /// Robot 1 heading, rad, counter-clockwise from +x.
        theta1,
        /// Robot 2 heading, rad, counter-clockwise from +x.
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
        /// Robot 1 yaw relative to the cluster, rad (`theta1 - theta_c`).
        phi1,
        /// Robot 2 yaw relative to the cluster, rad (`theta2 - theta_c`).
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
        /// Robot 1 yaw rate, rad/s, counter-clockwise positive.
        theta1_dot,
        /// Robot 2 yaw rate, rad/s, counter-clockwise positive.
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
