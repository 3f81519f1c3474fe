//! Tests that guard the chassis against creep at rest, tunnelling or blowing up at a wall,
//! and non-determinism.
#![cfg(feature = "sim")]

mod common;

use std::hash::{DefaultHasher, Hash, Hasher};

use bevy::prelude::*;
use clusterspace::chassis::{amigobot, omnibot};
use common::*;

#[test]
fn zero_command_robots_stay_at_rest_for_60_s() {
    let mut app = chassis_app();
    let diff = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 1.0);
    let omni = spawn_robot(&mut app, omnibot(), 3.0, 0.0, -2.0);
    let start = [pose(&app, diff), pose(&app, omni)];
    step(&mut app, ticks(60.0));
    for (robot, (x0, y0, h0)) in [diff, omni].into_iter().zip(start) {
        let (x, y, h) = pose(&app, robot);
        let creep = ((x - x0).powi(2) + (y - y0).powi(2)).sqrt();
        assert!(creep < 1e-6, "robot crept {creep} m in 60 s at rest");
        assert!(
            (h - h0).abs() < 1e-6,
            "robot turned {} rad in 60 s at rest",
            h - h0
        );
    }
}

#[test]
fn robot_driven_into_a_wall_at_top_speed_stops_there_and_stays_put() {
    for model in [amigobot(), omnibot()] {
        let name = model.name.clone();
        let top_speed = model.top_speed_m_s();
        let mut app = chassis_app();
        // Wall face at x = 1.0 m; the robot starts 1 m short, facing it.
        spawn_wall(&mut app, 1.1, 0.0, 0.1, 2.0);
        let half_length = match model.footprint {
            clusterspace::chassis::Footprint::Box { length_m, .. } => 0.5 * length_m,
            clusterspace::chassis::Footprint::Circle { radius_m } => radius_m,
        };
        let robot = spawn_robot(&mut app, model, 0.0, 0.0, 0.0);
        command(&mut app, robot, top_speed, 0.0, 0.0);
        let mut max_x: f64 = f64::MIN;
        for _ in 0..ticks(4.0) {
            step(&mut app, 1);
            let (x, y, h) = pose(&app, robot);
            let (f, l, w) = body_velocity(&app, robot);
            assert!(
                [x, y, h, f, l, w].iter().all(|v| v.is_finite()),
                "{name}: state went non-finite"
            );
            assert!(f.abs() < 2.0 * top_speed, "{name}: speed {f} m/s blew up");
            max_x = max_x.max(x);
        }
        let front = max_x + half_length;
        assert!(
            front < 1.0 + 0.01,
            "{name}: its front reached x = {front} m, through the wall face at 1.0 m"
        );
        assert!(
            front > 1.0 - 0.01,
            "{name}: stopped short of the wall at {front} m"
        );
        command(&mut app, robot, 0.0, 0.0, 0.0);
        step(&mut app, ticks(1.0));
        let before = pose(&app, robot);
        step(&mut app, ticks(3.0));
        let after = pose(&app, robot);
        let moved = ((after.0 - before.0).powi(2) + (after.1 - before.1).powi(2)).sqrt();
        assert!(
            moved < 1e-3,
            "{name}: after the command was removed it moved {moved} m"
        );
        assert!((after.2 - before.2).abs() < 1e-3, "{name}: and turned");
    }
}

/// Hash of every robot pose's bits after 10 s of a busy scene.
fn ten_second_pose_hash() -> u64 {
    let mut app = chassis_app();
    spawn_wall(&mut app, 2.0, 0.0, 0.1, 1.0);
    let robots = [
        spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0),
        spawn_robot(&mut app, amigobot(), 0.0, 0.6, 0.5),
        spawn_robot(&mut app, omnibot(), -1.0, -1.0, 0.0),
    ];
    command(&mut app, robots[0], 0.9, 0.0, 0.2);
    command(&mut app, robots[1], 0.6, 0.0, -0.7);
    command(&mut app, robots[2], 0.2, 0.3, 1.0);
    step(&mut app, ticks(10.0));
    let mut hasher = DefaultHasher::new();
    for robot in robots {
        let t = app.world().get::<Transform>(robot).unwrap();
        for v in [t.translation.x, t.translation.y, t.rotation.z, t.rotation.w] {
            v.to_bits().hash(&mut hasher);
        }
    }
    hasher.finish()
}

#[test]
fn same_run_twice_gives_bit_identical_poses() {
    assert_eq!(ten_second_pose_hash(), ten_second_pose_hash());
}

#[test]
fn robots_collide_with_each_other_instead_of_passing_through() {
    let mut app = chassis_app();
    let a = spawn_robot(&mut app, amigobot(), -0.6, 0.0, 0.0);
    let b = spawn_robot(&mut app, amigobot(), 0.6, 0.0, std::f32::consts::PI);
    command(&mut app, a, 0.6, 0.0, 0.0);
    command(&mut app, b, 0.6, 0.0, 0.0);
    let length = 0.33;
    let mut closest = f64::MAX;
    for _ in 0..ticks(3.0) {
        step(&mut app, 1);
        let (ax, ay, _) = pose(&app, a);
        let (bx, by, _) = pose(&app, b);
        assert!(ax.is_finite() && bx.is_finite());
        closest = closest.min(((ax - bx).powi(2) + (ay - by).powi(2)).sqrt());
    }
    assert!(
        closest > length - 0.01,
        "centres came {closest} m apart: the 0.33 m long bodies overlapped"
    );
    assert!(closest < length + 0.02, "they never met: {closest} m apart");
}
