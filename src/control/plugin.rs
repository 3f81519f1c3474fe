//! [`ControlPlugin`].

use bevy::prelude::*;

use super::{PilotInput, estimate_clusters, run_cluster_controllers};
use crate::sim::TickSystems;

/// The cluster-space estimator and controller; needs [`crate::sim::SimulationPlugin`],
/// [`crate::chassis::ChassisPlugin`] and [`crate::sensors::SensorPlugin`].
#[derive(Debug, Default, Clone, Copy)]
pub struct ControlPlugin;

impl Plugin for ControlPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PilotInput>().add_systems(
            FixedUpdate,
            (
                estimate_clusters.in_set(TickSystems::Estimate),
                run_cluster_controllers.in_set(TickSystems::Control),
            ),
        );
    }
}
