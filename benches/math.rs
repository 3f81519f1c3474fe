//! Time per evaluation of the cluster-space math: kinematics, Jacobians, the control law,
//! the avoidance law for 2 robots seeing 10, 100 and 1,000 obstacle points each, and a
//! robot's pose filter.

use clusterspace::math::{
    AngularLaw, AvoidanceParams, BodyDisplacement, ClusterController, ClusterKind,
    ClusterSpacePose, ClusterVector, EkfParams, ObstaclePoint, PoseFilter, PoseObservation,
    RigidFormation, RobotObstacles, RobotSpacePose, TimedObservation, cluster_repulsion,
    forward_jacobian, forward_kinematics, inverse_jacobian, inverse_kinematics,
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
    let kind = ClusterKind::Pair;
    let controller = ClusterController::uniform(&kind, 0.5);
    let measured = ClusterVector::from(cluster());
    let mut desired = measured.clone();
    desired[0] = 2.0;
    let rate = ClusterVector::zeros(6);
    bencher.bench(|| {
        controller
            .command(
                &kind,
                black_box(&desired),
                black_box(&rate),
                black_box(&measured),
            )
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
        max_speed_m_s: Some(1.0),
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

/// The cluster kinds the generic path serves, with robots placed by their kinematics:
/// the paper's pair, a triangle, and a five-robot rigid formation.
fn kinds() -> [(&'static str, ClusterKind, ClusterVector); 3] {
    use std::f64::consts::FRAC_PI_3;
    let five = RigidFormation::new(&[
        [0.0, 0.7],
        [0.4, 0.35],
        [-0.4, 0.35],
        [0.8, 0.0],
        [-0.8, 0.0],
    ])
    .unwrap();
    [
        ("pair", ClusterKind::Pair, ClusterVector::from(cluster())),
        (
            "triangle",
            ClusterKind::Triangle,
            ClusterVector::from(vec![1.0, 2.0, 0.3, 0.0, 0.0, 0.0, 0.8, 0.9, FRAC_PI_3]),
        ),
        (
            "rigid5",
            ClusterKind::Rigid(five),
            ClusterVector::from(vec![1.0, 2.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 1.2]),
        ),
    ]
}

/// Every kind's forward Jacobian at its robots (for the triangle, the analytic 9x9; for
/// the formation, the least-squares fit's derivative).
#[divan::bench(args = ["pair", "triangle", "rigid5"])]
fn kind_forward_jacobian(bencher: Bencher, name: &str) {
    let (_, kind, c) = kinds().into_iter().find(|k| k.0 == name).unwrap();
    let robots = kind.inverse_kinematics(&c).unwrap();
    bencher.bench(|| kind.forward_jacobian(black_box(&robots)).unwrap());
}

/// Every kind's inverse Jacobian (the triangle's by inverting its forward Jacobian).
#[divan::bench(args = ["pair", "triangle", "rigid5"])]
fn kind_inverse_jacobian(bencher: Bencher, name: &str) {
    let (_, kind, c) = kinds().into_iter().find(|k| k.0 == name).unwrap();
    bencher.bench(|| kind.inverse_jacobian(black_box(&c)).unwrap());
}

/// The barrier filter with one violated half-plane: the closed-form projection.
#[divan::bench]
fn barrier_filter_one_constraint(bencher: Bencher) {
    use clusterspace::math::{VelocityConstraint, barrier_filter};
    let wall = [VelocityConstraint {
        normal: nalgebra::Vector2::new(-1.0, 0.0),
        bound: -0.1,
    }];
    let nominal = nalgebra::Vector2::new(0.3, 0.2);
    bencher.bench(|| barrier_filter(black_box(nominal), black_box(&wall)).unwrap());
}

/// The barrier filter in a corner of three half-planes: the QP (clarabel).
#[divan::bench]
fn barrier_filter_three_constraints_qp(bencher: Bencher) {
    use clusterspace::math::{VelocityConstraint, barrier_filter};
    let corner = [
        VelocityConstraint {
            normal: nalgebra::Vector2::new(-1.0, 0.0),
            bound: -0.1,
        },
        VelocityConstraint {
            normal: nalgebra::Vector2::new(0.0, -1.0),
            bound: -0.1,
        },
        VelocityConstraint {
            normal: -nalgebra::Vector2::new(1.0, 1.0).normalize(),
            bound: -0.1,
        },
    ];
    let nominal = nalgebra::Vector2::new(0.5, 0.5);
    bencher.bench(|| barrier_filter(black_box(nominal), black_box(&corner)).unwrap());
}

/// One robot's ORCA velocity among 10 posts (16-gons) and one other robot.
#[divan::bench]
fn orca_velocity_ten_posts(bencher: Bencher) {
    use clusterspace::math::{
        OrcaAgent, OrcaParams, PlacedShape, Shape, orca_polygon, orca_velocity,
    };
    let posts: Vec<_> = (0..10)
        .map(|k| {
            orca_polygon(&PlacedShape {
                shape: Shape::Circle { radius_m: 0.05 },
                position_m: Point2::new(0.6 + 0.1 * k as f64, -0.5 + 0.3 * (k % 4) as f64),
                rotation_rad: 0.0,
            })
        })
        .collect();
    let me = OrcaAgent {
        position_m: Point2::origin(),
        velocity_m_s: nalgebra::Vector2::new(0.1, 0.0),
        radius_m: 0.15,
        responsibility: 1.0,
    };
    let other = OrcaAgent {
        position_m: Point2::new(0.0, 0.6),
        ..me
    };
    let preferred = nalgebra::Vector2::new(0.1, 0.0);
    bencher.bench(|| {
        orca_velocity(
            &OrcaParams::DEFAULT,
            black_box(&me),
            black_box(&[other]),
            black_box(&posts),
            preferred,
            0.5,
            0.25,
        )
        .unwrap()
    });
}

/// A pose filter after 10 s of odometry at 10 Hz with a fix every second.
fn running_filter() -> PoseFilter {
    let mut filter =
        PoseFilter::from_measurements(EkfParams::DEFAULT, 0.0, [0.0, 0.0], 0.5, 0.0, 0.05);
    for k in 1..=100 {
        let t = 0.1 * f64::from(k);
        filter.predict(t, step());
        if k % 10 == 0 {
            filter.update(fix(t - 0.3));
        }
    }
    filter
}

fn step() -> BodyDisplacement {
    BodyDisplacement {
        forward_m: 0.017,
        lateral_m: 0.0,
        yaw_rad: 0.002,
    }
}

fn fix(time_s: f64) -> TimedObservation {
    TimedObservation {
        time_s,
        observation: PoseObservation::Position {
            position_m: [1.7, 0.1],
            sigma_m: 0.5,
        },
    }
}

#[divan::bench]
fn pose_filter_odometry_step(bencher: Bencher) {
    let filter = running_filter();
    bencher
        .with_inputs(|| filter.clone())
        .bench_local_refs(|f| f.predict(black_box(10.1), black_box(step())));
}

#[divan::bench]
fn pose_filter_compass_reading_now(bencher: Bencher) {
    let filter = running_filter();
    let reading = TimedObservation {
        time_s: 10.0,
        observation: PoseObservation::Heading {
            heading_rad: 0.05,
            sigma_rad: 0.0445,
        },
    };
    bencher
        .with_inputs(|| filter.clone())
        .bench_local_refs(|f| f.update(black_box(reading)));
}

#[divan::bench]
fn pose_filter_gps_fix_0_325_s_late(bencher: Bencher) {
    let filter = running_filter();
    bencher
        .with_inputs(|| filter.clone())
        .bench_local_refs(|f| f.update(black_box(fix(10.0 - 0.325))));
}

/// A field of 20 posts (5 to 12 cm, at least 0.9 m apart) in a 10 m x 6 m room that a pair
/// 0.5 m apart crosses from (1, 3) to (9, 3), the planner at its defaults with a 12 cm
/// margin: the request's parts.
struct PlannedField {
    posts: Vec<clusterspace::math::PlacedShape>,
    start: ClusterVector,
    goal: ClusterVector,
    params: clusterspace::math::PlannerParams,
}

impl PlannedField {
    fn new() -> Self {
        use clusterspace::math::{NoiseStream, PlacedShape, Shape};
        let mut stream = NoiseStream::new(1, "planner-bench", 0);
        let mut posts: Vec<PlacedShape> = Vec::new();
        while posts.len() < 20 {
            let at = Point2::new(stream.uniform_in(2.0, 8.0), stream.uniform_in(0.3, 5.7));
            let radius_m = stream.uniform_in(0.05, 0.12);
            if posts
                .iter()
                .all(|p| (p.position_m - at).norm() > 0.9 + 0.24)
            {
                posts.push(PlacedShape {
                    shape: Shape::Circle { radius_m },
                    position_m: at,
                    rotation_rad: 0.0,
                });
            }
        }
        let pair = |xc: f64| -> ClusterVector {
            ClusterSpacePose {
                xc,
                yc: 3.0,
                d: 0.25,
                ..Default::default()
            }
            .into()
        };
        Self {
            posts,
            start: pair(1.0),
            goal: pair(9.0),
            params: clusterspace::math::PlannerParams {
                margin_m: 0.12,
                ..Default::default()
            },
        }
    }

    fn request<'a>(
        &'a self,
        posts: &'a [clusterspace::math::PlacedShape],
    ) -> clusterspace::math::PlanRequest<'a> {
        clusterspace::math::PlanRequest {
            kind: &ClusterKind::Pair,
            start: &self.start,
            goal: &self.goal,
            obstacles: posts,
            map: None,
            robot_radii_m: &[0.15, 0.15],
            bounds_m: Some((Point2::new(0.0, 0.0), Point2::new(10.0, 6.0))),
        }
    }
}

/// `search` repaired, or a plan made from nothing, after `new_post` joined `now`'s
/// obstacles.
fn plan_or_repair(
    bencher: Bencher,
    how: &str,
    search: &clusterspace::math::PathSearch,
    now: &clusterspace::math::PlanRequest,
    params: &clusterspace::math::PlannerParams,
    new_post: &clusterspace::math::PlacedShape,
) {
    match how {
        "full" => {
            bencher.bench_local(|| clusterspace::math::plan_cluster_path(now, params).unwrap())
        }
        _ => bencher
            .with_inputs(|| search.clone())
            .bench_local_values(|mut search| {
                search.block(now, std::slice::from_ref(new_post));
                search.plan(now).unwrap()
            }),
    }
}

/// A post of 10 cm at `at`.
fn post_at(at: Point2<f64>) -> clusterspace::math::PlacedShape {
    clusterspace::math::PlacedShape {
        shape: clusterspace::math::Shape::Circle { radius_m: 0.1 },
        position_m: at,
        rotation_rad: 0.0,
    }
}

/// After the first plan through the field (a nearly straight path, which the first
/// search found expanding few states), a post appears on the path 1.2 m ahead of the
/// cluster: `full` plans from nothing through the grown field, `repair` repairs the kept
/// search, splicing a detour onto the rest of the path (D* Lite alone would search the
/// detour's band back to the goal as a new plan does).
#[divan::bench(args = ["full", "repair"], sample_count = 20)]
fn plan_after_a_new_post_on_a_straight_path(bencher: Bencher, how: &str) {
    use clusterspace::math::{PathSearch, PlacedShape};
    let field = PlannedField::new();
    let request = field.request(&field.posts);
    let mut search = PathSearch::new(&request, &field.params).unwrap();
    let first = search.plan(&request).unwrap();
    let ahead = (first.poses[1].centroid() - first.poses[0].centroid()).normalize();
    let new_post = post_at(first.poses[0].centroid() + ahead * 1.2);
    let grown: Vec<PlacedShape> = field.posts.iter().chain([&new_post]).cloned().collect();
    let now = field.request(&grown);
    plan_or_repair(bencher, how, &search, &now, &field.params, &new_post);
}

/// A fence of posts across the room with one gap far off the straight line, which the
/// first search explored widely to find; then a post appears just ahead of the cluster:
/// the repair reuses the costs it had.
#[divan::bench(args = ["full", "repair"], sample_count = 20)]
fn plan_after_a_new_post_behind_a_fence(bencher: Bencher, how: &str) {
    use clusterspace::math::{PathSearch, PlacedShape};
    let field = PlannedField::new();
    let fence: Vec<PlacedShape> = (0..15)
        .map(|k| -0.5 + 0.5 * f64::from(k))
        .filter(|y| (y - 5.5).abs() > 0.6)
        .map(|y| post_at(Point2::new(6.0, y)))
        .collect();
    let request = field.request(&fence);
    let mut search = PathSearch::new(&request, &field.params).unwrap();
    let first = search.plan(&request).unwrap();
    let ahead = (first.poses[1].centroid() - first.poses[0].centroid()).normalize();
    let new_post = post_at(first.poses[0].centroid() + ahead * 1.2);
    let grown: Vec<PlacedShape> = fence.iter().chain([&new_post]).cloned().collect();
    let now = field.request(&grown);
    plan_or_repair(bencher, how, &search, &now, &field.params, &new_post);
}
