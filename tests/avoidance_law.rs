//! Tests for the avoidance law, eqs. (3) to (5), against the worked example of
//! docs/conventions.md, the law's symmetries, and the unit-free normalised angular term.

use clusterspace::math::{
    AngularLaw, AvoidanceParams, MathError, ObstaclePoint, RobotObstacles, cluster_repulsion,
    robot_repulsion,
};
use nalgebra::{Point2, Vector2};

const K: f64 = 0.7;

/// Eq. (5) as printed, computed in metres.
const MOMENT: AngularLaw = AngularLaw::PaperMoment { gain_per_m2: 1.0 };

/// Robots abreast at (1, 0) and (-1, 0), centroid at the origin, both seeing `obstacles`.
fn abreast(obstacles: &[ObstaclePoint]) -> [RobotObstacles<'_>; 2] {
    [1.0, -1.0].map(|x| RobotObstacles {
        position: Point2::new(x, 0.0),
        obstacles,
    })
}

/// The worked example of docs/conventions.md: p1 = (1, 0), p2 = (-1, 0), one obstacle at
/// (1, 1), under angular law `law`.
fn worked_example(r: f64, law: AngularLaw) -> clusterspace::math::ClusterRepulsion {
    let obstacle = [ObstaclePoint::new(1.0, 1.0)];
    let robots = abreast(&obstacle);
    cluster_repulsion(
        &AvoidanceParams::paper(K, r, law),
        Point2::origin(),
        &robots,
    )
    .unwrap()
}

fn assert_close(got: f64, want: f64, what: &str) {
    assert!(
        (got - want).abs() < 1e-12,
        "{what}: got {got}, want {want} (diff {:e})",
        got - want
    );
}

#[test]
fn worked_example_pins_the_sign_for_r_1_and_r_2_under_both_angular_laws() {
    // The arms are 1 m, so the normalised law with k_w = 1 and the moment law in metres
    // give the same numbers.
    for (r, law) in [1.0, 2.0]
        .into_iter()
        .flat_map(|r| [(r, MOMENT), (r, AngularLaw::NORMALISED)])
    {
        let out = worked_example(r, law);
        let scale = K / 5f64.powf(r / 2.0);
        let v1 = out.robot_repulsion_m_s[0];
        let v2 = out.robot_repulsion_m_s[1];
        assert_close(v1.x, 0.0, "V1.x");
        assert_close(v1.y, -K, "V1.y");
        assert_close(v2.x, -2.0 * scale, "V2.x");
        assert_close(v2.y, -scale, "V2.y");
        assert_close(out.translation_m_s.x, -2.0 * scale, "translation x");
        assert_close(out.translation_m_s.y, -K - scale, "translation y");
        let want = K * (1.0 - 5f64.powf(-r / 2.0));
        assert_close(out.theta_c_rate_rad_s, want, "theta_c rate");
        assert!(
            out.theta_c_rate_rad_s > 0.0,
            "{law:?}: the blocked robot 1 must swing back: theta_c grows (clockwise)"
        );
        let c_dot = out.to_cluster_vector(&clusterspace::math::ClusterKind::Pair);
        assert_eq!(
            (c_dot[0], c_dot[1], c_dot[3]),
            (
                out.translation_m_s.x,
                out.translation_m_s.y,
                out.theta_c_rate_rad_s
            )
        );
        assert_eq!((c_dot[2], c_dot[4], c_dot[5]), (0.0, 0.0, 0.0));
    }
}

#[test]
fn r_1_magnitude_is_independent_of_distance_and_r_2_is_k_over_distance() {
    for distance in [0.05, 0.3, 1.0, 4.0, 25.0] {
        let obstacle = [ObstaclePoint::new(distance * 0.6, -distance * 0.8)];
        let v1 = robot_repulsion(
            &AvoidanceParams::paper(K, 1.0, AngularLaw::Off),
            Point2::origin(),
            &obstacle,
        )
        .unwrap();
        assert_close(v1.norm(), K, "r = 1 magnitude");
        let v2 = robot_repulsion(
            &AvoidanceParams::paper(K, 2.0, AngularLaw::Off),
            Point2::origin(),
            &obstacle,
        )
        .unwrap();
        assert_close(v2.norm(), K / distance, "r = 2 magnitude");
        // Both point away from the obstacle.
        assert!(v2.dot(&obstacle[0].position.coords) < 0.0);
    }
}

#[test]
fn per_obstacle_gain_overrides_the_default() {
    let obstacles = [
        ObstaclePoint {
            position: Point2::new(2.0, 0.0),
            gain: Some(3.0),
        },
        ObstaclePoint::new(0.0, 2.0),
    ];
    let v = robot_repulsion(
        &AvoidanceParams::paper(K, 1.0, AngularLaw::Off),
        Point2::origin(),
        &obstacles,
    )
    .unwrap();
    assert_close(v.x, -3.0, "own gain");
    assert_close(v.y, -K, "default gain");
}

#[test]
fn detection_radius_zeroes_far_obstacles() {
    let mut params = AvoidanceParams::paper(K, 2.0, MOMENT);
    params.detection_radius_m = Some(1.5);
    let near_and_far = [ObstaclePoint::new(1.0, 0.0), ObstaclePoint::new(0.0, 1.6)];
    let v = robot_repulsion(&params, Point2::origin(), &near_and_far).unwrap();
    assert_close(v.x, -K, "near obstacle");
    assert_close(v.y, 0.0, "far obstacle ignored");
    let far_only = [ObstaclePoint::new(0.0, 1.6)];
    let robots = [RobotObstacles {
        position: Point2::origin(),
        obstacles: &far_only,
    }];
    let out = cluster_repulsion(&params, Point2::new(0.5, 0.0), &robots).unwrap();
    assert_eq!(out.translation_m_s, Vector2::zeros());
    assert_eq!(out.theta_c_rate_rad_s, 0.0);
}

#[test]
fn speed_cap_limits_each_robots_net_repulsion() {
    let mut params = AvoidanceParams::paper(1.0, 2.0, AngularLaw::Off);
    params.max_speed_m_s = Some(0.5);
    let close = [ObstaclePoint::new(0.1, 0.0)];
    let v = robot_repulsion(&params, Point2::origin(), &close).unwrap();
    assert_close(v.norm(), 0.5, "capped speed");
    assert!(v.x < 0.0, "cap keeps the direction");
}

#[test]
fn coincident_and_very_close_points_stay_finite() {
    let params = AvoidanceParams::paper(1.0, 3.0, MOMENT);
    let points = [ObstaclePoint::new(0.0, 0.0), ObstaclePoint::new(1e-9, 0.0)];
    let v = robot_repulsion(&params, Point2::origin(), &points).unwrap();
    assert!(v.iter().all(|c| c.is_finite()), "{v:?}");
    // The coincident point has no direction; the other is guarded at min_distance_m.
    let want = -1.0 / params.min_distance_m.powi(2);
    assert!(
        (v.x / want - 1.0).abs() < 1e-12,
        "guarded magnitude {} vs {want}",
        v.x
    );
}

#[test]
fn obstacle_on_the_axis_of_symmetry_ahead_gives_no_rotation() {
    // Robots abreast at (+-1, 0); the perpendicular bisector is the y axis.
    for r in [1.0, 2.0, 2.5] {
        let obstacle = [ObstaclePoint::new(0.0, 3.0)];
        let robots = abreast(&obstacle);
        let out = cluster_repulsion(
            &AvoidanceParams::paper(K, r, MOMENT),
            Point2::origin(),
            &robots,
        )
        .unwrap();
        assert!(out.theta_c_rate_rad_s.abs() < 1e-15, "r = {r}: {out:?}");
        assert!(out.translation_m_s.x.abs() < 1e-15);
        assert!(
            out.translation_m_s.y < 0.0,
            "pushed back, away from the obstacle"
        );
    }
}

#[test]
fn mirrored_scene_gives_mirrored_output() {
    let robots_xy = [(0.3, 1.1), (-0.9, -0.4)];
    let obstacles_xy = [(1.2, 2.0), (-0.5, 1.7), (2.2, -0.3)];
    let centroid = (-0.3, 0.35);
    let run = |mirror: f64| {
        let obstacles: Vec<ObstaclePoint> = obstacles_xy
            .iter()
            .map(|&(x, y)| ObstaclePoint::new(mirror * x, y))
            .collect();
        let robots: Vec<RobotObstacles> = robots_xy
            .iter()
            .map(|&(x, y)| RobotObstacles {
                position: Point2::new(mirror * x, y),
                obstacles: &obstacles,
            })
            .collect();
        cluster_repulsion(
            &AvoidanceParams::paper(K, 2.0, MOMENT),
            Point2::new(mirror * centroid.0, centroid.1),
            &robots,
        )
        .unwrap()
    };
    let (plain, mirrored) = (run(1.0), run(-1.0));
    assert_close(
        mirrored.translation_m_s.x,
        -plain.translation_m_s.x,
        "x flips",
    );
    assert_close(
        mirrored.translation_m_s.y,
        plain.translation_m_s.y,
        "y stays",
    );
    assert_close(
        mirrored.theta_c_rate_rad_s,
        -plain.theta_c_rate_rad_s,
        "rotation flips",
    );
    assert!(
        plain.theta_c_rate_rad_s.abs() > 1e-3,
        "asymmetric scene must rotate"
    );
}

#[test]
fn angular_term_off_gives_no_rotation() {
    let obstacle = [ObstaclePoint::new(1.0, 1.0)];
    let robots = [RobotObstacles {
        position: Point2::new(1.0, 0.0),
        obstacles: &obstacle,
    }];
    let out = cluster_repulsion(
        &AvoidanceParams::paper(K, 1.0, AngularLaw::Off),
        Point2::origin(),
        &robots,
    )
    .unwrap();
    assert_eq!(out.theta_c_rate_rad_s, 0.0);
    assert_close(out.translation_m_s.y, -K, "translation still applies");
}

#[test]
fn exponent_below_one_is_an_error() {
    let robots = [RobotObstacles {
        position: Point2::origin(),
        obstacles: &[],
    }];
    let err = cluster_repulsion(
        &AvoidanceParams::paper(K, 0.5, MOMENT),
        Point2::origin(),
        &robots,
    )
    .unwrap_err();
    assert_eq!(err, MathError::ExponentBelowOne { r: 0.5 });
    assert!(err.to_string().contains("r = 0.5 must be >= 1"), "{err}");
}

#[test]
fn nan_and_bad_parameters_are_errors_not_panics() {
    let params = AvoidanceParams::paper(K, 2.0, MOMENT);
    let nan_point = [ObstaclePoint::new(f64::NAN, 0.0)];
    let err = robot_repulsion(&params, Point2::origin(), &nan_point).unwrap_err();
    assert!(err.to_string().contains("obstacle point"), "{err}");
    let err = robot_repulsion(&params, Point2::new(0.0, f64::INFINITY), &[]).unwrap_err();
    assert!(err.to_string().contains("robot position"), "{err}");
    let robots = [RobotObstacles {
        position: Point2::origin(),
        obstacles: &[],
    }];
    let err = cluster_repulsion(&params, Point2::new(f64::NAN, 0.0), &robots).unwrap_err();
    assert!(err.to_string().contains("centroid"), "{err}");
    let mut bad = params;
    bad.exponent = f64::NAN;
    assert!(cluster_repulsion(&bad, Point2::origin(), &robots).is_err());
    let mut bad = params;
    bad.detection_radius_m = Some(-1.0);
    let err = cluster_repulsion(&bad, Point2::origin(), &robots).unwrap_err();
    assert!(err.to_string().contains("detection radius"), "{err}");
    let mut bad = params;
    bad.gain = -2.0;
    assert!(bad.validate().is_err());
    let negative_own_gain = [ObstaclePoint {
        position: Point2::new(1.0, 0.0),
        gain: Some(-1.0),
    }];
    assert!(robot_repulsion(&params, Point2::origin(), &negative_own_gain).is_err());
}

#[test]
fn the_moment_gain_scales_only_the_rotation() {
    let plain = worked_example(2.0, MOMENT);
    let obstacle = [ObstaclePoint::new(1.0, 1.0)];
    let inches = AngularLaw::PaperMoment {
        gain_per_m2: 1.0 / (0.0254 * 0.0254),
    };
    let params = AvoidanceParams::paper(K, 2.0, inches);
    let scaled = cluster_repulsion(&params, Point2::origin(), &abreast(&obstacle)).unwrap();
    assert_eq!(scaled.translation_m_s, plain.translation_m_s);
    assert_close(
        scaled.theta_c_rate_rad_s * 0.0254 * 0.0254,
        plain.theta_c_rate_rad_s,
        "K_w scales the rotation",
    );
}

/// A lopsided two-robot case, every length multiplied by `scale`, K by `scale^r` so that
/// every repulsive speed is multiplied by `scale` too.
fn scaled_case(scale: f64, r: f64, law: AngularLaw) -> clusterspace::math::ClusterRepulsion {
    let robots_xy = [(0.45, 1.3), (-0.2, 0.7)];
    let obstacles_xy = [(0.9, 1.5), (0.1, 2.4), (-0.6, 0.2)];
    let obstacles: Vec<ObstaclePoint> = obstacles_xy
        .iter()
        .map(|&(x, y)| ObstaclePoint::new(scale * x, scale * y))
        .collect();
    let robots: Vec<RobotObstacles> = robots_xy
        .iter()
        .map(|&(x, y)| RobotObstacles {
            position: Point2::new(scale * x, scale * y),
            obstacles: &obstacles,
        })
        .collect();
    let centroid = Point2::new(scale * 0.125, scale * 1.0);
    let params = AvoidanceParams::paper(0.05 * scale.powf(r), r, law);
    cluster_repulsion(&params, centroid, &robots).unwrap()
}

#[test]
fn the_normalised_angular_term_is_the_same_at_any_length_scale() {
    for r in [1.0, 2.0, 2.5] {
        let base = scaled_case(1.0, r, AngularLaw::NORMALISED);
        assert!(
            base.theta_c_rate_rad_s.abs() > 1e-3,
            "the case turns: {base:?}"
        );
        for scale in [0.0254, 0.3, 12.0, 1000.0] {
            let scaled = scaled_case(scale, r, AngularLaw::NORMALISED);
            let relative = scaled.theta_c_rate_rad_s / base.theta_c_rate_rad_s - 1.0;
            assert!(
                relative.abs() < 1e-9,
                "r = {r}, scale {scale}: theta_c rate {} vs {} at scale 1",
                scaled.theta_c_rate_rad_s,
                base.theta_c_rate_rad_s
            );
            let speed_ratio = scaled.translation_m_s.norm() / base.translation_m_s.norm();
            assert!(
                (speed_ratio / scale - 1.0).abs() < 1e-9,
                "speeds scale with lengths"
            );
        }
        // The printed moment law is not: its rate grows with the square of the scale.
        let moment_small = scaled_case(0.0254, r, MOMENT).theta_c_rate_rad_s;
        let moment_base = scaled_case(1.0, r, MOMENT).theta_c_rate_rad_s;
        assert!(
            (moment_small / moment_base / (0.0254 * 0.0254) - 1.0).abs() < 1e-9,
            "the moment law scales as length squared: {moment_small} vs {moment_base}"
        );
    }
}

#[test]
fn for_two_robots_the_laws_agree_when_k_w_is_capital_k_w_times_d_squared() {
    // Both arms are d in a two-robot cluster.
    let d = 0.18415;
    let obstacle = [ObstaclePoint::new(0.3, 0.25)];
    let robots = [d, -d].map(|y| RobotObstacles {
        position: Point2::new(0.0, y),
        obstacles: &obstacle,
    });
    let rate = |law| {
        cluster_repulsion(
            &AvoidanceParams::paper(0.002, 2.0, law),
            Point2::origin(),
            &robots,
        )
        .unwrap()
        .theta_c_rate_rad_s
    };
    let capital_k_w = 1550.0;
    let normalised = rate(AngularLaw::Normalised {
        gain: capital_k_w * d * d,
    });
    let moment = rate(AngularLaw::PaperMoment {
        gain_per_m2: capital_k_w,
    });
    assert!(moment.abs() > 1e-3, "{moment}");
    assert!(
        (normalised / moment - 1.0).abs() < 1e-12,
        "{normalised} vs {moment}"
    );
}

#[test]
fn a_robot_on_the_centroid_has_no_arm_under_the_normalised_law() {
    let obstacle = [ObstaclePoint::new(0.5, 0.5)];
    let robots = [RobotObstacles {
        position: Point2::origin(),
        obstacles: &obstacle,
    }];
    let out = cluster_repulsion(
        &AvoidanceParams::paper(K, 2.0, AngularLaw::NORMALISED),
        Point2::origin(),
        &robots,
    )
    .unwrap();
    assert_eq!(out.theta_c_rate_rad_s, 0.0);
    assert!(out.translation_m_s.norm() > 0.0);
}

#[test]
fn negative_angular_gains_are_errors() {
    for law in [
        AngularLaw::Normalised { gain: -1.0 },
        AngularLaw::PaperMoment {
            gain_per_m2: f64::NAN,
        },
    ] {
        let err = AvoidanceParams::paper(K, 2.0, law).validate().unwrap_err();
        assert!(err.to_string().contains("angular gain"), "{err}");
    }
}

#[test]
fn every_parameter_out_of_range_is_reported_at_its_field_and_validate_gives_the_first() {
    use clusterspace::math::{
        BarrierParams, EscapeField, EscapeMotion, EscapeParams, OrcaParams, ParamError,
    };
    let fields = |errors: Vec<ParamError>| -> Vec<String> {
        errors.iter().map(|e| e.field.join(".")).collect()
    };
    let params = AvoidanceParams {
        gain: -1.0,
        exponent: 0.5,
        angular: AngularLaw::Normalised { gain: f64::NAN },
        detection_radius_m: Some(0.0),
        max_speed_m_s: Some(-1.0),
        min_distance_m: 0.0,
    };
    assert_eq!(
        fields(params.check()),
        [
            "gain",
            "exponent",
            "angular.gain",
            "detection_radius_m",
            "max_speed_m_s",
            "min_distance_m"
        ]
    );
    assert_eq!(params.validate(), Err(params.check()[0].error.clone()));
    assert!(AvoidanceParams::paper(K, 2.0, MOMENT).check().is_empty());
    let escape = EscapeParams {
        field: EscapeField::Dither {
            gain: 0.0,
            period_s: -2.0,
        },
        motion: EscapeMotion::Translate,
        window_s: 0.0,
        stall_fraction: 1.5,
    };
    assert_eq!(
        fields(escape.check()),
        ["field.gain", "field.period_s", "window_s", "stall_fraction"]
    );
    assert!(
        escape.check()[3]
            .fix
            .contains("share of the commanded progress")
    );
    let orca = OrcaParams {
        margin_m: -0.01,
        ..OrcaParams::DEFAULT
    };
    assert_eq!(fields(orca.check()), ["margin_m"]);
    let barrier = BarrierParams {
        min_distance_m: f64::INFINITY,
        rate_per_s: 0.0,
    };
    assert_eq!(fields(barrier.check()), ["min_distance_m", "rate_per_s"]);
    assert!(
        barrier
            .validate()
            .unwrap_err()
            .to_string()
            .contains("d_min")
    );
}
