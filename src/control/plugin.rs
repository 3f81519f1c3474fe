//! [`ControlPlugin`].

use bevy::prelude::*;

use super::{
    Cluster, ClusterControlState, ClusterEstimate, Obstacle, PilotInput, PilotSettings,
    PoseSensing, estimate_clusters, run_cluster_controllers,
};
use crate::sim::{TickSystems, tick_schedule};

/// The cluster-space estimator and controller; needs [`crate::sim::SimulationPlugin`],
/// [`crate::chassis::ChassisPlugin`] and [`crate::sensors::SensorPlugin`].
#[derive(Debug, Default, Clone, Copy)]
pub struct ControlPlugin;

impl Plugin for ControlPlugin {
    fn build(&self, app: &mut App) {
        let schedule = tick_schedule(app);
        app.register_type::<PoseSensing>()
            .register_type::<Obstacle>()
            .register_type::<PilotInput>()
            .register_type::<PilotSettings>()
            .register_type::<Cluster>()
            .register_type::<ClusterEstimate>()
            .register_type::<ClusterControlState>()
            .add_systems(
                schedule,
                (
                    estimate_clusters.in_set(TickSystems::Estimate),
                    run_cluster_controllers.in_set(TickSystems::Control),
                ),
            );
    }
}
