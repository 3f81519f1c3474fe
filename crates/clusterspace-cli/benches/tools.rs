//! Wall-clock cost of the tools' runs: a batch of runs on a thread pool, the dense post
//! field's first 40 s under each avoidance method, a planned path through a generated
//! field, and replay's parts: saving the world's state, and a seek (spawn, restore, step
//! to the time).

use std::path::Path;

use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::load_scene;
use clusterspace_cli::parallel::run_scenes;
use clusterspace_cli::replay::{branch_sim, capture_state};
use divan::Bencher;

fn main() {
    divan::main();
}

/// Simulated time per run, s.
const SIMULATED_S: f64 = 10.0;

/// The library's shipped scene `name`.
fn scene_path(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(format!("{name}.ron"))
}

/// Runs per batch in the parallel benchmark.
const BATCH_RUNS: usize = 8;

/// `BATCH_RUNS` runs of 10 s of the IV.B rotational scene (seeds 1 to 8) on a thread pool of
/// `threads` threads: the speed-up of 2 threads over 1 is the parallel scaling.
#[divan::bench(args = [1, 2], sample_count = 5)]
fn eight_runs_on_threads(bencher: Bencher, threads: usize) {
    let path = scene_path("paper_iv_b_rotational");
    let base = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let scenes: Vec<_> = (1..=BATCH_RUNS as u64)
        .map(|seed| {
            let mut scene = base.clone();
            scene.file.seed = seed;
            scene.file.duration_s = SIMULATED_S;
            scene
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    bencher.bench_local(|| pool.install(|| run_scenes(&scenes)));
}

/// The dense post field under `method` for 40 s: into the first row, stalled, and (for the
/// cluster law) its escape; the safety layer on for every method.
#[divan::bench(
    args = ["cluster", "robot-fields", "orca", "barrier"],
    sample_count = 5
)]
fn dense_posts_forty_seconds_by_method(bencher: Bencher, method: &str) {
    use clusterspace_cli::compare::Method;
    let scene = load_scene(scene_path("dense_posts")).unwrap_or_else(|e| panic!("{e}"));
    let mut file = Method::parse(method)
        .unwrap()
        .apply(scene.file.clone(), None)
        .unwrap();
    file.duration_s = 40.0;
    let scene = clusterspace::scene::check_scene_file(file, &scene.origin).unwrap();
    bencher.bench_local(|| run_scene(&scene, |_| {}));
}

/// A `Goal` mission's plan at the start of the generated field of seed 1 (`generate field
/// --formation F`): the A* over the lattice of 10 cm cells and 16 headings with every
/// robot's body checked, and the smoothing.
#[divan::bench(args = ["pair", "triangle", "five"], sample_count = 10)]
fn plan_through_a_generated_field(bencher: Bencher, formation: &str) {
    use clusterspace_cli::generate::{FieldFormation, FieldParams, obstacle_field};
    let formation = FieldFormation::ALL
        .into_iter()
        .find(|f| f.name() == formation)
        .unwrap();
    let file = obstacle_field(&FieldParams {
        seed: 1,
        formation,
        ..FieldParams::default()
    })
    .unwrap();
    let scene = clusterspace::scene::check_scene_file(file, "field_1.ron").unwrap();
    bencher.bench_local(|| scene.plans_at_start());
}

/// The IV.B rotational scene's world after 50 s.
fn iv_b_at_50_s() -> (clusterspace::scene::Scene, HeadlessSim) {
    let path = scene_path("paper_iv_b_rotational");
    let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(50.0);
    (scene, sim)
}

/// A state keyframe as the recorder writes it: captured and written as JSON.
#[divan::bench(sample_count = 50)]
fn save_a_state_keyframe(bencher: Bencher) {
    let (_, mut sim) = iv_b_at_50_s();
    bencher.bench_local(|| {
        let state = capture_state(sim.world_mut()).unwrap();
        serde_json::to_vec(&state).unwrap()
    });
}

/// A replay's seek to `ticks_after` ticks past a keyframe: the scene spawned afresh, the
/// keyframe restored, the ticks run (240 is the most a 1 s keyframe period asks).
#[divan::bench(args = [0, 120, 240], sample_count = 20)]
fn seek_past_a_keyframe(bencher: Bencher, ticks_after: u64) {
    let (scene, mut sim) = iv_b_at_50_s();
    let keyframe = capture_state(sim.world_mut()).unwrap();
    let at_s = 50.0 + ticks_after as f64 / scene.file.physics_rate_hz;
    bencher.bench_local(|| branch_sim(&scene, &keyframe, at_s).unwrap());
}
