//! The scene editor's model: pointer gestures and key actions on a draft [`SceneFile`],
//! checked after every change exactly as `run` would check the saved file.
//!
//! The window (feature `render`) only turns mouse and keys into calls on a
//! [`SceneEditor`] and draws what it reports, so every edit is tested headless.
//!
//! A gesture is a press, any number of drags and a release. Each drag recomputes the
//! draft from the scene as it was at the press, so a gesture is a pure function of where
//! it started and where the pointer is; lengths are kept to 1 mm and angles to 0.1 deg,
//! which keeps saved files tidy. A gesture or key action that changed the draft can be
//! undone.

mod edits;
mod watch;

pub use edits::*;
pub use watch::*;

use nalgebra::{Point2, Rotation2, Vector2};

use clusterspace::math::PlacedShape;
use clusterspace::scene::{
    MissionSpec, ObstacleSpec, Scene, SceneErrors, SceneFile, ShapeSpec, WaypointSpec,
    obstacle_outline, parse_scene, save_scene, scene_to_ron,
};

/// Smallest length an edit leaves (a radius, a box side, a separation), m.
const MIN_SIZE_M: f64 = 0.01;
/// Distance from an outline to its rotation grip, in pick radii.
const GRIP_GAP: f64 = 3.0;
/// Undo steps kept.
const UNDO_DEPTH: usize = 200;

/// Something in the scene the editor can select.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EditTarget {
    /// `obstacles[i]`.
    Obstacle(usize),
    /// `robots[i]`'s start pose.
    Robot(usize),
    /// The cluster's start pose: both cluster robots together.
    Cluster,
    /// The mission's `waypoints[k]`.
    Waypoint(usize),
}

/// A kind of obstacle the editor places.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleKind {
    /// A disc.
    Circle,
    /// A rectangle.
    Box,
    /// A convex polygon (placed as a triangle).
    Polygon,
    /// A wall of no thickness.
    Wall,
}

/// What a press of the pointer does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EditTool {
    /// Select what is under the pointer (or a grip of the selection) and drag it.
    #[default]
    Select,
    /// Place a new obstacle of this kind under the pointer, then drag it.
    Place(ObstacleKind),
    /// Append a waypoint to the mission under the pointer, then drag it.
    AddWaypoint,
}

/// A grip on the selection; dragging it reshapes rather than moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grip {
    /// An obstacle's size: a circle's rim, a box's corner (length and width), a
    /// polygon's farthest vertex (uniform scale).
    Resize,
    /// An obstacle's rotation, or a robot's heading.
    Rotate,
    /// A wall's `from` end (`false`) or `to` end (`true`).
    WallEnd(bool),
    /// Halfway from the centroid to robot 1 of the cluster or of a waypoint: its distance
    /// sets half the separation d, its direction theta_c.
    Separation,
}

#[derive(Debug, Clone)]
enum GestureKind {
    Move,
    Grip(Grip),
}

#[derive(Debug, Clone)]
struct Gesture {
    target: EditTarget,
    kind: GestureKind,
    /// The draft at the press, after anything the press itself added.
    base: SceneFile,
    /// The pointer at the press, m.
    press_m: Point2<f64>,
    /// The draft before the press, for undo.
    undo_point: SceneFile,
}

/// Edits a draft of a scene and keeps it checked.
#[derive(Debug, Clone)]
pub struct SceneEditor {
    draft: SceneFile,
    saved: SceneFile,
    last_valid: Scene,
    errors: Option<SceneErrors>,
    origin: String,
    selected: Option<EditTarget>,
    gesture: Option<Gesture>,
    undo: Vec<SceneFile>,
    revision: u64,
    pick_radius_m: f64,
}

fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn tenth_deg(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

fn point(p: (f64, f64)) -> Point2<f64> {
    Point2::new(p.0, p.1)
}

fn pair(p: Point2<f64>) -> (f64, f64) {
    (mm(p.x), mm(p.y))
}

/// An angle in degrees wrapped to (-180, 180].
fn wrap_deg(deg: f64) -> f64 {
    let wrapped = deg.rem_euclid(360.0);
    if wrapped > 180.0 {
        wrapped - 360.0
    } else {
        wrapped
    }
}

/// Direction of theta_c (from +y, clockwise): robot 1 lies at `c + d * unit(theta_c)`.
fn theta_c_unit(theta_c_deg: f64) -> Vector2<f64> {
    let t = theta_c_deg.to_radians();
    Vector2::new(t.sin(), t.cos())
}

/// theta_c of the direction `v`, deg.
fn theta_c_deg_of(v: Vector2<f64>) -> f64 {
    v.x.atan2(v.y).to_degrees()
}

/// The ordinary (counter-clockwise from +x) angle of `v`, deg.
fn angle_deg_of(v: Vector2<f64>) -> f64 {
    v.y.atan2(v.x).to_degrees()
}

/// An obstacle's outline radius about its position, m.
fn reach_m(shape: &ShapeSpec) -> f64 {
    match shape {
        ShapeSpec::Circle { radius_m } => *radius_m,
        ShapeSpec::Box { length_m, width_m } => 0.5 * length_m.hypot(*width_m),
        ShapeSpec::Polygon { vertices } => {
            vertices.iter().map(|v| v.0.hypot(v.1)).fold(0.0, f64::max)
        }
        ShapeSpec::Wall { from, to } => from.0.hypot(from.1).max(to.0.hypot(to.1)),
    }
}

fn to_world(o: &ObstacleSpec, local: Vector2<f64>) -> Point2<f64> {
    point(o.position) + Rotation2::new(o.rotation_deg.to_radians()) * local
}

fn to_local(o: &ObstacleSpec, p: Point2<f64>) -> Vector2<f64> {
    Rotation2::new(-o.rotation_deg.to_radians()) * (p - point(o.position))
}

/// The polygon vertex farthest from its position, local frame.
fn farthest_vertex(vertices: &[(f64, f64)]) -> Vector2<f64> {
    vertices
        .iter()
        .map(|v| Vector2::new(v.0, v.1))
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
        .unwrap_or_else(Vector2::zeros)
}

/// The centroid, half-separation d (m) and theta_c (deg) of the robots at `positions`.
fn cluster_of(positions: [Point2<f64>; 2]) -> (Point2<f64>, f64, f64) {
    let [p1, p2] = positions;
    let c = Point2::from((p1.coords + p2.coords) / 2.0);
    (c, (p1 - p2).norm() / 2.0, theta_c_deg_of(p1 - p2))
}

impl SceneEditor {
    /// An editor on `scene`, which is taken as saved; `origin` names the draft in errors
    /// (the file it will be saved to).
    pub fn new(scene: Scene, origin: impl Into<String>) -> Self {
        Self {
            draft: scene.file.clone(),
            saved: scene.file.clone(),
            last_valid: scene,
            errors: None,
            origin: origin.into(),
            selected: None,
            gesture: None,
            undo: Vec::new(),
            revision: 0,
            pick_radius_m: 0.05,
        }
    }

    /// Replaces everything with `scene` (opened or reloaded), taken as saved.
    pub fn replace(&mut self, scene: Scene, origin: impl Into<String>) {
        let pick_radius_m = self.pick_radius_m;
        let revision = self.revision + 1;
        *self = Self::new(scene, origin);
        self.pick_radius_m = pick_radius_m;
        self.revision = revision;
    }

    /// The draft, as it would be saved.
    pub fn draft(&self) -> &SceneFile {
        &self.draft
    }

    /// The last draft that passed every check (the one to run and show).
    pub fn scene(&self) -> &Scene {
        &self.last_valid
    }

    /// The draft's problems, if it has any (it cannot then be saved or run).
    pub fn errors(&self) -> Option<&SceneErrors> {
        self.errors.as_ref()
    }

    /// Counts changes to [`Self::scene`]: the viewer respawns when it moves.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Whether the draft differs from what was last saved or loaded.
    pub fn is_dirty(&self) -> bool {
        self.draft != self.saved
    }

    /// The selection.
    pub fn selected(&self) -> Option<EditTarget> {
        self.selected
    }

    /// Whether a gesture is under way.
    pub fn is_dragging(&self) -> bool {
        self.gesture.is_some()
    }

    /// Sets how near the pointer must be to pick a point, a grip or a wall, m (the viewer
    /// passes a few pixels at the current zoom).
    pub fn set_pick_radius(&mut self, pick_radius_m: f64) {
        if pick_radius_m.is_finite() && pick_radius_m > 0.0 {
            self.pick_radius_m = pick_radius_m;
        }
    }

    /// How near the pointer must be to pick, m.
    pub fn pick_radius_m(&self) -> f64 {
        self.pick_radius_m
    }

    /// Indices in `robots` of the first cluster's robot 1 and robot 2, when it is a pair
    /// (the editor's cluster grips are a pair's).
    pub fn cluster_robots(&self) -> Option<[usize; 2]> {
        cluster_indices(&self.draft)
    }

    /// The draft's obstacle `i` as placed in the world, if its shape is valid.
    pub fn obstacle_outline(&self, i: usize) -> Option<PlacedShape> {
        self.draft
            .obstacles
            .get(i)
            .and_then(|o| obstacle_outline(o).ok())
    }

    fn robot_position(&self, i: usize) -> Point2<f64> {
        let pose = &self.draft.robots[i].pose;
        Point2::new(pose.x, pose.y)
    }

    /// Robot `i`'s bounding radius, m (from the last valid scene's chassis).
    pub fn robot_reach_m(&self, i: usize) -> f64 {
        self.last_valid
            .robots
            .get(i)
            .map_or(0.2, |r| r.model.bounding_radius_m())
    }

    /// The cluster's start centroid, half-separation d (m) and theta_c (deg).
    pub fn cluster_start(&self) -> Option<(Point2<f64>, f64, f64)> {
        cluster_start_of(&self.draft)
    }

    /// The first cluster's waypoints, if its mission has them.
    pub fn waypoints(&self) -> &[WaypointSpec] {
        match self.draft.first_cluster().map(|c| &c.mission) {
            Some(MissionSpec::Waypoints { waypoints }) => waypoints,
            _ => &[],
        }
    }

    /// The grips of the selection and where they are.
    pub fn grips(&self) -> Vec<(Grip, Point2<f64>)> {
        let gap = GRIP_GAP * self.pick_radius_m;
        match self.selected {
            Some(EditTarget::Obstacle(i)) => {
                let Some(o) = self.draft.obstacles.get(i) else {
                    return Vec::new();
                };
                let above = |reach: f64| (Grip::Rotate, to_world(o, Vector2::new(0.0, reach)));
                match &o.shape {
                    ShapeSpec::Circle { radius_m } => {
                        vec![(Grip::Resize, to_world(o, Vector2::new(*radius_m, 0.0)))]
                    }
                    ShapeSpec::Box { length_m, width_m } => vec![
                        (
                            Grip::Resize,
                            to_world(o, Vector2::new(0.5 * length_m, 0.5 * width_m)),
                        ),
                        above(0.5 * width_m + gap),
                    ],
                    ShapeSpec::Polygon { vertices } => vec![
                        (Grip::Resize, to_world(o, farthest_vertex(vertices))),
                        above(reach_m(&o.shape) + gap),
                    ],
                    ShapeSpec::Wall { from, to } => vec![
                        (Grip::WallEnd(false), to_world(o, point(*from).coords)),
                        (Grip::WallEnd(true), to_world(o, point(*to).coords)),
                    ],
                }
            }
            Some(EditTarget::Robot(i)) if i < self.draft.robots.len() => {
                let heading = self.draft.robots[i].pose.heading_deg.to_radians();
                let reach = self.robot_reach_m(i) + gap;
                vec![(
                    Grip::Rotate,
                    self.robot_position(i) + Vector2::new(heading.cos(), heading.sin()) * reach,
                )]
            }
            Some(EditTarget::Cluster) => self
                .cluster_start()
                .map(|(c, d, theta_c)| {
                    vec![(Grip::Separation, c + theta_c_unit(theta_c) * 0.5 * d)]
                })
                .unwrap_or_default(),
            Some(EditTarget::Waypoint(k)) => self
                .waypoints()
                .get(k)
                .and_then(|w| {
                    let d_m = w.d_m?;
                    Some(vec![(
                        Grip::Separation,
                        Point2::new(w.xc, w.yc) + theta_c_unit(w.theta_c_deg) * 0.5 * d_m,
                    )])
                })
                .unwrap_or_default(),
            _ => Vec::new(),
        }
    }

    /// What a press at `p` would pick: waypoints, then the cluster's centroid, robots and
    /// obstacles (the last drawn first).
    pub fn pick(&self, p: Point2<f64>) -> Option<EditTarget> {
        let near = |q: Point2<f64>| (p - q).norm() <= self.pick_radius_m;
        if let Some(k) = self
            .waypoints()
            .iter()
            .rposition(|w| near(Point2::new(w.xc, w.yc)))
        {
            return Some(EditTarget::Waypoint(k));
        }
        if self.cluster_start().is_some_and(|(c, ..)| near(c)) {
            return Some(EditTarget::Cluster);
        }
        if let Some(i) = (0..self.draft.robots.len())
            .rev()
            .find(|&i| (p - self.robot_position(i)).norm() <= self.robot_reach_m(i))
        {
            return Some(EditTarget::Robot(i));
        }
        (0..self.draft.obstacles.len())
            .rev()
            .find(|&i| {
                self.obstacle_outline(i)
                    .is_some_and(|o| o.signed_distance(p) <= self.pick_radius_m)
            })
            .map(EditTarget::Obstacle)
    }

    /// Selects `target` (or nothing).
    pub fn select(&mut self, target: Option<EditTarget>) {
        self.selected = target;
    }

    /// A press of the pointer at `p`, m: the start of a gesture with `tool`. Returns a
    /// message when the press cannot do what the tool asks.
    pub fn press(&mut self, p: Point2<f64>, tool: EditTool) -> Result<(), String> {
        self.gesture = None;
        let undo_point = self.draft.clone();
        let (target, kind) = match tool {
            EditTool::Select => {
                let grip = self
                    .grips()
                    .into_iter()
                    .find(|(_, at)| (p - at).norm() <= self.pick_radius_m);
                match (grip, self.selected) {
                    (Some((grip, _)), Some(target)) => (target, GestureKind::Grip(grip)),
                    _ => match self.pick(p) {
                        Some(target) => (target, GestureKind::Move),
                        None => {
                            self.selected = None;
                            return Ok(());
                        }
                    },
                }
            }
            EditTool::Place(kind) => {
                let shape = self.new_shape(kind);
                let index = add_obstacle(&mut self.draft, shape, pair(p));
                self.recheck();
                (EditTarget::Obstacle(index), GestureKind::Move)
            }
            EditTool::AddWaypoint => {
                let k = self.add_waypoint(p)?;
                self.recheck();
                (EditTarget::Waypoint(k), GestureKind::Move)
            }
        };
        self.selected = Some(target);
        self.gesture = Some(Gesture {
            target,
            kind,
            base: self.draft.clone(),
            press_m: p,
            undo_point,
        });
        Ok(())
    }

    /// The pointer moved to `p`, m, with the button held.
    pub fn drag_to(&mut self, p: Point2<f64>) {
        let Some(gesture) = self.gesture.take() else {
            return;
        };
        let mut draft = gesture.base.clone();
        let delta = p - gesture.press_m;
        match (&gesture.kind, gesture.target) {
            (GestureKind::Move, target) => apply_move(&mut draft, target, delta),
            (GestureKind::Grip(grip), target) => apply_grip(&mut draft, target, *grip, p),
        }
        if draft != self.draft {
            self.draft = draft;
            self.recheck();
        }
        self.gesture = Some(gesture);
    }

    /// The button was released: the gesture ends (and can be undone if it changed
    /// anything).
    pub fn release(&mut self) {
        if let Some(gesture) = self.gesture.take()
            && gesture.undo_point != self.draft
        {
            self.push_undo(gesture.undo_point);
        }
    }

    /// Turns the selection counter-clockwise by `delta_deg`: an obstacle about its
    /// position, a robot's heading, the cluster about its centroid (robots and headings
    /// together), a waypoint's theta_c.
    pub fn rotate_selected(&mut self, delta_deg: f64) -> bool {
        let Some(target) = self.selected else {
            return false;
        };
        let before = self.draft.clone();
        match target {
            EditTarget::Obstacle(i) => {
                rotate_obstacle(&mut self.draft, i, delta_deg);
                if let Some(o) = self.draft.obstacles.get_mut(i) {
                    o.rotation_deg = tenth_deg(o.rotation_deg).rem_euclid(360.0);
                }
            }
            EditTarget::Robot(i) => {
                if let Some(r) = self.draft.robots.get_mut(i) {
                    r.pose.heading_deg = tenth_deg(wrap_deg(r.pose.heading_deg + delta_deg));
                }
            }
            EditTarget::Cluster => {
                if let Some((c, d, theta_c)) = self.cluster_start() {
                    set_cluster(&mut self.draft, c, d, theta_c - delta_deg);
                }
            }
            EditTarget::Waypoint(k) => {
                if let Some(w) = waypoints_of(&mut self.draft).get_mut(k) {
                    w.theta_c_deg = tenth_deg(wrap_deg(w.theta_c_deg - delta_deg));
                }
            }
        }
        self.finish_action(before)
    }

    /// Scales the selection by `factor` (> 0): an obstacle's outline, the cluster's or a
    /// waypoint's separation. Robots keep their size.
    pub fn resize_selected(&mut self, factor: f64) -> bool {
        let Some(target) = self.selected else {
            return false;
        };
        if !(factor.is_finite() && factor > 0.0) {
            return false;
        }
        let before = self.draft.clone();
        match target {
            EditTarget::Obstacle(i) => {
                resize_obstacle(&mut self.draft, i, factor);
                if let Some(o) = self.draft.obstacles.get_mut(i) {
                    round_shape(&mut o.shape);
                }
            }
            EditTarget::Robot(_) => {}
            EditTarget::Cluster => {
                if let Some((c, d, theta_c)) = self.cluster_start() {
                    set_cluster(&mut self.draft, c, (d * factor).max(MIN_SIZE_M), theta_c);
                }
            }
            EditTarget::Waypoint(k) => {
                if let Some(d_m) = waypoints_of(&mut self.draft)
                    .get_mut(k)
                    .and_then(|w| w.d_m.as_mut())
                {
                    *d_m = mm((*d_m * factor).max(MIN_SIZE_M));
                }
            }
        }
        self.finish_action(before)
    }

    /// Deletes the selection: an obstacle, or a waypoint (not the mission's last one).
    /// Robots cannot be deleted: the cluster needs both.
    pub fn delete_selected(&mut self) -> Result<bool, String> {
        let before = self.draft.clone();
        match self.selected {
            None => return Ok(false),
            Some(EditTarget::Obstacle(i)) => delete_obstacle(&mut self.draft, i),
            Some(EditTarget::Waypoint(k)) => {
                let Some(waypoints) = waypoints_mut(&mut self.draft) else {
                    return Ok(false);
                };
                if waypoints.len() <= 1 {
                    return Err("a waypoint mission needs at least one waypoint".into());
                }
                if k < waypoints.len() {
                    waypoints.remove(k);
                }
            }
            Some(EditTarget::Robot(_) | EditTarget::Cluster) => {
                return Err("the cluster needs both of its robots; move them instead".into());
            }
        }
        self.selected = None;
        Ok(self.finish_action(before))
    }

    /// Changes the draft by `change` (the panel's typed values), checked and undoable like
    /// any other edit.
    pub fn edit_draft(&mut self, change: impl FnOnce(&mut SceneFile)) -> bool {
        let before = self.draft.clone();
        change(&mut self.draft);
        self.finish_action(before)
    }

    /// Sets the scene's seed for all sensor noise.
    pub fn set_seed(&mut self, seed: u64) -> bool {
        let before = self.draft.clone();
        self.draft.seed = seed;
        self.finish_action(before)
    }

    /// Undoes the last gesture or action that changed the draft.
    pub fn undo(&mut self) -> bool {
        let Some(previous) = self.undo.pop() else {
            return false;
        };
        self.gesture = None;
        self.draft = previous;
        if let Some(EditTarget::Obstacle(i)) = self.selected
            && i >= self.draft.obstacles.len()
        {
            self.selected = None;
        }
        if let Some(EditTarget::Waypoint(k)) = self.selected
            && k >= self.waypoints().len()
        {
            self.selected = None;
        }
        self.recheck();
        true
    }

    /// Checks the draft as `run` would and writes it to `path`; nothing is written if it
    /// has errors. The draft is then the saved state.
    pub fn save(&mut self, path: &std::path::Path) -> Result<(), SceneErrors> {
        save_scene(&self.draft, path)?;
        self.saved = self.draft.clone();
        Ok(())
    }

    /// A one-line description of the selection, for the panel.
    pub fn describe_selection(&self) -> Option<String> {
        Some(match self.selected? {
            EditTarget::Obstacle(i) => {
                let o = self.draft.obstacles.get(i)?;
                let name = o
                    .name
                    .as_deref()
                    .map(|n| format!(" {n:?}"))
                    .unwrap_or_default();
                let shape = match &o.shape {
                    ShapeSpec::Circle { radius_m } => format!("circle r {radius_m:.3} m"),
                    ShapeSpec::Box { length_m, width_m } => {
                        format!("box {length_m:.3} x {width_m:.3} m")
                    }
                    ShapeSpec::Polygon { vertices } => format!("polygon of {}", vertices.len()),
                    ShapeSpec::Wall { from, to } => {
                        format!("wall {:.3} m", (point(*to) - point(*from)).norm())
                    }
                };
                format!(
                    "obstacles[{i}]{name}: {shape} at ({:.3}, {:.3}), {:.1} deg",
                    o.position.0, o.position.1, o.rotation_deg
                )
            }
            EditTarget::Robot(i) => {
                let r = self.draft.robots.get(i)?;
                format!(
                    "robots[{i}] {:?}: ({:.3}, {:.3}), heading {:.1} deg",
                    r.name, r.pose.x, r.pose.y, r.pose.heading_deg
                )
            }
            EditTarget::Cluster => {
                let (c, d, theta_c) = self.cluster_start()?;
                format!(
                    "cluster start: centroid ({:.3}, {:.3}), d {d:.3} m, theta_c {theta_c:.1} deg",
                    c.x, c.y
                )
            }
            EditTarget::Waypoint(k) => {
                let w = self.waypoints().get(k)?;
                format!(
                    "waypoints[{k}]: ({:.3}, {:.3}), {}theta_c {:.1} deg, {:.3} m/s",
                    w.xc,
                    w.yc,
                    w.d_m.map_or(String::new(), |d| format!("d {d:.3} m, ")),
                    w.theta_c_deg,
                    w.speed_m_s
                )
            }
        })
    }

    fn new_shape(&self, kind: ObstacleKind) -> ShapeSpec {
        let w = &self.draft.world;
        let s = mm((0.03 * (w.max.0 - w.min.0).min(w.max.1 - w.min.1)).clamp(0.05, 2.0));
        match kind {
            ObstacleKind::Circle => ShapeSpec::Circle { radius_m: s },
            ObstacleKind::Box => ShapeSpec::Box {
                length_m: 2.0 * s,
                width_m: s,
            },
            ObstacleKind::Polygon => ShapeSpec::Polygon {
                vertices: (0..3)
                    .map(|k| {
                        let a = std::f64::consts::TAU * f64::from(k) / 3.0;
                        (mm(1.2 * s * a.cos()), mm(1.2 * s * a.sin()))
                    })
                    .collect(),
            },
            ObstacleKind::Wall => ShapeSpec::Wall {
                from: (-2.0 * s, 0.0),
                to: (2.0 * s, 0.0),
            },
        }
    }

    /// Appends a waypoint at `p` shaped like the last one; a Velocity mission becomes a
    /// Waypoints mission with the same shape and speed; a Goal mission's goal moves to `p`.
    fn add_waypoint(&mut self, p: Point2<f64>) -> Result<usize, String> {
        let (xc, yc) = pair(p);
        let Some(cluster) = self.draft.first_cluster_mut() else {
            return Err("the scene has no cluster to give waypoints".into());
        };
        let mission = &mut cluster.mission;
        let template = match mission {
            MissionSpec::Waypoints { waypoints } => waypoints.last().copied(),
            MissionSpec::Velocity {
                centroid_velocity_m_s,
                d_m,
                scale,
                theta_c_deg,
                phi1_deg,
                phi2_deg,
                phi_deg,
            } => {
                let speed = centroid_velocity_m_s.0.hypot(centroid_velocity_m_s.1);
                let template = WaypointSpec {
                    xc,
                    yc,
                    d_m: *d_m,
                    scale: *scale,
                    theta_c_deg: *theta_c_deg,
                    phi1_deg: *phi1_deg,
                    phi2_deg: *phi2_deg,
                    phi_deg: *phi_deg,
                    speed_m_s: if speed > 0.0 { speed } else { 0.1 },
                };
                *mission = MissionSpec::Waypoints {
                    waypoints: Vec::new(),
                };
                Some(template)
            }
            MissionSpec::Pilot => {
                return Err("a Pilot mission has no waypoints: the pilot flies it".into());
            }
            // A Goal mission's one waypoint is its goal: the click moves it there.
            MissionSpec::Goal { goal, .. } => {
                (goal.xc, goal.yc) = (xc, yc);
                return Ok(0);
            }
        };
        let (d_m, theta_c_deg) = self.cluster_start().map_or((0.5, 0.0), |(_, d, t)| (d, t));
        let waypoint = WaypointSpec {
            xc,
            yc,
            ..template.unwrap_or(WaypointSpec::pair(
                xc,
                yc,
                mm(d_m),
                tenth_deg(theta_c_deg),
                0.1,
            ))
        };
        let waypoints = waypoints_mut(&mut self.draft).expect("a waypoint mission by now");
        waypoints.push(waypoint);
        Ok(waypoints.len() - 1)
    }

    fn push_undo(&mut self, previous: SceneFile) {
        self.undo.push(previous);
        if self.undo.len() > UNDO_DEPTH {
            self.undo.remove(0);
        }
    }

    fn finish_action(&mut self, before: SceneFile) -> bool {
        if before == self.draft {
            return false;
        }
        self.push_undo(before);
        self.recheck();
        true
    }

    /// Checks the draft through the text it would be saved as.
    fn recheck(&mut self) {
        match parse_scene(&scene_to_ron(&self.draft), &self.origin) {
            Ok(scene) => {
                self.last_valid = scene;
                self.errors = None;
                self.revision += 1;
            }
            Err(errors) => self.errors = Some(errors),
        }
    }
}

fn waypoints_of(file: &mut SceneFile) -> &mut [WaypointSpec] {
    waypoints_mut(file).map_or(&mut [], Vec::as_mut_slice)
}

/// Indices of the first cluster's robot 1 and robot 2 in `file.robots`.
fn cluster_indices(file: &SceneFile) -> Option<[usize; 2]> {
    let [a, b] = file.first_cluster()?.robots.as_slice() else {
        return None;
    };
    let find = |name: &String| file.robots.iter().position(|r| &r.name == name);
    Some([find(a)?, find(b)?]).filter(|[a, b]| a != b)
}

/// The cluster's start centroid, half-separation d (m) and theta_c (deg) in `file`.
fn cluster_start_of(file: &SceneFile) -> Option<(Point2<f64>, f64, f64)> {
    let [a, b] = cluster_indices(file)?;
    let at = |i: usize| Point2::new(file.robots[i].pose.x, file.robots[i].pose.y);
    Some(cluster_of([at(a), at(b)]))
}

/// Places the cluster's robots at centroid `c`, half-separation `d_m` and `theta_c_deg`;
/// their headings turn with the cluster, as a rigid body would.
fn set_cluster(file: &mut SceneFile, c: Point2<f64>, d_m: f64, theta_c_deg: f64) {
    let (Some([a, b]), Some((_, _, old_theta_c))) = (cluster_indices(file), cluster_start_of(file))
    else {
        return;
    };
    // theta_c grows clockwise; headings counter-clockwise.
    let turn_deg = old_theta_c - theta_c_deg;
    let offset = theta_c_unit(theta_c_deg) * d_m;
    for (i, at) in [(a, c + offset), (b, c - offset)] {
        let pose = &mut file.robots[i].pose;
        (pose.x, pose.y) = pair(at);
        pose.heading_deg = tenth_deg(wrap_deg(pose.heading_deg + turn_deg));
    }
}

/// Rounds a shape's lengths to 1 mm, none below [`MIN_SIZE_M`].
fn round_shape(shape: &mut ShapeSpec) {
    let size = |v: &mut f64| *v = mm(v.max(MIN_SIZE_M));
    let at = |p: &mut (f64, f64)| *p = (mm(p.0), mm(p.1));
    match shape {
        ShapeSpec::Circle { radius_m } => size(radius_m),
        ShapeSpec::Box { length_m, width_m } => {
            size(length_m);
            size(width_m);
        }
        ShapeSpec::Polygon { vertices } => vertices.iter_mut().for_each(at),
        ShapeSpec::Wall { from, to } => {
            at(from);
            at(to);
        }
    }
}

fn apply_move(draft: &mut SceneFile, target: EditTarget, delta: Vector2<f64>) {
    match target {
        EditTarget::Obstacle(i) => {
            if let Some(o) = draft.obstacles.get_mut(i) {
                o.position = pair(point(o.position) + delta);
            }
        }
        EditTarget::Robot(i) => {
            if let Some(r) = draft.robots.get_mut(i) {
                (r.pose.x, r.pose.y) = pair(Point2::new(r.pose.x, r.pose.y) + delta);
            }
        }
        EditTarget::Cluster => {
            if let Some(indices) = cluster_indices(draft) {
                for i in indices {
                    let pose = &mut draft.robots[i].pose;
                    (pose.x, pose.y) = pair(Point2::new(pose.x, pose.y) + delta);
                }
            }
        }
        EditTarget::Waypoint(k) => {
            if let Some(w) = waypoints_of(draft).get_mut(k) {
                (w.xc, w.yc) = pair(Point2::new(w.xc, w.yc) + delta);
            }
        }
    }
}

fn apply_grip(draft: &mut SceneFile, target: EditTarget, grip: Grip, p: Point2<f64>) {
    match (target, grip) {
        (EditTarget::Obstacle(i), grip) => {
            let Some(o) = draft.obstacles.get_mut(i) else {
                return;
            };
            let local = to_local(o, p);
            let centre = point(o.position);
            match (&mut o.shape, grip) {
                (ShapeSpec::Circle { radius_m }, Grip::Resize) => {
                    *radius_m = mm((p - centre).norm().max(MIN_SIZE_M));
                }
                (ShapeSpec::Box { length_m, width_m }, Grip::Resize) => {
                    *length_m = mm((2.0 * local.x.abs()).max(MIN_SIZE_M));
                    *width_m = mm((2.0 * local.y.abs()).max(MIN_SIZE_M));
                }
                (ShapeSpec::Polygon { vertices }, Grip::Resize) => {
                    let reach = farthest_vertex(vertices).norm();
                    if reach > 0.0 {
                        let factor = (p - centre).norm().max(MIN_SIZE_M) / reach;
                        for v in vertices.iter_mut() {
                            *v = (mm(v.0 * factor), mm(v.1 * factor));
                        }
                    }
                }
                (ShapeSpec::Wall { from, to }, Grip::WallEnd(is_to)) => {
                    let end = (mm(local.x), mm(local.y));
                    let (moved, other) = if is_to { (to, from) } else { (from, to) };
                    if (point(end) - point(*other)).norm() >= MIN_SIZE_M {
                        *moved = end;
                    }
                }
                (_, Grip::Rotate) if (p - centre).norm() > 0.0 => {
                    o.rotation_deg = tenth_deg(angle_deg_of(p - centre) - 90.0).rem_euclid(360.0);
                }
                _ => {}
            }
        }
        (EditTarget::Robot(i), Grip::Rotate) => {
            if let Some(r) = draft.robots.get_mut(i) {
                let v = p - Point2::new(r.pose.x, r.pose.y);
                if v.norm() > 0.0 {
                    r.pose.heading_deg = tenth_deg(angle_deg_of(v));
                }
            }
        }
        (EditTarget::Cluster, Grip::Separation) => {
            if let Some((c, ..)) = cluster_start_of(draft) {
                let v = p - c;
                set_cluster(
                    draft,
                    c,
                    (2.0 * v.norm()).max(MIN_SIZE_M),
                    theta_c_deg_of(v),
                );
            }
        }
        (EditTarget::Waypoint(k), Grip::Separation) => {
            if let Some(w) = waypoints_of(draft).get_mut(k)
                && w.d_m.is_some()
            {
                let v = p - Point2::new(w.xc, w.yc);
                w.d_m = Some(mm((2.0 * v.norm()).max(MIN_SIZE_M)));
                w.theta_c_deg = tenth_deg(theta_c_deg_of(v));
            }
        }
        _ => {}
    }
}
