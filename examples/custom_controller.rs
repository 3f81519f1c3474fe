//! Replacing the cluster-space P law with an app's own law while keeping the avoidance law,
//! the scaling to the wheels and the inverse Jacobian: a system in `ControlSystems::Law`
//! writes the `NominalCommand` of clusters marked `CustomControlLaw`.
//!
//! The law here is a gain schedule: each variable's gain grows with its error (up to four
//! times the configured Kp), so a large shape error closes fast and a small one gently.
//! Two identical pairs start with their robots 0.35 m apart and are asked for 0.8 m; the
//! one with the scheduled law closes the gap sooner.
//!
//! ```sh
//! cargo run --release --example custom_controller
//! ```

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use clusterspace::ClusterSpacePlugins;
use clusterspace::control::{
    Cluster, ClusterDesired, ClusterEstimate, ControlSystems, ControllerClock, CustomControlLaw,
    NominalCommand, ProportionalLaw,
};
use clusterspace::math::{ClusterSpacePose, ClusterVector};
use clusterspace::scene::{ClusterBlueprint, MissionSpec, SpawnClusterExt};

const RATE_HZ: f64 = 240.0;
const RUN_S: f64 = 20.0;
/// The error at which the scheduled gain is twice the configured one (per unit: m or rad).
const ERROR_FOR_DOUBLE_GAIN: f64 = 0.1;

fn main() {
    App::new()
        .add_plugins((MinimalPlugins, ClusterSpacePlugins::default()))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / RATE_HZ,
        )))
        .add_systems(Startup, spawn_two_pairs)
        // The app's law runs where the built-in P law would.
        .add_systems(FixedUpdate, scheduled_law.in_set(ControlSystems::Law))
        .add_systems(Update, (print_separations, stop_after_the_run))
        .run();
}

/// A pair at `yc` with its robots 0.35 m apart, asked to hold 0.8 m (d = 0.4 m).
fn pair(name: &str, yc: f64) -> ClusterBlueprint {
    let mut blueprint = ClusterBlueprint::pair(
        name,
        "omnibot",
        ClusterSpacePose {
            yc,
            d: 0.175,
            ..Default::default()
        },
    );
    blueprint.mission = MissionSpec::Velocity {
        centroid_velocity_m_s: (0.0, 0.0),
        d_m: Some(0.4),
        theta_c_deg: 0.0,
        phi1_deg: 0.0,
        phi2_deg: 0.0,
        scale: None,
        phi_deg: None,
    };
    blueprint.controller.gains.d = 0.2;
    blueprint
}

fn spawn_two_pairs(mut commands: Commands) {
    commands
        .spawn_cluster(&pair("built-in P law", 1.0))
        .unwrap_or_else(|e| panic!("{e}"));
    let scheduled = commands
        .spawn_cluster(&pair("scheduled law", -1.0))
        .unwrap_or_else(|e| panic!("{e}"));
    commands.entity(scheduled.cluster).insert(CustomControlLaw);
}

/// What the app's law reads of a cluster (its kind and gains Kp, C, C_des and C_dot_des),
/// and the command it writes.
type LawItem = (
    &'static Cluster,
    &'static ProportionalLaw,
    &'static ClusterEstimate,
    &'static ControllerClock,
    &'static ClusterDesired,
    &'static mut NominalCommand,
);

/// `C_dot_des + K(e) e` with `K(e) = Kp (1 + min(|e| / e0, 3))` per variable, for every
/// due cluster that asked for the app's law.
fn scheduled_law(mut clusters: Query<LawItem, With<CustomControlLaw>>) {
    for (cluster, law, estimate, clock, desired, mut nominal) in &mut clusters {
        let (true, Some(measured)) = (clock.due, &estimate.pose) else {
            continue;
        };
        let error = cluster.kind.difference(&desired.pose, measured);
        let kp = &law.law.gains_per_s;
        let command = (0..error.0.len())
            .map(|i| {
                let schedule = 1.0 + (error[i].abs() / ERROR_FOR_DOUBLE_GAIN).min(3.0);
                desired.rate[i] + kp[i] * schedule * error[i]
            })
            .collect();
        nominal.0 = ClusterVector(command);
    }
}

/// Every two simulated seconds, each pair's separation.
fn print_separations(time: Res<Time>, clusters: Query<(&Name, &ClusterEstimate)>) {
    let ticks = (time.elapsed_secs_f64() * RATE_HZ).round() as u64;
    if !ticks.is_multiple_of(2 * RATE_HZ as u64) {
        return;
    }
    let line: Vec<String> = clusters
        .iter()
        .filter_map(|(name, e)| {
            e.pose
                .as_ref()
                .map(|c| format!("{name}: {:.3} m", 2.0 * c[2]))
        })
        .collect();
    if line.is_empty() {
        return;
    }
    println!(
        "t = {:4.1} s  separation  {}",
        time.elapsed_secs_f64(),
        line.join("   ")
    );
}

fn stop_after_the_run(time: Res<Time>, mut exit: MessageWriter<AppExit>) {
    if time.elapsed_secs_f64() >= RUN_S {
        exit.write(AppExit::Success);
    }
}
