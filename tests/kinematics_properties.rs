//! Property tests for the two-robot cluster kinematics: round trips, invariance of the
//! shape under rigid motions, the inverse Jacobian against finite differences of the
//! inverse kinematics, and J * J^-1 = I.

use clusterspace::math::{
    ClusterSpacePose, MIN_HALF_SEPARATION_M, RobotSpacePose, angle_difference, forward_jacobian,
    forward_kinematics, inverse_jacobian, inverse_kinematics,
};
use nalgebra::{Matrix6, Point2, Rotation2, Vector6};
use proptest::prelude::*;
use std::f64::consts::PI;

/// Robot-space poses with positions in a 2 km square and yaws in (-pi, pi].
fn robot_pose() -> impl Strategy<Value = RobotSpacePose> {
    (
        -1000.0..1000.0f64,
        -1000.0..1000.0f64,
        -1000.0..1000.0f64,
        -1000.0..1000.0f64,
        -PI..PI,
        -PI..PI,
    )
        .prop_map(|(x1, x2, y1, y2, theta1, theta2)| RobotSpacePose {
            x1,
            x2,
            y1,
            y2,
            theta1,
            theta2,
        })
}

/// Cluster-space poses with half-separations in [min_d, 100] m and any angles.
fn cluster_pose(min_d: f64) -> impl Strategy<Value = ClusterSpacePose> {
    (
        -1000.0..1000.0f64,
        -1000.0..1000.0f64,
        min_d..100.0f64,
        -4.0 * PI..4.0 * PI,
        -4.0 * PI..4.0 * PI,
        -4.0 * PI..4.0 * PI,
    )
        .prop_map(|(xc, yc, d, theta_c, phi1, phi2)| ClusterSpacePose {
            xc,
            yc,
            d,
            theta_c,
            phi1,
            phi2,
        })
}

/// Difference of two robot-space vectors, with the heading components wrapped.
fn robot_space_difference(a: &Vector6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    let mut diff = a - b;
    diff[4] = angle_difference(a[4], b[4]);
    diff[5] = angle_difference(a[5], b[5]);
    diff
}

/// `r` turned rigidly by `alpha_rad` counter-clockwise about `pivot` (as a Bevy rotation):
/// positions rotate, and every heading grows by alpha, so every paper yaw theta_i (clockwise)
/// shrinks by alpha.
fn rotated(r: &RobotSpacePose, alpha_rad: f64, pivot: Point2<f64>) -> RobotSpacePose {
    let turn = Rotation2::new(alpha_rad);
    let p = |x: f64, y: f64| pivot + turn * (Point2::new(x, y) - pivot);
    let headings = r.headings_rad().map(|h| h + alpha_rad);
    RobotSpacePose::from_headings([p(r.x1, r.y1), p(r.x2, r.y2)], headings)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn a_rigid_rotation_leaves_phi_and_d_and_shifts_theta_c(
        r in robot_pose(),
        alpha in -PI..PI,
        px in -100.0..100.0f64,
        py in -100.0..100.0f64,
    ) {
        let before = forward_kinematics(&r).unwrap();
        prop_assume!(before.d > 1e-3);
        let after = forward_kinematics(&rotated(&r, alpha, Point2::new(px, py))).unwrap();
        prop_assert!((after.d - before.d).abs() < 1e-9 * before.d.max(1.0));
        for (name, got, want) in [("phi1", after.phi1, before.phi1), ("phi2", after.phi2, before.phi2)] {
            let err = angle_difference(got, want).abs();
            prop_assert!(err < 1e-9, "{name} moved by {err:e} under a rigid rotation of {alpha}");
        }
        // theta_c grows clockwise: a counter-clockwise turn by alpha shifts it by -alpha.
        let shift = angle_difference(after.theta_c, before.theta_c);
        prop_assert!(
            angle_difference(shift, -alpha).abs() < 1e-9,
            "theta_c shifted by {shift}, want {}", -alpha
        );
    }

    #[test]
    fn robot_to_cluster_to_robot_round_trips(r in robot_pose()) {
        let c = forward_kinematics(&r).unwrap();
        prop_assume!(c.d > 1e-6);
        let back = inverse_kinematics(&c).unwrap();
        let err = robot_space_difference(&back.to_vector(), &r.to_vector()).amax();
        prop_assert!(err < 1e-9, "R -> C -> R error {err:e} for {r:?} via {c:?}");
    }

    #[test]
    fn cluster_to_robot_to_cluster_round_trips(c in cluster_pose(1e-3)) {
        let back = forward_kinematics(&inverse_kinematics(&c).unwrap()).unwrap();
        prop_assert!((back.xc - c.xc).abs() < 1e-9);
        prop_assert!((back.yc - c.yc).abs() < 1e-9);
        prop_assert!((back.d - c.d).abs() < 1e-9);
        for (got, want) in [(back.theta_c, c.theta_c), (back.phi1, c.phi1), (back.phi2, c.phi2)] {
            prop_assert!(angle_difference(got, want).abs() < 1e-9, "{got} vs {want}");
        }
    }

    #[test]
    fn inverse_jacobian_matches_finite_differences(c in cluster_pose(0.01)) {
        let j_inv = inverse_jacobian(&c).unwrap();
        let h = 1e-6;
        let base = c.to_vector();
        let mut numeric = Matrix6::zeros();
        for k in 0..6 {
            let mut plus = base;
            let mut minus = base;
            plus[k] += h;
            minus[k] -= h;
            let r_plus = inverse_kinematics(&plus.into()).unwrap().to_vector();
            let r_minus = inverse_kinematics(&minus.into()).unwrap().to_vector();
            numeric.set_column(k, &(robot_space_difference(&r_plus, &r_minus) / (2.0 * h)));
        }
        let err = (j_inv - numeric).amax();
        prop_assert!(err < 1e-6, "|J^-1 - dR/dC| = {err:e} at {c:?}");
    }

    #[test]
    fn forward_jacobian_inverts_the_inverse_jacobian(c in cluster_pose(0.01)) {
        let product = forward_jacobian(&c).unwrap() * inverse_jacobian(&c).unwrap();
        let err = (product - Matrix6::identity()).amax();
        prop_assert!(err < 1e-9, "|J J^-1 - I| = {err:e} at {c:?}");
        let product = inverse_jacobian(&c).unwrap() * forward_jacobian(&c).unwrap();
        let err = (product - Matrix6::identity()).amax();
        prop_assert!(err < 1e-9, "|J^-1 J - I| = {err:e} at {c:?}");
    }

    #[test]
    fn forward_jacobian_errors_only_near_coincidence(d in -1e-9..1e-9f64) {
        let c = ClusterSpacePose { d, ..Default::default() };
        prop_assert!(d.abs() > MIN_HALF_SEPARATION_M || forward_jacobian(&c).is_err());
    }
}
