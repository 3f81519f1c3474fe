//! Tests that the paper's three experiments, as scenes, reproduce its results (section IV)
//! headless, and that the JSON report has every documented key.
#![cfg(feature = "sim")]

use std::path::Path;

use clusterspace::runner::{RunOutcome, run_scene};
use clusterspace::scene::{DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN, load_scene, parse_scene};

fn run(file: &str) -> RunOutcome {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(file);
    let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    run_scene(&scene, |_| {})
}

/// Asserts every expectation of the run passed, listing the failures if not.
fn assert_expectations(outcome: &RunOutcome) {
    let failed: Vec<String> = outcome
        .report
        .expectations
        .iter()
        .filter(|e| !e.passed)
        .map(|e| format!("{}: value {} vs limit {}", e.name, e.value, e.limit))
        .collect();
    assert!(
        failed.is_empty(),
        "{}: failed expectations: {failed:?}",
        outcome.report.scene
    );
    assert!(!outcome.report.expectations.is_empty());
}

#[test]
fn paper_iv_a_diffdrive_holds_theta_c_and_separation_past_the_cardboard() {
    let outcome = run("paper_iv_a_diffdrive.ron");
    assert_expectations(&outcome);
    let c = &outcome.report.cluster;
    assert_eq!(outcome.report.collisions, 0);
    assert!(
        c.max_abs_theta_c_error_deg < 4.0,
        "theta_c within +-4 deg: {c:?}"
    );
    assert!(
        c.max_abs_separation_error_m < 0.5,
        "separation within +-0.5 m: {c:?}"
    );
    assert!(
        c.final_centroid[0] > 26.0,
        "passed the cardboard at x = 25 m: {c:?}"
    );
}

#[test]
fn paper_iv_b_translational_moves_as_one_keeping_theta_c() {
    let outcome = run("paper_iv_b_translational.ron");
    assert_expectations(&outcome);
    let c = &outcome.report.cluster;
    assert!(c.max_abs_theta_c_error_deg < 3.0, "{c:?}");
}

#[test]
fn paper_iv_b_rotational_reorients_through_the_centre_and_recovers() {
    let rotational = run("paper_iv_b_rotational.ron");
    assert_expectations(&rotational);
    let c = &rotational.report.cluster;
    assert!(
        c.max_abs_theta_c_error_deg > 30.0,
        "it must reorient: {c:?}"
    );
    assert!(c.final_theta_c_error_deg.abs() < 5.0, "and recover: {c:?}");
    // Through the centre: between the posts (y from 1.766 to 2.766 m) the centroid stays
    // near the middle while x passes them.
    let through = rotational
        .series
        .iter()
        .filter(|r| (1.95..2.2).contains(&r.true_cluster.xc));
    for row in through {
        assert!(
            (row.true_cluster.yc - 2.266).abs() < 0.2,
            "centroid at y = {} while passing the posts",
            row.true_cluster.yc
        );
    }
    // The angular term buys clearance in this tight field.
    let translational = run("paper_iv_b_translational.ron");
    assert!(
        rotational.report.min_clearance_m > translational.report.min_clearance_m,
        "rotational {:?} vs translational {:?}",
        rotational.report.min_clearance_m,
        translational.report.min_clearance_m
    );
}

#[test]
fn the_embedded_default_is_the_rotational_paper_scene() {
    let scene = parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN).unwrap();
    assert_eq!(scene.file.name, "paper_iv_b_rotational");
}

#[test]
fn the_json_report_has_every_documented_key() {
    let mut scene = parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN).unwrap();
    scene.file.duration_s = 2.0;
    let outcome = run_scene(&scene, |_| {});
    let json: serde_json::Value = serde_json::to_value(&outcome.report).unwrap();
    for key in [
        "scene",
        "seed",
        "sim_time_s",
        "wall_time_s",
        "steps",
        "collisions",
        "min_clearance_m",
        "cluster",
        "expectations",
    ] {
        assert!(json.get(key).is_some(), "report lacks {key}: {json}");
    }
    for key in [
        "max_abs_theta_c_error_deg",
        "rms_theta_c_error_deg",
        "max_abs_separation_error_m",
        "rms_separation_error_m",
        "final_centroid",
        "path_length_m",
    ] {
        assert!(
            json["cluster"].get(key).is_some(),
            "report lacks cluster.{key}"
        );
    }
    assert_eq!(json["steps"], 480);
    let first = &json["expectations"][0];
    for key in ["name", "limit", "value", "passed"] {
        assert!(first.get(key).is_some(), "expectation lacks {key}: {first}");
    }
}

#[test]
fn the_same_scene_and_seed_give_the_same_report_and_another_seed_does_not() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_iv_a_diffdrive.ron");
    let mut scene = load_scene(&path).unwrap();
    scene.file.duration_s = 20.0;
    let report = |seed: u64| {
        let mut scene = scene.clone();
        scene.file.seed = seed;
        let mut report = run_scene(&scene, |_| {}).report;
        report.wall_time_s = 0.0;
        report
    };
    assert_eq!(report(3), report(3), "the same seed must give the same run");
    assert_ne!(
        report(3).cluster,
        report(4).cluster,
        "the seed must drive the sensor noise"
    );
}
