//! clusterspace: a simulator for multi-robot cluster space control with cluster-level
//! collision avoidance, after Kitts, Stanhouse and Chindaphorn, "Cluster Space Collision
//! Avoidance for Mobile Two-Robot Systems".
//!
//! Add `ClusterSpacePlugins` to a Bevy app, spawn clusters with
//! `scene::SpawnClusterExt::spawn_cluster` or whole scene files with `scene::spawn_scene`,
//! and test them headless with `runner::HeadlessSim` (feature `sim`, on by default). The
//! smallest app is in `ClusterSpacePlugins`' documentation and in README.md. The tools
//! (the `clusterspace` command, run records, replay, sweeps, compare and the viewer)
//! stand on this library in their own crate, `clusterspace-cli`: a game that adds the
//! plugin compiles the simulation alone.
//!
//! | module | feature | responsibility |
//! |---|---|---|
//! | [`math`] | always | Bevy-free kinematics, Jacobians, avoidance law and control law |
//! | `sim` | `sim` | the fixed tick, its phases (`sim::TickSystems`), the Rapier world and the halt at a number that is not finite |
//! | `chassis` | `sim` | differential-drive and omniwheel bodies driven by wheel forces with friction and slip |
//! | `control` | `sim` | the cluster-space estimator and controller with the avoidance law |
//! | `faults` | `sim` | faults a scene injects (motors, sensors, shoves, obstacles, lost controllers), through each concept's own switch |
//! | `metrics` | `sim` | what a run did, from ground truth: collisions, clearance, cluster errors, series |
//! | `runner` | `sim` | the headless runner: `runner::HeadlessSim`, the run's report and its expectations judged |
//! | `scene` | `sim` | scene files: parsing, checking with located errors, spawning, writing |
//! | `sensors` | `sim` | sonar ray casts, overhead vision tracker, GPS and compass, seeded, with their fault switches |
//! | `shapes` | `sim` | obstacle and robot outlines: colliders and polylines |
#![warn(missing_docs)]

#[cfg(feature = "sim")]
pub mod chassis;
#[cfg(feature = "sim")]
pub mod control;
#[cfg(feature = "sim")]
pub mod faults;
pub mod math;
#[cfg(feature = "sim")]
pub mod metrics;
#[cfg(feature = "sim")]
mod plugins;
#[cfg(feature = "sim")]
pub mod runner;
#[cfg(feature = "sim")]
pub mod scene;
#[cfg(feature = "sim")]
pub mod sensors;
#[cfg(feature = "sim")]
pub mod shapes;
#[cfg(feature = "sim")]
pub mod sim;

#[cfg(feature = "sim")]
pub use plugins::ClusterSpacePlugins;

/// The bevy_rapier2d this library is built on (0.36, `dim2`), for a game that adds its
/// own `RapierPhysicsPlugin` ([`ClusterSpacePlugins::with_app_rapier`]) without a
/// dependency of its own to keep in step.
#[cfg(feature = "sim")]
pub use bevy_rapier2d;

/// What an app that adds cluster-space robots, and a test of it, usually needs:
/// `use clusterspace::prelude::*;`.
#[cfg(feature = "sim")]
pub mod prelude {
    pub use crate::ClusterSpacePlugins;
    pub use crate::control::{
        AvoidanceLaw, AvoidanceMethod, Cluster, ClusterCommand, ClusterDesired, ClusterEstimate,
        ControlSystems, ControllerClock, ControllerRate, CustomControlLaw, Escape, NominalCommand,
        PilotInput, ProportionalLaw, SafetyLayer,
    };
    pub use crate::math::{AngularLaw, ClusterSpacePose, ClusterSpaceVelocity, ClusterVector};
    pub use crate::metrics::RunMetrics;
    pub use crate::runner::{
        ExpectationResult, HeadlessSim, HeadlessSimBuilder, RunOutcome, RunReport, judge,
        play_scene, report_of, run_scene, summary_table,
    };
    pub use crate::scene::{
        ClusterBlueprint, ClusterKindSpec, ControllerSpec, ExpectationsSpec, GainsSpec,
        MissionSpec, ObstacleSpec, RobotSpec, Scene, SensingSpec, SpawnClusterExt, load_scene,
        parse_scene,
    };
    pub use crate::sim::{RapierSetup, TickSystems};
}
