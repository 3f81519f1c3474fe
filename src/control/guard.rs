//! The controller's part of the guard against numbers that are not finite: every
//! cluster's estimate and commands, after each physics step and after the robots'.

use bevy::prelude::*;

use super::{ClusterRead, ClusterReadItem};
use crate::math::ClusterVector;
use crate::sim::{SimulationHalt, all_finite, halt_at_non_finite};

/// A cluster's checked quantities: its estimate and its commands, by variable name.
fn cluster_quantities(c: &ClusterReadItem) -> Vec<(String, f64)> {
    let names: Vec<String> = c
        .cluster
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
    if let Some(pose) = &c.estimate.pose {
        q.extend(vector("estimate", pose));
    }
    q.extend(vector("P law command", &c.nominal.0));
    q.extend(vector("total command", &c.command.total));
    q.push(("command scale".to_string(), c.command.scale));
    q
}

/// Whether every number a cluster's guard checks is finite, without naming them.
fn cluster_is_finite(c: &ClusterReadItem) -> bool {
    c.estimate.pose.as_ref().is_none_or(|p| all_finite(&p.0))
        && all_finite(&c.nominal.0.0)
        && all_finite(&c.command.total.0)
        && c.command.scale.is_finite()
}

/// [`crate::sim::TickSystems::Guard`], after [`crate::chassis::guard_robots`]: halts the
/// run at the first cluster (in entity order) holding a number that is not finite,
/// naming the cluster, the quantity and the tick.
pub fn guard_clusters(
    time: Res<Time>,
    mut halt: ResMut<SimulationHalt>,
    clusters: Query<ClusterRead>,
) {
    if halt.halted() {
        return;
    }
    let bad = clusters
        .iter()
        .filter(|c| !cluster_is_finite(c))
        .map(|c| c.entity)
        .min();
    if let Some(c) = bad.and_then(|e| clusters.get(e).ok()) {
        halt_at_non_finite(
            &mut halt,
            &time,
            ("cluster", c.entity, c.name),
            cluster_quantities(&c),
        );
    }
}
