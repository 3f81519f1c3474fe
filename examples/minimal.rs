//! The smallest app with cluster-space robots: a headless Bevy app that adds
//! `ClusterSpacePlugins`, spawns two posts and a two-robot cluster from code, runs 30
//! simulated seconds as fast as the machine allows, and prints theta_c and d.
//!
//! ```sh
//! cargo run --release --example minimal
//! ```

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use clusterspace::ClusterSpacePlugins;
use clusterspace::control::{AvoidanceLaw, ClusterEstimate};
use clusterspace::math::ClusterSpacePose;
use clusterspace::scene::{ClusterBlueprint, MissionSpec, ObstacleSpec, SpawnClusterExt};

/// The physics rate, Hz: one app update is one tick of 1/240 s.
const RATE_HZ: f64 = 240.0;
/// Simulated seconds to run.
const RUN_S: f64 = 30.0;

fn main() {
    App::new()
        .add_plugins((MinimalPlugins, ClusterSpacePlugins::default()))
        // Every update advances the clock by one tick, however fast it runs.
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / RATE_HZ,
        )))
        .add_systems(Startup, build_the_world)
        .add_systems(Update, (print_the_cluster, stop_after_the_run))
        .run();
}

/// Two posts off-centre across the cluster's path, and an omnibot pair driving +x through
/// them with the avoidance law (translation and the normalised angular term).
fn build_the_world(mut commands: Commands) {
    for y in [0.36, -0.6] {
        commands
            .spawn_obstacle(&ObstacleSpec::post((1.5, y), 0.05))
            .expect("a valid post");
    }
    let pair = ClusterBlueprint {
        mission: MissionSpec::Velocity {
            centroid_velocity_m_s: (0.1, 0.0),
            d_m: Some(0.2),
            theta_c_deg: 0.0,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            scale: None,
            phi_deg: None,
        },
        avoidance: Some(AvoidanceLaw::normalised_r2(0.005, 0.6)),
        ..ClusterBlueprint::pair(
            "pair",
            "omnibot",
            ClusterSpacePose {
                d: 0.2,
                ..Default::default()
            },
        )
    };
    // A bad blueprint would be refused here with every problem and its field path.
    commands
        .spawn_cluster(&pair)
        .unwrap_or_else(|e| panic!("{e}"));
}

/// Once a simulated second, the cluster's estimated heading and half-separation.
fn print_the_cluster(time: Res<Time>, clusters: Query<(&Name, &ClusterEstimate)>) {
    let ticks = (time.elapsed_secs_f64() * RATE_HZ).round() as u64;
    if !ticks.is_multiple_of(RATE_HZ as u64) {
        return;
    }
    for (name, estimate) in &clusters {
        if let Some(c) = estimate.pose.as_ref().and_then(|c| c.pair_pose()) {
            println!(
                "t = {:4.1} s  {name}: centroid ({:.3}, {:.3}) m  theta_c = {:6.2} deg  d = {:.4} m",
                time.elapsed_secs_f64(),
                c.xc,
                c.yc,
                c.theta_c.to_degrees(),
                c.d
            );
        }
    }
}

fn stop_after_the_run(time: Res<Time>, mut exit: MessageWriter<AppExit>) {
    if time.elapsed_secs_f64() >= RUN_S {
        exit.write(AppExit::Success);
    }
}
