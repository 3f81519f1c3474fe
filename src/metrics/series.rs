//! The run's time series, sampled at `series_rate_hz`, for CSV files and plots.

use bevy::prelude::*;

use crate::math::{ClusterKind, ClusterVector, RobotPose};
use crate::sim::SampleClock;

use super::run::ClusterIndex;

/// One sample of the run's time series; cluster-space values in the kind's order.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct SeriesRow {
    /// Simulated time, s.
    pub time_s: f64,
    /// Each robot's true pose, robot 1 first.
    pub true_robots: Vec<RobotPose>,
    /// True cluster state.
    pub true_cluster: ClusterVector,
    /// The controller's estimate of the cluster state, if it has one.
    pub measured_cluster: Option<ClusterVector>,
    /// The reference C_des.
    pub desired: ClusterVector,
    /// The P law's command.
    pub proportional: ClusterVector,
    /// The avoidance law's cluster velocity (zero when off).
    pub avoidance: ClusterVector,
    /// The total cluster-space command, after scaling to the wheels' limits.
    pub command: ClusterVector,
    /// The factor the command was scaled by (1: not scaled).
    pub command_scale: f64,
    /// Smallest robot-obstacle distance at this sample, m.
    pub clearance_m: f64,
}

/// One cluster's time series.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ClusterSeries {
    /// The cluster's entity.
    pub cluster: Entity,
    /// Its name.
    pub name: String,
    /// Its kind (set at its first sample).
    pub kind: ClusterKind,
    /// The samples.
    #[reflect(ignore)]
    pub rows: Vec<SeriesRow>,
}

/// The run's time series, one per cluster, sampled at `series_rate_hz`.
#[derive(Resource, Debug, Clone, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct RunSeries {
    /// Samples per second, Hz.
    pub series_rate_hz: f64,
    /// Whether samples are kept. A run that writes no CSV or plot can switch this off,
    /// so that its memory stays flat however long it runs.
    pub recording: bool,
    /// Each cluster's samples, in the order the clusters were spawned.
    pub clusters: Vec<ClusterSeries>,
    pub(super) clock: Option<SampleClock>,
    /// Where each cluster's entry is in `clusters`.
    #[reflect(ignore)]
    index: ClusterIndex,
}

impl Default for RunSeries {
    /// Ten samples per second, recorded.
    fn default() -> Self {
        Self {
            series_rate_hz: 10.0,
            recording: true,
            clusters: Vec::new(),
            clock: None,
            index: ClusterIndex::default(),
        }
    }
}

impl RunSeries {
    /// The series of `cluster`, added (as `name`) if it has none yet.
    pub fn entry(&mut self, cluster: Entity, name: &str) -> &mut ClusterSeries {
        self.entry_named(cluster, || name.to_string())
    }

    /// The series of `cluster`, added (named by `name`) if it has none yet.
    pub(super) fn entry_named(
        &mut self,
        cluster: Entity,
        name: impl FnOnce() -> String,
    ) -> &mut ClusterSeries {
        let k = self.index.find(
            cluster,
            &mut self.clusters,
            |c| c.cluster,
            || ClusterSeries {
                cluster,
                name: name(),
                kind: ClusterKind::Pair,
                rows: Vec::new(),
            },
        );
        &mut self.clusters[k]
    }

    /// The first cluster's samples (none before a cluster is recorded).
    pub fn first_rows(&self) -> &[SeriesRow] {
        self.clusters.first().map_or(&[], |c| &c.rows)
    }
}
