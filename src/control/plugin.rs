//! [`ControlPlugin`].

use bevy::prelude::*;

use super::{
    AvoidanceLaw, AvoidanceMethod, Cluster, ClusterAvoidance, ClusterCommand, ClusterDesired,
    ClusterEscape, ClusterEstimate, ClusterMap, ClusterMember, ClusterPlan, ControlStatus,
    ControllerClock, ControllerLost, ControllerRate, CustomControlLaw, Escape, NominalCommand,
    Obstacle, ObstacleScan, ObstacleSensing, PilotInput, PilotSettings, PlanningBounds,
    PointOffset, PoseEstimator, PoseSensing, ProportionalLaw, RobotFilter, RobotPath, SafetyLayer,
    SeenObstacles, SensedSpace, apply_barrier, apply_cluster_law, apply_orca,
    apply_proportional_law, apply_robot_fields, apply_safety_layers, drive_cluster_robots,
    drive_robot_paths, escape_deadlocks, estimate_clusters, filter_robot_poses, guard_clusters,
    perceive_obstacles, plan_goal_paths, sum_cluster_commands, update_cluster_maps,
    update_cluster_references,
};
use crate::sim::{TickSystems, tick_schedule};

/// The controller's steps inside [`TickSystems::Control`], in order. An app can put its own
/// systems between them, or replace the P law in `Law` ([`super::CustomControlLaw`]).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControlSystems {
    /// Which clusters' controllers run this tick ([`super::ControllerClock`]), and their
    /// reference C_des ([`super::ClusterDesired`]), then a `Goal` mission's planned path
    /// ([`super::ClusterPlan`]).
    Reference,
    /// The nominal law (the P law): [`super::NominalCommand`].
    Law,
    /// What each robot sees ([`super::SeenObstacles`], [`super::SensedSpace`]); each
    /// avoidance method's system, the cluster law, its escape, robot fields, ORCA and the
    /// barrier, each for the clusters that avoid by it ([`super::ClusterAvoidance`],
    /// [`super::ClusterEscape`]); then each `Goal` mission's map ([`super::ClusterMap`]).
    Avoidance,
    /// The total command ([`super::ClusterCommand`], [`super::ControlStatus`]) through the
    /// inverse Jacobian to each robot's velocity, the safety layer of each cluster that
    /// has one, then the drive commands, scaled to the wheels.
    Command,
}

/// The cluster-space estimator and controller; needs [`crate::sim::SimulationPlugin`],
/// [`crate::chassis::ChassisPlugin`] and [`crate::sensors::SensorPlugin`].
#[derive(Debug, Default, Clone, Copy)]
pub struct ControlPlugin;

impl Plugin for ControlPlugin {
    fn build(&self, app: &mut App) {
        let schedule = tick_schedule(app);
        app.register_type::<ControllerLost>()
            .register_type::<PoseSensing>()
            .register_type::<PoseEstimator>()
            .register_type::<RobotFilter>()
            .register_type::<Obstacle>()
            .register_type::<PilotInput>()
            .register_type::<PilotSettings>()
            .register_type::<PlanningBounds>()
            .register_type::<Cluster>()
            .register_type::<ControllerRate>()
            .register_type::<ProportionalLaw>()
            .register_type::<PointOffset>()
            .register_type::<ObstacleSensing>()
            .register_type::<AvoidanceLaw>()
            .register_type::<AvoidanceMethod>()
            .register_type::<Escape>()
            .register_type::<SafetyLayer>()
            .register_type::<ClusterEstimate>()
            .register_type::<ControllerClock>()
            .register_type::<ClusterDesired>()
            .register_type::<ClusterPlan>()
            .register_type::<NominalCommand>()
            .register_type::<SeenObstacles>()
            .register_type::<ObstacleScan>()
            .register_type::<SensedSpace>()
            .register_type::<ClusterMap>()
            .register_type::<ClusterAvoidance>()
            .register_type::<ClusterEscape>()
            .register_type::<ClusterCommand>()
            .register_type::<ControlStatus>()
            .register_type::<CustomControlLaw>()
            .register_type::<ClusterMember>()
            .register_type::<RobotPath>()
            .configure_sets(
                schedule,
                (
                    ControlSystems::Reference,
                    ControlSystems::Law,
                    ControlSystems::Avoidance,
                    ControlSystems::Command,
                )
                    .chain()
                    .in_set(TickSystems::Control),
            )
            .add_systems(
                schedule,
                (
                    (filter_robot_poses, estimate_clusters)
                        .chain()
                        .in_set(TickSystems::Estimate),
                    (update_cluster_references, plan_goal_paths)
                        .chain()
                        .in_set(ControlSystems::Reference),
                    apply_proportional_law.in_set(ControlSystems::Law),
                    (
                        perceive_obstacles,
                        (apply_cluster_law, escape_deadlocks).chain(),
                        apply_robot_fields,
                        apply_orca,
                        apply_barrier,
                        update_cluster_maps,
                    )
                        .chain()
                        .in_set(ControlSystems::Avoidance),
                    (
                        (
                            sum_cluster_commands,
                            apply_safety_layers,
                            drive_cluster_robots,
                        )
                            .chain(),
                        drive_robot_paths,
                    )
                        .in_set(ControlSystems::Command),
                    guard_clusters
                        .in_set(TickSystems::Guard)
                        .after(crate::chassis::guard_robots),
                ),
            );
    }
}
