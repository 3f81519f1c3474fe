//! Tests that the paper's three experiments, as scenes, reproduce its results (section IV)
//! headless, that their obstacles stand in the cluster's path (without avoidance the
//! robots hit them).
#![cfg(feature = "sim")]

mod common;

use std::path::Path;

use clusterspace::runner::{RunOutcome, run_scene};
use clusterspace::scene::{DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN, Scene, load_scene, parse_scene};

fn load(file: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(file);
    load_scene(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn run(file: &str) -> RunOutcome {
    run_scene(&load(file), |_| {})
}

/// Asserts every expectation of the run passed, listing the failures if not, and that
/// the scene has some.
fn assert_expectations(outcome: &RunOutcome) {
    common::assert_expectations_passed(outcome, "");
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
        c.max_abs_separation_error_m.unwrap() < 0.5,
        "separation within +-0.5 m: {c:?}"
    );
    assert!(
        c.final_centroid[0] > 26.0,
        "passed the cardboard at x = 25 m: {c:?}"
    );
}

/// The middle of the gap between the IV.B posts, y, m, and the x of their line.
const GAP_MIDDLE_Y_M: f64 = 2.286;
const POSTS_X_M: f64 = 2.0;

/// Every paper scene with avoidance switched off: its obstacles are in the cluster's path.
#[test]
fn paper_obstacles_stand_in_the_clusters_path() {
    for file in [
        "paper_iv_a_diffdrive.ron",
        "paper_iv_b_translational.ron",
        "paper_iv_b_rotational.ron",
    ] {
        let mut scene = load(file);
        scene.clusters[0].controller.avoidance = None;
        let outcome = run_scene(&scene, |_| {});
        assert!(
            outcome.report.collisions > 0,
            "{file}: without avoidance the pair must hit an obstacle: {:?}",
            outcome.report
        );
        assert!(outcome.report.min_clearance_m.unwrap() <= 0.0);
    }
}

/// The centroid's y where it crosses the posts' line, m.
fn centroid_y_at_the_posts(outcome: &RunOutcome) -> f64 {
    outcome
        .first_rows()
        .iter()
        .min_by(|a, b| {
            let gap =
                |r: &clusterspace::metrics::SeriesRow| (r.true_cluster.xc() - POSTS_X_M).abs();
            gap(a).total_cmp(&gap(b))
        })
        .expect("a series")
        .true_cluster
        .yc()
}

#[test]
fn paper_iv_b_translational_moves_as_one_evenly_through_the_two_posts() {
    let outcome = run("paper_iv_b_translational.ron");
    assert_expectations(&outcome);
    let c = &outcome.report.cluster;
    assert_eq!(outcome.report.collisions, 0);
    assert!(c.max_abs_theta_c_error_deg < 5.0, "theta_c held: {c:?}");
    assert!(
        c.max_abs_separation_error_m.unwrap() < 0.01,
        "separation held: {c:?}"
    );
    // It starts 0.20 m off the gap's middle and crosses the posts' line near it.
    let start_y = outcome.first_rows()[0].true_cluster.yc();
    assert!((start_y - GAP_MIDDLE_Y_M - 0.2).abs() < 1e-3, "{start_y}");
    let y = centroid_y_at_the_posts(&outcome);
    assert!(
        (y - GAP_MIDDLE_Y_M).abs() < 0.04,
        "the centroid crosses the posts' line at y = {y}, the gap's middle is {GAP_MIDDLE_Y_M}"
    );
    assert!(
        c.final_centroid[0] > POSTS_X_M + 1.0,
        "and drives on: {c:?}"
    );
}

#[test]
fn paper_iv_b_rotational_reorients_through_the_centre_and_recovers() {
    let rotational = run("paper_iv_b_rotational.ron");
    assert_expectations(&rotational);
    let c = &rotational.report.cluster;
    assert_eq!(rotational.report.collisions, 0);
    assert!(
        c.max_abs_theta_c_error_deg > 30.0,
        "it must reorient: {c:?}"
    );
    assert!(c.final_theta_c_error_deg.abs() < 5.0, "and recover: {c:?}");
    assert!(
        c.max_abs_separation_error_m.unwrap() < 0.01,
        "holding its shape: {c:?}"
    );
    // Robot 1 is blocked by post_a (above): it swings back, a counter-clockwise turn, so
    // theta_c (clockwise positive) goes negative.
    let most_turned = rotational
        .first_rows()
        .iter()
        .map(|r| r.true_cluster[3])
        .min_by(f64::total_cmp)
        .unwrap();
    assert!(most_turned < -30f64.to_radians(), "{most_turned}");
    // Through the centre: the centroid crosses the posts' line between them, near the
    // middle.
    let y = centroid_y_at_the_posts(&rotational);
    assert!((y - GAP_MIDDLE_Y_M).abs() < 0.08, "crossed at y = {y}");
    // The angular term buys clearance in this tight field.
    let translational = run("paper_iv_b_translational.ron");
    assert!(
        rotational.report.min_clearance_m.unwrap()
            > translational.report.min_clearance_m.unwrap() + 0.02,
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
fn the_same_scene_and_seed_give_the_same_report_and_another_seed_does_not() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_iv_a_diffdrive.ron");
    let mut scene = load_scene(&path).unwrap();
    scene.file.duration_s = 20.0;
    let report = |seed: u64| {
        let mut scene = scene.clone();
        scene.file.seed = seed;
        run_scene(&scene, |_| {}).report.timeless()
    };
    assert_eq!(report(3), report(3), "the same seed must give the same run");
    assert_ne!(
        report(3).cluster,
        report(4).cluster,
        "the seed must drive the sensor noise"
    );
}
