//! Robots outside any cluster driving their own paths.

use bevy::prelude::*;
use nalgebra::Point2;

use super::RobotPath;
use crate::chassis::{Chassis, DriveCommand, DriveKind};
use crate::math::{BodyVelocity, holonomic_command, point_offset_command, wheel_speed_headroom};
use crate::sim::heading_rad;

/// How close a robot on its own path comes to a point before it heads for the next, m.
pub(super) const PATH_ARRIVAL_M: f64 = 0.05;

/// Look-ahead of the point-offset mapping for differential drives on their own paths, m.
pub(super) const PATH_POINT_OFFSET_M: f64 = 0.2;

/// Steers every robot that has a [`RobotPath`] to its next point at its speed, from its
/// true pose, every tick (slowing into the last point of a path that does not loop); the
/// command is scaled to its wheels' limits.
pub fn drive_robot_paths(
    mut robots: Query<(&Transform, &Chassis, &mut RobotPath, &mut DriveCommand)>,
) {
    for (transform, Chassis(model), mut path, mut drive) in &mut robots {
        let here = Point2::new(
            f64::from(transform.translation.x),
            f64::from(transform.translation.y),
        );
        let heading = heading_rad(transform);
        let mut to = None;
        while let Some(&[x, y]) = path.waypoints.get(path.next) {
            let offset = Point2::new(x, y) - here;
            if offset.norm() > PATH_ARRIVAL_M {
                to = Some(offset);
                break;
            }
            let last = path.next + 1 == path.waypoints.len();
            match (last, path.looped) {
                (true, true) if path.waypoints.len() > 1 => path.next = 0,
                (true, _) => break,
                (false, _) => path.next += 1,
            }
        }
        let Some(offset) = to else {
            drive.0 = BodyVelocity::default();
            continue;
        };
        let stopping = !path.looped && path.next + 1 == path.waypoints.len();
        let speed = if stopping {
            path.speed_m_s.min(0.5 * offset.norm())
        } else {
            path.speed_m_s
        };
        let velocity = offset.normalize() * speed;
        let command = match model.drive {
            DriveKind::Omni => holonomic_command(velocity, 0.0, heading),
            DriveKind::Differential => point_offset_command(velocity, heading, PATH_POINT_OFFSET_M),
        };
        let scale = wheel_speed_headroom(&model.wheels, &command, model.max_wheel_speed_rad_s);
        drive.0 = command.scaled(scale);
    }
}
