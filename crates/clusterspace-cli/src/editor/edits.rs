//! Editing a scene as data: what the interactive editor does to a [`SceneFile`], shared
//! with the headless code so that a saved scene is exactly what `run` and `check` read.

use nalgebra::Point2;

use clusterspace::scene::{ObstacleSpec, PoseSpec, Scene, SceneFile, ShapeSpec, WaypointSpec};

/// The obstacle under world point `p` (inside it, or within `pick_radius_m` of its
/// outline, which is how a wall is picked), the last drawn (topmost) first.
pub fn obstacle_at(scene: &Scene, p: Point2<f64>, pick_radius_m: f64) -> Option<usize> {
    scene
        .obstacles
        .iter()
        .rposition(|o| o.outline.signed_distance(p) <= pick_radius_m)
}

/// A new obstacle of `shape` at `position_m`.
pub fn add_obstacle(file: &mut SceneFile, shape: ShapeSpec, position_m: (f64, f64)) -> usize {
    file.obstacles.push(ObstacleSpec::new(shape, position_m));
    file.obstacles.len() - 1
}

/// Moves obstacle `index` by (dx, dy), m.
pub fn move_obstacle(file: &mut SceneFile, index: usize, delta_m: (f64, f64)) {
    if let Some(o) = file.obstacles.get_mut(index) {
        o.position.0 += delta_m.0;
        o.position.1 += delta_m.1;
    }
}

/// Turns obstacle `index` by `delta_deg`, counter-clockwise.
pub fn rotate_obstacle(file: &mut SceneFile, index: usize, delta_deg: f64) {
    if let Some(o) = file.obstacles.get_mut(index) {
        o.rotation_deg = (o.rotation_deg + delta_deg).rem_euclid(360.0);
    }
}

/// Scales obstacle `index`'s outline by `factor` (> 0) about its position.
pub fn resize_obstacle(file: &mut SceneFile, index: usize, factor: f64) {
    if !(factor.is_finite() && factor > 0.0) {
        return;
    }
    let Some(o) = file.obstacles.get_mut(index) else {
        return;
    };
    let scale = |p: &mut (f64, f64)| {
        p.0 *= factor;
        p.1 *= factor;
    };
    match &mut o.shape {
        ShapeSpec::Circle { radius_m } => *radius_m *= factor,
        ShapeSpec::Box { length_m, width_m } => {
            *length_m *= factor;
            *width_m *= factor;
        }
        ShapeSpec::Polygon { vertices } => vertices.iter_mut().for_each(scale),
        ShapeSpec::Wall { from, to } => {
            scale(from);
            scale(to);
        }
    }
}

/// Removes obstacle `index`.
pub fn delete_obstacle(file: &mut SceneFile, index: usize) {
    if index < file.obstacles.len() {
        file.obstacles.remove(index);
    }
}

/// Places robot `name` at `pose`; false if there is no such robot.
pub fn set_robot_pose(file: &mut SceneFile, name: &str, pose: PoseSpec) -> bool {
    match file.robots.iter_mut().find(|r| r.name == name) {
        Some(robot) => {
            robot.pose = pose;
            true
        }
        None => false,
    }
}

/// The first cluster's waypoints, if its mission is a waypoint mission.
pub fn waypoints_mut(file: &mut SceneFile) -> Option<&mut Vec<WaypointSpec>> {
    match &mut file.first_cluster_mut()?.mission {
        clusterspace::scene::MissionSpec::Waypoints { waypoints } => Some(waypoints),
        _ => None,
    }
}
