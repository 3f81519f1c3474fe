//! Semantic checks of a parsed scene, and its conversion into the simulator's types.

use bevy::math::Vec2;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::Collider;
use nalgebra::{Point2, Vector2, Vector6};

use super::locate::{FieldPath, locate};
use super::schema::*;
use super::{Scene, SceneError, SceneErrors, SceneObstacle, SceneRobot};
use crate::chassis::{ChassisModel, Floor, Footprint, PRESET_NAMES, preset};
use crate::control::{ClusterControllerConfig, ClusterReference, ObstacleSensing, PoseSensing};
use crate::math::{
    AngularLaw, AvoidanceParams, ClusterController, ClusterSpacePose, ClusterSpaceVelocity,
    MathResult, Mission, PlacedShape, ProportionalGains, RateLimits, RobotSpacePose, Shape,
    Waypoint, forward_kinematics, inverse_kinematics,
};
use crate::sensors::{Compass, GpsCommonError, GpsReceiver, OverheadTracker, SonarRing};

/// Collects located errors while the scene is checked.
struct Checker<'a> {
    source: &'a str,
    origin: &'a str,
    errors: Vec<SceneError>,
}

impl Checker<'_> {
    fn fail(&mut self, path: &FieldPath, message: impl Into<String>, help: impl Into<String>) {
        let (line, column) = locate(self.source, path);
        self.errors.push(SceneError {
            file: self.origin.to_string(),
            line,
            column,
            field: path.to_string(),
            message: message.into(),
            help: help.into(),
        });
    }

    /// Fails unless `value` is finite and above zero (or at least zero).
    fn positive(&mut self, path: &FieldPath, value: f64, allow_zero: bool) {
        let ok = value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0));
        if !ok {
            let allowed = if allow_zero {
                "a number >= 0"
            } else {
                "a number > 0"
            };
            self.fail(
                path,
                format!("{value} is not allowed"),
                format!("use {allowed}"),
            );
        }
    }

    /// Reports a failed model check (chassis, sensor) at `path`.
    fn model(&mut self, path: &FieldPath, result: MathResult<()>, help: &str) {
        if let Err(e) = result {
            self.fail(path, e.to_string(), help);
        }
    }
}

fn root() -> FieldPath {
    FieldPath::default()
}

/// The obstacle's outline in the world, or a message saying why it has none.
pub(super) fn obstacle_outline(
    spec: &ObstacleSpec,
) -> Result<PlacedShape, (&'static str, String, String)> {
    let shape = match &spec.shape {
        ShapeSpec::Circle { radius_m } => {
            if !(radius_m.is_finite() && *radius_m > 0.0) {
                return Err((
                    "radius_m",
                    format!("circle radius {radius_m} m"),
                    "use a radius > 0".into(),
                ));
            }
            Shape::Circle {
                radius_m: *radius_m,
            }
        }
        ShapeSpec::Box { length_m, width_m } => {
            if !(length_m.is_finite() && width_m.is_finite() && *length_m > 0.0 && *width_m > 0.0) {
                return Err((
                    "length_m",
                    format!("box of {length_m} m x {width_m} m"),
                    "use a length and width > 0".into(),
                ));
            }
            Shape::Box {
                half_extents_m: Vector2::new(0.5 * length_m, 0.5 * width_m),
            }
        }
        ShapeSpec::Polygon { vertices } => {
            let mut points: Vec<Point2<f64>> =
                vertices.iter().map(|&(x, y)| Point2::new(x, y)).collect();
            let twice_area: f64 = (0..points.len())
                .map(|i| {
                    let (a, b) = (points[i], points[(i + 1) % points.len()]);
                    a.x * b.y - b.x * a.y
                })
                .sum();
            if twice_area < 0.0 {
                points.reverse();
            }
            let convex = points.len() >= 3
                && twice_area.abs() > 1e-12
                && (0..points.len()).all(|i| {
                    let (a, b, c) = (
                        points[i],
                        points[(i + 1) % points.len()],
                        points[(i + 2) % points.len()],
                    );
                    (b - a).perp(&(c - b)) >= 0.0
                });
            if !convex {
                return Err((
                    "vertices",
                    format!("polygon of {} vertices is not convex", points.len()),
                    "give at least 3 vertices of a convex outline, in order around it".into(),
                ));
            }
            Shape::ConvexPolygon { vertices_m: points }
        }
        ShapeSpec::Wall { from, to } => {
            let (a, b) = (Point2::new(from.0, from.1), Point2::new(to.0, to.1));
            if (b - a).norm() < 1e-9 {
                return Err((
                    "to",
                    "wall of zero length".into(),
                    "give two different ends".into(),
                ));
            }
            Shape::Segment { a_m: a, b_m: b }
        }
    };
    Ok(PlacedShape {
        shape,
        position_m: Point2::new(spec.position.0, spec.position.1),
        rotation_rad: spec.rotation_deg.to_radians(),
    })
}

/// A Rapier collider and its placement for an obstacle outline.
pub(crate) fn obstacle_collider(outline: &PlacedShape) -> Collider {
    match &outline.shape {
        Shape::Circle { radius_m } => Collider::ball(*radius_m as f32),
        Shape::Box { half_extents_m } => {
            Collider::cuboid(half_extents_m.x as f32, half_extents_m.y as f32)
        }
        Shape::ConvexPolygon { vertices_m } => {
            let points: Vec<Vec2> = vertices_m
                .iter()
                .map(|p| Vec2::new(p.x as f32, p.y as f32))
                .collect();
            Collider::convex_hull(&points).expect("checked convex polygon")
        }
        Shape::Segment { a_m, b_m } => Collider::segment(
            Vec2::new(a_m.x as f32, a_m.y as f32),
            Vec2::new(b_m.x as f32, b_m.y as f32),
        ),
    }
}

/// A robot's collider.
pub(crate) fn robot_collider(model: &ChassisModel) -> Collider {
    match model.footprint {
        Footprint::Box { length_m, width_m } => {
            Collider::cuboid(0.5 * length_m as f32, 0.5 * width_m as f32)
        }
        Footprint::Circle { radius_m } => Collider::ball(radius_m as f32),
    }
}

fn pose(x: f64, y: f64, angle_rad: f64) -> parry::math::Pose {
    parry::math::Pose::new(Vec2::new(x as f32, y as f32), angle_rad as f32)
}

/// Whether two placed colliders overlap.
fn overlap(a: (&Collider, parry::math::Pose), b: (&Collider, parry::math::Pose)) -> bool {
    parry::query::intersection_test(&a.1, a.0.raw.as_ref(), &b.1, b.0.raw.as_ref()).unwrap_or(false)
}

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

fn inside_world(world: &WorldSpec, p: Point2<f64>, margin: f64) -> bool {
    p.x - margin >= world.min.0
        && p.x + margin <= world.max.0
        && p.y - margin >= world.min.1
        && p.y + margin <= world.max.1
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

fn sonar_ring(spec: &SonarSpec) -> SonarRing {
    let mut ring = SonarRing::amigobot();
    ring.ground_truth = spec.ground_truth;
    if let Some(v) = spec.rays_per_beam {
        ring.rays_per_beam = v;
    }
    if let Some(v) = spec.firing_interval_s {
        ring.firing_interval_s = v;
    }
    for t in &mut ring.transducers {
        if let Some(v) = spec.aperture_deg {
            t.aperture_rad = v.to_radians();
        }
        if let Some(v) = spec.min_range_m {
            t.min_range_m = v;
        }
        if let Some(v) = spec.max_range_m {
            t.max_range_m = v;
        }
    }
    let e = &mut ring.effects;
    if let Some(v) = spec.range_sigma_m {
        e.range_sigma_m = v;
    }
    if let Some(v) = spec.range_sigma_per_m {
        e.range_sigma_per_m = v;
    }
    if let Some(v) = spec.dropout_probability {
        e.dropout_probability = v;
    }
    if let Some(v) = spec.outlier_probability {
        e.outlier_probability = v;
    }
    if let Some(v) = spec.max_incidence_deg {
        e.max_incidence_rad = v.to_radians();
    }
    ring
}

fn tracker(spec: &VisionSpec, world: &WorldSpec) -> OverheadTracker {
    let defaults = OverheadTracker::default();
    let frame_rate_hz = spec.frame_rate_hz.unwrap_or(defaults.frame_rate_hz);
    let latency_s = spec.latency_s.unwrap_or(defaults.latency_s);
    let (min, max) = (
        spec.footprint_min.unwrap_or(world.min),
        spec.footprint_max.unwrap_or(world.max),
    );
    OverheadTracker {
        footprint_min_m: Vec2::new(min.0 as f32, min.1 as f32),
        footprint_max_m: Vec2::new(max.0 as f32, max.1 as f32),
        frame_rate_hz,
        latency_s,
        position_sigma_m: spec.position_sigma_m.unwrap_or(defaults.position_sigma_m),
        heading_sigma_rad: spec
            .heading_sigma_deg
            .map_or(defaults.heading_sigma_rad, f64::to_radians),
        dropout_probability: spec
            .dropout_probability
            .unwrap_or(defaults.dropout_probability),
        stale_after_s: latency_s + 2.0 / frame_rate_hz,
        ground_truth: spec.ground_truth,
    }
}

/// Checks `file` completely and converts it, or returns every problem found.
pub(super) fn check(file: SceneFile, source: &str, origin: &str) -> Result<Scene, SceneErrors> {
    let mut c = Checker {
        source,
        origin,
        errors: Vec::new(),
    };
    c.positive(&root().field("duration_s"), file.duration_s, false);
    c.positive(
        &root().field("physics_rate_hz"),
        file.physics_rate_hz,
        false,
    );

    let world = &file.world;
    let world_path = root().field("world");
    let world_valid = [world.min.0, world.min.1, world.max.0, world.max.1]
        .iter()
        .all(|v| v.is_finite())
        && world.max.0 > world.min.0
        && world.max.1 > world.min.1;
    if !world_valid {
        c.fail(
            &world_path.field("max"),
            format!("world from {:?} to {:?} is empty", world.min, world.max),
            "max must lie right of and above min",
        );
    }
    c.positive(
        &world_path.field("floor_friction"),
        world.floor_friction,
        true,
    );

    // Obstacles.
    let mut obstacles = Vec::new();
    let mut obstacle_colliders = Vec::new();
    for (j, spec) in file.obstacles.iter().enumerate() {
        let path = root().field("obstacles").index(j);
        match obstacle_outline(spec) {
            Ok(placed) => {
                let (lo, hi) = placed.bounding_box();
                if !inside_world(world, lo, -1e-9) || !inside_world(world, hi, -1e-9) {
                    c.fail(
                        &path.field("position"),
                        format!(
                            "obstacle reaches outside the world ({:.3}, {:.3}) to ({:.3}, {:.3})",
                            lo.x, lo.y, hi.x, hi.y
                        ),
                        format!(
                            "keep it within world.min {:?} and world.max {:?}",
                            world.min, world.max
                        ),
                    );
                }
                if let Some(gain) = spec.gain {
                    c.positive(&path.field("gain"), gain, true);
                }
                obstacle_colliders.push(Some((
                    obstacle_collider(&placed),
                    pose(
                        placed.position_m.x,
                        placed.position_m.y,
                        placed.rotation_rad,
                    ),
                )));
                obstacles.push(SceneObstacle {
                    name: spec.name.clone(),
                    outline: placed,
                    gain: spec.gain,
                });
            }
            Err((field, message, help)) => {
                c.fail(&path.field("shape").field(field), message, help);
                obstacle_colliders.push(None);
            }
        }
    }

    // Robots.
    let mut robots: Vec<SceneRobot> = Vec::new();
    for (i, spec) in file.robots.iter().enumerate() {
        let path = root().field("robots").index(i);
        if spec.name.is_empty() {
            c.fail(
                &path.field("name"),
                "empty robot name",
                "give every robot a unique name",
            );
        } else if let Some(first) = file.robots[..i].iter().position(|r| r.name == spec.name) {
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
        if !(x.is_finite() && y.is_finite() && heading.is_finite()) {
            c.fail(
                &pose_path,
                "pose has a non-finite number",
                "use finite numbers",
            );
            continue;
        }
        let radius = model.bounding_radius_m();
        if !inside_world(world, Point2::new(x, y), radius) {
            c.fail(
                &pose_path,
                format!("robot at ({x}, {y}) does not fit inside the world"),
                format!(
                    "keep it {radius:.3} m (its reach) inside world.min {:?} and world.max {:?}",
                    world.min, world.max
                ),
            );
        }
        let body = (&robot_collider(&model), pose(x, y, heading));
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
                &robot_collider(&other.model),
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
        robots.push(SceneRobot {
            name: spec.name.clone(),
            model,
            position_m: (x, y),
            heading_rad: heading,
        });
    }

    // The cluster.
    let cluster_path = root().field("cluster");
    let names = [&file.cluster.robots.0, &file.cluster.robots.1];
    let mut cluster_robots = [0usize; 2];
    for (k, name) in names.iter().enumerate() {
        match robots.iter().position(|r| &&r.name == name) {
            Some(i) => cluster_robots[k] = i,
            None => c.fail(
                &cluster_path.field("robots").index(k),
                format!("the cluster names robot {name:?}, which the scene does not have"),
                format!(
                    "name two of the scene's robots: {:?}",
                    robots.iter().map(|r| r.name.as_str()).collect::<Vec<_>>()
                ),
            ),
        }
    }
    if names[0] == names[1] {
        c.fail(
            &cluster_path.field("robots").index(1),
            format!("the cluster names robot {:?} twice", names[0]),
            "a cluster is two different robots",
        );
    }
    let cluster_known = c.errors.is_empty();
    let start = if cluster_known {
        let [a, b] = cluster_robots.map(|i| &robots[i]);
        forward_kinematics(&RobotSpacePose::from_headings(
            [a.position_m, b.position_m].map(|(x, y)| Point2::new(x, y)),
            [a.heading_rad, b.heading_rad],
        ))
        .ok()
    } else {
        None
    };
    let start = start.unwrap_or_default();
    let mission_path = cluster_path.field("mission");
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
    let reference = match &file.cluster.mission {
        MissionSpec::Velocity {
            centroid_velocity_m_s,
            d_m,
            theta_c_deg,
            phi1_deg,
            phi2_deg,
        } => {
            let shape = cluster_pose(*d_m, *theta_c_deg, *phi1_deg, *phi2_deg);
            let path = mission_path.clone();
            check_shape(&mut c, &path, &shape);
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
                    &mission_path.field("waypoints"),
                    "no waypoints",
                    "give at least one waypoint, or use Velocity or Pilot",
                );
            }
            let mut legs = Vec::new();
            for (k, w) in waypoints.iter().enumerate() {
                let path = mission_path.field("waypoints").index(k);
                let pose = ClusterSpacePose {
                    xc: w.xc,
                    yc: w.yc,
                    ..cluster_pose(w.d_m, w.theta_c_deg, w.phi1_deg, w.phi2_deg)
                };
                check_shape(&mut c, &path, &pose);
                c.positive(&path.field("speed_m_s"), w.speed_m_s, false);
                if let Ok(r) = inverse_kinematics(&pose) {
                    let radius = cluster_robots
                        .iter()
                        .filter(|_| cluster_known)
                        .map(|&i| robots[i].model.bounding_radius_m())
                        .fold(0.0, f64::max);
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
    };

    // Controller and avoidance.
    let controller_path = root().field("controller");
    let spec = &file.controller;
    c.positive(&controller_path.field("rate_hz"), spec.rate_hz, false);
    if spec.rate_hz > file.physics_rate_hz {
        c.fail(
            &controller_path.field("rate_hz"),
            format!(
                "controller at {} Hz is faster than the physics at {} Hz",
                spec.rate_hz, file.physics_rate_hz
            ),
            "use a controller rate at most the physics rate",
        );
    }
    c.positive(
        &controller_path.field("point_offset_m"),
        spec.point_offset_m,
        false,
    );
    let g = &spec.gains;
    let gains_path = controller_path.field("gains");
    for (name, value) in [
        ("xc", g.xc),
        ("yc", g.yc),
        ("d", g.d),
        ("theta_c", g.theta_c),
        ("phi1", g.phi1),
        ("phi2", g.phi2),
    ] {
        c.positive(&gains_path.field(name), value, true);
    }
    let l = &spec.limits;
    let limits_path = controller_path.field("limits");
    let limit = |c: &mut Checker, name: &'static str, value: Option<f64>, scale: f64| match value {
        Some(v) => {
            c.positive(&limits_path.field(name), v, false);
            v * scale
        }
        None => f64::INFINITY,
    };
    let deg = 1f64.to_radians();
    let limits = RateLimits(ClusterSpaceVelocity::from_vector(&Vector6::new(
        limit(&mut c, "xc_m_s", l.xc_m_s, 1.0),
        limit(&mut c, "yc_m_s", l.yc_m_s, 1.0),
        limit(&mut c, "d_m_s", l.d_m_s, 1.0),
        limit(&mut c, "theta_c_deg_s", l.theta_c_deg_s, deg),
        limit(&mut c, "phi1_deg_s", l.phi1_deg_s, deg),
        limit(&mut c, "phi2_deg_s", l.phi2_deg_s, deg),
    )));
    let a = &file.avoidance;
    let avoidance_path = root().field("avoidance");
    let angular = match a.angular {
        AngularSpec::Off => AngularLaw::Off,
        AngularSpec::Normalised { gain } => AngularLaw::Normalised { gain },
        AngularSpec::PaperMoment { gain_per_m2 } => AngularLaw::PaperMoment { gain_per_m2 },
    };
    let params = AvoidanceParams {
        gain: a.gain,
        exponent: a.exponent,
        angular,
        detection_radius_m: a.detection_radius_m,
        max_robot_repulsion_m_s: a.max_speed_m_s,
        min_distance_m: a.min_distance_m,
    };
    if a.enabled {
        c.positive(&avoidance_path.field("gain"), a.gain, true);
        match a.angular {
            AngularSpec::Off => {}
            AngularSpec::Normalised { gain } => {
                c.positive(&avoidance_path.field("angular").field("gain"), gain, true);
            }
            AngularSpec::PaperMoment { gain_per_m2 } => {
                c.positive(
                    &avoidance_path.field("angular").field("gain_per_m2"),
                    gain_per_m2,
                    true,
                );
            }
        }
        if a.exponent.is_nan() || a.exponent < 1.0 {
            c.fail(
                &avoidance_path.field("exponent"),
                format!(
                    "avoidance exponent r = {} must be >= 1 (paper eq. 3)",
                    a.exponent
                ),
                "use r >= 1: 1 for a constant magnitude, 2 for K/|P|",
            );
        }
        if let Some(radius) = a.detection_radius_m {
            c.positive(&avoidance_path.field("detection_radius_m"), radius, false);
        }
        if let Some(cap) = a.max_speed_m_s {
            c.positive(&avoidance_path.field("max_speed_m_s"), cap, false);
        }
        c.positive(
            &avoidance_path.field("min_distance_m"),
            a.min_distance_m,
            false,
        );
    }

    // Sensing.
    let sensing = &file.sensing;
    let sensing_path = root().field("sensing");
    let obstacle_sensing = match sensing.obstacles {
        ObstacleSensingSpec::GroundTruth => ObstacleSensing::GroundTruth,
        ObstacleSensingSpec::Sonar => ObstacleSensing::Sonar,
        ObstacleSensingSpec::Vision => ObstacleSensing::Vision,
    };
    let pose_sensing = match sensing.robots {
        RobotSensingSpec::GroundTruth => PoseSensing::GroundTruth,
        RobotSensingSpec::GpsCompass => PoseSensing::GpsCompass,
        RobotSensingSpec::Vision => PoseSensing::Vision,
    };
    let sonar = (obstacle_sensing == ObstacleSensing::Sonar).then(|| sonar_ring(&sensing.sonar));
    if let Some(ring) = &sonar {
        c.model(
            &sensing_path.field("sonar"),
            ring.validate(),
            "see scenes/README.md, sensing.sonar",
        );
    }
    let tracker = tracker(&sensing.vision, world);
    if pose_sensing == PoseSensing::Vision || obstacle_sensing == ObstacleSensing::Vision {
        c.model(
            &sensing_path.field("vision"),
            tracker.validate(),
            "see scenes/README.md, sensing.vision",
        );
    }
    let gps_defaults = GpsReceiver::default();
    let gps = GpsReceiver {
        rate_hz: sensing.gps.rate_hz.unwrap_or(gps_defaults.rate_hz),
        sigma_m: sensing.gps.sigma_m.unwrap_or(gps_defaults.sigma_m),
        latency_s: sensing.gps.latency_s.unwrap_or(gps_defaults.latency_s),
        ground_truth: sensing.gps.ground_truth,
    };
    let common_defaults = GpsCommonError::default();
    let gps_common = GpsCommonError {
        enabled: sensing.gps.common_bias.unwrap_or(common_defaults.enabled) && !gps.ground_truth,
        sigma_m: sensing
            .gps
            .common_sigma_m
            .unwrap_or(common_defaults.sigma_m),
        correlation_time_s: sensing
            .gps
            .common_correlation_time_s
            .unwrap_or(common_defaults.correlation_time_s),
    };
    let compass_defaults = Compass::default();
    let compass = Compass {
        rate_hz: sensing.compass.rate_hz.unwrap_or(compass_defaults.rate_hz),
        sigma_rad: sensing
            .compass
            .sigma_deg
            .map_or(compass_defaults.sigma_rad, f64::to_radians),
        latency_s: sensing
            .compass
            .latency_s
            .unwrap_or(compass_defaults.latency_s),
        ground_truth: sensing.compass.ground_truth,
    };
    let gps_compass = (pose_sensing == PoseSensing::GpsCompass).then_some((gps, compass));
    if gps_compass.is_some() {
        c.model(
            &sensing_path.field("gps"),
            gps.validate(),
            "see scenes/README.md, sensing.gps",
        );
        c.model(
            &sensing_path.field("gps"),
            gps_common.validate(),
            "see scenes/README.md, sensing.gps",
        );
        c.model(
            &sensing_path.field("compass"),
            compass.validate(),
            "see scenes/README.md, sensing.compass",
        );
    }

    // Expectations.
    let e = &file.expectations;
    let expectations_path = root().field("expectations");
    for (name, value) in [
        ("min_clearance_m", e.min_clearance_m),
        ("max_theta_c_error_deg", e.max_theta_c_error_deg),
        ("max_separation_error_m", e.max_separation_error_m),
        ("min_peak_theta_c_error_deg", e.min_peak_theta_c_error_deg),
        ("max_final_theta_c_error_deg", e.max_final_theta_c_error_deg),
        (
            "max_final_separation_error_m",
            e.max_final_separation_error_m,
        ),
    ] {
        if let Some(v) = value {
            c.positive(&expectations_path.field(name), v, true);
        }
    }
    if e.min_final_centroid_x_m.is_some_and(|v| !v.is_finite()) {
        c.fail(
            &expectations_path.field("min_final_centroid_x_m"),
            "non-finite limit",
            "use a finite number, m",
        );
    }

    if !c.errors.is_empty() {
        return Err(SceneErrors(c.errors));
    }
    let controller = ClusterControllerConfig {
        rate_hz: spec.rate_hz,
        law: ClusterController {
            gains: ProportionalGains {
                xc: g.xc,
                yc: g.yc,
                d: g.d,
                theta_c: g.theta_c,
                phi1: g.phi1,
                phi2: g.phi2,
            },
            limits,
        },
        avoidance: a.enabled.then_some(params),
        obstacle_sensing,
        point_offset_m: spec.point_offset_m,
    };
    Ok(Scene {
        floor: Floor {
            friction_coefficient: world.floor_friction,
            ..Floor::default()
        },
        origin: origin.to_string(),
        robots,
        obstacles,
        cluster_robots,
        reference,
        controller,
        pose_sensing,
        sonar,
        tracker,
        gps_compass,
        gps_common,
        file,
    })
}
