//! Wall-clock cost of the headless runner: 10 s of simulated time of each of the paper's
//! scenes (chassis, sensors, controller, metrics, Rapier), from spawn to report.

use std::path::Path;

use clusterspace::runner::run_scene;
use clusterspace::scene::load_scene;
use divan::Bencher;

fn main() {
    divan::main();
}

/// Simulated time per run, s.
const SIMULATED_S: f64 = 10.0;

#[divan::bench(
    args = ["paper_iv_a_diffdrive", "paper_iv_b_translational", "paper_iv_b_rotational"],
    sample_count = 10
)]
fn ten_simulated_seconds(bencher: Bencher, scene: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(format!("{scene}.ron"));
    let mut scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    scene.file.duration_s = SIMULATED_S;
    bencher.bench_local(|| run_scene(&scene, |_| {}));
}
