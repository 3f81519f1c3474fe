//! Tests for the angular avoidance term in a whole run: a wide cluster whose robot 1
//! passes a single post turns a little and comes back within 5 deg of its heading once the
//! post is outside the detection radius. Regression: eq. (5) as printed, with the gain
//! that reproduces the paper's inch-based testbed (K_w = 1550 per m^2), turns this cluster
//! over, because the moment law's strength grows with the square of the cluster's size.
#![cfg(feature = "sim")]

use clusterspace::runner::{RunOutcome, run_scene};
use clusterspace::scene::parse_scene;

const POST: (f64, f64) = (2.5, 2.62);
const DETECTION_RADIUS_M: f64 = 0.6;

/// Two omnibots 0.6 m apart (d = 0.3 m) driven along +x at 4 cm/s; robot 1's line is
/// y = 2.3 m and a 5 cm post stands 0.32 m beside it, outside the pair.
fn one_post_run(angular: &str) -> RunOutcome {
    let source = format!(
        r#"Scene(
    name: "one_post_wide_pair",
    seed: 11,
    duration_s: 120.0,
    world: (min: (0.0, 0.0), max: (6.0, 4.0)),
    obstacles: [
        (name: "post", shape: Circle(radius_m: 0.05), position: ({}, {})),
    ],
    robots: [
        (name: "r1", chassis: "omnibot", pose: (x: 0.5, y: 2.3, heading_deg: 0.0)),
        (name: "r2", chassis: "omnibot", pose: (x: 0.5, y: 1.7, heading_deg: 0.0)),
    ],
    clusters: [(
        robots: ["r1", "r2"],
        mission: Velocity(centroid_velocity_m_s: (0.04, 0.0), d_m: 0.3),
        controller: (rate_hz: 2.0, gains: (yc: 0.1, d: 0.2, theta_c: 0.1, phi1: 0.5, phi2: 0.5)),
        avoidance: (
            gain: 0.003,
            exponent: 2.0,
            angular: {angular},
            detection_radius_m: {DETECTION_RADIUS_M},
        ),
        sensing: (robots: Vision, obstacles: Vision),
    )],
)"#,
        POST.0, POST.1
    );
    let scene = parse_scene(&source, "one_post_wide_pair.ron").unwrap_or_else(|e| panic!("{e}"));
    run_scene(&scene, |_| {})
}

/// Whether both robots' centres are farther than the detection radius from the post's
/// surface at this sample, past it.
fn post_left_behind(row: &clusterspace::metrics::SeriesRow) -> bool {
    let surface = |x: f64, y: f64| (x - POST.0).hypot(y - POST.1) - 0.05;
    row.true_robots.iter().all(|r| {
        let p = r.position_m;
        p.x > POST.0 && surface(p.x, p.y) > DETECTION_RADIUS_M
    })
}

#[test]
fn the_normalised_term_turns_past_one_post_and_recovers_once_it_is_out_of_range() {
    let outcome = one_post_run("Normalised(gain: 1.0)");
    assert_eq!(outcome.report.collisions, 0);
    let c = &outcome.report.cluster;
    assert!(
        c.max_abs_theta_c_error_deg > 2.0,
        "the angular term must act near the post: {c:?}"
    );
    let after: Vec<f64> = outcome
        .first_rows()
        .iter()
        .filter(|r| post_left_behind(r))
        .map(|r| (r.true_cluster[3] - r.desired[3]).to_degrees())
        .collect();
    assert!(after.len() > 300, "the run must go on past the post");
    let worst = after.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    assert!(
        worst < 5.0,
        "theta_c must be back within 5 deg once the post is out of range: {worst} deg"
    );
}

#[test]
fn the_papers_moment_law_in_inches_overturns_the_same_cluster() {
    let outcome = one_post_run("PaperMoment(gain_per_m2: 1550.0)");
    let c = &outcome.report.cluster;
    assert!(
        c.max_abs_theta_c_error_deg > 90.0,
        "the moment law, K_w d^2 = 139 times k_w = 1 here, should overturn it: {c:?}"
    );
}
