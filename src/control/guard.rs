//! The controller's part of the guard against numbers that are not finite: every
//! cluster's estimate and commands, after each physics step and after the robots'.

use bevy::prelude::*;

use super::{Cluster, ClusterControlState, ClusterEstimate, ClusterReadItem};
use crate::math::ClusterVector;
use crate::sim::{SimulationHalt, all_finite, halt_at_non_finite};

/// A cluster's checked quantities: its estimate and its commands, by variable name.
fn cluster_quantities(
    cluster: &Cluster,
    estimate: &ClusterEstimate,
    state: &ClusterControlState,
) -> Vec<(String, f64)> {
    let names: Vec<String> = cluster
        .kind
        .variables()
        .into_iter()
        .map(|v| v.name)
        .collect();
    let vector = |what: &str, v: &ClusterVector| -> Vec<(String, f64)> {
        v.0.iter()
            .enumerate()
            .map(|(k, x)| {
                let name = names.get(k).map_or("?", String::as_str);
                (format!("{what} {name}"), *x)
            })
            .collect()
    };
    let mut q = Vec::new();
    if let Some(pose) = &estimate.pose {
        q.extend(vector("estimate", pose));
    }
    q.extend(vector("P law command", &state.proportional));
    q.extend(vector("total command", &state.command));
    q.push(("command scale".to_string(), state.command_scale));
    q
}

/// Whether every number a cluster's guard checks is finite, without naming them.
fn cluster_is_finite(estimate: &ClusterEstimate, state: &ClusterControlState) -> bool {
    estimate.pose.as_ref().is_none_or(|p| all_finite(&p.0))
        && all_finite(&state.proportional.0)
        && all_finite(&state.command.0)
        && state.command_scale.is_finite()
}

/// [`crate::sim::TickSystems::Guard`], after [`crate::chassis::guard_robots`]: halts the
/// run at the first cluster (in entity order) holding a number that is not finite,
/// naming the cluster, the quantity and the tick.
pub fn guard_clusters(
    time: Res<Time>,
    mut halt: ResMut<SimulationHalt>,
    clusters: Query<ClusterReadItem>,
) {
    if halt.halted() {
        return;
    }
    let bad = clusters
        .iter()
        .filter(|(_, _, _, estimate, state)| !cluster_is_finite(estimate, state))
        .map(|(entity, ..)| entity)
        .min();
    if let Some((entity, name, cluster, estimate, state)) = bad.and_then(|e| clusters.get(e).ok()) {
        halt_at_non_finite(
            &mut halt,
            &time,
            ("cluster", entity, name),
            cluster_quantities(cluster, estimate, state),
        );
    }
}
