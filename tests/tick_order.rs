//! Tests for the fixed tick: its phases run in the order of docs/conventions.md around
//! Rapier's step, once per tick, in a world without gravity.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use bevy_rapier2d::prelude::*;
use clusterspace::sim::TickSystems;

#[derive(Resource, Default)]
struct TickLog(Vec<&'static str>);

/// Probe x before (in Actuate) and after (in Record) the physics step, per tick.
#[derive(Resource, Default)]
struct ProbeX {
    before_step: Vec<f32>,
    after_step: Vec<f32>,
}

#[derive(Component)]
struct Probe;

fn log(name: &'static str) -> impl FnMut(ResMut<TickLog>) {
    move |mut log: ResMut<TickLog>| log.0.push(name)
}

fn probe_before_step(probe: Single<&Transform, With<Probe>>, mut x: ResMut<ProbeX>) {
    x.before_step.push(probe.translation.x);
}

fn probe_after_step(probe: Single<&Transform, With<Probe>>, mut x: ResMut<ProbeX>) {
    x.after_step.push(probe.translation.x);
}

#[test]
fn phases_run_in_order_once_per_tick_around_the_physics_step() {
    let rate = 120.0;
    let mut app = common::test_app(rate, |_| {});
    app.init_resource::<TickLog>()
        .init_resource::<ProbeX>()
        .add_systems(
            FixedUpdate,
            (
                log("sense").in_set(TickSystems::Sense),
                log("estimate").in_set(TickSystems::Estimate),
                log("control").in_set(TickSystems::Control),
                (log("actuate"), probe_before_step)
                    .chain()
                    .in_set(TickSystems::Actuate),
                (log("record"), probe_after_step)
                    .chain()
                    .in_set(TickSystems::Record),
            ),
        );
    app.world_mut().spawn((
        Probe,
        RigidBody::Dynamic,
        Collider::ball(0.1),
        Velocity::linear(Vec2::new(1.0, 0.0)),
        Transform::default(),
    ));
    // One tick to let Rapier create the body, then a measured run.
    common::step(&mut app, 1);
    app.world_mut().resource_mut::<TickLog>().0.clear();
    *app.world_mut().resource_mut::<ProbeX>() = ProbeX::default();
    let ticks = 60;
    common::step(&mut app, ticks);

    let log = &app.world().resource::<TickLog>().0;
    let one_tick = ["sense", "estimate", "control", "actuate", "record"];
    assert_eq!(
        log.len(),
        one_tick.len() * ticks,
        "one pass per tick: {log:?}"
    );
    for (i, chunk) in log.chunks(one_tick.len()).enumerate() {
        assert_eq!(chunk, one_tick, "tick {i} ran its phases out of order");
    }

    // Rapier steps between Actuate and Record: within one tick the body moves 1/rate m.
    let x = app.world().resource::<ProbeX>();
    assert_eq!(x.before_step.len(), ticks);
    for (tick, (before, after)) in x.before_step.iter().zip(&x.after_step).enumerate() {
        let dx = f64::from(after - before);
        assert!(
            (dx - 1.0 / rate).abs() < 1e-5,
            "tick {tick}: body moved {dx} m between Actuate and Record, expected {} m",
            1.0 / rate
        );
    }
    let transform = app
        .world_mut()
        .query_filtered::<&Transform, With<Probe>>()
        .single(app.world())
        .unwrap();
    assert!(
        transform.translation.y.abs() < 1e-6,
        "no gravity in the plane, but the body fell to y = {}",
        transform.translation.y
    );
}

#[test]
fn restarting_the_clock_changes_the_rate_and_starts_time_at_zero() {
    // The viewer respawns scenes that may ask for another physics rate.
    let mut app = common::test_app(240.0, |_| {});
    let body = app
        .world_mut()
        .spawn((
            RigidBody::Dynamic,
            Collider::ball(0.1),
            Velocity::linear(Vec2::new(1.0, 0.0)),
            Transform::default(),
        ))
        .id();
    common::step(&mut app, 24);
    assert!((app.world().resource::<Time<Fixed>>().elapsed_secs_f64() - 0.1).abs() < 1e-6);

    clusterspace::sim::restart_clock(app.world_mut(), 60.0);
    app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
        std::time::Duration::from_secs_f64(1.0 / 60.0),
    ));
    let x0 = app.world().get::<Transform>(body).unwrap().translation.x;
    common::step(&mut app, 6);
    let fixed = app.world().resource::<Time<Fixed>>();
    assert!((fixed.timestep().as_secs_f64() - 1.0 / 60.0).abs() < 1e-9);
    assert!(
        (fixed.elapsed_secs_f64() - 0.1).abs() < 1e-6,
        "{}",
        fixed.elapsed_secs_f64()
    );
    // Six ticks of 1/60 s at 1 m/s: Rapier steps the new dt.
    let x = app.world().get::<Transform>(body).unwrap().translation.x;
    assert!((x - x0 - 0.1).abs() < 1e-4, "moved {} m", x - x0);
}
