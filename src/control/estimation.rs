//! The estimator ([`crate::sim::TickSystems::Estimate`]): each robot's measured pose from
//! its sensors, and the cluster state C by the kind's forward kinematics.

use bevy::prelude::*;
use nalgebra::Point2;

use super::{Cluster, ClusterEstimate, MeasuredPose, PoseSensing};
use crate::math::RobotPose;
use crate::sensors::{CompassReading, GpsFix, VisionFix};
use crate::sim::heading_rad;

/// What [`estimate_clusters`] reads of each robot.
pub(super) type RobotSensorsItem = (
    &'static Transform,
    Option<&'static PoseSensing>,
    Option<&'static GpsFix>,
    Option<&'static CompassReading>,
    Option<&'static VisionFix>,
);

/// A robot's pose as its [`PoseSensing`] measures it.
pub(super) fn measured_pose(
    (pose, sensing, gps, compass, vision): (
        &Transform,
        Option<&PoseSensing>,
        Option<&GpsFix>,
        Option<&CompassReading>,
        Option<&VisionFix>,
    ),
) -> Option<MeasuredPose> {
    match sensing.copied().unwrap_or_default() {
        PoseSensing::GroundTruth => Some(MeasuredPose {
            position_m: Point2::new(f64::from(pose.translation.x), f64::from(pose.translation.y)),
            heading_rad: heading_rad(pose),
        }),
        PoseSensing::GpsCompass => {
            let fix = gps.filter(|g| !g.stale)?.latest?;
            let heading = compass.filter(|c| !c.stale)?.latest?;
            Some(MeasuredPose {
                position_m: Point2::new(f64::from(fix.position_m.x), f64::from(fix.position_m.y)),
                heading_rad: heading.heading_rad,
            })
        }
        PoseSensing::Vision => {
            let vision = vision.filter(|v| !v.stale)?;
            let m = vision.latest?;
            Some(MeasuredPose {
                position_m: Point2::new(f64::from(m.position_m.x), f64::from(m.position_m.y)),
                heading_rad: m.heading_rad?,
            })
        }
    }
}

/// Estimates each cluster's state from its robots' measured poses.
pub fn estimate_clusters(
    mut clusters: Query<(&Cluster, &mut ClusterEstimate)>,
    robots: Query<RobotSensorsItem>,
) {
    for (cluster, mut estimate) in &mut clusters {
        let estimate = &mut *estimate;
        estimate.robots.clear();
        estimate.robots.extend(
            cluster
                .robots
                .iter()
                .map(|robot| robots.get(*robot).ok().and_then(measured_pose)),
        );
        estimate.pose = robot_poses(&estimate.robots)
            .and_then(|poses| cluster.kind.forward_kinematics(&poses).ok());
    }
}

/// Every robot's pose in robot space, when every one is measured.
pub fn robot_poses(measured: &[Option<MeasuredPose>]) -> Option<Vec<RobotPose>> {
    measured
        .iter()
        .map(|m| m.map(|m| RobotPose::from_heading(m.position_m.x, m.position_m.y, m.heading_rad)))
        .collect()
}
