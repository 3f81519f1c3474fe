//! Tests for what a cluster senses, remembers and plans on: a scan's range and line of
//! sight (nothing seen through a wall or beyond the range), the cluster's occupancy map
//! fed by scans and sonar (obstacles marked, robots and the space in between not), an
//! unmapped wall found by a scan and planned round, and bad range, cell and decay
//! settings refused at their fields.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use clusterspace::control::{Cluster, ClusterMap, ClusterPlan, SeenObstacles};
use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::parse_scene;
use nalgebra::Point2;

/// A pair standing still below a wall; a post hidden behind the wall from both robots, one
/// in sight 3 m east of them, and one 6 m east, out of a 4 m range. `SENSING` is replaced.
const BEHIND_A_WALL: &str = r#"Scene(
    name: "behind_a_wall",
    duration_s: 3.0,
    world: (min: (-5.0, -5.0), max: (12.0, 8.0)),
    obstacles: [
        (name: "wall", shape: Box(length_m: 3.0, width_m: 0.1), position: (0.0, 2.0), mapped: false),
        (name: "hidden", shape: Circle(radius_m: 0.15), position: (0.0, 3.0), mapped: false),
        (name: "in_sight", shape: Circle(radius_m: 0.15), position: (3.0, 0.0), mapped: false),
        (name: "far", shape: Circle(radius_m: 0.15), position: (6.5, 0.0), mapped: false),
    ],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: -0.4, y: 0.0)),
        (name: "b", chassis: "omnibot", pose: (x: 0.4, y: 0.0)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Goal(goal: (xc: 0.0, yc: 0.0, d_m: 0.4, theta_c_deg: 90.0, speed_m_s: 0.1)),
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.001, exponent: 2.0, detection_radius_m: 0.3),
        sensing: SENSING,
    )],
)
"#;

fn behind_a_wall(sensing: &str) -> HeadlessSim {
    let text = BEHIND_A_WALL.replace("SENSING", sensing);
    let scene = parse_scene(&text, "behind_a_wall.ron").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(1.0);
    sim
}

/// Every point the cluster's robots saw at its last update.
fn seen_points(sim: &mut HeadlessSim) -> Vec<Point2<f64>> {
    let world = sim.world_mut();
    let seen = world
        .query::<&SeenObstacles>()
        .single(world)
        .expect("one cluster");
    seen.points.iter().flatten().map(|p| p.position).collect()
}

fn near(points: &[Point2<f64>], x: f64, y: f64, within_m: f64) -> bool {
    points
        .iter()
        .any(|p| (p - Point2::new(x, y)).norm() < within_m)
}

#[test]
fn a_scan_sees_nothing_behind_a_wall_nor_beyond_its_range() {
    let mut sim = behind_a_wall("(obstacles: GroundTruth, scan: (range_m: 4.0))");
    let points = seen_points(&mut sim);
    assert!(near(&points, 0.0, 1.95, 0.45), "the wall: {points:?}");
    assert!(
        near(&points, 2.85, 0.0, 0.05),
        "the post in sight: {points:?}"
    );
    assert!(
        !near(&points, 0.0, 3.0, 0.3),
        "seen through the wall: {points:?}"
    );
    assert!(
        !near(&points, 6.5, 0.0, 0.3),
        "seen beyond the range: {points:?}"
    );
    // Vision within the same reach sees the same.
    let mut sim = behind_a_wall("(robots: Vision, obstacles: Vision, scan: (range_m: 4.0))");
    let points = seen_points(&mut sim);
    assert!(near(&points, 2.85, 0.0, 0.05), "{points:?}");
    assert!(!near(&points, 0.0, 3.0, 0.3) && !near(&points, 6.5, 0.0, 0.3));
    // Without a scan (and a detection radius), every outline is seen, as an overhead
    // camera sees it.
    let text = BEHIND_A_WALL
        .replace("SENSING", "(obstacles: GroundTruth)")
        .replace(", detection_radius_m: 0.3", "");
    let mut sim = HeadlessSim::from_scene(&parse_scene(&text, "overhead.ron").unwrap());
    sim.run_for(1.0);
    let points = seen_points(&mut sim);
    assert!(near(&points, 0.0, 2.85, 0.05) && near(&points, 6.35, 0.0, 0.05));
}

/// Whether the cluster's map holds an occupied cell within `within_m` of (x, y).
fn occupied_near(sim: &mut HeadlessSim, x: f64, y: f64, within_m: f64) -> bool {
    let now = sim.time_s();
    let world = sim.world_mut();
    let map = world.query::<&ClusterMap>().single(world).unwrap();
    let grid = map.grid.as_ref().expect("a Goal mission keeps a map");
    grid.occupied_cells(now)
        .any(|c| (grid.cell_centre_m(c) - Point2::new(x, y)).norm() < within_m)
}

#[test]
fn the_map_holds_what_the_scan_saw_and_neither_the_robots_nor_the_space_between() {
    let mut sim = behind_a_wall("(obstacles: GroundTruth, scan: (range_m: 4.0))");
    assert!(occupied_near(&mut sim, 3.0, 0.0, 0.25), "the post in sight");
    assert!(occupied_near(&mut sim, 0.0, 1.95, 0.1), "the wall");
    assert!(!occupied_near(&mut sim, 0.0, 3.0, 0.3), "the hidden post");
    assert!(!occupied_near(&mut sim, 6.5, 0.0, 0.5), "the far post");
    assert!(
        !occupied_near(&mut sim, 1.5, 0.0, 0.5),
        "the free space on the way"
    );
    assert!(
        !occupied_near(&mut sim, 0.4, 0.0, 0.3),
        "a robot of its own"
    );
    let now = sim.time_s();
    let world = sim.world_mut();
    let map = world.query::<&ClusterMap>().single(world).unwrap();
    let grid = map.grid.as_ref().unwrap();
    assert_eq!(grid.size(), (340, 260), "the world at 5 cm cells");
    let free = grid.cell_at(Point2::new(1.5, 0.0)).unwrap();
    assert!(grid.log_odds(free, now) < 0.0, "the rays' way is free");
    let behind = grid.cell_at(Point2::new(0.0, 3.0)).unwrap();
    assert_eq!(
        grid.log_odds(behind, now),
        0.0,
        "behind the wall is unknown"
    );
}

/// A Goal pair whose map watches a second, velocity pair drive by, 2 m in front of it.
const ANOTHER_CLUSTER: &str = r#"Scene(
    name: "another_cluster",
    duration_s: 6.0,
    world: (min: (-5.0, -5.0), max: (8.0, 8.0)),
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: -0.4, y: 0.0)),
        (name: "b", chassis: "omnibot", pose: (x: 0.4, y: 0.0)),
        (name: "c", chassis: "omnibot", pose: (x: -2.0, y: 2.0)),
        (name: "d", chassis: "omnibot", pose: (x: -2.0, y: 2.8)),
    ],
    clusters: [
        (
            robots: ["a", "b"],
            mission: Goal(goal: (xc: 0.0, yc: 0.0, d_m: 0.4, theta_c_deg: 90.0, speed_m_s: 0.1)),
            controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
            avoidance: (gain: 0.001, exponent: 2.0, detection_radius_m: 0.3),
            sensing: (obstacles: GroundTruth, scan: (range_m: 4.0)),
        ),
        (
            robots: ["c", "d"],
            mission: Velocity(centroid_velocity_m_s: (0.3, 0.0), d_m: 0.4, theta_c_deg: 180.0),
            controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        ),
    ],
)
"#;

#[test]
fn other_clusters_robots_are_seen_to_avoid_but_never_mapped() {
    let scene =
        parse_scene(ANOTHER_CLUSTER, "another_cluster.ron").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = HeadlessSim::from_scene(&scene);
    let mut seen_a_robot = false;
    while sim.time_s() < 5.0 {
        sim.run_for(0.25);
        let now = sim.time_s();
        let world = sim.world_mut();
        let mut clusters = world.query::<(&Cluster, &SeenObstacles, &ClusterMap)>();
        for (cluster, seen, map) in clusters.iter(world) {
            let Some(grid) = &map.grid else {
                continue;
            };
            assert!(
                matches!(
                    cluster.reference,
                    clusterspace::control::ClusterReference::Mission(
                        clusterspace::math::Mission::Goal { .. }
                    )
                ),
                "only a Goal mission keeps a map"
            );
            seen_a_robot |= seen.points.iter().flatten().any(|p| p.position.y > 1.5);
            let occupied: Vec<_> = grid.occupied_cells(now).collect();
            assert!(
                occupied.is_empty(),
                "robots mapped at {now} s: {occupied:?}"
            );
        }
    }
    assert!(
        seen_a_robot,
        "the other cluster's robots are points for the law"
    );
}

/// The unmapped wall of tests/planner_goal.rs, seen by a 2 m scan: the pair plans round it
/// from its own map.
const UNMAPPED_WALL: &str = r#"Scene(
    name: "unmapped_wall_scan",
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
        avoidance: (gain: 0.003, exponent: 2.0, detection_radius_m: 0.5),
        sensing: (obstacles: GroundTruth, scan: (range_m: 2.0)),
    )],
    expectations: (max_collisions: 0, min_clearance_m: 0.03),
)
"#;

#[test]
fn an_unmapped_wall_seen_by_a_scan_is_planned_round_from_the_map() {
    let scene = parse_scene(UNMAPPED_WALL, "unmapped_wall_scan.ron").unwrap();
    let outcome = run_scene(&scene, |_| {});
    common::assert_expectations_passed(&outcome, "");
    let c = &outcome.report.cluster;
    assert!(
        (c.planned_length_m.unwrap() - 6.0).abs() < 1e-6,
        "first plan: straight"
    );
    assert!(c.plans >= 2, "{} plans", c.plans);
    let time = c.time_to_goal_s.expect("reached the goal");
    assert!(time < 1.6 * 6.0 / 0.15, "{time} s to the goal");
    // The wall is on the map when the cluster plans round it.
    let mut sim = HeadlessSim::from_scene(&scene);
    loop {
        sim.run_for(0.2);
        let world = sim.world_mut();
        let plans = world.query::<&ClusterPlan>().single(world).unwrap().plans;
        if plans >= 2 {
            break;
        }
        assert!(sim.time_s() < 40.0, "no replan by 40 s");
    }
    assert!(occupied_near(&mut sim, 4.0, 0.0, 0.1));
}

/// An AmigoBot pair with its sonar rings, a post 1.2 m ahead of robot a.
const SONAR_POST: &str = r#"Scene(
    name: "sonar_post",
    duration_s: 4.0,
    world: (min: (-4.0, -4.0), max: (4.0, 4.0)),
    obstacles: [
        (name: "post", shape: Circle(radius_m: 0.1), position: (1.5, 0.5), mapped: false),
    ],
    robots: [
        (name: "a", chassis: "amigobot", pose: (x: 0.0, y: 0.5)),
        (name: "b", chassis: "amigobot", pose: (x: 0.0, y: -0.5)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Goal(goal: (xc: 0.0, yc: 0.0, d_m: 0.5, theta_c_deg: 0.0, speed_m_s: 0.1)),
        controller: (rate_hz: 3.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.001, exponent: 2.0, detection_radius_m: 0.3),
        sensing: (obstacles: Sonar),
    )],
)
"#;

#[test]
fn sonar_maps_the_post_it_hears_and_not_the_partner_it_hears() {
    let scene = parse_scene(SONAR_POST, "sonar_post.ron").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(3.0);
    assert!(occupied_near(&mut sim, 1.5, 0.5, 0.3), "the post");
    assert!(!occupied_near(&mut sim, 0.0, -0.5, 0.35), "the partner");
    assert!(!occupied_near(&mut sim, 0.0, 0.5, 0.35), "the robot itself");
    let world = sim.world_mut();
    let mut readings = world.query::<&clusterspace::sensors::SonarReadings>();
    let partner_echoes = readings
        .iter(world)
        .flat_map(|r| r.latest.iter().flatten())
        .filter(|r| r.robot_echo)
        .count();
    assert!(
        partner_echoes > 0,
        "each robot hears the other, and knows it is a robot"
    );
}

/// The scene's text with `from` replaced by `to`, refused; the error's text and the line
/// of `to` in it.
fn refused(text: &str, from: &str, to: &str) -> (String, usize) {
    assert!(text.contains(from), "{from:?}");
    let bad = text.replace(from, to);
    let errors = parse_scene(&bad, "bad.ron").expect_err("refused");
    let needle = to.lines().next().unwrap();
    let line = bad.lines().position(|l| l.contains(needle)).unwrap() + 1;
    (errors.to_string(), line)
}

#[test]
fn an_impossible_range_cell_or_decay_is_refused_at_its_field() {
    let sensing = "sensing: (obstacles: GroundTruth, scan: (range_m: 2.0)),";
    let (message, line) = refused(
        UNMAPPED_WALL,
        sensing,
        "sensing: (obstacles: GroundTruth, scan: (range_m: -1.0)),",
    );
    assert!(message.contains(&format!("bad.ron:{line}")), "{message}");
    assert!(
        message.contains("scan range") && message.contains("> 0"),
        "{message}"
    );
    let (message, _) = refused(
        UNMAPPED_WALL,
        sensing,
        "sensing: (obstacles: GroundTruth, scan: (resolution_deg: 45.0)),",
    );
    assert!(message.contains("[0.1, 10]"), "{message}");
    let (message, _) = refused(
        UNMAPPED_WALL,
        sensing,
        "sensing: (obstacles: Sonar, scan: ()),",
    );
    assert!(message.contains("sonar.max_range_m"), "{message}");
    let world = "world: (min: (0.0, -4.0), max: (10.0, 4.0)),";
    let (message, line) = refused(
        UNMAPPED_WALL,
        world,
        "world: (min: (0.0, -4.0), max: (10.0, 4.0),\n        map: (cell_m: 0.0)),",
    );
    assert!(
        message.contains(&format!("bad.ron:{}", line + 1)),
        "{message}"
    );
    assert!(
        message.contains("map cell") && message.contains("> 0"),
        "{message}"
    );
    let (message, _) = refused(
        UNMAPPED_WALL,
        world,
        "world: (min: (0.0, -4.0), max: (10.0, 4.0), map: (decay_s: -3.0)),",
    );
    assert!(
        message.contains("decay_s") || message.contains("decay"),
        "{message}"
    );
    // A map that does not fit is refused at check time, saying what to change.
    let (message, _) = refused(
        UNMAPPED_WALL,
        world,
        "world: (min: (0.0, -4.0), max: (1000.0, 1000.0), map: (cell_m: 0.01)),",
    );
    assert!(
        message.contains("do not fit") && message.contains("use a cell_m of at least"),
        "{message}"
    );
}
