//! A run's running totals: the world's, and each cluster's entry by entity.

use bevy::prelude::*;

use super::cluster::ClusterMetrics;
use super::estimation::RobotEstimationMetrics;

/// Running totals of a run's metrics: the world's, and each cluster's.
#[derive(Resource, Debug, Clone, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct RunMetrics {
    /// Ticks recorded.
    pub steps: u64,
    /// Simulated time at the last tick, s.
    pub sim_time_s: f64,
    /// Contact starts between a robot and an obstacle or another robot.
    pub collisions: u32,
    /// The same, by what the robot ran into.
    pub collisions_by_kind: CollisionCounts,
    /// Smallest robot-obstacle distance so far, m (infinite with no obstacles).
    pub min_clearance_m: f64,
    /// Smallest distance so far between the bodies of two robots of different clusters,
    /// or of a cluster's robot and a robot in no cluster (parked or driving a path), m
    /// (infinite while there is no such pair).
    pub min_robot_clearance_m: f64,
    /// Each cluster's metrics, in the order the clusters were spawned.
    pub clusters: Vec<ClusterMetrics>,
    /// Each filtered robot's estimation metrics, in the order they were first recorded.
    pub estimation: Vec<RobotEstimationMetrics>,
    /// Where each robot's entry is in `estimation`.
    #[reflect(ignore)]
    pub(super) estimation_index: ClusterIndex,
    /// Where each cluster's entry is in `clusters`.
    #[reflect(ignore)]
    index: ClusterIndex,
    /// Pairs of bodies within Rapier's prediction distance that have not touched since
    /// they came within it.
    #[reflect(ignore)]
    pub(super) near_contacts: Vec<(Entity, Entity)>,
}

impl RunMetrics {
    /// The metrics of `cluster`, added (as `name`) if it has none yet.
    pub fn entry(&mut self, cluster: Entity, name: &str) -> &mut ClusterMetrics {
        self.entry_named(cluster, || name.to_string())
    }

    /// The metrics of `cluster`, added (named by `name`) if it has none yet.
    pub(super) fn entry_named(
        &mut self,
        cluster: Entity,
        name: impl FnOnce() -> String,
    ) -> &mut ClusterMetrics {
        let k = self.index.find(
            cluster,
            &mut self.clusters,
            |c| c.cluster,
            || ClusterMetrics::new(cluster, name()),
        );
        &mut self.clusters[k]
    }
}

/// Where each cluster's (or robot's) entry is in a per-entity list, so that a tick finds
/// every one in constant time; a list changed behind its back is searched instead.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct ClusterIndex(bevy::platform::collections::HashMap<Entity, usize>);

impl ClusterIndex {
    /// The position of `cluster`'s entry in `list` (whose entries name their cluster by
    /// `of`), pushing `new()` if it has none.
    pub(super) fn find<T>(
        &mut self,
        cluster: Entity,
        list: &mut Vec<T>,
        of: impl Fn(&T) -> Entity,
        new: impl FnOnce() -> T,
    ) -> usize {
        if let Some(&k) = self.0.get(&cluster)
            && list.get(k).is_some_and(|entry| of(entry) == cluster)
        {
            return k;
        }
        let k = list
            .iter()
            .position(|entry| of(entry) == cluster)
            .unwrap_or_else(|| {
                list.push(new());
                list.len() - 1
            });
        self.0.insert(cluster, k);
        k
    }
}

impl Default for RunMetrics {
    fn default() -> Self {
        Self {
            steps: 0,
            sim_time_s: 0.0,
            collisions: 0,
            collisions_by_kind: CollisionCounts::default(),
            min_clearance_m: f64::INFINITY,
            min_robot_clearance_m: f64::INFINITY,
            clusters: Vec::new(),
            estimation: Vec::new(),
            estimation_index: ClusterIndex::default(),
            index: ClusterIndex::default(),
            near_contacts: Vec::new(),
        }
    }
}

/// Contact starts by what a robot ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Reflect, serde::Serialize)]
pub struct CollisionCounts {
    /// A robot and an obstacle.
    pub robot_obstacle: u32,
    /// Two robots of one cluster.
    pub within_cluster: u32,
    /// Robots of two clusters, or a robot and one in no cluster.
    pub between_clusters: u32,
}
