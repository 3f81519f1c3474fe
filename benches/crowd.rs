//! Wall-clock cost of a crowd: two-robot clusters in two groups that cross a room towards
//! each other (ground-truth sensing, the avoidance law with a 1 m detection radius), with
//! every system of the tick: sensors, controller, chassis, Rapier, metrics. One sample is
//! 0.1 s of simulated time (24 ticks at 240 Hz), after a 1 s warm-up.

#[path = "support/crowd.rs"]
mod crowd;

use crowd::crowd;
use divan::Bencher;

fn main() {
    divan::main();
}

/// Simulated time per sample, s.
const SAMPLE_S: f64 = 0.1;

#[divan::bench(args = [10, 50, 500], sample_count = 10)]
fn a_tenth_of_a_simulated_second(bencher: Bencher, clusters: usize) {
    let mut sim = crowd(clusters);
    bencher.bench_local(|| sim.run_for(SAMPLE_S));
}
