//! A scene's plans at its start: each `Goal` mission's path from its starting pose
//! through the scene's mapped obstacles within its world, as the controller's planner
//! would make it before sensing anything ([`Scene::plans_at_start`]).

use nalgebra::Point2;

use super::Scene;
use crate::control::{ClusterReference, PlanningBounds};
use crate::math::{Mission, PlacedShape, PlanError, PlanRequest, PlannedPath, plan_cluster_path};

impl Scene {
    /// The world's rectangle, the bounds every `Goal` mission plans within.
    pub fn planning_bounds(&self) -> PlanningBounds {
        let world = &self.file.world;
        PlanningBounds {
            min_m: [world.min.0, world.min.1],
            max_m: [world.max.0, world.max.1],
        }
    }

    /// Per cluster, in file order: the path its `Goal` mission's planner finds from the
    /// mission's start through the mapped obstacles within the world, or why it finds
    /// none; `None` for a cluster with another mission.
    pub fn plans_at_start(&self) -> Vec<Option<Result<PlannedPath, PlanError>>> {
        self.plans_through(|o| o.mapped)
    }

    /// As [`Scene::plans_at_start`], through every obstacle of the scene, mapped or not:
    /// the path a cluster that knew the whole world would take (the yardstick of a time
    /// ratio on a field nobody mapped).
    pub fn plans_knowing_every_obstacle(&self) -> Vec<Option<Result<PlannedPath, PlanError>>> {
        self.plans_through(|_| true)
    }

    fn plans_through(
        &self,
        known: impl Fn(&crate::control::PlacedObstacle) -> bool,
    ) -> Vec<Option<Result<PlannedPath, PlanError>>> {
        let obstacles: Vec<PlacedShape> = self
            .obstacles
            .iter()
            .filter(|o| known(o))
            .map(|o| o.outline.clone())
            .collect();
        let bounds = self.planning_bounds();
        self.clusters
            .iter()
            .map(|cluster| {
                let ClusterReference::Mission(Mission::Goal {
                    start,
                    goal,
                    planner,
                }) = &cluster.reference
                else {
                    return None;
                };
                let radii: Vec<f64> = cluster
                    .robots
                    .iter()
                    .map(|r| r.model.bounding_radius_m())
                    .collect();
                let request = PlanRequest {
                    kind: &cluster.kind,
                    start,
                    goal: &goal.pose,
                    obstacles: &obstacles,
                    map: None,
                    robot_radii_m: &radii,
                    bounds_m: Some((Point2::from(bounds.min_m), Point2::from(bounds.max_m))),
                };
                Some(plan_cluster_path(&request, planner))
            })
            .collect()
    }
}
