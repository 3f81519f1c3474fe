//! Tests for the faults a scene declares: each does what it promises while its window
//! lasts, the cluster recovers after it, and the report lists the faults that fired.
#![cfg(feature = "sim")]

use bevy::prelude::*;
use bevy_rapier2d::prelude::Velocity;
use clusterspace::chassis::{Chassis, CommandWatchdog, WheelStates};
use clusterspace::control::{
    Cluster, ClusterEstimate, ControlStatus, ControllerClock, Obstacle, RobotFilter,
};
use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::{Scene, check_scene_file, parse_scene};
use clusterspace::sensors::{CompassReading, GpsFix, SonarReadings};

/// An omnibot pair 1 m apart driving from x = 2 m to a waypoint at x = 8 m at 0.2 m/s,
/// with `{sensing}` and `{faults}` to fill in.
const SCENE: &str = r#"Scene(
    name: "faults",
    seed: 3,
    duration_s: 40.0,
    world: (min: (0.0, 0.0), max: (10.0, 10.0)),
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 2.0, y: 6.0)),
        (name: "b", chassis: "omnibot", pose: (x: 2.0, y: 4.0)),
    ],
    clusters: [(
        robots: ["a", "b"],
        mission: Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)]),
        controller: (rate_hz: 2.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5, phi1: 0.5, phi2: 0.5)),
        avoidance: (gain: 0.01, exponent: 2.0, detection_radius_m: 1.0),
        sensing: SENSING,
    )],
    faults: [FAULTS],
)
"#;

/// The scene with `sensing` and `faults` filled in, checked.
fn scene(sensing: &str, faults: &str) -> Scene {
    let text = SCENE.replace("SENSING", sensing).replace("FAULTS", faults);
    parse_scene(&text, "faults.ron").unwrap_or_else(|e| panic!("{e}"))
}

/// The robot called `name`.
fn robot(sim: &mut HeadlessSim, name: &str) -> Entity {
    let world = sim.world_mut();
    let mut q = world.query::<(Entity, &Name, &Chassis)>();
    q.iter(world)
        .find(|(_, n, _)| n.as_str() == name)
        .map(|(e, ..)| e)
        .unwrap_or_else(|| panic!("no robot {name}"))
}

/// The cluster's entity.
fn cluster(sim: &mut HeadlessSim) -> Entity {
    let world = sim.world_mut();
    let mut q = world.query_filtered::<Entity, With<Cluster>>();
    q.single(world).unwrap()
}

/// The fastest robot's speed, m/s.
fn top_speed(sim: &mut HeadlessSim) -> f32 {
    let world = sim.world_mut();
    let mut q = world.query_filtered::<&Velocity, With<Chassis>>();
    q.iter(world).map(|v| v.linear.length()).fold(0.0, f32::max)
}

fn status(sim: &mut HeadlessSim) -> ControlStatus {
    let c = cluster(sim);
    *sim.world().get::<ControlStatus>(c).unwrap()
}

/// Steps to simulated time `t_s`.
fn run_to(sim: &mut HeadlessSim, t_s: f64) {
    let left = t_s - sim.time_s();
    sim.run_for(left.max(0.0));
}

#[test]
fn a_dead_wheel_delivers_no_torque_and_the_cluster_recovers_after() {
    let scene = scene(
        "(robots: GroundTruth, obstacles: GroundTruth)",
        r#"(kind: DeadWheel(robot: "a", wheel: 0), from_s: 2.0, until_s: 6.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene);
    let a = robot(&mut sim, "a");
    run_to(&mut sim, 2.0);
    let mut other_wheels_pushed = 0.0f64;
    while sim.time_s() < 5.99 {
        sim.step(1);
        let wheels = sim.world().get::<WheelStates>(a).unwrap();
        assert_eq!(
            wheels.delivered_torque_n_m[0],
            0.0,
            "a dead motor delivers nothing at t = {}",
            sim.time_s()
        );
        assert!(
            wheels.torque_command_n_m[0] != 0.0 || sim.time_s() < 2.5,
            "its loop still asks"
        );
        other_wheels_pushed = other_wheels_pushed.max(wheels.delivered_torque_n_m[1].abs());
    }
    assert!(other_wheels_pushed > 0.0, "the other motors still work");
    let during = sim.metrics().clusters[0].shape_error_m.max_abs;
    run_to(&mut sim, 7.0);
    let wheels = sim.world().get::<WheelStates>(a).unwrap();
    assert!(
        wheels.delivered_torque_n_m[0] != 0.0,
        "the motor works again after the window"
    );
    run_to(&mut sim, 40.0);
    let report = sim.report("faults");
    let c = &report.cluster;
    assert!(c.final_shape_error_m < 0.02, "recovered: {c:?}");
    assert!(
        (c.final_centroid[0] - 8.0).abs() < 0.05,
        "reached the waypoint: {c:?}"
    );
    assert!(during > 0.0);
    assert_eq!(report.faults.len(), 1);
    assert_eq!(report.faults[0].kind, "DeadWheel");
    assert_eq!(report.faults[0].fault, r#"dead wheel 0 of robot "a""#);
    assert!((report.faults[0].fired_at_s - 2.0).abs() < 1e-6);
    assert!((report.faults[0].ended_at_s.unwrap() - 6.0).abs() < 1e-6);
}

#[test]
fn a_weak_wheel_gets_its_share_of_the_torque_and_a_full_share_changes_nothing() {
    let weak = scene(
        "(robots: GroundTruth, obstacles: GroundTruth)",
        r#"(kind: WeakWheel(robot: "b", wheel: 1, torque_fraction: 0.25), from_s: 1.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&weak);
    let b = robot(&mut sim, "b");
    let stall = sim.world().get::<Chassis>(b).unwrap().0.wheels[1]
        .motor
        .stall_torque_n_m;
    run_to(&mut sim, 1.0);
    let mut largest = 0.0f64;
    for _ in 0..240 * 5 {
        sim.step(1);
        let w = sim.world().get::<WheelStates>(b).unwrap();
        largest = largest.max(w.delivered_torque_n_m[1].abs());
        assert!(
            w.delivered_torque_n_m[1].abs() <= 0.25 * stall + 1e-12,
            "{} N m is over a quarter of the {stall} N m stall torque",
            w.delivered_torque_n_m[1]
        );
    }
    assert!(largest > 0.0);
    // A share of 1 is a healthy motor: the run is bit for bit the one without the fault.
    let full = scene(
        "(robots: GroundTruth, obstacles: GroundTruth)",
        r#"(kind: WeakWheel(robot: "b", wheel: 1, torque_fraction: 1.0), from_s: 1.0)"#,
    );
    let healthy = scene("(robots: GroundTruth, obstacles: GroundTruth)", "");
    let (full, healthy) = (run_scene(&full, |_| {}), run_scene(&healthy, |_| {}));
    assert_eq!(full.series, healthy.series);
    assert_eq!(full.report.faults.len(), 1);
    assert!(healthy.report.faults.is_empty());
}

/// Asserts the cluster is stopped (status `why`, robots still) over `[from_s, to_s]`,
/// and tracking and moving by `resumed_s`.
fn assert_stops_and_resumes(
    sim: &mut HeadlessSim,
    from_s: f64,
    to_s: f64,
    why: ControlStatus,
    resumed_s: f64,
) {
    run_to(sim, from_s);
    while sim.time_s() + 0.05 < to_s {
        sim.step(12);
        assert_eq!(status(sim), why, "at t = {}", sim.time_s());
        let speed = top_speed(sim);
        assert!(speed < 0.01, "stopped at t = {}: {speed} m/s", sim.time_s());
    }
    run_to(sim, resumed_s);
    assert_eq!(status(sim), ControlStatus::Tracking, "resumed");
    assert!(
        top_speed(sim) > 0.05,
        "moving again: {} m/s",
        top_speed(sim)
    );
}

#[test]
fn a_vision_blackout_longer_than_the_staleness_limit_stops_the_cluster_and_it_resumes() {
    let scene = scene(
        "(robots: Vision, obstacles: GroundTruth)",
        "(kind: Blackout(sensor: Vision), from_s: 4.0, until_s: 8.0)",
    );
    let stale_after_s = scene.tracker.stale_after_s;
    assert!(stale_after_s < 0.5);
    let mut sim = HeadlessSim::from_scene(&scene);
    run_to(&mut sim, 3.9);
    assert_eq!(status(&mut sim), ControlStatus::Tracking);
    assert!(top_speed(&mut sim) > 0.05);
    // Stale after the limit, stopped at the next controller update and after braking.
    assert_stops_and_resumes(
        &mut sim,
        4.0 + stale_after_s + 1.5,
        8.0,
        ControlStatus::NoEstimate,
        10.0,
    );
    run_to(&mut sim, 40.0);
    let report = sim.report("faults");
    assert!(
        report.cluster.final_shape_error_m < 0.05,
        "{:?}",
        report.cluster
    );
    assert_eq!(
        report.faults[0].fault,
        "vision blackout on the whole camera"
    );
}

#[test]
fn gps_and_compass_blackouts_stop_the_cluster_until_fixes_come_again() {
    let scene = scene(
        "(robots: GpsCompass, obstacles: GroundTruth, gps: (sigma_m: 0.01), compass: (sigma_deg: 0.5))",
        r#"(kind: Blackout(sensor: Gps, robot: "a"), from_s: 4.0, until_s: 9.0),
           (kind: Blackout(sensor: Compass), from_s: 16.0, until_s: 20.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene);
    let a = robot(&mut sim, "a");
    let gps_stale_s = 0.325 + 2.0;
    run_to(&mut sim, 3.9);
    assert_eq!(status(&mut sim), ControlStatus::Tracking);
    assert!(!sim.world().get::<GpsFix>(a).unwrap().stale);
    assert_stops_and_resumes(
        &mut sim,
        4.0 + gps_stale_s + 1.5,
        9.0,
        ControlStatus::NoEstimate,
        12.0,
    );
    let compass_stale_s = 0.1 + 2.0 / 10.0;
    assert_stops_and_resumes(
        &mut sim,
        16.0 + compass_stale_s + 1.5,
        20.0,
        ControlStatus::NoEstimate,
        22.0,
    );
    assert!(!sim.world().get::<CompassReading>(a).unwrap().stale);
    let report = sim.report("faults");
    let faults: Vec<&str> = report.faults.iter().map(|f| f.fault.as_str()).collect();
    assert_eq!(
        faults,
        [
            r#"GPS blackout on robot "a""#,
            "compass blackout on every robot"
        ]
    );
}

#[test]
fn a_filtered_cluster_coasts_through_a_gps_blackout_until_its_uncertainty_passes_the_limit() {
    // The filter's random walk of 0.05 m per sqrt(s) grows the position uncertainty to at
    // most 5 cm between fixes, and past the 0.15 m limit some 9 s into the blackout; the
    // raw readings would be stale after 2.3 s.
    let mut scene = scene(
        "(robots: GpsCompass, obstacles: GroundTruth, gps: (sigma_m: 0.01), compass: (sigma_deg: 0.5),
          estimator: Ekf(position_sigma_m_per_sqrt_s: 0.05, max_position_sigma_m: 0.15))",
        r#"(kind: Blackout(sensor: Gps, robot: "a"), from_s: 4.0, until_s: 25.0)"#,
    );
    // Without the error every receiver shares, which drifts the fixes' frame by some
    // 0.1 m a second.
    scene.gps_common.enabled = false;
    let mut sim = HeadlessSim::from_scene(&scene);
    let a = robot(&mut sim, "a");
    let sigma = |sim: &HeadlessSim| {
        let filter = sim.world().get::<RobotFilter>(a).unwrap();
        filter.filter.as_ref().unwrap().belief().position_sigma_m()
    };
    run_to(&mut sim, 3.9);
    assert_eq!(status(&mut sim), ControlStatus::Tracking);
    let before = sigma(&sim);
    assert!(before < 0.06, "{before} m");
    // Coasting on odometry long after the raw fix went stale.
    run_to(&mut sim, 10.0);
    assert!(sim.world().get::<GpsFix>(a).unwrap().stale);
    assert_eq!(status(&mut sim), ControlStatus::Tracking);
    assert!(top_speed(&mut sim) > 0.05, "coasting");
    let coasting = sigma(&sim);
    assert!(coasting > before + 0.03 && coasting < 0.15, "{coasting} m");
    // Odometry kept the estimate on the robot meanwhile.
    let c = cluster(&mut sim);
    let measured = sim.world().get::<ClusterEstimate>(c).unwrap().robots[0].unwrap();
    let truth = sim.world().get::<Transform>(a).unwrap().translation;
    let off = (measured.position_m.x - f64::from(truth.x))
        .hypot(measured.position_m.y - f64::from(truth.y));
    assert!(off < 0.05, "the coasting estimate is {off} m off");
    // Beyond the limit: stopped until fixes come again.
    assert_stops_and_resumes(&mut sim, 16.0, 25.0, ControlStatus::NoEstimate, 28.0);
    assert!(sigma(&sim) < 0.06);
}

#[test]
fn a_sonar_blackout_blinds_the_cluster_which_stops_until_its_ring_pings_again() {
    let scene = scene(
        "(robots: GroundTruth, obstacles: Sonar)",
        r#"(kind: Blackout(sensor: Sonar, robot: "b"), from_s: 4.0, until_s: 8.0)"#,
    );
    let ring = scene.clusters[0].sensing.sonar.clone().unwrap();
    let cycle_s = ring.firing_interval_s * ring.transducers.len() as f64;
    let mut sim = HeadlessSim::from_scene(&scene);
    let b = robot(&mut sim, "b");
    run_to(&mut sim, 3.9);
    assert_eq!(status(&mut sim), ControlStatus::Tracking);
    run_to(&mut sim, 4.0);
    let last_ping = |sim: &HeadlessSim| {
        sim.world()
            .get::<SonarReadings>(b)
            .unwrap()
            .latest
            .iter()
            .flatten()
            .map(|r| r.time_s)
            .fold(f64::MIN, f64::max)
    };
    let before = last_ping(&sim);
    assert_stops_and_resumes(
        &mut sim,
        4.0 + cycle_s + 1.5,
        8.0,
        ControlStatus::ObstaclesUnseen,
        10.0,
    );
    assert!(last_ping(&sim) > 8.0, "the ring pings again");
    assert!(before <= 4.0 + 1e-9);
}

#[test]
fn frozen_sensors_repeat_their_last_reading_with_fresh_times() {
    // The tracker: robot a's measured pose holds while it moves.
    let scene_vision = scene(
        "(robots: Vision, obstacles: GroundTruth)",
        r#"(kind: Frozen(sensor: Vision, robot: "a"), from_s: 4.0, until_s: 6.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene_vision);
    let c = cluster(&mut sim);
    run_to(&mut sim, 4.5);
    let frozen = sim.world().get::<ClusterEstimate>(c).unwrap().robots[0].unwrap();
    run_to(&mut sim, 5.9);
    let later = sim.world().get::<ClusterEstimate>(c).unwrap().robots[0].unwrap();
    assert_eq!(frozen, later, "the frozen view repeats itself");
    assert_eq!(status(&mut sim), ControlStatus::Tracking, "and looks fresh");
    let b_then = sim.world().get::<ClusterEstimate>(c).unwrap().robots[1].unwrap();
    run_to(&mut sim, 12.0);
    let thawed = sim.world().get::<ClusterEstimate>(c).unwrap().robots[0].unwrap();
    assert_ne!(thawed, frozen, "the view moves again after the window");
    assert_ne!(b_then, frozen);
    run_to(&mut sim, 40.0);
    assert!(sim.report("faults").cluster.final_shape_error_m < 0.05);

    // GPS and compass: the fix's position and the heading hold, their times advance.
    let scene_gps = scene(
        "(robots: GpsCompass, obstacles: GroundTruth, gps: (sigma_m: 0.01), compass: (sigma_deg: 0.5))",
        r#"(kind: Frozen(sensor: Gps, robot: "a"), from_s: 4.0, until_s: 9.0),
           (kind: Frozen(sensor: Compass, robot: "a"), from_s: 4.0, until_s: 9.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene_gps);
    let a = robot(&mut sim, "a");
    run_to(&mut sim, 5.5);
    let fix = sim.world().get::<GpsFix>(a).unwrap().latest.unwrap();
    let heading = sim
        .world()
        .get::<CompassReading>(a)
        .unwrap()
        .latest
        .unwrap();
    run_to(&mut sim, 8.5);
    let fix_later = sim.world().get::<GpsFix>(a).unwrap().latest.unwrap();
    let heading_later = sim
        .world()
        .get::<CompassReading>(a)
        .unwrap()
        .latest
        .unwrap();
    assert_eq!(fix.position_m, fix_later.position_m);
    assert!(fix_later.time_s > fix.time_s + 2.0);
    assert_eq!(heading.heading_rad, heading_later.heading_rad);
    assert!(heading_later.time_s > heading.time_s + 2.0);
    run_to(&mut sim, 11.0);
    assert_ne!(
        sim.world()
            .get::<GpsFix>(a)
            .unwrap()
            .latest
            .unwrap()
            .position_m,
        fix.position_m
    );

    // Sonar: every transducer's range holds.
    let scene_sonar = scene(
        "(robots: GroundTruth, obstacles: Sonar)",
        r#"(kind: Frozen(sensor: Sonar, robot: "a"), from_s: 4.0, until_s: 9.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene_sonar);
    let a = robot(&mut sim, "a");
    run_to(&mut sim, 4.0);
    let ranges = |sim: &HeadlessSim| -> Vec<Option<f64>> {
        sim.world()
            .get::<SonarReadings>(a)
            .unwrap()
            .latest
            .iter()
            .map(|r| r.and_then(|r| r.range_m))
            .collect()
    };
    let at_freeze = ranges(&sim);
    run_to(&mut sim, 8.9);
    assert_eq!(ranges(&sim), at_freeze);
    assert_eq!(
        status(&mut sim),
        ControlStatus::Tracking,
        "a frozen ring looks alive"
    );
}

#[test]
fn a_shove_is_recovered_within_the_expectations_tolerance() {
    let scene = scene(
        "(robots: GroundTruth, obstacles: GroundTruth)",
        r#"(kind: Shove(robot: "a", impulse_n_s: (0.0, 3.0), angular_impulse_n_m_s: 0.2), from_s: 5.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene);
    let a = robot(&mut sim, "a");
    let mass = sim.world().get::<Chassis>(a).unwrap().0.body.mass_kg;
    run_to(&mut sim, 5.0);
    let before = sim.world().get::<Velocity>(a).unwrap().linear;
    sim.step(1);
    let after = sim.world().get::<Velocity>(a).unwrap().linear;
    let kick = f64::from(after.y - before.y);
    assert!(
        kick > 0.5 * 3.0 / mass,
        "the impulse moves the robot: {kick} m/s of {} m/s",
        3.0 / mass
    );
    run_to(&mut sim, 7.0);
    let displaced = sim.metrics().clusters[0].shape_error_m.max_abs;
    assert!(
        displaced > 0.05,
        "the shove pushed it out of shape: {displaced} m"
    );
    run_to(&mut sim, 40.0);
    let results = sim.check(&clusterspace::scene::ExpectationsSpec {
        max_final_shape_error_m: Some(0.02),
        max_final_theta_c_error_deg: Some(2.0),
        ..Default::default()
    });
    assert!(results.iter().all(|r| r.passed), "{results:?}");
    let report = sim.report("faults");
    assert_eq!(report.faults[0].kind, "Shove");
    assert_eq!(
        report.faults[0].ended_at_s,
        report.faults[0].fired_at_s.into()
    );
}

/// [`SCENE`] as velocity regulation along +x at 0.1 m/s (no feedback on the centroid, as
/// in the paper's IV.B runs), so that the avoidance law alone steers round what appears,
/// with `faults` and avoidance `enabled` or not (K = 0.05 m^2/s: at contact, 0.2 m from
/// a robot's centre, its repulsion outruns the drive even halved over the pair).
fn velocity_scene(faults: &str, enabled: bool) -> Scene {
    let text = SCENE
        .replace(
            "Waypoints(waypoints: [(xc: 8.0, yc: 5.0, d_m: 1.0, speed_m_s: 0.2)])",
            "Velocity(centroid_velocity_m_s: (0.1, 0.0), d_m: 1.0)",
        )
        .replace("gains: (xc: 0.5, yc: 0.5,", "gains: (xc: 0.0, yc: 0.0,")
        .replace(
            "avoidance: (gain: 0.01,",
            "avoidance: (gain: 0.05, angular: Normalised(gain: 1.0),",
        )
        .replace("SENSING", "(robots: GroundTruth, obstacles: GroundTruth)")
        .replace("FAULTS", faults);
    let mut file = parse_scene(&text, "velocity.ron")
        .unwrap_or_else(|e| panic!("{e}"))
        .file;
    if !enabled {
        file.clusters[0].avoidance = None;
    }
    check_scene_file(file, "velocity.ron").unwrap_or_else(|e| panic!("{e:?}"))
}

#[test]
fn an_obstacle_that_appears_in_the_path_is_kept_clear_of_and_goes_at_the_end_of_its_window() {
    let crate_fault = r#"(kind: Obstacle(obstacle: (name: "crate", shape: Circle(radius_m: 0.2), position: (5.0, 6.05))),
            from_s: 6.0, until_s: 30.0)"#;
    let scene = velocity_scene(crate_fault, true);
    let mut sim = HeadlessSim::from_scene(&scene);
    let obstacles = |sim: &mut HeadlessSim| {
        let world = sim.world_mut();
        let mut q = world.query_filtered::<&Name, With<Obstacle>>();
        q.iter(world).map(|n| n.to_string()).collect::<Vec<_>>()
    };
    run_to(&mut sim, 5.9);
    assert!(obstacles(&mut sim).is_empty());
    run_to(&mut sim, 6.1);
    assert_eq!(obstacles(&mut sim), ["crate"]);
    run_to(&mut sim, 29.9);
    let report = sim.report("faults");
    assert_eq!(report.collisions, 0, "{report:?}");
    let clearance = report.min_clearance_m.unwrap();
    assert!(clearance > 0.1, "kept {clearance} m from it");
    assert_eq!(report.faults[0].fault, r#"obstacle "crate" appears"#);
    let held_at_x = report.cluster.final_centroid[0];
    run_to(&mut sim, 30.1);
    assert!(
        obstacles(&mut sim).is_empty(),
        "gone at the end of its window"
    );
    run_to(&mut sim, 40.0);
    let report = sim.report("faults");
    assert!(
        report.cluster.final_centroid[0] > held_at_x + 0.5,
        "on its way again once it has gone: {:?}",
        report.cluster
    );
    assert_eq!(report.faults[0].ended_at_s.map(f64::round), Some(30.0));
    // Without avoidance robot a drives into it: the test's obstacle is in the path.
    let blind = velocity_scene(crate_fault, false);
    assert!(run_scene(&blind, |_| {}).report.collisions > 0);
}

#[test]
fn a_lost_controller_sends_nothing_and_the_watchdogs_stop_the_robots_until_it_is_back() {
    let scene = scene(
        "(robots: GroundTruth, obstacles: GroundTruth)",
        r#"(kind: LostController(cluster: "cluster"), from_s: 4.0, until_s: 10.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene);
    let c = cluster(&mut sim);
    let a = robot(&mut sim, "a");
    let timeout_s = sim.world().get::<CommandWatchdog>(a).unwrap().timeout_s;
    assert!((timeout_s - 1.5).abs() < 1e-12, "three 2 Hz periods");
    run_to(&mut sim, 4.0);
    let updates = sim.world().get::<ControllerClock>(c).unwrap().updates;
    // The last update before the fault was at most one period (0.5 s) before it.
    run_to(&mut sim, 4.0 + timeout_s - 0.6);
    assert!(
        top_speed(&mut sim) > 0.05,
        "the last command holds until the watchdog"
    );
    run_to(&mut sim, 4.0 + timeout_s + 1.0);
    while sim.time_s() + 0.05 < 10.0 {
        sim.step(12);
        assert!(
            top_speed(&mut sim) < 0.01,
            "stopped at t = {}",
            sim.time_s()
        );
        assert!(sim.world().get::<CommandWatchdog>(a).unwrap().tripped);
    }
    assert_eq!(
        sim.world().get::<ControllerClock>(c).unwrap().updates,
        updates,
        "no controller update while it is lost"
    );
    run_to(&mut sim, 11.0);
    assert!(top_speed(&mut sim) > 0.05, "moving again");
    assert!(!sim.world().get::<CommandWatchdog>(a).unwrap().tripped);
    run_to(&mut sim, 40.0);
    let report = sim.report("faults");
    assert!(report.cluster.final_shape_error_m < 0.02);
    assert!((report.cluster.final_centroid[0] - 8.0).abs() < 0.05);
    assert_eq!(report.faults[0].kind, "LostController");
}

#[test]
fn a_fault_after_the_end_of_the_run_does_not_fire_or_appear_in_the_report() {
    let mut scene = scene(
        "(robots: GroundTruth, obstacles: GroundTruth)",
        r#"(kind: DeadWheel(robot: "a", wheel: 0), from_s: 30.0)"#,
    );
    scene.file.duration_s = 5.0;
    let outcome = run_scene(&scene, |_| {});
    assert!(outcome.report.faults.is_empty());
    let json = serde_json::to_string(&outcome.report).unwrap();
    assert!(json.contains(r#""faults":[]"#), "{json}");
}

#[test]
fn an_obstacle_leaving_while_a_camera_fault_is_scheduled_is_not_given_sensor_faults() {
    // Regression: when the crate left, the faults' states were set again over every
    // tracked target, the leaving crate among them, and inserting into it panicked.
    let scene = scene(
        "(robots: Vision, obstacles: Vision)",
        r#"(kind: Frozen(sensor: Vision), from_s: 1.0, until_s: 2.0),
           (kind: Obstacle(obstacle: (shape: Circle(radius_m: 0.2), position: (9.0, 9.0))), from_s: 1.5, until_s: 3.0)"#,
    );
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(4.0);
    let report = sim.report("faults");
    assert_eq!(report.faults.len(), 2);
    assert!(report.faults.iter().all(|f| f.ended_at_s.is_some()));
}
