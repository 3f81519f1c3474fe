//! Tests that bad scenes never run and that every error names the file, line and column
//! and the field at fault.
#![cfg(feature = "sim")]

mod common;

use clusterspace::scene::{SceneErrors, parse_scene};

/// The small valid scene the error tests edit.
const GOOD: &str = common::SMALL_SCENE;

/// The 1-based line of the first line of `source` containing `needle`.
fn line_of(source: &str, needle: &str) -> usize {
    source
        .lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("{needle:?} not in the scene"))
        + 1
}

/// Parses `GOOD` with `from` replaced by `to`, expecting errors.
fn errors_with(from: &str, to: &str) -> (String, SceneErrors) {
    assert!(GOOD.contains(from), "{from:?} is not in the good scene");
    let source = GOOD.replace(from, to);
    let errors = parse_scene(&source, "scenes/bad.ron").expect_err("the scene must be refused");
    (source, errors)
}

/// Asserts the first error is at `line` in scenes/bad.ron and mentions every needle.
fn assert_error(errors: &SceneErrors, line: usize, needles: &[&str]) {
    let first = &errors.0[0];
    let text = errors.to_string();
    assert_eq!(first.file, "scenes/bad.ron");
    assert_eq!(first.line, line, "wrong line in: {text}");
    assert!(first.column >= 1);
    assert!(
        text.starts_with(&format!("error: scenes/bad.ron:{line}:")),
        "message must start with file:line:column: {text}"
    );
    for needle in needles {
        assert!(text.contains(needle), "{needle:?} missing from: {text}");
    }
}

#[test]
fn the_good_scene_is_accepted() {
    parse_scene(GOOD, "good.ron").unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn a_typo_in_a_field_name_names_its_line() {
    let (source, errors) = errors_with("duration_s: 5.0", "duraton_s: 5.0");
    assert_error(&errors, line_of(&source, "duraton_s"), &["duraton_s"]);
}

#[test]
fn an_unknown_field_names_its_line_and_what_is_allowed() {
    let (source, errors) = errors_with(
        r#"(name: "b", chassis"#,
        r#"(name: "b", colour: "red", chassis"#,
    );
    assert_error(&errors, line_of(&source, "colour"), &["colour", "chassis"]);
}

#[test]
fn a_robot_inside_an_obstacle_names_the_robots_line() {
    let (source, errors) = errors_with("pose: (x: 2.0, y: 4.0)", "pose: (x: 5.0, y: 4.6)");
    assert_error(
        &errors,
        line_of(&source, "y: 4.6"),
        &["robots[1].pose", "inside obstacles[0]", "help:"],
    );
}

#[test]
fn robots_inside_each_other_are_refused() {
    let (source, errors) = errors_with("pose: (x: 2.0, y: 4.0)", "pose: (x: 2.1, y: 5.8)");
    assert_error(&errors, line_of(&source, "y: 5.8"), &["inside robot \"a\""]);
}

#[test]
fn an_exponent_below_one_names_the_avoidance_line() {
    let (source, errors) = errors_with("exponent: 2.0", "exponent: 0.5");
    assert_error(
        &errors,
        line_of(&source, "exponent: 0.5"),
        &["clusters[0].avoidance.exponent", "r = 0.5", ">= 1"],
    );
}

#[test]
fn a_non_positive_rate_is_refused() {
    let (source, errors) = errors_with("rate_hz: 2.0", "rate_hz: 0.0");
    assert_error(
        &errors,
        line_of(&source, "rate_hz: 0.0"),
        &["clusters[0].controller.rate_hz", "> 0"],
    );
}

#[test]
fn a_cluster_naming_a_missing_robot_is_refused() {
    let (source, errors) = errors_with(r#"robots: ["a", "b"]"#, r#"robots: ["a", "c"]"#);
    assert_error(
        &errors,
        line_of(&source, r#"["a", "c"]"#),
        &["clusters[0].robots[1]", "\"c\""],
    );
    let (_, errors) = errors_with(r#"robots: ["a", "b"]"#, r#"robots: ["a", "a"]"#);
    assert!(errors.to_string().contains("twice"), "{errors}");
}

#[test]
fn a_cluster_of_three_robots_is_refused() {
    let (source, errors) = errors_with(r#"robots: ["a", "b"]"#, r#"robots: ["a", "b", "a"]"#);
    assert_error(
        &errors,
        line_of(&source, r#"["a", "b", "a"]"#),
        &["clusters[0].robots", "3 robots", "two robots"],
    );
}

#[test]
fn a_clusters_robot_with_a_path_of_its_own_is_refused() {
    let (source, errors) = errors_with(
        r#"(name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0)),"#,
        r#"(name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0), path: (waypoints: [(3.0, 4.0)], speed_m_s: 0.1)),"#,
    );
    assert_error(
        &errors,
        line_of(&source, r#"["a", "b"]"#),
        &["clusters[0].robots[1]", "path of its own"],
    );
    let (source, errors) = errors_with(
        r#"(name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0)),"#,
        r#"(name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0)),
        (name: "c", chassis: "omnibot", pose: (x: 8.0, y: 8.0), path: (waypoints: [(30.0, 4.0)], speed_m_s: 0.0)),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "30.0"),
        &["robots[2].path", "not inside the world"],
    );
    assert!(
        errors.to_string().contains("robots[2].path.speed_m_s"),
        "{errors}"
    );
}

#[test]
fn a_robot_in_two_clusters_is_refused() {
    let second = r#"    )],
)"#;
    let (source, errors) = errors_with(
        second,
        r#"    ), (
        robots: ["b", "a"],
        mission: Pilot,
        controller: (rate_hz: 2.0, gains: (d: 0.5)),
    )],
)"#,
    );
    assert_error(
        &errors,
        line_of(&source, r#"["b", "a"]"#),
        &["clusters[1].robots[0]", "already in another cluster"],
    );
}

#[test]
fn the_one_cluster_form_of_earlier_files_is_refused_with_how_to_move_it() {
    let old = GOOD.replace(
        r#"    clusters: [(
        robots: ["a", "b"],
        mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),
        controller: (rate_hz: 2.0, gains: (d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.01, exponent: 2.0),
    )],"#,
        r#"    cluster: (
        robots: ("a", "b"),
        mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),
    ),
    controller: (rate_hz: 2.0, gains: (d: 0.5, theta_c: 0.5)),
    avoidance: (gain: 0.01, exponent: 2.0),
    clusters: [],"#,
    );
    let errors = parse_scene(&old, "scenes/bad.ron").unwrap_err();
    assert_error(
        &errors,
        line_of(&old, "cluster: ("),
        &["`cluster` at the top level", "clusters: [(robots:"],
    );
    let text = errors.to_string();
    assert!(
        text.contains("controller") && text.contains("avoidance"),
        "{text}"
    );
}

#[test]
fn a_waypoint_outside_the_world_names_its_line() {
    let (source, errors) = errors_with("(xc: 8.0, yc: 5.0", "(xc: 12.0, yc: 5.0");
    assert_error(
        &errors,
        line_of(&source, "xc: 12.0"),
        &["clusters[0].mission.waypoints[0]", "outside the world"],
    );
}

#[test]
fn an_unknown_preset_lists_the_known_ones() {
    let (source, errors) = errors_with(
        r#"chassis: "omnibot", pose: (x: 2.0, y: 6.0)"#,
        r#"chassis: "tank", pose: (x: 2.0, y: 6.0)"#,
    );
    assert_error(
        &errors,
        line_of(&source, "tank"),
        &["tank", "amigobot", "omnibot"],
    );
}

#[test]
fn several_problems_are_all_reported() {
    let source = GOOD
        .replace("exponent: 2.0", "exponent: 0.5")
        .replace("rate_hz: 2.0", "rate_hz: -1.0");
    let errors = parse_scene(&source, "scenes/bad.ron").unwrap_err();
    assert_eq!(errors.0.len(), 2, "{errors}");
}

#[test]
fn the_example_in_scenes_readme_is_valid_and_meets_its_expectations() {
    let readme = include_str!("../scenes/README.md");
    let example = readme
        .split("```ron\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("scenes/README.md has a ron example");
    let scene = parse_scene(example, "scenes/README.md example").unwrap_or_else(|e| panic!("{e}"));
    let outcome = clusterspace::runner::run_scene(&scene, |_| {});
    assert!(outcome.report.passed(), "{:?}", outcome.report.expectations);
}

#[test]
fn a_run_longer_than_a_million_seconds_is_refused() {
    let (source, errors) = errors_with("duration_s: 5.0,", "duration_s: 1e12,");
    assert_error(
        &errors,
        line_of(&source, "duration_s"),
        &["duration_s", "longer than a run may be", "at most 1e6 s"],
    );
}

#[test]
fn a_physics_rate_above_ten_kilohertz_is_refused() {
    let (source, errors) =
        errors_with("duration_s: 5.0,", "duration_s: 5.0, physics_rate_hz: 1e7,");
    assert_error(
        &errors,
        line_of(&source, "physics_rate_hz"),
        &[
            "physics_rate_hz",
            "faster than the physics may tick",
            "at most 10000 Hz",
        ],
    );
}

/// Parses `GOOD` with `faults` as its faults' list, expecting errors.
fn fault_errors(faults: &str) -> (String, SceneErrors) {
    errors_with(
        "    )],\n)",
        &format!("    )],\n    faults: [\n{faults}\n    ],\n)"),
    )
}

#[test]
fn a_fault_on_a_missing_robot_or_wheel_is_refused_at_its_line() {
    let (source, errors) =
        fault_errors(r#"        (kind: DeadWheel(robot: "c", wheel: 0), from_s: 1.0),"#);
    assert_error(
        &errors,
        line_of(&source, "DeadWheel"),
        &[
            "faults[0].kind.robot",
            r#"no robot is called "c""#,
            r#"["a", "b"]"#,
        ],
    );
    let (source, errors) = fault_errors(
        r#"        (kind: DeadWheel(robot: "a", wheel: 0), from_s: 1.0),
        (kind: WeakWheel(robot: "b", wheel: 7, torque_fraction: 0.5), from_s: 1.0),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "WeakWheel"),
        &["faults[1].kind.wheel", "there is no wheel 7", "from 0 to"],
    );
}

#[test]
fn a_torque_fraction_outside_zero_to_one_is_refused() {
    let (source, errors) = fault_errors(
        r#"        (kind: WeakWheel(robot: "a", wheel: 0, torque_fraction: 1.5), from_s: 1.0),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "torque_fraction"),
        &["torque_fraction", "1.5", "[0, 1]"],
    );
}

#[test]
fn a_fault_window_must_start_at_zero_or_later_and_end_after_it_starts() {
    let (source, errors) =
        fault_errors(r#"        (kind: DeadWheel(robot: "a", wheel: 0), from_s: -1.0),"#);
    assert_error(
        &errors,
        line_of(&source, "from_s"),
        &["faults[0].from_s", ">= 0"],
    );
    let (source, errors) = fault_errors(
        r#"        (kind: DeadWheel(robot: "a", wheel: 0), from_s: 3.0, until_s: 2.0),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "until_s"),
        &["faults[0].until_s", "not after it starts at 3 s"],
    );
}

#[test]
fn a_sensor_fault_on_a_sensor_the_robot_lacks_is_refused() {
    let (source, errors) =
        fault_errors(r#"        (kind: Blackout(sensor: Gps, robot: "a"), from_s: 1.0),"#);
    assert_error(
        &errors,
        line_of(&source, "Blackout"),
        &[
            "faults[0].kind.sensor",
            r#"robot "a" has no GPS"#,
            "sensing",
        ],
    );
    let (source, errors) = fault_errors(r#"        (kind: Frozen(sensor: Vision), from_s: 1.0),"#);
    assert_error(
        &errors,
        line_of(&source, "Frozen"),
        &["no robot of the scene has vision to fail"],
    );
}

#[test]
fn a_shove_that_would_launch_a_robot_or_has_an_end_is_refused() {
    let (source, errors) = fault_errors(
        r#"        (kind: Shove(robot: "a", impulse_n_s: (1e300, 0.0)), from_s: 1.0),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "Shove"),
        &["faults[0].kind.impulse_n_s", "a shove is a push", "50 m/s"],
    );
    let (source, errors) = fault_errors(
        r#"        (kind: Shove(robot: "a", impulse_n_s: (1.0, 0.0)), from_s: 1.0, until_s: 2.0),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "Shove"),
        &["faults[0].until_s", "instantaneous", "remove until_s"],
    );
}

#[test]
fn an_appearing_obstacle_outside_the_world_and_a_missing_cluster_are_refused() {
    let (source, errors) = fault_errors(
        r#"        (kind: Obstacle(obstacle: (shape: Circle(radius_m: 0.5), position: (9.8, 5.0))), from_s: 1.0),"#,
    );
    assert_error(
        &errors,
        line_of(&source, "Obstacle"),
        &["faults[0].kind.obstacle.position", "outside the world"],
    );
    let (source, errors) =
        fault_errors(r#"        (kind: LostController(cluster: "pair"), from_s: 1.0),"#);
    assert_error(
        &errors,
        line_of(&source, "LostController"),
        &[
            "faults[0].kind.cluster",
            r#"no cluster is called "pair""#,
            r#"["cluster"]"#,
        ],
    );
}

#[test]
fn an_escape_with_a_robot_level_method_is_refused_at_the_escape() {
    let (source, errors) = errors_with(
        "avoidance: (gain: 0.01, exponent: 2.0),",
        "avoidance: (gain: 0.01, exponent: 2.0),\n        method: RobotFields,\n        escape: (field: Vortex(gain: 1.0)),",
    );
    assert_error(
        &errors,
        line_of(&source, "escape: (field"),
        &["clusters[0].escape", "robot-level method", "ClusterLaw"],
    );
}

#[test]
fn an_earlier_files_avoidance_switch_method_and_escape_are_refused_with_how_to_move_them() {
    let (source, errors) = errors_with(
        "avoidance: (gain: 0.01, exponent: 2.0),",
        "avoidance: (enabled: true, gain: 0.01, exponent: 2.0),",
    );
    assert_error(
        &errors,
        line_of(&source, "enabled: true"),
        &["enabled", "drop `enabled: true`", "scenes/README.md"],
    );
    for moved in ["method: Orca()", "escape: (field: Vortex())"] {
        let (source, errors) = errors_with(
            "avoidance: (gain: 0.01, exponent: 2.0),",
            &format!("avoidance: (gain: 0.01, exponent: 2.0,\n            {moved}),"),
        );
        assert_error(
            &errors,
            line_of(&source, moved),
            &["inside `avoidance`", "beside `avoidance`"],
        );
    }
}

#[test]
fn an_escape_with_a_bad_window_or_fraction_is_refused() {
    let (source, errors) = errors_with(
        "avoidance: (gain: 0.01, exponent: 2.0),",
        "avoidance: (gain: 0.01, exponent: 2.0),\n        escape: (field: Dither(gain: 1.0), stall_fraction: 1.5),",
    );
    assert_error(
        &errors,
        line_of(&source, "stall_fraction: 1.5"),
        &["escape.stall_fraction", "[0, 1]"],
    );
}

#[test]
fn an_orca_horizon_or_a_safety_rate_that_is_not_positive_is_refused() {
    let (source, errors) = errors_with(
        "avoidance: (gain: 0.01, exponent: 2.0),",
        "avoidance: (gain: 0.01, exponent: 2.0),\n        method: Orca(time_horizon_s: 0.0),",
    );
    assert_error(
        &errors,
        line_of(&source, "time_horizon_s: 0.0"),
        &["clusters[0].method.time_horizon_s", "> 0"],
    );
    let (source, errors) = errors_with(
        "avoidance: (gain: 0.01, exponent: 2.0),",
        "avoidance: (gain: 0.01, exponent: 2.0),\n        safety: (rate_per_s: -1.0),",
    );
    assert_error(
        &errors,
        line_of(&source, "rate_per_s: -1.0"),
        &["clusters[0].safety.rate_per_s", "> 0"],
    );
}

#[test]
fn a_filter_over_ground_truth_poses_is_refused_with_the_sensing_to_choose() {
    let (source, errors) = errors_with(
        "exponent: 2.0),",
        "exponent: 2.0),\n        sensing: (estimator: Ekf()),",
    );
    assert_error(
        &errors,
        line_of(&source, "estimator: Ekf()"),
        &[
            "clusters[0].sensing.estimator",
            "GroundTruth",
            "GpsCompass or Vision",
        ],
    );
}

#[test]
fn an_impossible_filter_setting_names_its_field() {
    let (source, errors) = errors_with(
        "exponent: 2.0),",
        "exponent: 2.0),\n        sensing: (robots: Vision, estimator: Ekf(history_s: 0.0)),",
    );
    assert_error(
        &errors,
        line_of(&source, "history_s: 0.0"),
        &[
            "clusters[0].sensing.estimator.history_s",
            "filter history",
            "> 0",
        ],
    );
}

#[test]
fn encoders_without_counts_are_refused() {
    let (source, errors) = errors_with(
        "exponent: 2.0),",
        "exponent: 2.0),\n        sensing: (odometry: (counts_per_rev: 0)),",
    );
    assert_error(
        &errors,
        line_of(&source, "counts_per_rev: 0"),
        &["clusters[0].sensing.odometry.counts_per_rev", "at least 1"],
    );
}

#[test]
fn an_unwrapped_error_prints_its_located_messages_not_a_debug_dump() {
    let (_, errors) = errors_with("duration_s: 5.0", "duration_s: -5.0");
    let debug = format!("{errors:?}");
    assert_eq!(debug, errors.to_string());
    assert!(debug.starts_with("error: scenes/bad.ron:"), "{debug}");
    assert!(!debug.contains("SceneError {"), "{debug}");
    // A blueprint's errors, which `spawn_cluster(..).unwrap()` prints, the same way.
    let mut pair = clusterspace::scene::ClusterBlueprint::default();
    pair.controller.rate_hz = 0.0;
    let spec_errors = pair.check().expect_err("a zero rate is refused");
    let debug = format!("{spec_errors:?}");
    assert_eq!(debug, spec_errors.to_string());
    assert!(debug.contains("controller.rate_hz"), "{debug}");
}

#[test]
fn a_scene_is_loaded_from_a_string_path_and_a_missing_file_is_named() {
    let root = env!("CARGO_MANIFEST_DIR");
    let scene = clusterspace::scene::load_scene(format!("{root}/scenes/dense_posts.ron"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene.file.name, "dense_posts");
    let missing = clusterspace::scene::load_scene("scenes/no_such_scene.ron")
        .expect_err("a missing file is refused");
    let text = missing.to_string();
    assert!(
        text.contains("scenes/no_such_scene.ron") && text.contains("cannot read"),
        "{text}"
    );
}
