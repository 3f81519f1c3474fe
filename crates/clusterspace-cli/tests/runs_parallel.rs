//! Tests for parallel runs: a scene played among others on a thread pool gives the same
//! report and series as played alone.

#[path = "../../../tests/common/mod.rs"]
mod common;

use clusterspace::runner::{RunOutcome, run_scene};
use clusterspace::scene::load_scene;
use clusterspace_cli::parallel::run_scenes;

/// The outcome with its wall-clock times zeroed, the one thing that may differ.
fn timeless(mut outcome: RunOutcome) -> RunOutcome {
    outcome.report = outcome.report.timeless();
    outcome
}

#[test]
fn a_run_in_a_parallel_batch_matches_the_same_run_alone() {
    let dir = common::root().join("scenes");
    let mut scenes = Vec::new();
    for (name, seed) in [
        ("paper_iv_a_diffdrive", 3),
        ("paper_iv_b_rotational", 5),
        ("paper_iv_b_rotational", 6),
        ("triangle_posts", 1),
    ] {
        let mut scene = load_scene(dir.join(format!("{name}.ron"))).unwrap();
        scene.file.seed = seed;
        scene.file.duration_s = 8.0;
        scenes.push(scene);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let together = pool.install(|| run_scenes(&scenes));
    assert_eq!(together.len(), scenes.len());
    for (scene, outcome) in scenes.iter().zip(together) {
        let alone = timeless(run_scene(scene, |_| {}));
        let outcome = timeless(outcome);
        assert_eq!(
            outcome.report, alone.report,
            "{} seed {}",
            scene.file.name, scene.file.seed
        );
        assert_eq!(outcome.series, alone.series, "{}", scene.file.name);
    }
}
