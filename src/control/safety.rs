//! The robot-level safety layer: the barrier filter on every robot's velocity after the
//! cluster's command.

use bevy::prelude::*;
use nalgebra::Vector2;

use super::barrier::barrier_velocity;
use super::robots::{RobotActuatorItem, RobotRate, partner_poses};
use super::{Cluster, ClusterEstimate, SeenObstacles};
use crate::math::{BarrierParams, ParamError};

/// A cluster's robot-level safety layer: the barrier filter on every robot's commanded
/// velocity, after the cluster law and any baseline, while the cluster has this component.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
#[serde(transparent)]
pub struct SafetyLayer(pub BarrierParams);

impl SafetyLayer {
    /// Every parameter out of range, at its field ([`BarrierParams::check`]).
    pub fn check(&self) -> Vec<ParamError> {
        self.0.check()
    }
}

/// The safety layer: each robot's velocity in `rates` through the barrier filter of
/// `params` against the obstacle points it saw at this update and the cluster's other
/// robots; returns how many robots' velocities it changed.
pub(super) fn apply_safety_layer(
    params: &BarrierParams,
    cluster: &Cluster,
    estimate: &ClusterEstimate,
    seen: &SeenObstacles,
    robots: &Query<RobotActuatorItem>,
    rates: &mut [RobotRate],
) -> u64 {
    let Some(poses) = estimate.robots.iter().copied().collect::<Option<Vec<_>>>() else {
        return 0;
    };
    let partners = partner_poses(cluster, &poses, robots);
    let mut changed = 0;
    for (i, rate) in rates.iter_mut().enumerate() {
        let points = seen.points.get(i).map_or(&[][..], Vec::as_slice);
        let nominal = Vector2::from(rate.velocity_m_s);
        let (v, intervened) = barrier_velocity(params, i, &partners, points, nominal);
        if intervened {
            rate.velocity_m_s = [v.x, v.y];
            changed += 1;
        }
    }
    changed
}
