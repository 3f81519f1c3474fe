//! The long run (not in CI: it takes a quarter of an hour or more): one simulated hour of
//! 1,000 robots (500 pairs, each touring its own square, seen by the noisy overhead
//! tracker, avoiding its neighbours) stays finite and its memory flat.
//!
//! ```text
//! cargo test --release --test long_run -- --ignored --nocapture
//! LONG_RUN_S=120 cargo test --release --test long_run -- --ignored --nocapture   # shorter
//! ```
//! It prints its figures (BENCHMARKS.md, "Long run").
#![cfg(feature = "sim")]

use std::time::Instant;

use bevy::prelude::*;
use clusterspace::chassis::Chassis;
use clusterspace::control::AvoidanceLaw;
use clusterspace::metrics::RunSeries;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{
    ClusterKindSpec, ClusterSpec, ControllerSpec, MissionSpec, RobotSpec, SceneFile, SensingSpec,
    WaypointSpec, WorldSpec, parse_scene, scene_to_ron,
};

/// Pairs along each side of the grid, and its pitch, m.
const GRID: usize = 25;
const PITCH_M: f64 = 4.0;
/// Side of each pair's square tour, m, and its speed, m/s (a lap in 80 s).
const SQUARE_M: f64 = 2.0;
const SPEED_M_S: f64 = 0.1;

/// 500 pairs on a 25 x 20 grid, each touring its own square for `duration_s`.
fn long_run_scene(duration_s: f64) -> SceneFile {
    let (columns, rows) = (GRID, 20);
    let laps = (duration_s * SPEED_M_S / (4.0 * SQUARE_M)).ceil() as usize + 1;
    let mut robots = Vec::new();
    let mut clusters = Vec::new();
    for k in 0..columns * rows {
        let (x0, y0) = (
            3.0 + PITCH_M * (k % columns) as f64,
            3.0 + PITCH_M * (k / columns) as f64,
        );
        let (a, b) = (format!("p{k}a"), format!("p{k}b"));
        // theta_c = 0: robot 1 is +y of robot 2.
        robots.push(RobotSpec::new(&a, "omnibot", (x0, y0 + 0.25), 0.0));
        robots.push(RobotSpec::new(&b, "omnibot", (x0, y0 - 0.25), 0.0));
        let corners = [
            (x0 + SQUARE_M, y0),
            (x0 + SQUARE_M, y0 + SQUARE_M),
            (x0, y0 + SQUARE_M),
            (x0, y0),
        ];
        let waypoints = (0..laps)
            .flat_map(|_| corners)
            .map(|(x, y)| WaypointSpec::pair(x, y, 0.25, 0.0, SPEED_M_S))
            .collect();
        clusters.push(ClusterSpec {
            name: format!("pair{k}"),
            kind: ClusterKindSpec::Pair,
            robots: vec![a, b],
            mission: MissionSpec::Waypoints { waypoints },
            // 0.5/s on every variable.
            controller: ControllerSpec {
                rate_hz: 4.0,
                ..ControllerSpec::default()
            },
            avoidance: Some(AvoidanceLaw::normalised_r2(0.03, 1.0)),
            method: Default::default(),
            escape: None,
            safety: None,
            sensing: SensingSpec {
                robots: clusterspace::control::PoseSensing::Vision,
                obstacles: clusterspace::control::ObstacleSensing::Vision,
                ..SensingSpec::default()
            },
        });
    }
    let width = 6.0 + PITCH_M * columns as f64;
    let height = 6.0 + PITCH_M * rows as f64;
    SceneFile {
        name: "long_run".into(),
        description: "500 pairs touring squares under the noisy overhead tracker".into(),
        seed: 11,
        duration_s,
        physics_rate_hz: 240.0,
        world: WorldSpec {
            min: (0.0, 0.0),
            max: (width, height),
            floor_friction: clusterspace::chassis::DEFAULT_FLOOR_FRICTION,
            map: Default::default(),
        },
        obstacles: Vec::new(),
        robots,
        clusters,
        tracker: Default::default(),
        gps_bias: Default::default(),
        expectations: Default::default(),
        faults: Vec::new(),
        cluster: None,
        controller: None,
        avoidance: None,
        sensing: None,
    }
}

/// This process's peak and current resident set sizes, KiB (Linux).
fn rss_kib() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

#[test]
#[ignore = "a quarter of an hour or more; run it with --ignored (see the file's docs)"]
fn an_hour_of_a_thousand_robots_stays_finite_with_flat_memory() {
    let duration_s: f64 = std::env::var("LONG_RUN_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3600.0);
    let file = long_run_scene(duration_s);
    let scene = parse_scene(&scene_to_ron(&file), "long_run").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene.robots.len(), 1000);
    let mut sim = HeadlessSim::from_scene(&scene);
    // No CSV is written: the series is not kept, as `clusterspace run` without --csv.
    sim.world_mut().resource_mut::<RunSeries>().recording = false;
    let started = Instant::now();
    let minute_s = 60.0f64.min(duration_s);
    sim.run_for(minute_s);
    let (peak_after_minute, rss_after_minute) = rss_kib();
    let mut last_report = Instant::now();
    while sim.time_s() + 1e-6 < duration_s && !sim.halted() {
        sim.run_for(60.0f64.min(duration_s - sim.time_s()));
        if last_report.elapsed().as_secs() >= 60 || std::env::var_os("LONG_RUN_VERBOSE").is_some() {
            let (peak, rss) = rss_kib();
            eprintln!(
                "t = {:.0} s, wall {:.0} s, peak RSS {peak} KiB, RSS {rss} KiB",
                sim.time_s(),
                started.elapsed().as_secs_f64()
            );
            last_report = Instant::now();
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let (peak_end, rss_end) = rss_kib();
    assert!(sim.halt().is_none(), "halted: {:?}", sim.halt());
    let world = sim.world_mut();
    let mut robots = world.query_filtered::<&Transform, With<Chassis>>();
    assert!(
        robots
            .iter(world)
            .all(|t| t.translation.is_finite() && t.rotation.is_finite())
    );
    let report = sim.report("long_run");
    let json = serde_json::to_string(&report).unwrap();
    assert!(!json.contains("NaN") && !json.contains("inf"));
    eprintln!(
        "long run: {:.0} s simulated in {wall_s:.0} s wall ({:.2}x real time), {} ticks; \
         peak RSS {peak_after_minute} KiB after the first minute ({rss_after_minute} KiB \
         resident), {peak_end} KiB at the end ({rss_end} KiB resident, {:+.1} %); \
         collisions {}, largest shape error {:.3} m",
        report.sim_time_s,
        report.sim_time_s / wall_s,
        report.steps,
        100.0 * (peak_end as f64 / peak_after_minute as f64 - 1.0),
        report.collisions,
        report
            .clusters
            .iter()
            .map(|c| c.max_shape_error_m)
            .fold(0.0, f64::max),
    );
    assert!(
        peak_end as f64 <= 1.10 * peak_after_minute as f64,
        "peak RSS grew from {peak_after_minute} KiB to {peak_end} KiB"
    );
}
