//! Property tests for every cluster definition (pair, triangle, rigid formation): the
//! forward Jacobian against central finite differences of the forward kinematics, the
//! inverse Jacobian against finite differences of the inverse kinematics, `J J^-1 = I`,
//! and round trips through the position kinematics.

use clusterspace::math::{
    ClusterKind, ClusterVector, RigidFormation, RobotPose, VariableRole, angle_difference,
};
use nalgebra::{DMatrix, DVector, Point2};
use proptest::prelude::*;
use std::f64::consts::PI;

const STEP: f64 = 1e-6;

fn kinds() -> Vec<ClusterKind> {
    vec![
        ClusterKind::Pair,
        ClusterKind::Triangle,
        ClusterKind::Rigid(
            RigidFormation::new(&[
                [0.0, 0.8],
                [-0.5, 0.3],
                [0.5, 0.3],
                [-0.9, -0.2],
                [0.9, -0.2],
            ])
            .unwrap(),
        ),
        ClusterKind::Rigid(RigidFormation::new(&[[0.0, 0.4], [0.3, -0.2], [-0.3, -0.2]]).unwrap()),
    ]
}

/// Robots scattered about (0, 0) within 2 m, with any yaws.
fn scattered(n: usize) -> impl Strategy<Value = Vec<RobotPose>> {
    prop::collection::vec((-2.0..2.0f64, -2.0..2.0f64, -PI..PI), n).prop_map(|v| {
        v.into_iter()
            .map(|(x, y, theta)| RobotPose {
                position_m: Point2::new(x, y),
                theta_rad: theta,
            })
            .collect()
    })
}

fn flatten(robots: &[RobotPose]) -> DVector<f64> {
    DVector::from_iterator(
        3 * robots.len(),
        robots
            .iter()
            .flat_map(|r| [r.position_m.x, r.position_m.y, r.theta_rad]),
    )
}

fn unflatten(v: &DVector<f64>) -> Vec<RobotPose> {
    (0..v.len() / 3)
        .map(|i| RobotPose {
            position_m: Point2::new(v[3 * i], v[3 * i + 1]),
            theta_rad: v[3 * i + 2],
        })
        .collect()
}

/// Largest entry of |a - b| relative to the larger of 1 and |a|'s largest entry.
fn relative_gap(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max() / a.abs().max().max(1.0)
}

/// Whether the configuration is comfortably regular for finite differences: away from
/// coincident robots and from a triangle's robot 1 at the centroid.
fn well_conditioned(kind: &ClusterKind, robots: &[RobotPose]) -> bool {
    let Ok(c) = kind.forward_kinematics(robots) else {
        return false;
    };
    let min_pair = (0..robots.len())
        .flat_map(|i| (i + 1..robots.len()).map(move |j| (i, j)))
        .map(|(i, j)| (robots[i].position_m - robots[j].position_m).norm())
        .fold(f64::INFINITY, f64::min);
    let arm = (robots[0].position_m - c.centroid()).norm();
    let scale_ok = match kind {
        ClusterKind::Rigid(_) => c[kind.dimension() - 1] > 0.2,
        _ => true,
    };
    min_pair > 0.2 && arm > 0.1 && scale_ok
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn forward_jacobian_matches_finite_differences(seed in scattered(5)) {
        for kind in kinds() {
            let robots = &seed[..kind.robot_count()];
            prop_assume!(well_conditioned(&kind, robots));
            let j = kind.forward_jacobian(robots).unwrap();
            let r = flatten(robots);
            let variables = kind.variables();
            let numeric = DMatrix::from_fn(kind.dimension(), r.len(), |row, column| {
                let mut plus = r.clone();
                let mut minus = r.clone();
                plus[column] += STEP;
                minus[column] -= STEP;
                let a = kind.forward_kinematics(&unflatten(&plus)).unwrap();
                let b = kind.forward_kinematics(&unflatten(&minus)).unwrap();
                let delta = if variables[row].role.is_angle() {
                    angle_difference(a[row], b[row])
                } else {
                    a[row] - b[row]
                };
                delta / (2.0 * STEP)
            });
            let gap = relative_gap(&j, &numeric);
            prop_assert!(gap < 1e-5, "{} J off finite differences by {gap}", kind.name());
        }
    }

    #[test]
    fn inverse_jacobian_matches_finite_differences_and_inverts_j(seed in scattered(5)) {
        for kind in kinds() {
            let robots = &seed[..kind.robot_count()];
            prop_assume!(well_conditioned(&kind, robots));
            let c = kind.forward_kinematics(robots).unwrap();
            let j_inv = kind.inverse_jacobian(&c).unwrap();
            let numeric = DMatrix::from_fn(3 * kind.robot_count(), kind.dimension(), |row, column| {
                let mut plus = c.clone();
                let mut minus = c.clone();
                plus[column] += STEP;
                minus[column] -= STEP;
                let a = flatten(&kind.inverse_kinematics(&plus).unwrap());
                let b = flatten(&kind.inverse_kinematics(&minus).unwrap());
                let delta = if row % 3 == 2 { angle_difference(a[row], b[row]) } else { a[row] - b[row] };
                delta / (2.0 * STEP)
            });
            let gap = relative_gap(&j_inv, &numeric);
            prop_assert!(gap < 1e-5, "{} J^-1 off finite differences by {gap}", kind.name());
            // J is evaluated where the robots are; for a rigid formation that is its slots.
            let slots = kind.inverse_kinematics(&c).unwrap();
            let product = kind.forward_jacobian(&slots).unwrap() * &j_inv;
            let identity = DMatrix::identity(kind.dimension(), kind.dimension());
            let gap = relative_gap(&product, &identity);
            prop_assert!(gap < 1e-9, "{} J J^-1 - I = {gap}", kind.name());
        }
    }

    #[test]
    fn position_kinematics_round_trip(seed in scattered(5)) {
        for kind in kinds() {
            let robots = &seed[..kind.robot_count()];
            prop_assume!(well_conditioned(&kind, robots));
            let c = kind.forward_kinematics(robots).unwrap();
            let back = kind.forward_kinematics(&kind.inverse_kinematics(&c).unwrap()).unwrap();
            let diff = kind.difference(&back, &c);
            prop_assert!(diff.0.iter().all(|e| e.abs() < 1e-9), "{}: {diff:?}", kind.name());
        }
    }
}

#[test]
fn every_kind_names_its_shape_variables() {
    let shapes: Vec<Vec<String>> = kinds()
        .iter()
        .map(|k| {
            k.variables()
                .into_iter()
                .filter(|v| v.role.is_shape())
                .map(|v| v.name)
                .collect()
        })
        .collect();
    assert_eq!(shapes[0], ["d"]);
    assert_eq!(shapes[1], ["p", "q", "beta"]);
    assert_eq!(shapes[2], ["scale"]);
    for kind in kinds() {
        for (k, v) in kind.variables().iter().enumerate() {
            assert_eq!(kind.role(k), v.role, "{} variable {k}", kind.name());
        }
    }
    let tri = ClusterKind::Triangle.variables();
    assert_eq!(tri[2].role, VariableRole::Heading);
    assert_eq!(ClusterKind::Triangle.theta_c_index(), 2);
    assert_eq!(ClusterKind::Pair.theta_c_index(), 3);
    assert_eq!(
        ClusterVector::zeros(ClusterKind::Triangle.dimension())
            .0
            .len(),
        9
    );
}
