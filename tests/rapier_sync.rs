//! Tests for how the plugin meets Rapier: the chassis' forces go straight into the body
//! set, and a headless run writes the bodies back without change detection
//! (`BodyWriteback::Untracked`). Both move the robots bit for bit as bevy_rapier's own
//! sync does (the pinned fingerprints were made on that path and still hold); these tests
//! show the two writebacks agree, that the untracked one really is untracked, and that
//! what an app sets still reaches Rapier.
#![cfg(feature = "sim")]

mod common;

use bevy::ecs::change_detection::Tick;
use bevy::prelude::*;
use bevy_rapier2d::plugin::RapierContextEntityLink;
use bevy_rapier2d::prelude::{ExternalForce, RapierRigidBodyHandle, RapierRigidBodySet};
use clusterspace::ClusterSpacePlugins;
use clusterspace::chassis::Chassis;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN, Scene, parse_scene, spawn_scene};
use clusterspace::sim::BodyWriteback;

/// Every robot's pose and velocity bits, in entity order.
fn states(sim: &mut HeadlessSim) -> Vec<[u32; 6]> {
    let world = sim.world_mut();
    let mut robots = world
        .query_filtered::<(Entity, &Transform, &bevy_rapier2d::prelude::Velocity), With<Chassis>>();
    let mut states: Vec<(Entity, [u32; 6])> = robots
        .iter(world)
        .map(|(e, t, v)| {
            let bits = [
                t.translation.x,
                t.translation.y,
                t.rotation.z,
                v.linear.x,
                v.linear.y,
                v.angular,
            ];
            (e, bits.map(f32::to_bits))
        })
        .collect();
    states.sort_by_key(|(e, _)| *e);
    states.into_iter().map(|(_, s)| s).collect()
}

/// `scene` in a sim whose bodies come back as `writeback` says.
fn sim_with(scene: &Scene, writeback: BodyWriteback) -> HeadlessSim {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        ClusterSpacePlugins::default()
            .with_physics_rate_hz(scene.file.physics_rate_hz)
            .with_body_writeback(writeback),
    ));
    let mut sim = HeadlessSim::from_app(app);
    spawn_scene(sim.world_mut(), scene);
    sim
}

#[test]
fn tracked_and_untracked_writebacks_move_the_robots_bit_for_bit() {
    let scene = parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN).unwrap();
    let mut tracked = sim_with(&scene, BodyWriteback::Tracked);
    let mut untracked = sim_with(&scene, BodyWriteback::Untracked);
    for second in 0..15 {
        tracked.step(240);
        untracked.step(240);
        assert_eq!(
            states(&mut tracked),
            states(&mut untracked),
            "the writebacks part at second {second}"
        );
    }
    assert_eq!(tracked.metrics(), untracked.metrics());
}

/// Whether, over 240 ticks after the first 240, some robot's `Transform` or `Velocity`
/// was marked changed, and whether some robot's `ExternalForce` was.
fn marked_changed(writeback: BodyWriteback) -> (bool, bool) {
    let scene = parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN).unwrap();
    let mut sim = sim_with(&scene, writeback);
    sim.step(240);
    let before = sim.world_mut().change_tick();
    sim.step(240);
    let world = sim.world_mut();
    let now = world.change_tick();
    let mut robots = world.query_filtered::<(
        Ref<Transform>,
        Ref<bevy_rapier2d::prelude::Velocity>,
        Ref<ExternalForce>,
    ), With<Chassis>>();
    let since = |r: Tick| r.is_newer_than(before, now);
    let mut moved = false;
    let mut forced = false;
    for (t, v, f) in robots.iter(world) {
        moved |= since(t.last_changed()) || since(v.last_changed());
        forced |= since(f.last_changed());
    }
    (moved, forced)
}

#[test]
fn an_untracked_writeback_and_the_direct_forces_mark_no_robot_changed() {
    assert_eq!(
        marked_changed(BodyWriteback::Tracked),
        (true, false),
        "bevy_rapier's writeback marks the moving robots; the forces skip the component"
    );
    assert_eq!(marked_changed(BodyWriteback::Untracked), (false, false));
}

#[test]
fn each_robots_ground_force_is_its_bodys_force() {
    let scene = parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN).unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.step(240);
    let world = sim.world_mut();
    let mut robots = world.query_filtered::<(
        &ExternalForce,
        &RapierRigidBodyHandle,
        &RapierContextEntityLink,
    ), With<Chassis>>();
    let robots: Vec<_> = robots.iter(world).map(|(f, h, l)| (*f, h.0, l.0)).collect();
    assert_eq!(robots.len(), 2);
    for (force, handle, context) in robots {
        let set = world.get::<RapierRigidBodySet>(context).unwrap();
        let body = set.bodies.get(handle).unwrap();
        assert!(force.force.length() > 0.0, "{force:?}");
        assert_eq!(body.user_force(), force.force);
        assert_eq!(body.user_torque(), force.torque);
    }
}

#[test]
fn a_robot_the_app_puts_back_where_it_started_is_there_after_the_next_tick() {
    let scene = parse_scene(common::SMALL_SCENE, "small.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    let robot = sim.scene_entities().unwrap().robots[0];
    let start = *sim.world().get::<Transform>(robot).unwrap();
    sim.run_for(3.0);
    let moved = *sim.world().get::<Transform>(robot).unwrap();
    assert!(
        moved.translation.distance(start.translation) > 0.1,
        "{moved:?}"
    );
    // Exactly the spawn pose: bevy_rapier's own record of the last pose it saw is that
    // one, so only a forced update from the changed transform puts the body back.
    *sim.world_mut().get_mut::<Transform>(robot).unwrap() = start;
    sim.step(1);
    let after = *sim.world().get::<Transform>(robot).unwrap();
    assert!(
        after.translation.distance(start.translation) < 0.01,
        "the body stayed where it was: {after:?}, start {start:?}"
    );
}

#[test]
fn with_the_apps_rapier_the_ground_force_goes_into_the_body_too() {
    use std::time::Duration;

    use bevy::time::TimeUpdateStrategy;
    use bevy_rapier2d::prelude::{NoUserData, RapierPhysicsPlugin};
    use clusterspace::chassis::{DriveCommand, chassis_bundle, omnibot};

    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
        ClusterSpacePlugins::default().with_app_rapier(),
    ))
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / 64.0,
    )));
    app.finish();
    app.cleanup();
    app.update();
    let robot = app
        .world_mut()
        .spawn(chassis_bundle(omnibot(), Vec2::ZERO, 0.0))
        .id();
    app.world_mut()
        .get_mut::<DriveCommand>(robot)
        .unwrap()
        .0
        .forward_m_s = 0.3;
    for _ in 0..32 {
        app.update();
    }
    let world = app.world();
    let force = *world.get::<ExternalForce>(robot).unwrap();
    let handle = world.get::<RapierRigidBodyHandle>(robot).unwrap().0;
    let context = world.get::<RapierContextEntityLink>(robot).unwrap().0;
    let body = world
        .get::<RapierRigidBodySet>(context)
        .unwrap()
        .bodies
        .get(handle)
        .unwrap();
    assert!(force.force.length() > 0.0, "{force:?}");
    assert_eq!(body.user_force(), force.force);
    assert_eq!(body.user_torque(), force.torque);
    assert!(body.translation().x > 0.05, "{:?}", body.translation());
}
