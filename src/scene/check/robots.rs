//! The robots section: names, chassis presets and overrides, start poses.

use nalgebra::Point2;

use super::obstacles::{PlacedCollider, overlap, pose};
use super::world::inside_world;
use super::{Checker, root};
use crate::chassis::{ChassisModel, PRESET_NAMES, preset};
use crate::control::RobotPath;
use crate::scene::FieldPath;
use crate::scene::SceneRobot;
use crate::scene::schema::{ChassisOverrides, RobotPathSpec, RobotSpec, SceneFile, WorldSpec};

fn apply_overrides(model: &mut ChassisModel, o: &ChassisOverrides) {
    if let Some(v) = o.mass_kg {
        model.body.mass_kg = v;
    }
    if let Some(v) = o.yaw_inertia_kg_m2 {
        model.body.yaw_inertia_kg_m2 = v;
    }
    for wheel in &mut model.wheels {
        if let Some(v) = o.wheel_radius_m {
            wheel.radius_m = v;
        }
        if let Some(v) = o.stall_torque_n_m {
            wheel.motor.stall_torque_n_m = v;
        }
        if let Some(v) = o.no_load_speed_rad_s {
            wheel.motor.no_load_speed_rad_s = v;
        }
    }
    if let Some(v) = o.max_wheel_speed_rad_s {
        model.max_wheel_speed_rad_s = v;
    }
    if let Some(v) = o.wheel_loop_rate_hz {
        model.wheel_loop_rate_hz = v;
    }
    if let Some(v) = o.wheel_kp {
        model.wheel_speed_gains.kp_n_m_s_per_rad = v;
    }
    if let Some(v) = o.wheel_ki {
        model.wheel_speed_gains.ki_n_m_per_rad = v;
    }
    if let Some(v) = o.driven_load_fraction {
        model.driven_load_fraction = v;
    }
    if let Some(v) = o.body_friction {
        model.body_friction = v;
    }
}

/// Checks a robot's own path at `path`: some points, finite and (with a `world`) inside it
/// by the robot's `radius`, and a speed above zero.
fn check_path(
    c: &mut Checker,
    path: &FieldPath,
    spec: &RobotPathSpec,
    world: Option<&WorldSpec>,
    radius: f64,
) -> RobotPath {
    if spec.waypoints.is_empty() {
        c.fail(
            &path.field("waypoints"),
            "a path with no points",
            "give at least one point (x, y), m",
        );
    }
    for (k, &(x, y)) in spec.waypoints.iter().enumerate() {
        let ok = x.is_finite()
            && y.is_finite()
            && world.is_none_or(|w| inside_world(w, Point2::new(x, y), radius));
        if !ok {
            c.fail(
                &path.field("waypoints").index(k),
                format!("the point ({x}, {y}) is not inside the world"),
                "keep the robot's whole body inside the world at every point",
            );
        }
    }
    c.positive(&path.field("speed_m_s"), spec.speed_m_s, false);
    RobotPath {
        waypoints: spec.waypoints.iter().map(|&(x, y)| [x, y]).collect(),
        speed_m_s: spec.speed_m_s,
        looped: spec.looped,
        next: 0,
    }
}

/// Checks the robots of a scene (at `robots[i]`): each alone, inside the world, clear of
/// the obstacles and of each other.
pub(super) fn check_scene_robots(
    c: &mut Checker,
    file: &SceneFile,
    obstacle_colliders: &[Option<PlacedCollider>],
) -> Vec<SceneRobot> {
    check_robot_list(c, &file.robots, Some(&file.world), obstacle_colliders)
}

/// Checks `specs` (at `robots[i]`): unique names, presets and overrides, finite poses,
/// inside `world` when there is one, clear of `obstacle_colliders` and of each other.
/// Returns the valid robots.
pub(crate) fn check_robot_list(
    c: &mut Checker,
    specs: &[RobotSpec],
    world: Option<&WorldSpec>,
    obstacle_colliders: &[Option<PlacedCollider>],
) -> Vec<SceneRobot> {
    let mut robots: Vec<SceneRobot> = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let path = root().field("robots").index(i);
        if spec.name.is_empty() {
            c.fail(
                &path.field("name"),
                "empty robot name",
                "give every robot a unique name",
            );
        } else if let Some(first) = specs[..i].iter().position(|r| r.name == spec.name) {
            c.fail(
                &path.field("name"),
                format!(
                    "robot name {:?} is already used by robots[{first}]",
                    spec.name
                ),
                "give every robot a unique name",
            );
        }
        let Some(mut model) = preset(&spec.chassis) else {
            c.fail(
                &path.field("chassis"),
                format!("unknown chassis preset {:?}", spec.chassis),
                format!("use one of {PRESET_NAMES:?}"),
            );
            continue;
        };
        apply_overrides(&mut model, &spec.overrides);
        c.model(
            &path.field("overrides"),
            model.validate(),
            "see scenes/README.md for the chassis overrides",
        );
        let (x, y, heading) = (spec.pose.x, spec.pose.y, spec.pose.heading_deg.to_radians());
        let pose_path = path.field("pose");
        let mut finite = true;
        for (field, value) in [("x", x), ("y", y), ("heading_deg", heading)] {
            if !value.is_finite() {
                c.fail(
                    &pose_path.field(field),
                    format!("{value} is not a number the robot can start at"),
                    "use finite numbers",
                );
                finite = false;
            }
        }
        if !finite {
            continue;
        }
        let radius = model.bounding_radius_m();
        if let Some(world) = world
            && !inside_world(world, Point2::new(x, y), radius)
        {
            c.fail(
                &pose_path,
                format!("robot at ({x}, {y}) does not fit inside the world"),
                format!(
                    "keep it {radius:.3} m (its reach) inside world.min {:?} and world.max {:?}",
                    world.min, world.max
                ),
            );
        }
        let body = (&model.footprint.collider(), pose(x, y, heading));
        for (j, other) in obstacle_colliders.iter().enumerate() {
            if let Some((collider, at)) = other
                && overlap(body, (collider, *at))
            {
                c.fail(
                    &pose_path,
                    format!("robot {:?} starts inside obstacles[{j}]", spec.name),
                    "move the robot or the obstacle so that they do not overlap",
                );
            }
        }
        for (k, other) in robots.iter().enumerate() {
            let other_body = (
                &other.model.footprint.collider(),
                pose(other.position_m.0, other.position_m.1, other.heading_rad),
            );
            if overlap(body, other_body) {
                c.fail(
                    &pose_path,
                    format!("robot {:?} starts inside robot {:?}", spec.name, other.name),
                    format!("move it clear of robots[{k}]"),
                );
            }
        }
        let path = spec
            .path
            .as_ref()
            .map(|p| check_path(c, &path.field("path"), p, world, radius));
        robots.push(SceneRobot {
            name: spec.name.clone(),
            model,
            position_m: (x, y),
            heading_rad: heading,
            path,
        });
    }
    robots
}
