//! Wall-clock cost of a crowd: two-robot clusters in two groups that cross a room towards
//! each other (ground-truth sensing, the avoidance law with a 1 m detection radius), with
//! every system of the tick: sensors, controller, chassis, Rapier, metrics. One sample is
//! 0.1 s of simulated time (24 ticks at 240 Hz), after a 1 s warm-up.
//!
//! Before the samples it prints the scaling table of BENCHMARKS.md: the cost per tick at
//! 10, 100, 1,000 and 10,000 robots, the exponent of a least-squares fit of
//! cost = a * robots^b, and the resident memory each robot adds; then 10,000 robots with
//! every robot's sonar ring on (AmigoBot rings on their firing schedule, the avoidance
//! seeing through them).

#[path = "support/crowd.rs"]
mod crowd;

use std::time::Instant;

use clusterspace::control::ObstacleSensing;
use clusterspace::scene::SensingSpec;
use crowd::crowd;
use divan::Bencher;

fn main() {
    print_scaling();
    divan::main();
}

/// Simulated time per sample, s.
const SAMPLE_S: f64 = 0.1;

/// Resident set size of this process, bytes (Linux; 0 elsewhere).
fn resident_bytes() -> f64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: f64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|p| p.parse().ok())
        .unwrap_or(0.0);
    pages * 4096.0
}

/// Prints the cost per tick (fastest of 3 samples of 24 ticks) and the memory per robot
/// for 5 to 5,000 clusters, and the exponent of the cost's power-law fit in robots.
fn print_scaling() {
    println!("crowd scaling (ticks at 240 Hz, fastest of 3 samples of 24 ticks):");
    println!("| robots | sensing | per tick | simulated / wall | resident memory per robot |");
    println!("|---|---|---|---|---|");
    let ground_truth = SensingSpec::default();
    let sonar = SensingSpec {
        obstacles: ObstacleSensing::Sonar,
        ..Default::default()
    };
    let mut points = Vec::new();
    for (clusters, sensing, name) in [
        (5, &ground_truth, "ground truth"),
        (50, &ground_truth, "ground truth"),
        (500, &ground_truth, "ground truth"),
        (5000, &ground_truth, "ground truth"),
        (5000, &sonar, "sonar rings"),
    ] {
        let robots = 2 * clusters;
        let before = resident_bytes();
        let mut sim = crowd(clusters, sensing);
        let per_robot_kib = (resident_bytes() - before) / robots as f64 / 1024.0;
        let per_tick_s = (0..3)
            .map(|_| {
                let started = Instant::now();
                sim.step(24);
                started.elapsed().as_secs_f64() / 24.0
            })
            .fold(f64::INFINITY, f64::min);
        println!(
            "| {robots} | {name} | {:.1} us | {:.2}x | {per_robot_kib:.1} KiB |",
            per_tick_s * 1e6,
            1.0 / 240.0 / per_tick_s
        );
        if std::ptr::eq(sensing, &ground_truth) {
            points.push(((robots as f64).ln(), per_tick_s.ln()));
        }
        drop(sim);
    }
    let n = points.len() as f64;
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let slope = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / points.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    println!("fit (ground truth): cost per tick ~ robots^{slope:.2}");
    println!(
        "compute task pool: {} threads",
        bevy::tasks::ComputeTaskPool::get().thread_num()
    );
}

#[divan::bench(args = [10, 50, 500], sample_count = 10)]
fn a_tenth_of_a_simulated_second(bencher: Bencher, clusters: usize) {
    let mut sim = crowd(clusters, &SensingSpec::default());
    bencher.bench_local(|| sim.run_for(SAMPLE_S));
}
