//! Tests that the documented potential-field deadlock (an obstacle centred on a robot's
//! path) and a dense post field stop the cluster-level law, that the report says how long
//! (`deadlock_s`, `max_deadlock_s`), that each escape passes them, and that the safety
//! layer keeps its distance where the field alone lets a robot touch a post.
#![cfg(feature = "sim")]

mod common;

use clusterspace::math::{EscapeField, EscapeMotion, EscapeParams};
use clusterspace::runner::{RunOutcome, run_scene};
use clusterspace::scene::{Scene, check_scene_file};

/// `scene` with each cluster's escape replaced by `escape`.
fn with_escape(scene: &Scene, escape: Option<EscapeParams>) -> Scene {
    let mut file = scene.file.clone();
    for cluster in &mut file.clusters {
        cluster.escape = escape.map(clusterspace::control::Escape);
    }
    check_scene_file(file, &scene.origin).unwrap_or_else(|e| panic!("{e:?}"))
}

fn escape(field: EscapeField, motion: EscapeMotion) -> Option<EscapeParams> {
    Some(EscapeParams {
        field,
        motion,
        window_s: 5.0,
        stall_fraction: 0.2,
    })
}

fn summary(outcome: &RunOutcome) -> String {
    let c = &outcome.report.cluster;
    format!(
        "collisions {}, clearance {:?}, deadlocked {:.1} s, final centroid {:?}, escapes {}",
        outcome.report.collisions,
        outcome.report.min_clearance_m,
        c.deadlock_s,
        c.final_centroid,
        c.escapes
    )
}

fn assert_passed(outcome: &RunOutcome) {
    common::assert_expectations_passed(outcome, &summary(outcome));
}

#[test]
fn the_board_centred_on_a_robots_path_deadlocks_the_cluster_law_without_an_escape() {
    let scene = common::shipped("deadlock_board.ron");
    let off = run_scene(&with_escape(&scene, None), |_| {});
    let c = &off.report.cluster;
    // Stuck in front of the board at x = 25 m from about 120 s of the 240 s run.
    assert!(c.final_centroid[0] < 25.0, "{}", summary(&off));
    assert!(c.deadlock_s > 60.0, "{}", summary(&off));
    assert_eq!(c.escapes, 0);
    let failed = common::failed_expectations(&off);
    assert!(
        failed.contains(&"max_deadlock_s") && failed.contains(&"min_final_centroid_x_m"),
        "{failed:?}"
    );
}

#[test]
fn a_vortex_escape_passes_the_centred_board() {
    let scene = common::shipped("deadlock_board.ron");
    let translating = run_scene(&scene, |_| {});
    assert_passed(&translating);
    assert!(translating.report.cluster.escapes > 0);
}

#[test]
fn a_dither_escape_passes_the_centred_board() {
    let scene = common::shipped("deadlock_board.ron");
    let dither = run_scene(
        &with_escape(
            &scene,
            escape(
                EscapeField::Dither {
                    gain: 2.0,
                    period_s: 2.0,
                },
                EscapeMotion::Translate,
            ),
        ),
        |_| {},
    );
    let c = &dither.report.cluster;
    assert_eq!(dither.report.collisions, 0, "{}", summary(&dither));
    assert!(c.final_centroid[0] > 30.0, "{}", summary(&dither));
}

#[test]
fn rotating_threads_a_gap_too_narrow_abreast_where_translating_goes_round_the_wall() {
    let scene = common::shipped("narrow_gap.ron");
    let rotating = run_scene(&scene, |_| {});
    assert_passed(&rotating);
    let c = &rotating.report.cluster;
    // Through the gap at y = 2 m: the centroid ends on its line, the pair turned about
    // 90 deg on the way.
    assert!(
        (c.final_centroid[1] - 2.0).abs() < 0.3,
        "{}",
        summary(&rotating)
    );
    assert!(c.max_abs_theta_c_error_deg > 60.0, "{}", summary(&rotating));
    let translating = run_scene(
        &with_escape(
            &scene,
            escape(EscapeField::Vortex { gain: 1.0 }, EscapeMotion::Translate),
        ),
        |_| {},
    );
    let t = &translating.report.cluster;
    assert!(
        (t.final_centroid[1] - 2.0).abs() > 1.5,
        "round the wall's end: {}",
        summary(&translating)
    );
    let off = run_scene(&with_escape(&scene, None), |_| {});
    assert!(
        off.report.cluster.final_centroid[0] < 3.0,
        "{}",
        summary(&off)
    );
}

#[test]
fn the_dense_post_field_stops_the_pair_without_an_escape_and_is_crossed_with_one() {
    let scene = common::shipped("dense_posts.ron");
    let on = run_scene(&scene, |_| {});
    assert_passed(&on);
    let off = run_scene(&with_escape(&scene, None), |_| {});
    let c = &off.report.cluster;
    assert!(
        c.final_centroid[0] < 3.0,
        "before the first row: {}",
        summary(&off)
    );
    assert!(c.deadlock_s > 60.0, "{}", summary(&off));
    assert!(
        off.report
            .expectations
            .iter()
            .any(|e| e.name == "max_deadlock_s" && !e.passed)
    );
}

#[test]
fn the_safety_layer_keeps_its_distance_where_the_field_alone_touches_a_post() {
    let scene = common::shipped("dense_posts.ron");
    let with = run_scene(&scene, |_| {});
    let mut file = scene.file.clone();
    file.clusters[0].safety = None;
    let without = run_scene(
        &check_scene_file(file, &scene.origin).unwrap_or_else(|e| panic!("{e:?}")),
        |_| {},
    );
    let clearance = |o: &RunOutcome| o.report.min_clearance_m.unwrap();
    assert!(
        clearance(&without) < 0.02,
        "the field alone comes within 2 cm: {}",
        summary(&without)
    );
    assert_eq!(without.report.cluster.safety_interventions, 0);
    // The layer's 3 cm, less the body's lag behind the filtered command.
    assert!(clearance(&with) > 0.028, "{}", summary(&with));
    assert_eq!(with.report.collisions, 0, "{}", summary(&with));
    assert!(with.report.cluster.safety_interventions > 0);
}
