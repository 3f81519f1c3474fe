//! Tests for `HeadlessSim`'s fast tick: stepping the fixed schedules alone gives the same
//! world, bit for bit, as whole frames of the app; systems added between steps run.
#![cfg(feature = "sim")]

use bevy::prelude::*;
use clusterspace::chassis::Chassis;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN, parse_scene};

/// Every robot's position and heading bits, in entity order.
fn poses(sim: &mut HeadlessSim) -> Vec<[u32; 3]> {
    let world = sim.world_mut();
    let mut robots = world.query_filtered::<(Entity, &Transform), With<Chassis>>();
    let mut poses: Vec<(Entity, [u32; 3])> = robots
        .iter(world)
        .map(|(e, t)| {
            (
                e,
                [
                    t.translation.x.to_bits(),
                    t.translation.y.to_bits(),
                    t.rotation.z.to_bits(),
                ],
            )
        })
        .collect();
    poses.sort_by_key(|(e, _)| *e);
    poses.into_iter().map(|(_, p)| p).collect()
}

#[test]
fn fast_steps_match_whole_frames_bit_for_bit() {
    let scene = parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN).unwrap();
    let mut fast = HeadlessSim::from_scene(&scene);
    let mut frames = HeadlessSim::from_scene(&scene);
    for second in 0..20 {
        fast.step(240);
        for _ in 0..240 {
            frames.update();
        }
        assert_eq!(
            poses(&mut fast),
            poses(&mut frames),
            "the fast tick and whole frames part at second {second}"
        );
    }
    assert_eq!(fast.metrics(), frames.metrics());
    assert_eq!(fast.time_s(), frames.time_s());
}

#[derive(Resource, Default)]
struct Counts {
    fixed: u32,
    frame: u32,
}

#[test]
fn systems_added_between_steps_run_on_the_later_ones() {
    let mut sim = HeadlessSim::new(240.0);
    sim.step(10);
    sim.app_mut()
        .init_resource::<Counts>()
        .add_systems(FixedUpdate, |mut c: ResMut<Counts>| c.fixed += 1)
        .add_systems(Update, |mut c: ResMut<Counts>| c.frame += 1);
    sim.step(5);
    let counts = sim.world().resource::<Counts>();
    assert_eq!(
        (counts.fixed, counts.frame),
        (5, 0),
        "a step runs the fixed schedules only"
    );
    sim.update();
    sim.step(2);
    let counts = sim.world().resource::<Counts>();
    assert_eq!(
        (counts.fixed, counts.frame),
        (8, 1),
        "a frame is one tick and one Update"
    );
    let elapsed = sim.world().resource::<Time<Fixed>>().elapsed_secs_f64();
    // Whole nanoseconds a tick: within 1 us of 18 / 240 s.
    assert!((elapsed - 18.0 / 240.0).abs() < 1e-6, "{elapsed}");
}
