//! Time per evaluation of the cluster-space math: kinematics, Jacobians, the control law
//! and the avoidance law for 2 robots seeing 10, 100 and 1,000 obstacle points each.

use clusterspace::math::{
    AngularLaw, AvoidanceParams, ClusterController, ClusterSpacePose, ClusterSpaceVelocity,
    ObstaclePoint, ProportionalGains, RateLimits, RobotObstacles, RobotSpacePose,
    cluster_repulsion, forward_jacobian, forward_kinematics, inverse_jacobian, inverse_kinematics,
};
use divan::{Bencher, black_box};
use nalgebra::Point2;

fn main() {
    divan::main();
}

const ROBOTS: RobotSpacePose = RobotSpacePose {
    x1: 1.3,
    x2: -0.7,
    y1: 0.4,
    y2: -0.9,
    theta1: 0.3,
    theta2: -1.2,
};

fn cluster() -> ClusterSpacePose {
    forward_kinematics(&ROBOTS).unwrap()
}

#[divan::bench]
fn forward_position_kinematics() -> ClusterSpacePose {
    forward_kinematics(black_box(&ROBOTS)).unwrap()
}

#[divan::bench]
fn inverse_position_kinematics(bencher: Bencher) {
    let c = cluster();
    bencher.bench(|| inverse_kinematics(black_box(&c)).unwrap());
}

#[divan::bench]
fn inverse_jacobian_matrix(bencher: Bencher) {
    let c = cluster();
    bencher.bench(|| inverse_jacobian(black_box(&c)).unwrap());
}

#[divan::bench]
fn forward_jacobian_matrix(bencher: Bencher) {
    let c = cluster();
    bencher.bench(|| forward_jacobian(black_box(&c)).unwrap());
}

#[divan::bench]
fn proportional_control_law(bencher: Bencher) {
    let controller = ClusterController {
        gains: ProportionalGains::uniform(0.5),
        limits: RateLimits::none(),
    };
    let measured = cluster();
    let desired = ClusterSpacePose {
        xc: 2.0,
        ..measured
    };
    let rate = ClusterSpaceVelocity::default();
    bencher.bench(|| {
        controller
            .command(black_box(&desired), black_box(&rate), black_box(&measured))
            .unwrap()
    });
}

/// `count` obstacle points on a ring of radius 3 m around the origin.
fn ring(count: usize) -> Vec<ObstaclePoint> {
    (0..count)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / count as f64;
            ObstaclePoint::new(3.0 * a.cos(), 3.0 * a.sin())
        })
        .collect()
}

#[divan::bench(args = [10, 100, 1000])]
fn avoidance_law_two_robots(bencher: Bencher, points_per_robot: usize) {
    let points = ring(points_per_robot);
    let params = AvoidanceParams {
        detection_radius_m: Some(10.0),
        max_robot_repulsion_m_s: Some(1.0),
        ..AvoidanceParams::paper(0.5, 2.0, AngularLaw::NORMALISED)
    };
    let c = cluster();
    let robots = [
        RobotObstacles {
            position: Point2::new(ROBOTS.x1, ROBOTS.y1),
            obstacles: &points,
        },
        RobotObstacles {
            position: Point2::new(ROBOTS.x2, ROBOTS.y2),
            obstacles: &points,
        },
    ];
    bencher.bench(|| {
        cluster_repulsion(
            black_box(&params),
            black_box(Point2::new(c.xc, c.yc)),
            black_box(&robots),
        )
        .unwrap()
    });
}
