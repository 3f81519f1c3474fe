//! ORCA as an avoidance method: the world one robot of a cluster sees, as `dodgy_2d`'s
//! agents and obstacles.

use bevy::prelude::*;
use nalgebra::Vector2;

use super::perception::SeenWorld;
use super::{MeasuredPose, RobotRate};
use crate::math::{ObstaclePoint, OrcaAgent, OrcaParams, orca_polygon, orca_velocity};

/// The speed ORCA is held to for a chassis with no top speed of its own (no wheel rolls
/// forward), m/s: ORCA needs a finite one.
pub(super) const ORCA_SPEED_CAP_M_S: f64 = 1e3;

/// What ORCA sees around one cluster at an update.
pub(super) struct OrcaWorld<'a> {
    pub(super) params: &'a OrcaParams,
    /// The cluster's robots at their measured poses, with their radii.
    pub(super) partners: &'a [(MeasuredPose, f64)],
    /// Each robot's velocity from the formation controller.
    pub(super) preferred: &'a [RobotRate],
    /// Each robot's velocity commanded at the last update (empty before the first).
    pub(super) last: &'a [RobotRate],
    pub(super) seen: Option<&'a SeenWorld>,
    pub(super) radius_m: Option<f64>,
    pub(super) time_step_s: f64,
}

impl OrcaWorld<'_> {
    /// Robot `i`'s ORCA velocity, at most `top_speed_m_s`: the cluster's other robots
    /// avoid reciprocally; obstacles are polygons, other clusters' robots agents that
    /// leave the avoiding to it, and sonar echoes (`points`, when there is no seen world)
    /// points that do.
    pub(super) fn velocity(
        &self,
        i: usize,
        own: &[Entity],
        points: &[ObstaclePoint],
        top_speed_m_s: f64,
    ) -> Vector2<f64> {
        let velocity =
            |k: usize| Vector2::from(self.last.get(k).unwrap_or(&self.preferred[k]).velocity_m_s);
        let (pose, radius_m) = self.partners[i];
        let me = OrcaAgent {
            position_m: pose.position_m,
            velocity_m_s: velocity(i),
            radius_m,
            responsibility: 1.0,
        };
        let mut neighbours: Vec<OrcaAgent> = self
            .partners
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(k, (p, r))| OrcaAgent {
                position_m: p.position_m,
                velocity_m_s: velocity(k),
                radius_m: *r,
                responsibility: 1.0,
            })
            .collect();
        let mut polygons = Vec::new();
        match self.seen {
            Some(seen) => {
                for s in seen.near(pose.position_m, self.radius_m) {
                    match s.robot {
                        Some(r) if own.contains(&r) => {}
                        Some(_) => neighbours.push(OrcaAgent {
                            position_m: s.outline.position_m,
                            velocity_m_s: s.velocity_m_s,
                            radius_m: s.radius_m,
                            responsibility: 0.0,
                        }),
                        None => polygons.push(orca_polygon(&s.outline)),
                    }
                }
            }
            None => neighbours.extend(points.iter().map(|p| OrcaAgent {
                position_m: p.position,
                velocity_m_s: Vector2::zeros(),
                radius_m: 0.0,
                responsibility: 0.0,
            })),
        }
        let preferred = Vector2::from(self.preferred[i].velocity_m_s);
        orca_velocity(
            self.params,
            &me,
            &neighbours,
            &polygons,
            preferred,
            top_speed_m_s.min(ORCA_SPEED_CAP_M_S),
            self.time_step_s,
        )
        .unwrap_or_else(|_| Vector2::zeros())
    }
}
