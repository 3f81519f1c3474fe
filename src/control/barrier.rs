//! The barrier filter as an avoidance method and as the safety layer: one robot's velocity
//! kept inside every obstacle point's half-plane.

use bevy::prelude::*;
use nalgebra::Vector2;

use super::MeasuredPose;
use crate::math::{BarrierParams, BarrierShare, ObstaclePoint, barrier_constraint, barrier_filter};

/// Robot `i`'s velocity nearest `nominal` that keeps the barrier of `params` to each of
/// `points` (obstacles, other clusters' robots: all its own) and to each other robot of
/// its cluster in `robots` (shared), and whether the filter changed it; a robot that
/// cannot keep them all is stopped.
pub(super) fn barrier_velocity(
    params: &BarrierParams,
    i: usize,
    robots: &[(MeasuredPose, f64)],
    points: &[ObstaclePoint],
    nominal: Vector2<f64>,
) -> (Vector2<f64>, bool) {
    let (me, radius) = robots[i];
    let constraints: Vec<_> = points
        .iter()
        .filter_map(|p| {
            barrier_constraint(
                params,
                me.position_m,
                radius,
                p.position,
                0.0,
                BarrierShare::Whole,
            )
        })
        .chain(
            robots
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != i)
                .filter_map(|(_, (other, other_radius))| {
                    barrier_constraint(
                        params,
                        me.position_m,
                        radius,
                        other.position_m,
                        *other_radius,
                        BarrierShare::Half,
                    )
                }),
        )
        .collect();
    match barrier_filter(nominal, &constraints) {
        Ok(out) => (out.velocity, out.intervened),
        Err(_) => (Vector2::zeros(), true),
    }
}
