//! The cluster section: its kind, its robots, and its mission as a reference to track.

use nalgebra::Point2;

use super::Checker;
use super::world::inside_world;
use crate::control::ClusterReference;
use crate::math::{ClusterKind, ClusterVector, Mission, RigidFormation, RobotPose, Waypoint};
use crate::scene::FieldPath;
use crate::scene::SceneRobot;
use crate::scene::schema::{ClusterKindSpec, ClusterSpec, MissionSpec, WaypointSpec, WorldSpec};

/// Checks the cluster kind at `path` and returns it, or `None` (with the errors
/// reported) when its shape is impossible.
pub(crate) fn check_kind(
    c: &mut Checker,
    path: &FieldPath,
    spec: &ClusterKindSpec,
) -> Option<ClusterKind> {
    match spec {
        ClusterKindSpec::Pair => Some(ClusterKind::Pair),
        ClusterKindSpec::Triangle { p_m, q_m, beta_deg } => {
            let p = c.positive(&path.field("p_m"), *p_m, false);
            let q = c.positive(&path.field("q_m"), *q_m, false);
            if !beta_deg.is_finite() || beta_deg.abs() > 180.0 {
                c.fail(
                    &path.field("beta_deg"),
                    format!("beta_deg = {beta_deg}"),
                    "give the angle at robot 1 from side p to side q in [-180, 180] deg",
                );
                return None;
            }
            let (p, q) = (p?, q?);
            let kind = ClusterKind::Triangle;
            let shape = kind
                .state(
                    Point2::origin(),
                    0.0,
                    &[0.0; 3],
                    &[p, q, beta_deg.to_radians()],
                )
                .ok()?;
            if let Err(e) = kind.check_regular(&shape) {
                c.fail(
                    path,
                    e.to_string(),
                    "keep robot 1 off the midpoint of robots 2 and 3: change beta_deg or make p_m and q_m differ",
                );
                return None;
            }
            Some(kind)
        }
        ClusterKindSpec::Rigid { offsets_m } => {
            let path = path.field("offsets_m");
            let offsets: Vec<[f64; 2]> = offsets_m.iter().map(|o| [o.0, o.1]).collect();
            match RigidFormation::new(&offsets) {
                Ok(f) => Some(ClusterKind::Rigid(f)),
                Err(e) => {
                    c.fail(
                        &path,
                        e.to_string(),
                        "give each robot's offset (x, y) in m, at least two robots, not all at one point",
                    );
                    None
                }
            }
        }
    }
}

/// The indices into `robots` of the robots the cluster at `path` names, or `None` (with
/// the errors reported) if it does not name as many different robots of the scene as its
/// kind has (`count`), none of them in an earlier cluster (`taken`).
pub(super) fn cluster_robot_indices(
    c: &mut Checker,
    path: &FieldPath,
    spec: &ClusterSpec,
    count: usize,
    robots: &[SceneRobot],
    taken: &[usize],
) -> Option<Vec<usize>> {
    let path = path.field("robots");
    if spec.robots.len() != count {
        let kind = match &spec.kind {
            ClusterKindSpec::Pair => "a pair is two robots, robot 1 and robot 2: robots: [\"a\", \"b\"] (or give the cluster a `kind`: Triangle(...) for three, Rigid(offsets_m: [...]) for any number)".to_string(),
            ClusterKindSpec::Triangle { .. } => "a triangle is three robots: robots: [\"a\", \"b\", \"c\"]".to_string(),
            ClusterKindSpec::Rigid { .. } => format!("this rigid formation has {count} offsets: name one robot per offset, in order"),
        };
        c.fail(
            &path,
            format!("the cluster names {} robots", spec.robots.len()),
            kind,
        );
        return None;
    }
    let found: Vec<Option<usize>> = spec
        .robots
        .iter()
        .map(|name| robots.iter().position(|r| &r.name == name))
        .collect();
    for (k, (name, index)) in spec.robots.iter().zip(&found).enumerate() {
        match index {
            None => c.fail(
                &path.index(k),
                format!("the cluster names robot {name:?}, which the scene does not have"),
                format!(
                    "name robots of the scene: {:?}",
                    robots.iter().map(|r| r.name.as_str()).collect::<Vec<_>>()
                ),
            ),
            Some(i) if taken.contains(i) => c.fail(
                &path.index(k),
                format!("robot {name:?} is already in another cluster"),
                "a robot belongs to one cluster at most",
            ),
            Some(_) => {}
        }
        if spec.robots[..k].contains(name) {
            c.fail(
                &path.index(k),
                format!("the cluster names robot {name:?} twice"),
                "a cluster's robots are different robots",
            );
            return None;
        }
    }
    found.into_iter().collect()
}

/// The shape and yaw fields of one mission pose, as written.
struct PoseFields {
    d_m: Option<f64>,
    scale: Option<f64>,
    theta_c_deg: f64,
    phi1_deg: f64,
    phi2_deg: f64,
    phi_deg: Option<f64>,
}

/// The cluster state at `centroid` a mission pose at `path` asks for, checking that its
/// fields are those of `kind` (a pair's d and phi1, phi2; a formation's scale; a
/// triangle's shape comes from its kind, `kind_spec`).
fn mission_pose(
    c: &mut Checker,
    path: &FieldPath,
    kind: &ClusterKind,
    kind_spec: &ClusterKindSpec,
    centroid: Point2<f64>,
    f: &PoseFields,
) -> Option<ClusterVector> {
    let n = kind.robot_count();
    // A pose built in code with another kind's constructor is named with the right one.
    let from_code = match kind_spec {
        ClusterKindSpec::Pair => {
            "from code, a pair's velocity mission is `MissionSpec::pair_velocity(velocity, d_m)`"
        }
        _ => {
            "from code, a triangle's or a formation's velocity mission is \
             `MissionSpec::velocity(velocity, theta_c_deg)`"
        }
    };
    let wrong = |c: &mut Checker, field: &'static str, help: &str| {
        c.fail(
            &path.field(field),
            format!(
                "`{field}` is not a field of a {} cluster's pose",
                kind.name()
            ),
            format!("{help}; {from_code}"),
        );
    };
    let shape = match kind_spec {
        ClusterKindSpec::Pair => {
            if f.scale.is_some() {
                wrong(c, "scale", "a pair's size is d_m");
            }
            if f.phi_deg.is_some() {
                wrong(
                    c,
                    "phi_deg",
                    "a pair's relative yaws are phi1_deg and phi2_deg",
                );
            }
            let Some(d) = f.d_m else {
                c.fail(
                    path,
                    "a pair's pose needs its half-separation d_m",
                    format!("add d_m: half the distance between the robots, m; {from_code}"),
                );
                return None;
            };
            vec![c.positive(&path.field("d_m"), d, false)?]
        }
        ClusterKindSpec::Triangle { p_m, q_m, beta_deg } => {
            if f.d_m.is_some() {
                wrong(
                    c,
                    "d_m",
                    "a triangle holds the shape of its kind: Triangle(p_m, q_m, beta_deg)",
                );
            }
            if f.scale.is_some() {
                wrong(
                    c,
                    "scale",
                    "a triangle holds the shape of its kind: Triangle(p_m, q_m, beta_deg)",
                );
            }
            vec![*p_m, *q_m, beta_deg.to_radians()]
        }
        ClusterKindSpec::Rigid { .. } => {
            if f.d_m.is_some() {
                wrong(
                    c,
                    "d_m",
                    "a rigid formation's size is its scale (1: the offsets as given)",
                );
            }
            let scale = f.scale.unwrap_or(1.0);
            vec![c.positive(&path.field("scale"), scale, false)?]
        }
    };
    let phi: Vec<f64> = match kind_spec {
        ClusterKindSpec::Pair => vec![f.phi1_deg.to_radians(), f.phi2_deg.to_radians()],
        _ => {
            for (field, v) in [("phi1_deg", f.phi1_deg), ("phi2_deg", f.phi2_deg)] {
                if v != 0.0 {
                    wrong(c, field, "give every robot's relative yaw with phi_deg");
                }
            }
            vec![f.phi_deg.unwrap_or(0.0).to_radians(); n]
        }
    };
    let state = kind
        .state(centroid, f.theta_c_deg.to_radians(), &phi, &shape)
        .ok()?;
    if !state.is_finite() {
        c.fail(
            path,
            "non-finite number in the cluster pose",
            "use finite numbers",
        );
        return None;
    }
    if let Err(e) = kind.check_regular(&state) {
        c.fail(path, e.to_string(), "choose a shape whose robots are apart");
        return None;
    }
    Some(state)
}

/// Checks the waypoint `w` at `path` of a `kind` cluster of `robots`: its speed, its pose,
/// and with a `world` every robot inside it.
fn check_waypoint(
    c: &mut Checker,
    path: &FieldPath,
    w: &WaypointSpec,
    kind: &ClusterKind,
    kind_spec: &ClusterKindSpec,
    robots: &[&SceneRobot],
    world: Option<&WorldSpec>,
) -> Option<Waypoint> {
    c.positive(&path.field("speed_m_s"), w.speed_m_s, false);
    let fields = PoseFields {
        d_m: w.d_m,
        scale: w.scale,
        theta_c_deg: w.theta_c_deg,
        phi1_deg: w.phi1_deg,
        phi2_deg: w.phi2_deg,
        phi_deg: w.phi_deg,
    };
    let pose = mission_pose(c, path, kind, kind_spec, Point2::new(w.xc, w.yc), &fields)?;
    let radius = robots
        .iter()
        .map(|r| r.model.bounding_radius_m())
        .fold(0.0, f64::max);
    if let (Some(world), Ok(placed)) = (world, kind.inverse_kinematics(&pose)) {
        let outside: Vec<String> = placed
            .iter()
            .filter(|r| !inside_world(world, r.position_m, radius))
            .map(|r| format!("({:.3}, {:.3})", r.position_m.x, r.position_m.y))
            .collect();
        if !outside.is_empty() {
            c.fail(
                path,
                format!(
                    "waypoint puts robots at {}, outside the world",
                    outside.join(" and ")
                ),
                format!(
                    "keep every robot inside world.min {:?} and world.max {:?}",
                    world.min, world.max
                ),
            );
        }
    }
    Some(Waypoint {
        pose,
        speed_m_s: w.speed_m_s,
    })
}

/// Checks the mission at `path` for a `kind` cluster of `robots` (robot 1 first) and
/// returns its reference, started from the robots' pose. With a `world`, every robot of
/// every waypoint must be inside it.
pub(crate) fn check_mission(
    c: &mut Checker,
    path: &FieldPath,
    mission: &MissionSpec,
    kind: &ClusterKind,
    kind_spec: &ClusterKindSpec,
    robots: &[&SceneRobot],
    world: Option<&WorldSpec>,
) -> ClusterReference {
    let poses: Vec<RobotPose> = robots
        .iter()
        .map(|r| RobotPose::from_heading(r.position_m.0, r.position_m.1, r.heading_rad))
        .collect();
    let start = match kind
        .forward_kinematics(&poses)
        .and_then(|s| kind.check_regular(&s).map(|()| s))
    {
        Ok(s) => s,
        Err(e) => {
            c.fail(
                &path.parent().field("robots"),
                format!("the robots start at a singular configuration: {e}"),
                "place the robots apart, robot 1 off the centroid",
            );
            ClusterVector::zeros(kind.dimension())
        }
    };
    match mission {
        MissionSpec::Velocity {
            centroid_velocity_m_s,
            d_m,
            scale,
            theta_c_deg,
            phi1_deg,
            phi2_deg,
            phi_deg,
        } => {
            if !(centroid_velocity_m_s.0.is_finite() && centroid_velocity_m_s.1.is_finite()) {
                c.fail(
                    &path.field("centroid_velocity_m_s"),
                    "non-finite centroid velocity",
                    "use finite numbers, m/s",
                );
            }
            let fields = PoseFields {
                d_m: *d_m,
                scale: *scale,
                theta_c_deg: *theta_c_deg,
                phi1_deg: *phi1_deg,
                phi2_deg: *phi2_deg,
                phi_deg: *phi_deg,
            };
            let pose = mission_pose(c, path, kind, kind_spec, start.centroid(), &fields)
                .unwrap_or_else(|| start.clone());
            ClusterReference::Mission(Mission::VelocityRegulation {
                start: pose,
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
            let legs = waypoints
                .iter()
                .enumerate()
                .filter_map(|(k, w)| {
                    let at = path.field("waypoints").index(k);
                    check_waypoint(c, &at, w, kind, kind_spec, robots, world)
                })
                .collect();
            ClusterReference::Mission(Mission::Waypoints {
                start,
                waypoints: legs,
            })
        }
        MissionSpec::Goal { goal, planner } => {
            c.params(&path.field("planner"), planner.check());
            let at = path.field("goal");
            let goal =
                check_waypoint(c, &at, goal, kind, kind_spec, robots, world).unwrap_or(Waypoint {
                    pose: start.clone(),
                    speed_m_s: 1.0,
                });
            ClusterReference::Mission(Mission::Goal {
                start,
                goal,
                planner: *planner,
            })
        }
        MissionSpec::Pilot => {
            // A triangle's pilot holds the shape of its kind; the others keep the start's.
            let mut start = start;
            if let ClusterKindSpec::Triangle { p_m, q_m, beta_deg } = kind_spec {
                start[6] = *p_m;
                start[7] = *q_m;
                start[8] = beta_deg.to_radians();
            }
            ClusterReference::Pilot { start }
        }
    }
}
