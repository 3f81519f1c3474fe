//! Tests of the `Goal` mission: the reference planned in cluster space through the
//! obstacles the cluster knows takes a pair through a gap too narrow abreast by turning
//! it, plans again when sensing finds an unmapped obstacle on the path, brings a triangle
//! and a rigid formation through posts, and a bad planner setting is refused at its field.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use clusterspace::control::ClusterPlan;
use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::parse_scene;

#[test]
fn a_goal_mission_turns_a_pair_out_of_abreast_through_a_gap_too_narrow_for_it() {
    let scene = common::shipped("narrow_gap_planned.ron");
    let outcome = run_scene(&scene, |_| {});
    common::assert_expectations_passed(&outcome, "");
    let c = &outcome.report.cluster;
    assert_eq!(c.plans, 1, "no replan was needed");
    let length = c.planned_length_m.unwrap();
    assert!((5.0..6.0).contains(&length), "planned {length} m");
    // The pair, 1.2 m wide abreast, is turned well away from abreast at the 0.6 m gap.
    let mut sim = HeadlessSim::from_scene(&scene);
    let mut turned = 0.0f64;
    while sim.time_s() < 60.0 {
        sim.run_for(0.25);
        let rows = &sim.series().clusters[0].rows;
        if let Some(row) = rows.last() {
            turned = turned.max(row.true_cluster[3].abs());
        }
    }
    assert!(turned > 0.7, "turned at most {turned} rad");
}

/// An omnibot pair abreast with a goal 6 m east; an unmapped wall across the straight
/// line, which its sensing (ground truth, 1 m) finds on the way.
const UNMAPPED_WALL: &str = r#"Scene(
    name: "unmapped_wall",
    duration_s: 120.0,
    world: (min: (0.0, -4.0), max: (10.0, 4.0)),
    obstacles: [
        (name: "unmapped", shape: Wall(from: (4.0, -1.2), to: (4.0, 1.2)), mapped: false),
    ],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 1.0, y: 0.4)),
        (name: "b", chassis: "omnibot", pose: (x: 1.0, y: -0.4)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Goal(goal: (xc: 7.0, yc: 0.0, d_m: 0.4, speed_m_s: 0.15)),
        controller: (rate_hz: 5.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.003, exponent: 2.0, detection_radius_m: 1.0),
    )],
    expectations: (max_collisions: 0, min_clearance_m: 0.05),
)
"#;

#[test]
fn an_unmapped_obstacle_seen_on_the_path_makes_the_cluster_plan_again() {
    let scene = parse_scene(UNMAPPED_WALL, "unmapped_wall.ron").unwrap();
    let outcome = run_scene(&scene, |_| {});
    common::assert_expectations_passed(&outcome, "");
    let c = &outcome.report.cluster;
    // The first plan is the straight line through the unseen wall: 6 m.
    assert!((c.planned_length_m.unwrap() - 6.0).abs() < 1e-6);
    assert!(c.plans >= 2, "{} plans", c.plans);
    assert!(c.time_to_goal_s.is_some(), "never reached the goal");
    // The second plan comes when the wall is seen, well before the pair could stall at
    // it (a stall is found 4 s after the cluster stops).
    let mut sim = HeadlessSim::from_scene(&scene);
    let replanned_at_x = loop {
        sim.run_for(0.2);
        let plans = sim
            .world_mut()
            .query::<&ClusterPlan>()
            .single(sim.world())
            .map(|p| p.plans)
            .unwrap();
        let x = sim.metrics().clusters[0].final_centroid_m[0];
        if plans >= 2 {
            break x;
        }
        assert!(sim.time_s() < 60.0, "no replan by 60 s (at x = {x})");
    };
    assert!(replanned_at_x < 3.4, "replanned at x = {replanned_at_x}");
    // Mapped, the wall is planned round from the start.
    let mapped = parse_scene(
        &UNMAPPED_WALL.replace(", mapped: false", ""),
        "mapped_wall.ron",
    )
    .unwrap();
    let report = run_scene(&mapped, |_| {}).report;
    assert!(report.cluster.planned_length_m.unwrap() > 6.2);
    assert!(report.cluster.time_to_goal_s.is_some());
}

/// A cluster of `kind` and `robots` with the goal `goal`, through two staggered rows of
/// posts.
fn through_posts(kind: &str, gains: &str, robots: &str, goal: &str) -> String {
    format!(
        r#"Scene(
    name: "posts",
    duration_s: 150.0,
    world: (min: (-1.0, -4.0), max: (10.0, 4.0)),
    obstacles: [
        (shape: Circle(radius_m: 0.15), position: (3.0, -1.6)),
        (shape: Circle(radius_m: 0.15), position: (3.0, 0.0)),
        (shape: Circle(radius_m: 0.15), position: (3.0, 1.6)),
        (shape: Circle(radius_m: 0.15), position: (5.0, -0.8)),
        (shape: Circle(radius_m: 0.15), position: (5.0, 0.8)),
    ],
    robots: [{robots}],
    clusters: [(
        kind: {kind},
        robots: ["r1", "r2", "r3"],
        mission: Goal(goal: {goal}),
        controller: (rate_hz: 5.0, gains: {gains}),
        avoidance: (gain: 0.002, exponent: 2.0, detection_radius_m: 0.3),
    )],
    expectations: (max_collisions: 0, max_time_to_goal_ratio: 1.3),
)
"#
    )
}

#[test]
fn a_triangle_and_a_rigid_formation_reach_their_goals_through_posts() {
    let robots = r#"
        (name: "r1", chassis: "omnibot", pose: (x: 0.6, y: 0.0)),
        (name: "r2", chassis: "omnibot", pose: (x: 0.0, y: -0.35)),
        (name: "r3", chassis: "omnibot", pose: (x: 0.0, y: 0.35)),"#;
    let goal = "(xc: 8.0, yc: 0.0, theta_c_deg: 90.0, speed_m_s: 0.15)";
    for (kind, gains) in [
        (
            "Triangle(p_m: 0.7, q_m: 0.7, beta_deg: 60.0)",
            "(xc: 0.5, yc: 0.5, theta_c: 0.5, phi: 0.5, p: 0.8, q: 0.8, beta: 0.8)",
        ),
        (
            "Rigid(offsets_m: [(0.0, 0.4), (0.35, -0.2), (-0.35, -0.2)])",
            "(xc: 0.5, yc: 0.5, theta_c: 0.5, phi: 0.5, scale: 0.5, formation: 1.0)",
        ),
    ] {
        let text = through_posts(kind, gains, robots, goal);
        let scene = parse_scene(&text, "posts.ron").unwrap_or_else(|e| panic!("{kind}: {e:?}"));
        let outcome = run_scene(&scene, |_| {});
        common::assert_expectations_passed(&outcome, kind);
        assert!(outcome.report.cluster.planned_length_m.unwrap() >= 7.0);
    }
}

#[test]
fn a_bad_planner_setting_is_refused_at_its_field() {
    let text = UNMAPPED_WALL.replace(
        "speed_m_s: 0.15))",
        "speed_m_s: 0.15), planner: (headings: 2))",
    );
    let errors = parse_scene(&text, "bad_planner.ron").expect_err("headings: 2 is refused");
    let message = errors.to_string();
    let line = text
        .lines()
        .position(|l| l.contains("headings: 2"))
        .unwrap()
        + 1;
    assert!(
        message.contains(&format!("bad_planner.ron:{line}")) && message.contains("headings"),
        "{message}"
    );
    assert!(message.contains("16"), "{message}");
}

/// Touches every cluster mutably each tick, as a viewer's gain sliders do.
fn touch_clusters(mut clusters: Query<&mut clusterspace::control::Cluster>) {
    for mut cluster in &mut clusters {
        cluster.set_changed();
    }
}

#[test]
fn a_cluster_touched_every_tick_keeps_its_plan() {
    let scene = common::shipped("narrow_gap_planned.ron");
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.app_mut().add_systems(FixedUpdate, touch_clusters);
    sim.run_for(scene.file.duration_s);
    let c = &sim.metrics().clusters[0];
    assert!(c.time_to_goal_s.is_some(), "never reached the goal");
    assert_eq!(
        c.plans, 1,
        "planned again for a change that was not the goal's"
    );
    assert!(
        c.max_abs_theta_c_error_rad < 0.05,
        "theta_c error {} rad: the reference went back to the straight line",
        c.max_abs_theta_c_error_rad
    );
}

/// An omnibot pair with a goal beyond a wall that leaves a 0.9 m gap at the world's top
/// edge: open space below the world's bottom edge would be the short way round.
const WALL_AT_THE_EDGE: &str = r#"Scene(
    name: "wall_at_the_edge",
    duration_s: 150.0,
    world: (min: (0.0, 0.0), max: (8.0, 4.0)),
    obstacles: [
        (name: "wall", shape: Box(length_m: 0.1, width_m: 3.1), position: (4.0, 1.55)),
    ],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 1.0, y: 1.25)),
        (name: "b", chassis: "omnibot", pose: (x: 1.0, y: 0.75)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Goal(goal: (xc: 7.0, yc: 1.0, d_m: 0.25, speed_m_s: 0.1)),
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.003, exponent: 2.0, detection_radius_m: 0.3),
    )],
)
"#;

#[test]
fn a_plan_keeps_every_robot_inside_the_world() {
    let scene = parse_scene(WALL_AT_THE_EDGE, "wall_at_the_edge.ron").unwrap();
    let path = scene.plans_at_start()[0].clone().unwrap().unwrap();
    let kind = &scene.clusters[0].kind;
    let inside = |r: &clusterspace::math::RobotPose| {
        let p = r.position_m;
        (0.149..=3.851).contains(&p.y) && (0.149..=7.851).contains(&p.x)
    };
    for pose in &path.poses {
        let robots = kind.inverse_kinematics(pose).unwrap();
        assert!(robots.iter().all(inside), "{robots:?} leave the world");
    }
    assert!(
        path.poses.iter().any(|p| p.yc() > 3.0),
        "through the gap at the top"
    );
    // The controller's planner keeps to the same world.
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(1.0);
    let planned = sim
        .world_mut()
        .query::<&ClusterPlan>()
        .single(sim.world())
        .unwrap()
        .path
        .clone()
        .unwrap();
    assert!(planned.poses.iter().any(|p| p.yc() > 3.0));
    assert!((planned.length_m - path.length_m).abs() < 0.05);
}

#[test]
fn seeing_a_mapped_obstacle_does_not_make_the_cluster_plan_again() {
    // Ground-truth sensing sees the wall's nearest points all the way past it.
    let scene = parse_scene(WALL_AT_THE_EDGE, "wall_at_the_edge.ron").unwrap();
    let outcome = run_scene(&scene, |_| {});
    let c = &outcome.report.cluster;
    assert_eq!(c.plans, 1, "planned again for what the map held");
    assert_eq!(outcome.report.collisions, 0);
    assert!(c.time_to_goal_s.is_some(), "never reached the goal");
}
