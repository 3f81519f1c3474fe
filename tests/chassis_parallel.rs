//! Tests for the split per-robot loops: a world whose chassis loops run over the compute
//! task pool in many batches moves bit for bit as one whose loops never split.
#![cfg(feature = "sim")]

use bevy::prelude::*;
use bevy::tasks::ComputeTaskPool;
use clusterspace::chassis::{Chassis, WheelStates};
use clusterspace::control::AvoidanceLaw;
use clusterspace::math::ClusterSpacePose;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{ClusterBlueprint, MissionSpec};
use clusterspace::sim::RobotParallelism;

/// 100 omnibot pairs in two facing groups that meet, with loops that split from
/// `min_robots` robots.
fn crossing_pairs(min_robots: usize) -> HeadlessSim {
    let mut sim = HeadlessSim::new(240.0);
    sim.world_mut()
        .insert_resource(RobotParallelism { min_robots });
    for k in 0..100 {
        let (side, i) = (k % 2, k / 2);
        let direction = if side == 0 { 1.0 } else { -1.0 };
        let blueprint = ClusterBlueprint {
            mission: MissionSpec::pair_velocity((0.3 * direction, 0.0), 0.25),
            avoidance: Some(AvoidanceLaw::normalised_r2(0.03, 1.0)),
            ..ClusterBlueprint::pair(
                &format!("pair{k}"),
                "omnibot",
                ClusterSpacePose {
                    xc: -direction * (1.0 + (i / 10) as f64),
                    yc: 1.5 * (i % 10) as f64 + 0.75 * side as f64,
                    d: 0.25,
                    ..Default::default()
                },
            )
        };
        sim.spawn_cluster(&blueprint).unwrap();
    }
    sim
}

/// Every robot's pose and wheel spins, as bits, in entity order.
fn state_bits(sim: &mut HeadlessSim) -> Vec<Vec<u64>> {
    let world = sim.world_mut();
    let mut robots = world.query::<(Entity, &Transform, &WheelStates, &Chassis)>();
    let mut state: Vec<(Entity, Vec<u64>)> = robots
        .iter(world)
        .map(|(entity, pose, wheels, _)| {
            let mut bits = vec![
                u64::from(pose.translation.x.to_bits()),
                u64::from(pose.translation.y.to_bits()),
                u64::from(pose.rotation.z.to_bits()),
            ];
            bits.extend(wheels.spin_rad_s.iter().map(|w| w.to_bits()));
            (entity, bits)
        })
        .collect();
    state.sort_by_key(|(entity, _)| *entity);
    state.into_iter().map(|(_, bits)| bits).collect()
}

#[test]
fn split_chassis_loops_move_the_world_bit_for_bit_as_unsplit_ones() {
    let mut split = crossing_pairs(16);
    let mut whole = crossing_pairs(usize::MAX);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores > 1 {
        assert!(
            ComputeTaskPool::get().thread_num() > 1,
            "HeadlessSim gives the compute pool every core, so that the loops split"
        );
    }
    for _ in 0..4 {
        split.step(60);
        whole.step(60);
        assert_eq!(state_bits(&mut split), state_bits(&mut whole));
    }
    let moved = state_bits(&mut split)[0][0] != state_bits(&mut crossing_pairs(16))[0][0];
    assert!(moved, "the robots drove");
}
