//! Tests for each robot's pose filter (`sensing.estimator: Ekf`): it beats the raw
//! readings on the paper's outdoor pair, it is consistent with its own covariance over a
//! long run, and the shipped scene's expectations hold with it and fail without it.
#![cfg(feature = "sim")]

mod common;

use clusterspace::control::{ClusterEstimate, PoseEstimator, RobotFilter};
use clusterspace::math::EkfParams;
use clusterspace::runner::{HeadlessSim, run_scene};
use clusterspace::scene::{Scene, check_scene_file};
use common::*;

/// The IV.A pair of `scenes/paper_iv_a_ekf.ron` with `estimator`, and the shared GPS
/// bias on or off.
fn iv_a(estimator: PoseEstimator, shared_bias: bool) -> Scene {
    let mut file = shipped("paper_iv_a_ekf.ron").file;
    file.clusters[0].sensing.estimator = estimator;
    file.gps_bias.enabled = Some(shared_bias);
    check_scene_file(file, "paper_iv_a_ekf.ron").unwrap_or_else(|e| panic!("{e}"))
}

fn shipped_ekf() -> PoseEstimator {
    shipped("paper_iv_a_ekf.ron").file.clusters[0]
        .sensing
        .estimator
}

#[test]
fn the_filtered_pair_holds_its_shape_where_raw_fixes_do_not() {
    let filtered = run_scene(&iv_a(shipped_ekf(), true), |_| {});
    assert_expectations_passed(&filtered, "with the filter");
    let raw = run_scene(&iv_a(PoseEstimator::Raw, true), |_| {});
    assert_eq!(
        failed_expectations(&raw),
        ["max_theta_c_error_deg", "max_separation_error_m"],
        "raw readings miss the shape the filter holds"
    );
    let (f, r) = (&filtered.report.cluster, &raw.report.cluster);
    let (f_sep, r_sep) = (
        f.max_abs_separation_error_m.unwrap(),
        r.max_abs_separation_error_m.unwrap(),
    );
    assert!(
        f_sep < 0.5 * r_sep,
        "separation {f_sep} m against {r_sep} m"
    );
    assert!(f.max_abs_theta_c_error_deg < r.max_abs_theta_c_error_deg);
    assert!(
        raw.report.estimation.is_empty(),
        "raw robots are not filtered"
    );
}

#[test]
fn the_filter_is_consistent_with_its_covariance_over_a_long_run() {
    // Without the shared bias, which the filter does not model (it moves every receiver
    // alike), the readings' noise is what the filter assumes.
    let outcome = run_scene(&iv_a(PoseEstimator::Ekf(EkfParams::DEFAULT), false), |_| {});
    assert_eq!(outcome.report.estimation.len(), 2);
    for e in &outcome.report.estimation {
        // NEES is chi-squared with 3 degrees of freedom: 95 % of the samples within the
        // two-sided bounds, mean 3. The samples of one run are correlated, so the share
        // and the mean are allowed some slack, on both sides: an over-cautious filter
        // fails as surely as an over-confident one.
        assert!(
            (0.85..=0.995).contains(&e.nees_within_95),
            "{}: {:.1} % within the 95 % bounds",
            e.robot,
            100.0 * e.nees_within_95
        );
        assert!(
            (1.2..=5.0).contains(&e.mean_nees),
            "{}: mean NEES {:.2}",
            e.robot,
            e.mean_nees
        );
        // And it is much better than the readings it fuses.
        assert!(
            e.position_rms_m < 0.3 * e.raw_position_rms_m,
            "{}: {:.3} m against raw {:.3} m",
            e.robot,
            e.position_rms_m,
            e.raw_position_rms_m
        );
        assert!(e.heading_rms_deg < 0.3 * e.raw_heading_rms_deg);
    }
}

#[test]
fn the_cluster_gives_the_controller_each_filtered_pose_with_its_covariance() {
    let mut sim = HeadlessSim::from_scene(&iv_a(shipped_ekf(), true));
    sim.run_for(40.0);
    let robots = sim.scene_entities().unwrap().robots.clone();
    let cluster = sim.scene_entities().unwrap().clusters[0];
    let estimate = sim.world().get::<ClusterEstimate>(cluster).unwrap().clone();
    for (k, robot) in robots.iter().enumerate() {
        let filter = sim.world().get::<RobotFilter>(*robot).unwrap();
        let belief = *filter.filter.as_ref().expect("started").belief();
        let measured = estimate.robots[k].expect("trusted after 40 s");
        assert_eq!(measured.covariance, Some(belief.covariance));
        assert_eq!(measured.position_m.x, belief.mean.x);
        assert!(belief.position_sigma_m() < 0.1);
    }
}

#[test]
fn three_metres_of_gps_noise_leave_the_filtered_pair_within_half_a_metre() {
    // 3 m of each receiver's own noise per axis, nothing shared: the separation's error is
    // the receivers' noise averaged, 4.2 / sqrt(N) m after N fixes, so the cluster waits
    // for a 0.25 m uncertainty (about 145 fixes) before it drives. Seed 5 is the worst of
    // seeds 1 to 5 (0.12 to 0.48 m).
    let scene = |estimator: PoseEstimator| {
        let mut file = shipped("paper_iv_a_ekf.ron").file;
        file.seed = 5;
        file.gps_bias.enabled = Some(false);
        let sensing = &mut file.clusters[0].sensing;
        sensing.estimator = estimator;
        sensing.gps.sigma_m = Some(3.0);
        check_scene_file(file, "paper_iv_a_ekf.ron").unwrap_or_else(|e| panic!("{e}"))
    };
    let patient = EkfParams {
        max_position_sigma_m: 0.25,
        ..EkfParams::DEFAULT
    };
    let separation = |estimator| {
        run_scene(&scene(estimator), |_| {})
            .report
            .cluster
            .max_abs_separation_error_m
            .unwrap()
    };
    let (filtered, raw) = (
        separation(PoseEstimator::Ekf(patient)),
        separation(PoseEstimator::Raw),
    );
    assert!(
        filtered <= 0.5 && raw > 1.5,
        "separation {filtered} m filtered, {raw} m raw"
    );
}
