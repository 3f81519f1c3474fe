//! Tests for wheel odometry: the encoders count the chassis' own wheel spins, so the pose
//! dead-reckoned from them follows the body where the wheels grip, and drifts off it where
//! they slip.
#![cfg(feature = "sim")]

mod common;

use clusterspace::chassis::{
    ChassisModel, Floor, OdometryReading, WheelOdometry, amigobot, omnibot,
};
use clusterspace::math::WheelEncoder;
use common::*;

/// A robot on `model` driven `forward` m/s at `yaw_rate` rad/s for `seconds` on a floor of
/// `friction`, its odometry read at 50 Hz with 2,000 counts a revolution: the distance
/// between the dead-reckoned and the true position at the end, m, the heading error, rad,
/// and the distance driven, m.
fn drive(
    model: ChassisModel,
    friction: f64,
    forward: f64,
    yaw_rate: f64,
    seconds: f64,
) -> (f64, f64, f64) {
    let mut app = chassis_app();
    app.world_mut().resource_mut::<Floor>().friction_coefficient = friction;
    let robot = spawn_robot(&mut app, model, 1.0, -0.5, 0.4);
    app.world_mut().entity_mut(robot).insert(WheelOdometry {
        encoder: WheelEncoder {
            counts_per_rev: 2000,
        },
        rate_hz: 50.0,
    });
    command(&mut app, robot, forward, 0.0, yaw_rate);
    let mut driven = 0.0;
    let mut last = pose(&app, robot);
    for _ in 0..ticks(seconds) {
        step(&mut app, 1);
        let now = pose(&app, robot);
        driven += (now.0 - last.0).hypot(now.1 - last.1);
        last = now;
    }
    let reading = app.world().get::<OdometryReading>(robot).unwrap();
    let odometry = reading.pose.expect("a reading was taken");
    let (x, y, heading) = last;
    let heading_error = (odometry.heading_rad() - heading + std::f64::consts::PI)
        .rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    (
        (odometry.position_m.x - x).hypot(odometry.position_m.y - y),
        heading_error.abs(),
        driven,
    )
}

#[test]
fn odometry_follows_a_robot_whose_wheels_grip() {
    for (name, model) in [("amigobot", amigobot()), ("omnibot", omnibot())] {
        let (error, heading_error, driven) = drive(model, 0.8, 0.3, 0.4, 20.0);
        assert!(driven > 5.0, "{name}: drove {driven} m");
        assert!(
            error < 0.01 * driven && heading_error < 0.02,
            "{name}: {error} m and {heading_error} rad off after {driven} m"
        );
    }
}

#[test]
fn odometry_drifts_where_the_wheels_slip() {
    // Hard turns on ice: the wheels spin and skid, the encoders count what the wheels did.
    let (grip, _, _) = drive(amigobot(), 0.8, 0.6, 2.0, 10.0);
    let (ice, _, driven) = drive(amigobot(), 0.05, 0.6, 2.0, 10.0);
    assert!(
        ice > 5.0 * grip.max(1e-3) && ice > 0.05,
        "on ice {ice} m off after {driven} m, with grip {grip} m"
    );
}
