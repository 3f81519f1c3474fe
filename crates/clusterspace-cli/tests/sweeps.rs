//! Tests for sweeps: a sweep run whole and as shards (through an array job's environment)
//! then merged gives the same table; finished runs are skipped; bad fields and values are
//! refused before anything runs.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use clusterspace_cli::sweep::{Shard, load_sweep, run_sweep};

/// A folder of its own for `tag`, with the small scene (2 s) and a sweep over it:
/// 3 gains x 2 exponents x 2 seeds = 12 runs.
fn sweep_folder(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("clusterspace-sweep-{tag}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("small.ron"),
        common::SMALL_SCENE.replace("duration_s: 5.0", "duration_s: 2.0"),
    )
    .unwrap();
    std::fs::write(
        dir.join("gains.ron"),
        r#"Sweep(
    scene: "small.ron",
    grid: [
        (field: "clusters[0].avoidance.gain", values: [0.005, 0.01, 0.02]),
        (field: "clusters[0].avoidance.exponent", values: [1.0, 2.0]),
    ],
    seeds_per_point: 2,
)"#,
    )
    .unwrap();
    dir
}

fn clusterspace(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_clusterspace"));
    command.args(args);
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
    ] {
        command.env_remove(var);
    }
    for (k, v) in env {
        command.env(k, v);
    }
    command.output().unwrap()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_sweep_run_whole_and_as_merged_shards_gives_the_same_table() {
    let dir = sweep_folder("shards");
    let file = dir.join("gains.ron");
    let (whole, sharded) = (dir.join("whole"), dir.join("sharded"));
    let out = clusterspace(&["sweep", path(&file), "--out", path(&whole)], &[]);
    assert!(out.status.success(), "{out:?}");
    // Three tasks of a Slurm array --array=4-6, so that the index is ID - MIN.
    for id in ["4", "5", "6"] {
        let env = [
            ("SLURM_ARRAY_TASK_ID", id),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        let out = clusterspace(&["sweep", path(&file), "--out", path(&sharded)], &env);
        assert!(out.status.success(), "{out:?}");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let index = id.parse::<u64>().unwrap() - 4;
        assert!(stdout.contains(&format!("shard {index}/3")), "{stdout}");
        assert!(
            stdout.contains("4 runs (4 ran now, 0 already done)"),
            "{stdout}"
        );
    }
    let out = clusterspace(&["sweep", "merge", path(&sharded)], &[]);
    assert!(out.status.success(), "{out:?}");
    let table = std::fs::read_to_string(whole.join("sweep.csv")).unwrap();
    let merged = std::fs::read_to_string(sharded.join("sweep.csv")).unwrap();
    assert_eq!(table.lines().count(), 13, "a header and 12 runs");
    assert_eq!(
        merged, table,
        "the merged shards are the whole sweep, row for row"
    );
    assert!(
        table.starts_with("run,clusters[0].avoidance.gain,clusters[0].avoidance.exponent,seed,")
    );
    assert!(whole.join("sweep_min_clearance_m.png").exists());
    assert!(sharded.join("sweep_max_shape_error_m.png").exists());

    // A re-run task skips what is done; a Kubernetes Indexed Job's index works too.
    std::fs::remove_file(sharded.join("runs/run-000004.json")).unwrap();
    let out = clusterspace(
        &[
            "sweep",
            path(&file),
            "--out",
            path(&sharded),
            "--shards",
            "3",
        ],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    assert!(out.status.success(), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("4 runs (1 ran now, 3 already done)"),
        "{out:?}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn each_runs_values_and_seed_come_from_its_index_alone() {
    let dir = sweep_folder("index");
    let sweep = load_sweep(&dir.join("gains.ron")).unwrap();
    assert_eq!(sweep.run_count(), 12);
    let run = sweep.run(7);
    // Point 3 (gain 0.01, exponent 2) with the second seed.
    assert_eq!(run.values, [0.01, 2.0]);
    assert_eq!(run.seed, sweep.base.file.seed + 1);
    let scene = sweep.scene(7).unwrap();
    assert_eq!(scene.file.clusters[0].avoidance.unwrap().0.gain, 0.01);
    assert_eq!(scene.file.clusters[0].avoidance.unwrap().0.exponent, 2.0);
    // A shard's rows are the whole sweep's rows for its runs.
    let whole = run_sweep(&sweep, Shard::WHOLE, &dir.join("a"), false).unwrap();
    let shard = run_sweep(&sweep, Shard::new(2, 5).unwrap(), &dir.join("b"), false).unwrap();
    let picked: Vec<_> = whole
        .rows
        .iter()
        .filter(|r| r.k % 5 == 2)
        .cloned()
        .collect();
    assert_eq!(shard.rows, picked);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn random_samples_reproduce_and_stay_in_their_ranges() {
    let dir = sweep_folder("random");
    std::fs::write(
        dir.join("random.ron"),
        r#"Sweep(
    scene: "small.ron",
    random: (samples: 6, seed: 4, ranges: [
        (field: "clusters[0].avoidance.gain", min: 0.001, max: 0.1, log: true),
        (field: "clusters[0].controller.rate_hz", min: 1.0, max: 4.0),
    ]),
)"#,
    )
    .unwrap();
    let a = load_sweep(&dir.join("random.ron")).unwrap();
    let b = load_sweep(&dir.join("random.ron")).unwrap();
    assert_eq!(a.points, b.points);
    assert_eq!(a.points.len(), 6);
    for p in &a.points {
        assert!(
            (0.001..=0.1).contains(&p[0]) && (1.0..=4.0).contains(&p[1]),
            "{p:?}"
        );
    }
    let distinct: std::collections::BTreeSet<u64> =
        a.points.iter().map(|p| p[0].to_bits()).collect();
    assert_eq!(distinct.len(), 6);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_fields_and_values_are_refused_before_anything_runs() {
    let dir = sweep_folder("bad");
    let write = |text: &str| {
        std::fs::write(dir.join("bad.ron"), text).unwrap();
        load_sweep(&dir.join("bad.ron")).unwrap_err()
    };
    let error = write(
        r#"Sweep(scene: "small.ron", grid: [(field: "clusters[0].avoidance.gian", values: [1.0])])"#,
    );
    assert!(
        error.contains("unknown field `gian`") && error.contains("`gain`"),
        "{error}"
    );
    let error = write(
        r#"Sweep(scene: "small.ron", grid: [(field: "clusters[0].robots[0]", values: [1.0])])"#,
    );
    assert!(error.contains("is not a number"), "{error}");
    let error = write(
        r#"Sweep(scene: "small.ron", grid: [(field: "clusters[0].avoidance.exponent", values: [2.0, 0.5])])"#,
    );
    assert!(
        error.contains("run 1 (clusters[0].avoidance.exponent = 0.5)")
            && error.contains("clusters[0].avoidance.exponent"),
        "{error}"
    );
    let error = write(r#"Sweep(scene: "small.ron")"#);
    assert!(error.contains("nothing to vary"), "{error}");
    let error =
        write(r#"Sweep(scene: "small.ron", grid: [(field: "seed", values: [1.0])], typo: 1)"#);
    assert!(error.contains("bad.ron:1:"), "{error}");
    // Merging a folder with a missing run is refused, naming it.
    let sweep = load_sweep(&dir.join("gains.ron")).unwrap();
    let out = dir.join("partial");
    run_sweep(&sweep, Shard::new(0, 2).unwrap(), &out, false).unwrap();
    let error = clusterspace_cli::sweep::merge_shards(&out).unwrap_err();
    assert!(error.contains("6 of 12 runs are missing"), "{error}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_shipped_sweeps_and_the_guides_example_load_with_every_run_checked() {
    let root = common::root();
    for entry in std::fs::read_dir(root.join("sweeps")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ron") {
            load_sweep(&path).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let guide = include_str!("../../../docs/sweeps.md");
    let block = guide
        .split("```ron\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("docs/sweeps.md has a ron example");
    let file: clusterspace_cli::sweep::SweepFile = clusterspace::scene::ron_options()
        .from_str(block)
        .unwrap_or_else(|e| panic!("docs/sweeps.md: {e}"));
    let base =
        clusterspace::scene::load_scene(root.join("scenes/paper_iv_b_rotational.ron")).unwrap();
    let sweep = clusterspace_cli::sweep::plan(file, "docs/sweeps.md".into(), base).unwrap();
    assert_eq!(sweep.run_count(), 12);
}

#[test]
fn fields_reach_through_enum_variants_and_set_optional_numbers() {
    let root = common::root();
    let scene =
        clusterspace::scene::load_scene(root.join("scenes/paper_iv_b_rotational.ron")).unwrap();
    let fields = [
        "clusters[0].avoidance.angular.gain".to_string(),
        "clusters[0].mission.centroid_velocity_m_s[0]".to_string(),
        "clusters[0].avoidance.max_speed_m_s".to_string(),
    ];
    let file =
        clusterspace_cli::sweep::with_values(&scene.file, &fields, &[0.5, 0.03, 0.2]).unwrap();
    let cluster = &file.clusters[0];
    assert_eq!(
        cluster.avoidance.unwrap().0.angular,
        clusterspace::math::AngularLaw::Normalised { gain: 0.5 }
    );
    assert!(matches!(
        cluster.mission,
        clusterspace::scene::MissionSpec::Velocity {
            centroid_velocity_m_s: (0.03, _),
            ..
        }
    ));
    assert_eq!(cluster.avoidance.unwrap().0.max_speed_m_s, Some(0.2));
}
