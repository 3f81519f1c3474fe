//! Tests for the clearance metric: the obstacle index finds exactly the smallest
//! robot-obstacle distance that checking every pair finds, in a field of posts, also after
//! an obstacle moves.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::Collider;
use clusterspace::chassis::Chassis;
use clusterspace::control::Obstacle;
use clusterspace::math::{ClusterSpacePose, NoiseStream};
use clusterspace::metrics::record_run;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{AvoidanceSpec, ClusterBlueprint, MissionSpec, ObstacleSpec};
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
        avoidance: AvoidanceSpec::normalised_r2(0.01, 0.8),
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
