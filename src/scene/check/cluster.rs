//! The cluster section: its two robots, and its mission as a reference to track.

use nalgebra::Point2;

use super::Checker;
use super::world::inside_world;
use crate::control::ClusterReference;
use crate::math::{
    ClusterSpacePose, Mission, RobotSpacePose, Waypoint, forward_kinematics, inverse_kinematics,
};
use crate::scene::FieldPath;
use crate::scene::SceneRobot;
use crate::scene::schema::{ClusterSpec, MissionSpec, WorldSpec};

/// The indices into `robots` of the two robots the cluster at `path` names, or `None`
/// (with the errors reported) if it does not name two different robots of the scene that
/// no earlier cluster has (`taken`).
pub(super) fn cluster_robot_indices(
    c: &mut Checker,
    path: &FieldPath,
    spec: &ClusterSpec,
    robots: &[SceneRobot],
    taken: &[usize],
) -> Option<[usize; 2]> {
    let path = path.field("robots");
    if spec.robots.len() != 2 {
        c.fail(
            &path,
            format!("the cluster names {} robots", spec.robots.len()),
            "a cluster is two robots, robot 1 and robot 2: robots: [\"a\", \"b\"]",
        );
        return None;
    }
    let names = [&spec.robots[0], &spec.robots[1]];
    let found = names.map(|name| robots.iter().position(|r| &r.name == name));
    for (k, (name, index)) in names.iter().zip(found).enumerate() {
        match index {
            None => c.fail(
                &path.index(k),
                format!("the cluster names robot {name:?}, which the scene does not have"),
                format!(
                    "name two of the scene's robots: {:?}",
                    robots.iter().map(|r| r.name.as_str()).collect::<Vec<_>>()
                ),
            ),
            Some(i) if taken.contains(&i) => c.fail(
                &path.index(k),
                format!("robot {name:?} is already in another cluster"),
                "a robot belongs to one cluster at most",
            ),
            Some(_) => {}
        }
    }
    if names[0] == names[1] {
        c.fail(
            &path.index(1),
            format!("the cluster names robot {:?} twice", names[0]),
            "a cluster is two different robots",
        );
        return None;
    }
    Some([found[0]?, found[1]?])
}

fn cluster_pose(d_m: f64, theta_c_deg: f64, phi1_deg: f64, phi2_deg: f64) -> ClusterSpacePose {
    ClusterSpacePose {
        xc: 0.0,
        yc: 0.0,
        d: d_m,
        theta_c: theta_c_deg.to_radians(),
        phi1: phi1_deg.to_radians(),
        phi2: phi2_deg.to_radians(),
    }
}

/// Checks the mission at `path` for a cluster of `robots` (robot 1, robot 2) and returns
/// its reference, started from the robots' pose. With a `world`, both robots of every
/// waypoint must be inside it.
pub(crate) fn check_mission(
    c: &mut Checker,
    path: &FieldPath,
    mission: &MissionSpec,
    robots: [&SceneRobot; 2],
    world: Option<&WorldSpec>,
) -> ClusterReference {
    let start = forward_kinematics(&RobotSpacePose::from_headings(
        robots.map(|r| Point2::new(r.position_m.0, r.position_m.1)),
        robots.map(|r| r.heading_rad),
    ))
    .unwrap_or_default();
    let check_shape = |c: &mut Checker, path: &FieldPath, p: &ClusterSpacePose| {
        c.positive(&path.field("d_m"), p.d, false);
        if !p.to_vector().iter().all(|v| v.is_finite()) {
            c.fail(
                path,
                "non-finite number in the cluster pose",
                "use finite numbers",
            );
        }
    };
    match mission {
        MissionSpec::Velocity {
            centroid_velocity_m_s,
            d_m,
            theta_c_deg,
            phi1_deg,
            phi2_deg,
        } => {
            let shape = cluster_pose(*d_m, *theta_c_deg, *phi1_deg, *phi2_deg);
            check_shape(c, path, &shape);
            if !(centroid_velocity_m_s.0.is_finite() && centroid_velocity_m_s.1.is_finite()) {
                c.fail(
                    &path.field("centroid_velocity_m_s"),
                    "non-finite centroid velocity",
                    "use finite numbers, m/s",
                );
            }
            ClusterReference::Mission(Mission::VelocityRegulation {
                start: ClusterSpacePose {
                    xc: start.xc,
                    yc: start.yc,
                    ..shape
                },
                centroid_velocity_m_s: [centroid_velocity_m_s.0, centroid_velocity_m_s.1],
            })
        }
        MissionSpec::Waypoints { waypoints } => {
            if waypoints.is_empty() {
                c.fail(
                    &path.field("waypoints"),
                    "no waypoints",
                    "give at least one waypoint, or use Velocity or Pilot",
                );
            }
            let radius = robots
                .iter()
                .map(|r| r.model.bounding_radius_m())
                .fold(0.0, f64::max);
            let mut legs = Vec::new();
            for (k, w) in waypoints.iter().enumerate() {
                let path = path.field("waypoints").index(k);
                let pose = ClusterSpacePose {
                    xc: w.xc,
                    yc: w.yc,
                    ..cluster_pose(w.d_m, w.theta_c_deg, w.phi1_deg, w.phi2_deg)
                };
                check_shape(c, &path, &pose);
                c.positive(&path.field("speed_m_s"), w.speed_m_s, false);
                if let (Some(world), Ok(r)) = (world, inverse_kinematics(&pose)) {
                    let ends = [Point2::new(r.x1, r.y1), Point2::new(r.x2, r.y2)];
                    if !ends.iter().all(|p| inside_world(world, *p, radius)) {
                        c.fail(
                            &path,
                            format!(
                                "waypoint puts the robots at ({:.3}, {:.3}) and ({:.3}, {:.3}), outside the world",
                                r.x1, r.y1, r.x2, r.y2
                            ),
                            format!(
                                "keep both robots inside world.min {:?} and world.max {:?}",
                                world.min, world.max
                            ),
                        );
                    }
                }
                legs.push(Waypoint {
                    pose,
                    speed_m_s: w.speed_m_s,
                });
            }
            ClusterReference::Mission(Mission::Waypoints {
                start,
                waypoints: legs,
            })
        }
        MissionSpec::Pilot => ClusterReference::Pilot { start },
    }
}
