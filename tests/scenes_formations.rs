//! Clusters of three and more robots end to end: the shipped triangle and five-robot
//! formation scenes meet their expectations (and the triangle's posts do need the
//! avoidance law), the report names each cluster's kind and its shape errors in its own
//! variables, and scenes that give a kind the wrong robots, gains or shape are refused
//! with the field named.
#![cfg(feature = "sim")]

mod common;

use clusterspace::control::{Cluster, ControlStatus};
use clusterspace::math::{ClusterKind, ClusterKindName};
use common::shipped;

use clusterspace::runner::{HeadlessSim, RunOutcome, run_scene};
use clusterspace::scene::parse_scene;

fn assert_passed(outcome: &RunOutcome) {
    common::assert_expectations_passed(outcome, "");
}

#[test]
fn a_triangle_crosses_the_post_field_keeping_its_shape() {
    let scene = shipped("triangle_posts.ron");
    assert_eq!(scene.clusters[0].kind, ClusterKind::Triangle);
    let outcome = run_scene(&scene, |_| {});
    assert_passed(&outcome);
    let c = &outcome.report.cluster;
    assert_eq!(c.kind, Some(ClusterKindName::Triangle));
    let names: Vec<&str> = c.shape_errors.iter().map(|e| e.variable.as_str()).collect();
    assert_eq!(names, ["p", "q", "beta"]);
    assert_eq!(c.shape_errors[2].unit, "deg");
    assert!(c.shape_errors[0].max_abs < 0.02, "{c:?}");
    assert_eq!(
        c.max_abs_separation_error_m, None,
        "a triangle has no separation"
    );
    // The posts are in its way: without avoidance it runs into them.
    let mut blind = scene.clone();
    blind.clusters[0].controller.avoidance = None;
    let blind = run_scene(&blind, |_| {});
    assert!(
        blind.report.collisions_by_kind.robot_obstacle > 0,
        "{:?}",
        blind.report
    );
}

#[test]
fn a_five_robot_formation_shrinks_through_the_corridor() {
    let scene = shipped("formation_corridor.ron");
    assert_eq!(scene.clusters[0].kind.robot_count(), 5);
    let outcome = run_scene(&scene, |_| {});
    assert_passed(&outcome);
    let c = &outcome.report.cluster;
    assert_eq!(c.kind, Some(ClusterKindName::Rigid));
    assert_eq!(c.shape_errors[0].variable, "scale");
    // The formation shrank to 0.6 in the narrow part and grew back.
    let rows = outcome.first_rows();
    let scale = |r: &clusterspace::metrics::SeriesRow| r.true_cluster[r.true_cluster.0.len() - 1];
    let smallest = rows.iter().map(scale).fold(f64::INFINITY, f64::min);
    assert!((smallest - 0.6).abs() < 0.02, "smallest scale {smallest}");
    assert!((scale(rows.last().unwrap()) - 1.0).abs() < 0.02);
}

#[test]
fn a_formation_pulled_off_its_slots_returns_to_them() {
    // Robots placed off the formation: the formation gain pulls each to its slot.
    let source = r#"Scene(
    name: "off_slots",
    duration_s: 15.0,
    world: (min: (-3.0, -3.0), max: (3.0, 3.0)),
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 0.0, y: 0.9)),
        (name: "b", chassis: "omnibot", pose: (x: -0.9, y: -0.5)),
        (name: "c", chassis: "omnibot", pose: (x: 0.6, y: -0.4)),
        (name: "d", chassis: "omnibot", pose: (x: 1.5, y: 0.5)),
    ],
    clusters: [(
        kind: Rigid(offsets_m: [(0.0, 0.8), (-0.8, 0.0), (0.0, -0.8), (0.8, 0.0)]),
        robots: ["a", "b", "c", "d"],
        mission: Pilot,
        controller: (rate_hz: 10.0, gains: (xc: 0.5, yc: 0.5, theta_c: 0.5, phi: 0.5, scale: 0.5, formation: 1.0)),
    )],
)"#;
    let scene = parse_scene(source, "off_slots.ron").unwrap_or_else(|e| panic!("{e}"));
    let start = &scene.clusters[0];
    let kind = &start.kind;
    let robots: Vec<_> = start
        .robots
        .iter()
        .map(|r| clusterspace::math::RobotPose::from_heading(r.position_m.0, r.position_m.1, 0.0))
        .collect();
    let before = kind
        .formation_residual(&robots)
        .unwrap()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max);
    assert!(before > 0.2, "the robots start off their slots: {before}");
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(15.0);
    let report = sim.report("off_slots");
    assert!(
        report.cluster.final_shape_error_m < 0.02,
        "{:?}",
        report.cluster
    );
    let cluster = sim.scene_entities().unwrap().clusters[0];
    let status = sim.world().get::<ControlStatus>(cluster).unwrap();
    assert_eq!(*status, ControlStatus::Tracking);
    assert_eq!(sim.world().get::<Cluster>(cluster).unwrap().robots.len(), 4);
}

fn errors_of(source: &str) -> String {
    parse_scene(source, "bad.ron").unwrap_err().to_string()
}

const ROBOTS: &str = r#"robots: [
        (name: "a", chassis: "omnibot", pose: (x: 0.5, y: 0.0)),
        (name: "b", chassis: "omnibot", pose: (x: -0.3, y: 0.4)),
        (name: "c", chassis: "omnibot", pose: (x: -0.3, y: -0.4)),
    ],"#;

fn scene_with(cluster: &str) -> String {
    format!(
        r#"Scene(
    name: "bad",
    duration_s: 1.0,
    world: (min: (-3.0, -3.0), max: (3.0, 3.0)),
    {ROBOTS}
    clusters: [({cluster})],
)"#
    )
}

#[test]
fn a_kind_with_the_wrong_robots_gains_or_shape_is_refused_with_the_field_named() {
    // Three robots named for a pair.
    let message = errors_of(&scene_with(
        r#"robots: ["a", "b", "c"], mission: Pilot, controller: (rate_hz: 2.0, gains: ())"#,
    ));
    assert!(
        message.contains("clusters[0].robots") && message.contains("Triangle"),
        "{message}"
    );
    // A pair's gain on a triangle.
    let message = errors_of(&scene_with(
        r#"kind: Triangle(p_m: 0.9, q_m: 0.9, beta_deg: 53.0), robots: ["a", "b", "c"], mission: Pilot,
        controller: (rate_hz: 2.0, gains: (d: 0.5))"#,
    ));
    assert!(
        message.contains("clusters[0].controller.gains.d") && message.contains("p, q, beta"),
        "{message}"
    );
    // A triangle whose robot 1 sits at the centroid: theta_c has no direction.
    let message = errors_of(&scene_with(
        r#"kind: Triangle(p_m: 0.8, q_m: 0.8, beta_deg: 180.0), robots: ["a", "b", "c"], mission: Pilot,
        controller: (rate_hz: 2.0, gains: ())"#,
    ));
    assert!(
        message.contains("clusters[0].kind") && message.contains("midway"),
        "{message}"
    );
    // A pair's d on a triangle's waypoint.
    let message = errors_of(&scene_with(
        r#"kind: Triangle(p_m: 0.9, q_m: 0.9, beta_deg: 53.0), robots: ["a", "b", "c"],
        mission: Waypoints(waypoints: [(xc: 1.0, yc: 0.0, d_m: 0.3, speed_m_s: 0.1)]),
        controller: (rate_hz: 2.0, gains: ())"#,
    ));
    assert!(
        message.contains("clusters[0].mission.waypoints[0].d_m"),
        "{message}"
    );
    // A formation whose robots all share one place.
    let message = errors_of(&scene_with(
        r#"kind: Rigid(offsets_m: [(0.1, 0.1), (0.1, 0.1), (0.1, 0.1)]), robots: ["a", "b", "c"],
        mission: Pilot, controller: (rate_hz: 2.0, gains: ())"#,
    ));
    assert!(
        message.contains("clusters[0].kind.offsets_m") && message.contains("spread"),
        "{message}"
    );
    // A separation limit in a scene with no pair.
    let source = scene_with(
        r#"kind: Triangle(p_m: 0.9, q_m: 0.9, beta_deg: 53.0), robots: ["a", "b", "c"], mission: Pilot,
        controller: (rate_hz: 2.0, gains: ())"#,
    )
    .replace(
        "clusters: [",
        "expectations: (max_separation_error_m: 0.1), clusters: [",
    );
    let message = errors_of(&source);
    assert!(
        message.contains("expectations.max_separation_error_m"),
        "{message}"
    );
}

#[test]
fn a_triangle_pushed_into_its_singular_line_stops_its_robots() {
    let source = scene_with(
        r#"kind: Triangle(p_m: 0.9, q_m: 0.9, beta_deg: 53.0), robots: ["a", "b", "c"],
        mission: Velocity(centroid_velocity_m_s: (0.1, 0.0), theta_c_deg: 90.0),
        controller: (rate_hz: 10.0, gains: (theta_c: 0.5, p: 0.5, q: 0.5, beta: 0.5))"#,
    );
    let scene = parse_scene(&source, "singular.ron").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(0.5);
    let cluster = sim.scene_entities().unwrap().clusters[0];
    let state = |sim: &HeadlessSim| *sim.world().get::<ControlStatus>(cluster).unwrap();
    assert_eq!(state(&sim), ControlStatus::Tracking);
    // Robot 1 midway between robots 2 and 3 on one line: theta_c has no direction.
    let robots = sim.world().get::<Cluster>(cluster).unwrap().robots.clone();
    for (robot, y) in robots.iter().zip([0.0f32, 0.6, -0.6]) {
        let mut entity = sim.world_mut().entity_mut(*robot);
        let mut transform = entity.get_mut::<bevy::prelude::Transform>().unwrap();
        transform.translation = bevy::prelude::Vec3::new(1.0, y, 0.0);
    }
    sim.run_for(0.5);
    assert_eq!(state(&sim), ControlStatus::Singular);
    for robot in &robots {
        let drive = sim
            .world()
            .get::<clusterspace::chassis::DriveCommand>(*robot)
            .unwrap();
        assert_eq!(drive.0, Default::default(), "told to stop");
    }
}

#[test]
fn triangle_and_formation_scenes_survive_a_save_and_reload() {
    for file in ["triangle_posts.ron", "formation_corridor.ron"] {
        let scene = shipped(file);
        let saved = clusterspace::scene::scene_to_ron(&scene.file);
        let reloaded = parse_scene(&saved, file).unwrap_or_else(|e| panic!("{file}: {e}\n{saved}"));
        assert_eq!(reloaded.file, scene.file, "{file}");
        assert_eq!(reloaded.clusters, scene.clusters, "{file}");
    }
}
