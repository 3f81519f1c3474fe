//! A `Goal` mission's own map ([`ClusterMap`]): an occupancy grid over the world, fed at
//! each controller update by what every robot of the cluster sensed ([`SensedSpace`]):
//! scan rays, sonar cones and seen points, with robots left out (they are no walls: the
//! avoidance law between robots keeps them apart) and mapped obstacles left to the
//! planner's map. The planner plans on the mapped obstacles plus the grid's occupied
//! cells.

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};

use super::SensedSpace;
use super::{
    Cluster, ClusterEstimate, ClusterReference, ControllerClock, Obstacle, PlanningBounds,
};
use crate::math::{Mission, OccupancyGrid, OccupancyParams};
use crate::sim::state_time_s;

/// How far beyond its start and goal a `Goal` mission's map reaches when no
/// [`PlanningBounds`] say where the world is, m.
pub const UNBOUNDED_MAP_MARGIN_M: f64 = 10.0;

/// A cluster's map of what its robots sensed ([`OccupancyGrid`]), made at the first
/// controller update of a `Goal` mission over the [`PlanningBounds`] (or its start and goal
/// grown by [`UNBOUNDED_MAP_MARGIN_M`] without them); other missions keep none.
#[derive(Component, Debug, Clone, PartialEq, Default, Reflect)]
#[reflect(Component)]
pub struct ClusterMap {
    /// The grid's settings (a scene's `world.map`).
    pub params: OccupancyParams,
    /// The grid, once made.
    #[reflect(ignore)]
    pub grid: Option<OccupancyGrid>,
    /// Why it could not be made, if it could not.
    pub failure: Option<String>,
}

impl ClusterMap {
    /// An empty map with `params`.
    pub fn new(params: OccupancyParams) -> Self {
        Self {
            params,
            ..Default::default()
        }
    }

    /// The grid over `bounds`, or the box around `from` and `to` grown by the margin.
    fn grid(
        &mut self,
        bounds: Option<&PlanningBounds>,
        from: Point2<f64>,
        to: Point2<f64>,
    ) -> Option<&mut OccupancyGrid> {
        if self.grid.is_none() && self.failure.is_none() {
            let (min, max) = match bounds {
                Some(b) => (Point2::from(b.min_m), Point2::from(b.max_m)),
                None => {
                    let margin = Vector2::repeat(UNBOUNDED_MAP_MARGIN_M);
                    (from.inf(&to) - margin, from.sup(&to) + margin)
                }
            };
            match OccupancyGrid::new(self.params, min, max) {
                Ok(grid) => self.grid = Some(grid),
                Err(e) => self.failure = Some(e.to_string()),
            }
        }
        self.grid.as_mut()
    }
}

/// Sonar echoes nearer than this beyond the arc's reach to a mapped obstacle are that
/// obstacle, already on the planner's map, m.
const ON_MAP_TOLERANCE_M: f64 = 0.05;

/// [`super::ControlSystems::Avoidance`], after perception: each due `Goal` mission's map
/// takes what its robots sensed at this update (a sonar echo whose arc reaches a mapped
/// obstacle frees its cone and marks nothing).
pub fn update_cluster_maps(
    time: Res<Time>,
    bounds: Option<Res<PlanningBounds>>,
    obstacles: Query<&Obstacle>,
    mut clusters: Query<(
        &Cluster,
        &ControllerClock,
        &ClusterEstimate,
        &SensedSpace,
        &mut ClusterMap,
    )>,
) {
    let now_s = state_time_s(&time);
    for (cluster, clock, estimate, sensed, mut map) in &mut clusters {
        let ClusterReference::Mission(Mission::Goal { goal, .. }) = &cluster.reference else {
            continue;
        };
        let (true, Some(measured), Some(sensed_s)) = (clock.due, &estimate.pose, sensed.time_s)
        else {
            continue;
        };
        if sensed_s != now_s {
            continue;
        }
        let Some(grid) = map.grid(bounds.as_deref(), measured.centroid(), goal.pose.centroid())
        else {
            continue;
        };
        grid.mark_rays(&sensed.rays, now_s);
        for cone in &sensed.cones {
            let echo = cone.origin_m
                + Vector2::new(cone.axis_rad.cos(), cone.axis_rad.sin()) * cone.range_m;
            let reach = cone.range_m * cone.half_aperture_rad.tan() + ON_MAP_TOLERANCE_M;
            let on_map = cone.hit
                && obstacles
                    .iter()
                    .any(|o| o.mapped && o.outline.signed_distance(echo) < reach);
            grid.mark_cone(
                cone.origin_m,
                cone.axis_rad,
                cone.half_aperture_rad,
                cone.range_m,
                cone.hit && !on_map,
                now_s,
            );
        }
        grid.mark_points(&sensed.points, now_s);
    }
}

/// Whether the cluster keeps a map: a `Goal` mission's does.
pub(super) fn keeps_map(cluster: &Cluster) -> bool {
    matches!(
        cluster.reference,
        ClusterReference::Mission(Mission::Goal { .. })
    )
}
