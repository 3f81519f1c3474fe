//! Regression tests for the deadlock measure: a cluster holding its goal is not
//! deadlocked however long it rests, and one pushing into a wall it cannot pass is
//! deadlocked for the time it pushed, with efficacy over the same samples.
#![cfg(feature = "sim")]

mod common;

use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::{check_scene_file, parse_scene};

#[test]
fn a_formation_resting_at_its_last_waypoint_is_not_deadlocked() {
    // The five-robot arrowhead reaches its last waypoint well before 110 s; 40 s more of
    // rest, where the P law regulates a residual error of a fraction of a millimetre.
    let scene = common::shipped("formation_corridor.ron");
    let mut file = scene.file.clone();
    file.duration_s += 40.0;
    let scene = check_scene_file(file, &scene.origin).unwrap();
    let report = run_scene(&scene, |_| {}).report;
    let c = &report.cluster;
    let arrived = c.time_to_goal_s.expect("the formation reaches its goal");
    assert!(
        arrived < scene.file.duration_s - 40.0,
        "arrived at {arrived} s"
    );
    assert_eq!(c.deadlock_s, 0.0, "deadlocked while resting at the goal");
    let efficacy = c.efficacy.expect("the mission commanded motion");
    assert!((0.8..=1.05).contains(&efficacy), "efficacy {efficacy}");
}

/// An omnibot pair abreast (d = 1 m) driven east at 0.2 m/s into a wall across its path
/// at x = 5 m, with no avoidance.
const WALL_AHEAD: &str = r#"Scene(
    name: "wall_ahead",
    duration_s: 45.0,
    world: (min: (0.0, 0.0), max: (10.0, 10.0)),
    obstacles: [(name: "wall", shape: Wall(from: (5.0, 2.0), to: (5.0, 8.0)))],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 2.0, y: 5.5)),
        (name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.5)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Velocity(centroid_velocity_m_s: (0.2, 0.0), d_m: 0.5),
        controller: (rate_hz: 5.0, gains: (d: 0.5, theta_c: 0.5)),
    )],
)
"#;

#[test]
fn a_pair_pushing_into_a_wall_it_cannot_pass_is_deadlocked_for_the_time_it_pushed() {
    let scene = parse_scene(WALL_AHEAD, "wall_ahead.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    let mut touched_s = None;
    while sim.time_s() < scene.file.duration_s {
        sim.step(1);
        if touched_s.is_none() && sim.metrics().collisions > 0 {
            touched_s = Some(sim.time_s());
        }
    }
    let touched_s = touched_s.expect("the pair reaches the wall");
    assert!(
        (12.0..=16.0).contains(&touched_s),
        "touched at {touched_s} s"
    );
    let c = &sim.metrics().clusters[0];
    let pushed_s = sim.time_s() - touched_s;
    assert!(
        (c.deadlock_s - pushed_s).abs() <= 1.5,
        "deadlocked {:.2} s of the {pushed_s:.2} s it pushed",
        c.deadlock_s
    );
    // Efficacy counts the same samples: about the share of the commanded travel made
    // before the wall.
    let efficacy = c.efficacy().unwrap();
    assert!(efficacy < 0.6, "efficacy {efficacy}");
}
