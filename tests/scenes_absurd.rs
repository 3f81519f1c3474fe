//! Scenes whose numbers are finite but absurd are refused with an error, or run with every
//! robot's pose finite: a world a million metres across, a controller at 1e-6 Hz, 1,000
//! posts stacked on one spot, a 0.1 mm robot, gains, speeds and radii near f64's limit.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use clusterspace::chassis::Chassis;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::parse_scene;
use common::SMALL_SCENE;

/// The small scene with a 1 m detection radius and each `(from, to)` replacement made.
fn variant(edits: &[(&str, &str)]) -> String {
    let mut text = SMALL_SCENE.replacen(
        "exponent: 2.0)",
        "exponent: 2.0, detection_radius_m: 1.0)",
        1,
    );
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} is not in the scene");
        text = text.replacen(from, to, 1);
    }
    text
}

/// Parses `text`; when it is a scene, runs it for 2 s and asserts every pose is finite.
/// Returns whether it ran.
fn refused_or_runs_finite(name: &str, text: &str) -> bool {
    let scene = match parse_scene(text, name) {
        Ok(scene) => scene,
        Err(errors) => {
            assert!(errors.0.iter().all(|e| e.line >= 1), "{name}: {errors}");
            return false;
        }
    };
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(2.0);
    let world = sim.world_mut();
    let mut robots = world.query_filtered::<&Transform, With<Chassis>>();
    for pose in robots.iter(world) {
        assert!(
            pose.translation.is_finite() && pose.rotation.is_finite(),
            "{name}: a robot's pose went non-finite: {pose:?}"
        );
    }
    true
}

#[test]
fn absurd_but_finite_scenes_are_refused_or_run_with_finite_poses() {
    let posts: String = (0..1000)
        .map(|i| {
            format!(
                "(shape: Circle(radius_m: 0.01), position: (3.0, {}.0)),\n",
                2 + i % 2
            )
        })
        .collect();
    let cases: Vec<(&str, String)> = vec![
        (
            "a world a million metres across",
            variant(&[("max: (10.0, 10.0)", "max: (1e6, 1e6)")]),
        ),
        (
            "a controller at 1e-6 Hz",
            variant(&[("rate_hz: 2.0", "rate_hz: 1e-6")]),
        ),
        (
            "1,000 posts on two spots",
            variant(&[("    obstacles: [\n", &format!("    obstacles: [\n{posts}"))]),
        ),
        (
            "a 0.1 mm robot",
            variant(&[(
                "chassis: \"omnibot\", pose: (x: 2.0, y: 6.0)",
                "chassis: \"omnibot\", overrides: (mass_kg: 1e-7, yaw_inertia_kg_m2: 1e-15, \
                 wheel_radius_m: 1e-4), pose: (x: 2.0, y: 6.0)",
            )]),
        ),
        (
            "avoidance gain 1e300",
            variant(&[("gain: 0.01", "gain: 1e300")]),
        ),
        (
            "avoidance exponent 1e300",
            variant(&[("exponent: 2.0", "exponent: 1e300")]),
        ),
        (
            "detection radius 1e300 m",
            variant(&[("detection_radius_m: 1.0", "detection_radius_m: 1e300")]),
        ),
        (
            "a waypoint speed of 1e300 m/s",
            variant(&[("speed_m_s: 0.2", "speed_m_s: 1e300")]),
        ),
        (
            "a waypoint 1e300 m away",
            variant(&[("(xc: 8.0, yc: 5.0", "(xc: 1e300, yc: 5.0")]),
        ),
        (
            "controller gains 1e300",
            variant(&[(
                "gains: (d: 0.5, theta_c: 0.5)",
                "gains: (d: 1e300, theta_c: 1e300)",
            )]),
        ),
        (
            "a separation of 1e-9 m",
            variant(&[("d_m: 1.0", "d_m: 1e-9")]),
        ),
    ];
    let ran: Vec<&str> = cases
        .iter()
        .filter(|(name, text)| refused_or_runs_finite(name, text))
        .map(|(name, _)| *name)
        .collect();
    assert!(
        ran.contains(&"a world a million metres across"),
        "ran: {ran:?}"
    );
}
