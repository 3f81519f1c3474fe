//! Tests for scenes with many clusters: each avoids the robots of every other cluster (and
//! parked robots), sensed the way its own sensing says, and collisions are counted by
//! kind; the shipped crossing scene swaps ten clusters across a room.
#![cfg(feature = "sim")]

mod common;

use common::shipped;

use clusterspace::runner::{RunOutcome, run_scene};
use clusterspace::scene::{Scene, parse_scene};

fn without_avoidance(mut scene: Scene) -> Scene {
    for cluster in &mut scene.clusters {
        cluster.controller.avoidance = None;
    }
    scene
}

#[test]
fn ten_clusters_swap_places_across_the_room_without_a_collision() {
    let scene = shipped("crossing.ron");
    assert_eq!(scene.clusters.len(), 10);
    let outcome = run_scene(&scene, |_| {});
    let failed: Vec<_> = outcome
        .report
        .expectations
        .iter()
        .filter(|e| !e.passed)
        .collect();
    assert!(failed.is_empty(), "{failed:?}");
    assert_eq!(
        outcome.report.collisions, 0,
        "{:?}",
        outcome.report.collisions_by_kind
    );
    assert_eq!(outcome.report.clusters.len(), 10);
    // Each cluster ends where the one opposite started.
    for (k, cluster) in outcome.report.clusters.iter().enumerate() {
        let a = std::f64::consts::TAU * k as f64 / 10.0;
        let goal = [6.0 - 4.5 * a.cos(), 6.0 - 4.5 * a.sin()];
        let miss = (cluster.final_centroid[0] - goal[0]).hypot(cluster.final_centroid[1] - goal[1]);
        assert!(
            miss < 0.1,
            "{} ended {miss} m from its target",
            cluster.name
        );
        assert!(
            cluster.max_abs_separation_error_m < Some(0.05),
            "{cluster:?}"
        );
    }
    // They do meet: without avoidance they run into each other.
    let blind = run_scene(&without_avoidance(scene), |_| {});
    let kinds = blind.report.collisions_by_kind;
    assert!(kinds.between_clusters > 0, "{kinds:?}");
    // Each cluster counts its own robots' contacts: one between two clusters counts for
    // both, so the clusters' counts add up to the run's with those counted twice.
    let per_cluster: u32 = blind.report.clusters.iter().map(|c| c.collisions).sum();
    assert_eq!(
        per_cluster,
        2 * kinds.between_clusters + kinds.within_cluster + kinds.robot_obstacle,
        "{kinds:?}"
    );
    assert!(outcome.report.clusters.iter().all(|c| c.collisions == 0));
}

/// Two pairs driving at each other (one about y = 2 from x = 0.5, one about y = 1.7 from
/// x = 5.5: their robots' lines overlap), and a parked omnibot; `sensing` for both.
fn head_on(sensing: &str, parked_y: f64) -> Scene {
    let source = format!(
        r#"Scene(
    name: "head_on",
    seed: 3,
    duration_s: 70.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0)),
    robots: [
        (name: "a1", chassis: "omnibot", pose: (x: 0.5, y: 2.25)),
        (name: "a2", chassis: "omnibot", pose: (x: 0.5, y: 1.75)),
        (name: "b1", chassis: "omnibot", pose: (x: 5.5, y: 1.45, heading_deg: 180.0)),
        (name: "b2", chassis: "omnibot", pose: (x: 5.5, y: 1.95, heading_deg: 180.0)),
        (name: "parked", chassis: "omnibot", pose: (x: 3.0, y: {parked_y})),
    ],
    clusters: [
        (
            name: "east",
            robots: ["a1", "a2"],
            mission: Velocity(centroid_velocity_m_s: (0.08, 0.0), d_m: 0.25),
            controller: (rate_hz: 4.0, gains: (d: 0.5, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
            avoidance: (gain: 0.03, exponent: 2.0, detection_radius_m: 1.0),
            sensing: {sensing},
        ),
        (
            name: "west",
            robots: ["b1", "b2"],
            mission: Velocity(centroid_velocity_m_s: (-0.08, 0.0), d_m: 0.25, theta_c_deg: 180.0),
            controller: (rate_hz: 4.0, gains: (d: 0.5, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
            avoidance: (gain: 0.03, exponent: 2.0, detection_radius_m: 1.0),
            sensing: {sensing},
        ),
    ],
)"#
    );
    parse_scene(&source, "head_on.ron").unwrap_or_else(|e| panic!("{e}"))
}

fn run(scene: &Scene) -> RunOutcome {
    run_scene(scene, |_| {})
}

#[test]
fn clusters_avoid_each_other_by_ground_truth_and_by_the_tracker() {
    for sensing in [
        "(robots: GroundTruth, obstacles: GroundTruth)",
        "(robots: Vision, obstacles: Vision)",
    ] {
        // The parked robot is out of the way, at the room's edge.
        let scene = head_on(sensing, 0.4);
        let outcome = run(&scene);
        let report = &outcome.report;
        assert_eq!(
            report.collisions, 0,
            "{sensing}: {:?}",
            report.collisions_by_kind
        );
        // They passed each other.
        let [east, west] = [&report.clusters[0], &report.clusters[1]];
        assert!(
            east.final_centroid[0] > 3.5 && west.final_centroid[0] < 2.5,
            "{sensing}: {east:?} {west:?}"
        );
        let blind = run(&without_avoidance(scene));
        assert!(
            blind.report.collisions_by_kind.between_clusters > 0,
            "{sensing}: without avoidance they meet: {:?}",
            blind.report.collisions_by_kind
        );
    }
}

#[test]
fn a_parked_robot_is_an_obstacle_to_every_cluster() {
    // Parked on the pairs' line, between them.
    let scene = head_on("(robots: GroundTruth, obstacles: GroundTruth)", 2.0);
    let report = run(&scene).report;
    assert_eq!(report.collisions, 0, "{:?}", report.collisions_by_kind);
    let blind = run(&without_avoidance(scene)).report;
    assert!(
        blind.collisions_by_kind.between_clusters > 0,
        "{:?}",
        blind.collisions_by_kind
    );
    assert_eq!(blind.collisions_by_kind.robot_obstacle, 0);
}

#[test]
fn a_robot_on_its_own_path_is_a_moving_obstacle_the_cluster_avoids() {
    // A pair drives east along y = 2; a robot shuttles north and south across its path
    // at x = 2.5, reaching its line as the pair does.
    let source = r#"Scene(
    name: "crossing_traffic",
    duration_s: 60.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0)),
    robots: [
        (name: "a1", chassis: "omnibot", pose: (x: 0.5, y: 2.25)),
        (name: "a2", chassis: "omnibot", pose: (x: 0.5, y: 1.75)),
        (
            name: "shuttle",
            chassis: "omnibot",
            pose: (x: 2.5, y: 0.4, heading_deg: 90.0),
            path: (waypoints: [(2.5, 3.6), (2.5, 0.4)], speed_m_s: 0.1),
        ),
    ],
    clusters: [(
        robots: ["a1", "a2"],
        mission: Velocity(centroid_velocity_m_s: (0.1, 0.0), d_m: 0.25),
        controller: (rate_hz: 4.0, gains: (d: 0.5, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
        avoidance: (gain: 0.03, exponent: 2.0, detection_radius_m: 1.0),
    )],
)"#;
    let scene = parse_scene(source, "crossing_traffic.ron").unwrap_or_else(|e| panic!("{e}"));
    let shuttle = scene
        .robots
        .iter()
        .position(|r| r.name == "shuttle")
        .unwrap();
    let mut sim = clusterspace::runner::HeadlessSim::from_scene(&scene);
    let entity = sim.scene_entities().unwrap().robots[shuttle];
    let mut ys = Vec::new();
    for _ in 0..600 {
        sim.run_for(0.1);
        ys.push(
            sim.world()
                .get::<bevy::prelude::Transform>(entity)
                .unwrap()
                .translation
                .y,
        );
    }
    let (lowest, highest) = ys
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &y| (a.min(y), b.max(y)));
    assert!(
        highest > 3.4 && lowest < 0.6 && ys.last().unwrap() < &3.4,
        "the shuttle went up and back: {lowest}..{highest}"
    );
    let report = sim.report("crossing_traffic");
    assert_eq!(report.collisions, 0, "{:?}", report.collisions_by_kind);
    assert!(
        report.cluster.final_centroid[0] > 4.5,
        "{:?}",
        report.cluster
    );
    let blind = run(&without_avoidance(scene)).report;
    assert!(
        blind.collisions_by_kind.between_clusters > 0,
        "{:?}",
        blind.collisions_by_kind
    );
}
