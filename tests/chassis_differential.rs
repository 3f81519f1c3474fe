//! Tests for the differential-drive chassis: speed tracking through the wheel loops, no
//! side slip in a turn, turning in place, and real slip on a slippery floor.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use clusterspace::chassis::{AMIGOBOT_AXLE_AHEAD_OF_COM_M, Floor, amigobot};
use common::*;

/// The sideways speed of the point midway between the drive wheels, m/s: zero without
/// slip. (The centre of mass, 19.5 mm behind the axle, swings sideways at
/// `-yaw_rate * 19.5 mm` in a turn without any slip.)
fn axle_side_slip(app: &App, robot: Entity) -> f64 {
    let (_, lateral, yaw_rate) = body_velocity(app, robot);
    lateral + yaw_rate * AMIGOBOT_AXLE_AHEAD_OF_COM_M
}

/// The point midway between the drive wheels, world frame, m.
fn axle_centre(app: &App, robot: Entity) -> (f64, f64) {
    let (x, y, heading) = pose(app, robot);
    (
        x + AMIGOBOT_AXLE_AHEAD_OF_COM_M * heading.cos(),
        y + AMIGOBOT_AXLE_AHEAD_OF_COM_M * heading.sin(),
    )
}

/// Forward speed the AmigoBot is asked for in the straight-line tests, m/s.
const NOMINAL_SPEED_M_S: f64 = 0.8;
/// The straight-line command must reach 95 % of its speed within this time, s.
const RISE_TIME_LIMIT_S: f64 = 0.6;

#[test]
fn straight_command_reaches_95_percent_in_time_and_holds_within_2_percent() {
    let mut app = chassis_app();
    let robot = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.3);
    command(&mut app, robot, NOMINAL_SPEED_M_S, 0.0, 0.0);
    let mut reached_at = None;
    for tick in 0..ticks(4.0) {
        step(&mut app, 1);
        let (forward, _, _) = body_velocity(&app, robot);
        let t = (tick + 1) as f64 / clusterspace::sim::DEFAULT_PHYSICS_RATE_HZ;
        if reached_at.is_none() && forward >= 0.95 * NOMINAL_SPEED_M_S {
            reached_at = Some(t);
        }
        if t > 1.0 {
            assert!(
                (forward / NOMINAL_SPEED_M_S - 1.0).abs() < 0.02,
                "at t = {t:.3} s forward speed {forward:.4} m/s strays over 2 % from {NOMINAL_SPEED_M_S}"
            );
        }
    }
    let reached_at = reached_at.expect("never reached 95 % of the commanded speed");
    assert!(
        reached_at <= RISE_TIME_LIMIT_S,
        "95 % of {NOMINAL_SPEED_M_S} m/s took {reached_at:.3} s (limit {RISE_TIME_LIMIT_S} s)"
    );
    // Heading kept: it drove straight along its initial heading of 0.3 rad.
    let (x, y, heading) = pose(&app, robot);
    assert!((heading - 0.3).abs() < 1e-3, "heading drifted to {heading}");
    assert!(
        (y.atan2(x) - 0.3).abs() < 1e-3,
        "path bent: ended at ({x}, {y})"
    );
}

#[test]
fn steady_turn_at_nominal_speed_has_under_1_percent_side_slip() {
    let mut app = chassis_app();
    let robot = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0);
    let (v, omega) = (0.5, 1.0);
    command(&mut app, robot, v, 0.0, omega);
    step(&mut app, ticks(2.0));
    let mut worst: f64 = 0.0;
    for _ in 0..ticks(3.0) {
        step(&mut app, 1);
        let (forward, _, yaw_rate) = body_velocity(&app, robot);
        assert!((forward / v - 1.0).abs() < 0.02, "forward {forward}");
        assert!((yaw_rate / omega - 1.0).abs() < 0.02, "yaw rate {yaw_rate}");
        worst = worst.max(axle_side_slip(&app, robot).abs() / forward);
    }
    assert!(
        worst < 0.01,
        "side slip reached {:.3} % of the forward speed",
        100.0 * worst
    );
}

#[test]
fn pure_rotation_turns_in_place() {
    let mut app = chassis_app();
    let robot = spawn_robot(&mut app, amigobot(), 1.0, -2.0, 0.0);
    let omega = 1.5;
    command(&mut app, robot, 0.0, 0.0, omega);
    let mut turned = 0.0;
    let mut last_heading = 0.0;
    let (x0, y0) = axle_centre(&app, robot);
    for _ in 0..ticks(3.0) {
        step(&mut app, 1);
        let (_, _, heading) = pose(&app, robot);
        turned += clusterspace::math::angle_difference(heading, last_heading);
        last_heading = heading;
        let (x, y) = axle_centre(&app, robot);
        let drift = ((x - x0).powi(2) + (y - y0).powi(2)).sqrt();
        assert!(
            drift < 0.005,
            "the axle's centre drifted {drift} m while turning in place"
        );
    }
    // About 0.3 s to spin up, a small overshoot, then omega: expect about 4.5 rad.
    assert!(
        turned > 0.85 * omega * 3.0 && turned < 1.02 * omega * 3.0,
        "turned {turned} rad in 3 s at {omega} rad/s"
    );
}

#[test]
fn on_ice_the_wheels_spin_and_the_body_accelerates_at_most_mu_g() {
    let mu = 0.1;
    let accelerate = |friction: f64| {
        let mut app = chassis_app();
        app.world_mut().resource_mut::<Floor>().friction_coefficient = friction;
        let robot = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0);
        command(&mut app, robot, 1.0, 0.0, 0.0);
        let mut max_slip: f64 = 0.0;
        let mut max_accel: f64 = 0.0;
        let mut last_speed = 0.0;
        let dt = 1.0 / clusterspace::sim::DEFAULT_PHYSICS_RATE_HZ;
        for _ in 0..ticks(0.5) {
            step(&mut app, 1);
            let (speed, _, _) = body_velocity(&app, robot);
            max_accel = max_accel.max((speed - last_speed) / dt);
            last_speed = speed;
            let surface_speed = wheels(&app, robot).spin_rad_s[0] * 0.05;
            max_slip = max_slip.max(surface_speed - speed);
        }
        (max_slip, max_accel, last_speed)
    };
    let g = Floor::default().gravity_m_s2;
    let (ice_slip, ice_accel, ice_speed) = accelerate(mu);
    assert!(
        ice_slip > 0.2,
        "on ice the wheel surface should outrun the ground by a clear margin, got {ice_slip} m/s"
    );
    assert!(
        ice_accel <= 1.02 * mu * g,
        "on ice the body accelerated at {ice_accel} m/s², above mu g = {} m/s²",
        mu * g
    );
    assert!(
        ice_speed > 0.25 * mu * g * 0.5,
        "it must still move: {ice_speed} m/s after 0.5 s"
    );
    let (dry_slip, dry_accel, _) = accelerate(0.8);
    assert!(
        dry_slip < 0.01,
        "on a dry floor the wheels grip: slip {dry_slip} m/s"
    );
    assert!(
        dry_accel > 2.0 * ice_accel,
        "dry {dry_accel} vs ice {ice_accel} m/s²"
    );
}

#[test]
fn friction_model_gives_the_same_motion_from_120_to_960_hz() {
    let mut final_states = Vec::new();
    for rate in [120.0, 240.0, 480.0, 960.0] {
        let mut app = chassis_app_at(rate);
        let robot = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0);
        command(&mut app, robot, NOMINAL_SPEED_M_S, 0.0, 0.8);
        let mut peak: f64 = 0.0;
        for _ in 0..(3.0 * rate) as usize {
            step(&mut app, 1);
            peak = peak.max(body_velocity(&app, robot).0);
        }
        let (forward, _, yaw_rate) = body_velocity(&app, robot);
        assert!(
            (forward / NOMINAL_SPEED_M_S - 1.0).abs() < 0.01 && (yaw_rate / 0.8 - 1.0).abs() < 0.01,
            "{rate} Hz: settled at {forward} m/s, {yaw_rate} rad/s"
        );
        let slip = axle_side_slip(&app, robot);
        assert!(
            slip.abs() < 0.01 * forward,
            "{rate} Hz: side slip {slip} m/s"
        );
        assert!(
            peak < 1.15 * NOMINAL_SPEED_M_S,
            "{rate} Hz: overshoot to {peak} m/s"
        );
        final_states.push((rate, pose(&app, robot)));
    }
    let (_, reference) = final_states[1];
    for (rate, (x, y, _)) in final_states {
        let apart = ((x - reference.0).powi(2) + (y - reference.1).powi(2)).sqrt();
        assert!(apart < 0.02, "{rate} Hz ends {apart} m from the 240 Hz run");
    }
}

#[test]
fn wheel_loops_run_at_their_configured_rate() {
    for loop_rate_hz in [30.0, 120.0, 240.0] {
        let mut model = amigobot();
        model.wheel_loop_rate_hz = loop_rate_hz;
        let mut app = chassis_app();
        let robot = spawn_robot(&mut app, model, 0.0, 0.0, 0.0);
        command(&mut app, robot, 0.5, 0.0, 0.3);
        let mut updates = 0;
        let mut last = wheels(&app, robot).loop_clock.last_sample_s;
        for _ in 0..ticks(2.0) {
            step(&mut app, 1);
            let now = wheels(&app, robot).loop_clock.last_sample_s;
            if now != last {
                updates += 1;
                last = now;
            }
        }
        let expected = 2.0 * loop_rate_hz;
        assert!(
            (f64::from(updates) - expected).abs() <= 1.0,
            "loop at {loop_rate_hz} Hz updated {updates} times in 2 s, expected {expected}"
        );
    }
}
