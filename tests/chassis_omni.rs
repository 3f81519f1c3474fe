//! Tests for the omniwheel (kiwi) chassis: body-velocity tracking in every direction, and
//! sideways motion that a differential drive given the same command cannot make.
#![cfg(feature = "sim")]

mod common;

use clusterspace::chassis::{amigobot, omnibot};
use common::*;

/// Mean body-frame velocity over `seconds` after a settling time.
fn settled_velocity(
    app: &mut bevy::prelude::App,
    robot: bevy::prelude::Entity,
    settle_s: f64,
    seconds: f64,
) -> (f64, f64, f64) {
    step(app, ticks(settle_s));
    let n = ticks(seconds);
    let mut sum = (0.0, 0.0, 0.0);
    for _ in 0..n {
        step(app, 1);
        let (f, l, w) = body_velocity(app, robot);
        sum = (sum.0 + f, sum.1 + l, sum.2 + w);
    }
    (sum.0 / n as f64, sum.1 / n as f64, sum.2 / n as f64)
}

#[test]
fn omni_tracks_body_velocity_within_5_percent_in_eight_directions() {
    let speed = 0.3;
    for k in 0..8 {
        let direction = f64::from(k) * std::f64::consts::FRAC_PI_4;
        for yaw_rate in [0.0, 0.8] {
            let (vx, vy) = (speed * direction.cos(), speed * direction.sin());
            let mut app = chassis_app();
            let robot = spawn_robot(&mut app, omnibot(), 0.0, 0.0, 0.4);
            command(&mut app, robot, vx, vy, yaw_rate);
            let (f, l, w) = settled_velocity(&mut app, robot, 1.5, 1.0);
            let error = ((f - vx).powi(2) + (l - vy).powi(2)).sqrt();
            assert!(
                error < 0.05 * speed,
                "direction {} deg, yaw rate {yaw_rate}: body velocity ({f:.4}, {l:.4}) vs ({vx:.4}, {vy:.4})",
                45 * k
            );
            assert!(
                (w - yaw_rate).abs() < 0.05 * yaw_rate.max(0.2),
                "direction {} deg: yaw rate {w:.4} vs {yaw_rate}",
                45 * k
            );
        }
    }
}

#[test]
fn omni_moves_sideways_and_a_differential_drive_cannot() {
    let sideways = 0.25;
    let mut app = chassis_app();
    let omni = spawn_robot(&mut app, omnibot(), 0.0, 0.0, 0.0);
    let diff = spawn_robot(&mut app, amigobot(), 0.0, 5.0, 0.0);
    command(&mut app, omni, 0.0, sideways, 0.0);
    command(&mut app, diff, 0.0, sideways, 0.0);
    step(&mut app, ticks(3.0));
    let (ox, oy, oh) = pose(&app, omni);
    assert!(
        oy > 0.8 * sideways * 3.0 - 0.3,
        "omni went only {oy} m sideways"
    );
    assert!(
        ox.abs() < 0.01 && oh.abs() < 0.01,
        "omni strayed: x {ox}, heading {oh}"
    );
    let (dx, dy, dh) = pose(&app, diff);
    let moved = (dx.powi(2) + (dy - 5.0).powi(2)).sqrt();
    assert!(
        moved < 1e-3 && dh.abs() < 1e-3,
        "a differential drive cannot move sideways, yet it moved {moved} m and turned {dh} rad"
    );
}

/// An omnibot with four omniwheels at 45, 135, 225 and 315 deg instead of three.
fn four_wheel_omnibot() -> clusterspace::chassis::ChassisModel {
    let mut model = omnibot();
    let template = model.wheels[0];
    let mount_radius_m = template.position_m.norm();
    model.name = "omnibot-4".into();
    model.wheels = [45.0f64, 135.0, 225.0, 315.0]
        .into_iter()
        .map(|deg| {
            let a = deg.to_radians();
            clusterspace::math::Wheel {
                position_m: nalgebra::Vector2::new(a.cos(), a.sin()) * mount_radius_m,
                rolling_direction: nalgebra::Vector2::new(-a.sin(), a.cos()),
                ..template
            }
        })
        .collect();
    model
}

#[test]
fn four_wheel_omni_tracks_body_velocity_within_5_percent() {
    for (vx, vy, yaw_rate) in [(0.3, 0.0, 0.0), (0.0, -0.3, 0.0), (0.2, 0.2, 0.6)] {
        let mut app = chassis_app();
        let robot = spawn_robot(&mut app, four_wheel_omnibot(), 0.0, 0.0, 0.0);
        command(&mut app, robot, vx, vy, yaw_rate);
        let (f, l, w) = settled_velocity(&mut app, robot, 1.5, 1.0);
        let speed = f64::hypot(vx, vy);
        let error = ((f - vx).powi(2) + (l - vy).powi(2)).sqrt();
        assert!(
            error < 0.05 * speed,
            "({vx}, {vy}, {yaw_rate}): body velocity ({f:.4}, {l:.4})"
        );
        assert!(
            (w - yaw_rate).abs() < 0.05 * yaw_rate.max(0.2),
            "yaw rate {w}"
        );
    }
}
