//! Tests for the clearance metrics: the obstacle index finds exactly the smallest
//! robot-obstacle distance that checking every pair finds, in a field of posts, also after
//! an obstacle moves; the grid over robots finds the smallest distance between robots of
//! different clusters and a parked robot that checking every pair finds (to parry's f32
//! rounding).
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::Collider;
use clusterspace::chassis::Chassis;
use clusterspace::control::{AvoidanceLaw, ClusterMember, Obstacle};
use clusterspace::math::{ClusterSpacePose, NoiseStream};
use clusterspace::metrics::record_run;
use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::{
    ClusterBlueprint, MissionSpec, ObstacleSpec, check_scene_file, parse_scene,
};
use clusterspace::sim::heading_rad;

/// The smallest distance over every robot-obstacle pair, every tick, m.
#[derive(Resource)]
struct AllPairsClearance(f64);

fn pose(t: &Transform) -> parry::math::Pose {
    parry::math::Pose::new(t.translation.truncate(), heading_rad(t) as f32)
}

fn all_pairs(
    robots: Query<(&Transform, &Collider), With<Chassis>>,
    obstacles: Query<(&Transform, &Collider), With<Obstacle>>,
    mut best: ResMut<AllPairsClearance>,
) {
    for (rt, rc) in &robots {
        for (ot, oc) in &obstacles {
            let d = parry::query::distance(&pose(rt), rc.raw.as_ref(), &pose(ot), oc.raw.as_ref())
                .unwrap();
            best.0 = best.0.min(f64::from(d));
        }
    }
}

#[test]
fn indexed_clearance_equals_all_pairs_in_a_post_field_with_a_moved_post() {
    let mut sim = HeadlessSim::new(240.0);
    let mut place = NoiseStream::new(4, "clearance", 0);
    let mut posts = Vec::new();
    for _ in 0..300 {
        let (x, y) = (place.uniform_in(1.0, 30.0), place.uniform_in(-10.0, 10.0));
        if y.abs() < 1.0 && x < 4.0 {
            continue;
        }
        posts.push(
            sim.spawn_obstacle(&ObstacleSpec::post((x, y), 0.05))
                .unwrap(),
        );
    }
    let pair = ClusterBlueprint {
        mission: MissionSpec::pair_velocity((0.2, 0.0), 0.25),
        avoidance: Some(AvoidanceLaw::normalised_r2(0.01, 0.8)),
        ..ClusterBlueprint::pair(
            "pair",
            "omnibot",
            ClusterSpacePose {
                d: 0.25,
                ..Default::default()
            },
        )
    };
    sim.spawn_cluster(&pair).unwrap();
    sim.app_mut()
        .insert_resource(AllPairsClearance(f64::INFINITY))
        .add_systems(FixedUpdate, all_pairs.after(record_run));
    sim.run_for(5.0);
    // A far post moved to 0.4 m ahead of the cluster: the index must see it there.
    let ahead = sim.metrics().clusters[0].final_centroid_m;
    let moved = *posts.last().unwrap();
    sim.world_mut()
        .entity_mut(moved)
        .get_mut::<Transform>()
        .unwrap()
        .translation = Vec3::new(ahead[0] as f32 + 0.4, ahead[1] as f32 + 0.3, 0.0);
    sim.run_for(5.0);
    let indexed = sim.metrics().min_clearance_m;
    let all_pairs = sim.world().resource::<AllPairsClearance>().0;
    assert!(indexed.is_finite() && indexed < 0.5, "{indexed}");
    assert_eq!(indexed, all_pairs, "the index missed the nearest obstacle");
}

#[test]
fn a_waypoint_mission_reports_its_time_to_goal_and_no_deadlock() {
    // The small scene's pair: 6 m to its waypoint at 0.2 m/s, a 30 s leg; without the
    // post in its way it arrives a little after the reference.
    let source = common::SMALL_SCENE
        .replace("duration_s: 5.0", "duration_s: 45.0")
        .replace("(shape: Circle(radius_m: 0.5), position: (5.0, 5.0)),", "");
    let scene = clusterspace::scene::parse_scene(&source, "small.ron").unwrap();
    let report = clusterspace::runner::run_scene(&scene, |_| {}).report;
    let c = &report.cluster;
    let t = c.time_to_goal_s.expect("the goal is reached");
    assert!((30.0..36.0).contains(&t), "time to goal {t} s");
    assert_eq!(c.deadlock_s, 0.0);
    let efficacy = c.efficacy.unwrap();
    assert!((0.85..=1.05).contains(&efficacy), "efficacy {efficacy}");
    // The same mission cut short never gets there.
    let short = clusterspace::scene::parse_scene(
        &source.replace("duration_s: 45.0", "duration_s: 20.0"),
        "short.ron",
    )
    .unwrap();
    let report = clusterspace::runner::run_scene(&short, |_| {}).report;
    assert_eq!(report.cluster.time_to_goal_s, None);
}

/// The smallest distance over every pair of robots whose distance the robot clearance
/// counts (different clusters, or a cluster's robot and one in no cluster), every tick, m.
#[derive(Resource)]
struct AllRobotPairsClearance(f64);

fn all_robot_pairs(
    robots: Query<(&Transform, &Collider, Option<&ClusterMember>), With<Chassis>>,
    mut best: ResMut<AllRobotPairsClearance>,
) {
    let robots: Vec<_> = robots.iter().collect();
    for (i, (ta, ca, ma)) in robots.iter().enumerate() {
        for (tb, cb, mb) in &robots[i + 1..] {
            let (a, b) = (ma.map(|m| m.0), mb.map(|m| m.0));
            if a == b || (a.is_none() && b.is_none()) {
                continue;
            }
            let d = parry::query::distance(&pose(ta), ca.raw.as_ref(), &pose(tb), cb.raw.as_ref())
                .unwrap();
            best.0 = best.0.min(f64::from(d));
        }
    }
}

/// Two omnibot pairs meeting nearly head-on in overlapping lanes, and a parked robot
/// beside their meeting point.
const HEAD_ON: &str = r#"Scene(
    name: "head_on",
    duration_s: 40.0,
    world: (min: (0.0, 0.0), max: (10.0, 8.0)),
    robots: [
        (name: "e1", chassis: "omnibot", pose: (x: 1.0, y: 3.5)),
        (name: "e2", chassis: "omnibot", pose: (x: 1.0, y: 2.5)),
        (name: "w1", chassis: "omnibot", pose: (x: 9.0, y: 4.3)),
        (name: "w2", chassis: "omnibot", pose: (x: 9.0, y: 3.3)),
        (name: "parked", chassis: "omnibot", pose: (x: 5.0, y: 5.6)),
    ],
    clusters: [
        (
            name: "east",
            robots: ["e1", "e2"],
            mission: Velocity(centroid_velocity_m_s: (0.2, 0.0), d_m: 0.5),
            controller: (rate_hz: 5.0, gains: (d: 0.5, theta_c: 0.5)),
            avoidance: (gain: 0.01, exponent: 2.0, detection_radius_m: 1.0),
        ),
        (
            name: "west",
            robots: ["w1", "w2"],
            mission: Velocity(centroid_velocity_m_s: (-0.2, 0.0), d_m: 0.5),
            controller: (rate_hz: 5.0, gains: (d: 0.5, theta_c: 0.5)),
            avoidance: (gain: 0.01, exponent: 2.0, detection_radius_m: 1.0),
        ),
    ],
    expectations: (min_robot_clearance_m: 0.02),
)
"#;

#[test]
fn the_robot_clearance_between_clusters_and_a_parked_robot_equals_all_pairs() {
    let scene = parse_scene(HEAD_ON, "head_on.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.app_mut()
        .insert_resource(AllRobotPairsClearance(f64::INFINITY))
        .add_systems(FixedUpdate, all_robot_pairs.after(record_run));
    sim.run_for(scene.file.duration_s);
    let swept = sim.metrics().min_robot_clearance_m;
    let all_pairs = sim.world().resource::<AllRobotPairsClearance>().0;
    // Discs are measured from their circles in f64, parry in f32: the same to 1e-5 m.
    assert!(
        (swept - all_pairs).abs() < 1e-5,
        "the sweep missed the nearest pair: {swept} against {all_pairs}"
    );
    // The pairs passed each other within a metre, and the report says so.
    assert!(swept.is_finite() && swept < 1.0, "{swept}");
    let outcome = run_scene(&scene, |_| {});
    assert_eq!(outcome.report.min_robot_clearance_m, Some(swept));
    let limit = &outcome.report.expectations[0];
    assert_eq!(limit.name, "min_robot_clearance_m");
    assert_eq!(limit.passed, swept >= 0.02);
    // Robots of one cluster only: no pair counts.
    let alone = scene.file.clone();
    let mut alone = alone;
    alone.clusters.truncate(1);
    alone.robots.retain(|r| r.name.starts_with('e'));
    alone.expectations = Default::default();
    let alone = check_scene_file(alone, "alone.ron").unwrap();
    assert_eq!(run_scene(&alone, |_| {}).report.min_robot_clearance_m, None);
}

#[test]
fn the_robot_grid_finds_the_all_pairs_clearance_in_a_crossing_crowd_every_second() {
    // Forty pairs in two groups crossing each other, lanes 1.5 m apart and the groups'
    // lanes 0.75 m apart: the closest robots of different clusters stay well within the
    // grid's cell (the head-on pairs above, 8 m apart at first, take the sweep).
    let mut sim = HeadlessSim::new(240.0);
    for k in 0..40 {
        let (side, i) = (k % 2, k / 2);
        let (lane, rank) = (i % 5, i / 5);
        let direction = if side == 0 { 1.0 } else { -1.0 };
        let pair = ClusterBlueprint {
            mission: MissionSpec::pair_velocity((0.3 * direction, 0.0), 0.25),
            avoidance: Some(AvoidanceLaw::normalised_r2(0.03, 1.0)),
            ..ClusterBlueprint::pair(
                &format!("pair{k}"),
                "omnibot",
                ClusterSpacePose {
                    xc: -direction * (2.0 + 2.0 * rank as f64),
                    yc: 1.5 * lane as f64 + 0.75 * side as f64,
                    d: 0.25,
                    ..Default::default()
                },
            )
        };
        sim.spawn_cluster(&pair).unwrap();
    }
    sim.app_mut()
        .insert_resource(AllRobotPairsClearance(f64::INFINITY))
        .add_systems(FixedUpdate, all_robot_pairs.after(record_run));
    let mut first = None;
    for second in 1..=30 {
        sim.run_for(1.0);
        let grid = sim.metrics().min_robot_clearance_m;
        let all_pairs = sim.world().resource::<AllRobotPairsClearance>().0;
        assert!(
            (grid - all_pairs).abs() < 1e-5,
            "at {second} s: {grid} against {all_pairs}"
        );
        first.get_or_insert(grid);
    }
    let last = sim.metrics().min_robot_clearance_m;
    assert!(last < 0.5 && last < first.unwrap(), "{first:?} then {last}");
}

/// Rapier's own contact starts, which come at its 2 cm prediction distance.
#[derive(Resource, Default)]
struct RapierStarts(u32);

fn count_rapier_starts(
    mut events: MessageReader<bevy_rapier2d::prelude::CollisionEvent>,
    mut starts: ResMut<RapierStarts>,
) {
    for event in events.read() {
        if matches!(event, bevy_rapier2d::prelude::CollisionEvent::Started(..)) {
            starts.0 += 1;
        }
    }
}

/// An omnibot pair abreast driving east blind past one post at `post_y` (radius 5 cm,
/// x = 2 m): robot 1 runs along y = 0.25, robot 2 along y = -0.25.
fn blind_pair_past_a_post(post_y: f64) -> (u32, u32, f64) {
    let text = format!(
        r#"Scene(
    name: "past_a_post",
    duration_s: 30.0,
    world: (min: (-1.0, -2.0), max: (5.0, 2.0)),
    obstacles: [(name: "post", shape: Circle(radius_m: 0.05), position: (2.0, {post_y}))],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 0.5, y: 0.25)),
        (name: "b", chassis: "omnibot", pose: (x: 0.5, y: -0.25)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Velocity(centroid_velocity_m_s: (0.1, 0.0), d_m: 0.25),
        controller: (rate_hz: 10.0, gains: (yc: 1.0, d: 1.0, theta_c: 1.0, phi1: 1.0, phi2: 1.0)),
    )],
)"#
    );
    let scene = parse_scene(&text, "past_a_post.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.app_mut()
        .init_resource::<RapierStarts>()
        .add_systems(FixedUpdate, count_rapier_starts);
    sim.run_for(scene.file.duration_s);
    let rapier = sim.app_mut().world().resource::<RapierStarts>().0;
    let m = sim.metrics();
    (m.collisions, rapier, m.min_clearance_m)
}

#[test]
fn a_robot_passing_within_rapiers_prediction_distance_is_no_contact() {
    // Robot 1's body passes 1 cm from the post: Rapier starts a contact, the bodies never
    // meet.
    let (collisions, rapier, clearance) = blind_pair_past_a_post(0.25 + 0.15 + 0.01 + 0.05);
    assert!(rapier >= 1, "Rapier reported no contact within 2 cm");
    assert!(
        (0.005..0.015).contains(&clearance),
        "clearance {clearance} m"
    );
    assert_eq!(collisions, 0, "a near pass counted as a contact");
    // Robot 2 drives into a post on its line: one contact.
    let (collisions, _, clearance) = blind_pair_past_a_post(-0.25);
    assert_eq!(collisions, 1);
    assert!(clearance < 1e-3, "clearance {clearance} m");
}
