//! Authoring in the window: the mouse and keys drive a [`SceneEditor`], and every change
//! that checks respawns the scene at its start.
//!
//! Left press picks (or places, with a placing tool) and drags; the selection's grips
//! resize, rotate, move a wall's end or set a separation. Keys: `Delete` or `Backspace`
//! deletes, `[` / `]` turn counter-clockwise / clockwise by 15 deg (1 deg with `Shift`),
//! `-` / `=` shrink / grow by 10 %, `Ctrl+Z` undoes, `Esc` drops the selection and the
//! tool, `1`-`6` pick the tool.

use bevy::input::mouse::MouseButton;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::EguiContexts;
use nalgebra::Point2;

use super::layout::pointer_on_ui;
use super::{Playback, SceneFileState, ViewedScene};
use crate::editor::{EditTarget, EditTool, ObstacleKind, SceneEditor};
use clusterspace::math::PlacedShape;
use clusterspace::scene::Scene;

/// Pointer pick radius, logical pixels.
const PICK_RADIUS_PX: f32 = 8.0;
/// A key turn, deg (with `Shift`: 1 deg).
pub const KEY_TURN_DEG: f64 = 15.0;
/// A key resize, times.
pub const KEY_GROW: f64 = 1.1;

const EDIT_OUTLINE: Color = Color::srgb(0.35, 0.85, 1.0);
const EDIT_INVALID: Color = Color::srgb(1.0, 0.3, 0.3);
const EDIT_SELECTED: Color = Color::srgb(1.0, 1.0, 0.4);
const WAYPOINT: Color = Color::srgb(0.7, 0.95, 0.5);

/// The tools, their keys and names, in the panel's order.
pub const TOOLS: [(EditTool, KeyCode, &str); 6] = [
    (EditTool::Select, KeyCode::Digit1, "select"),
    (
        EditTool::Place(ObstacleKind::Circle),
        KeyCode::Digit2,
        "circle",
    ),
    (EditTool::Place(ObstacleKind::Box), KeyCode::Digit3, "box"),
    (
        EditTool::Place(ObstacleKind::Polygon),
        KeyCode::Digit4,
        "polygon",
    ),
    (EditTool::Place(ObstacleKind::Wall), KeyCode::Digit5, "wall"),
    (EditTool::AddWaypoint, KeyCode::Digit6, "waypoint"),
];

/// The window's editor: whether editing is on, the tool, and the draft.
#[derive(Resource, Debug)]
pub struct Editing {
    /// Editing mode (`M`): the run is paused at its start and the mouse edits.
    pub on: bool,
    /// What a left press does.
    pub tool: EditTool,
    /// The draft and its checks.
    pub editor: SceneEditor,
    /// The editor revision the spawned scene shows.
    shown_revision: u64,
}

impl Editing {
    /// An editor on `scene`, saved to `origin`, editing from the start if `on`.
    pub fn new(scene: Scene, origin: &str, on: bool) -> Self {
        let editor = SceneEditor::new(scene, origin);
        Self {
            on,
            shown_revision: editor.revision(),
            tool: EditTool::Select,
            editor,
        }
    }

    /// Turns editing on (pausing the run at its start) or off (playing the edited scene).
    pub fn set_on(&mut self, on: bool, time: &mut Time<Virtual>, playback: &mut Playback) {
        if on == self.on {
            return;
        }
        self.on = on;
        if on {
            time.pause();
            playback.piloting = false;
            playback.reset = true;
        } else {
            time.unpause();
        }
    }
}

fn point(v: Vec2) -> Point2<f64> {
    Point2::new(f64::from(v.x), f64::from(v.y))
}

fn v2(p: Point2<f64>) -> Vec2 {
    Vec2::new(p.x as f32, p.y as f32)
}

/// Left press, drag and release on the floor drive the editor's gestures.
#[allow(
    clippy::too_many_arguments,
    reason = "a Bevy system reading the pointer, the camera and the UI"
)]
pub fn edit_with_mouse(
    buttons: Res<ButtonInput<MouseButton>>,
    windows: Query<&Window, With<PrimaryWindow>>,
    cameras: Query<(&Camera, &GlobalTransform, &Projection), With<Camera2d>>,
    mut editing: ResMut<Editing>,
    mut file: ResMut<SceneFileState>,
    mut egui: EguiContexts,
) {
    if !editing.on {
        return;
    }
    let (Ok(window), Ok((camera, camera_transform, projection))) =
        (windows.single(), cameras.single())
    else {
        return;
    };
    let Projection::Orthographic(ortho) = projection else {
        return;
    };
    let Some(p) = window
        .cursor_position()
        .and_then(|c| camera.viewport_to_world_2d(camera_transform, c).ok())
        .map(point)
    else {
        return;
    };
    let editor = &mut editing.editor;
    editor.set_pick_radius(f64::from(PICK_RADIUS_PX * ortho.scale));
    if buttons.just_pressed(MouseButton::Left) && !pointer_on_ui(window, &mut egui) {
        let tool = editing.tool;
        if let Err(message) = editing.editor.press(p, tool) {
            file.message = Some((message, true));
        }
    } else if buttons.pressed(MouseButton::Left) && editor.is_dragging() {
        editor.drag_to(p);
    }
    if buttons.just_released(MouseButton::Left) {
        editing.editor.release();
    }
}

/// The editing keys (see the module's doc).
pub fn edit_keys(
    keys: Res<ButtonInput<KeyCode>>,
    mut editing: ResMut<Editing>,
    mut file: ResMut<SceneFileState>,
    mut egui: EguiContexts,
) {
    let typing = egui
        .ctx_mut()
        .is_ok_and(|ctx| ctx.egui_wants_keyboard_input());
    if !editing.on || typing {
        return;
    }
    for (tool, key, _) in TOOLS {
        if keys.just_pressed(key) {
            editing.tool = tool;
        }
    }
    let fine = keys.any_pressed([KeyCode::ShiftLeft, KeyCode::ShiftRight]);
    let control = keys.any_pressed([KeyCode::ControlLeft, KeyCode::ControlRight]);
    let turn = if fine { 1.0 } else { KEY_TURN_DEG };
    let editor = &mut editing.editor;
    if keys.just_pressed(KeyCode::BracketLeft) {
        editor.rotate_selected(turn);
    }
    if keys.just_pressed(KeyCode::BracketRight) {
        editor.rotate_selected(-turn);
    }
    if keys.just_pressed(KeyCode::Minus) {
        editor.resize_selected(1.0 / KEY_GROW);
    }
    if keys.just_pressed(KeyCode::Equal) {
        editor.resize_selected(KEY_GROW);
    }
    if keys.any_just_pressed([KeyCode::Delete, KeyCode::Backspace])
        && let Err(message) = editor.delete_selected()
    {
        file.message = Some((message, true));
    }
    if control && keys.just_pressed(KeyCode::KeyZ) {
        editor.undo();
    }
    if keys.just_pressed(KeyCode::Escape) {
        editor.select(None);
        editing.tool = EditTool::Select;
    }
}

/// When the editor has a new checked scene, it becomes the viewed scene and is respawned.
pub fn show_edited_scene(
    mut editing: ResMut<Editing>,
    mut viewed: ResMut<ViewedScene>,
    mut playback: ResMut<Playback>,
) {
    let revision = editing.editor.revision();
    if revision != editing.shown_revision {
        editing.shown_revision = revision;
        viewed.0 = editing.editor.scene().clone();
        playback.reset = true;
    }
}

fn outline(gizmos: &mut Gizmos, shape: &PlacedShape, color: Color) {
    gizmos.linestrip_2d(shape.outline_points(48).into_iter().map(v2), color);
}

/// The draft as the editor sees it: obstacle outlines (red while the draft has errors),
/// robots' start footprints, the cluster's centroid, the waypoints with the robots' places
/// at each, the selection and its grips.
pub fn draw_editor(mut gizmos: Gizmos, editing: Res<Editing>) {
    if !editing.on {
        return;
    }
    let editor = &editing.editor;
    let base = if editor.errors().is_some() {
        EDIT_INVALID
    } else {
        EDIT_OUTLINE
    };
    let color_of = |target: EditTarget| {
        if editor.selected() == Some(target) {
            EDIT_SELECTED
        } else {
            base
        }
    };
    for i in 0..editor.draft().obstacles.len() {
        if let Some(shape) = editor.obstacle_outline(i) {
            outline(&mut gizmos, &shape, color_of(EditTarget::Obstacle(i)));
        }
    }
    for (i, robot) in editor.draft().robots.iter().enumerate() {
        let centre = Vec2::new(robot.pose.x as f32, robot.pose.y as f32);
        gizmos.circle_2d(
            Isometry2d::from_translation(centre),
            editor.robot_reach_m(i) as f32,
            color_of(EditTarget::Robot(i)),
        );
    }
    if let Some((c, d, theta_c)) = editor.cluster_start() {
        let c = v2(c);
        let unit = Vec2::new(
            theta_c.to_radians().sin() as f32,
            theta_c.to_radians().cos() as f32,
        );
        gizmos.line_2d(
            c - unit * d as f32,
            c + unit * d as f32,
            base.with_alpha(0.6),
        );
        gizmos.cross_2d(
            Isometry2d::from_translation(c),
            0.6 * editor.robot_reach_m(0) as f32,
            color_of(EditTarget::Cluster),
        );
        draw_waypoints(&mut gizmos, editor, c, &color_of);
    }
    let grip_size = 2.0 * PICK_RADIUS_PX * 0.6;
    let scale = editor.pick_radius_m() as f32 / PICK_RADIUS_PX;
    for (_, at) in editor.grips() {
        gizmos.rect_2d(
            Isometry2d::from_translation(v2(at)),
            Vec2::splat(grip_size * scale),
            EDIT_SELECTED,
        );
    }
}

fn draw_waypoints(
    gizmos: &mut Gizmos,
    editor: &SceneEditor,
    start: Vec2,
    color_of: &dyn Fn(EditTarget) -> Color,
) {
    let waypoints = editor.waypoints();
    if waypoints.is_empty() {
        return;
    }
    let centres: Vec<Vec2> = waypoints
        .iter()
        .map(|w| Vec2::new(w.xc as f32, w.yc as f32))
        .collect();
    gizmos.linestrip_2d(
        std::iter::once(start).chain(centres.iter().copied()),
        WAYPOINT.with_alpha(0.5),
    );
    let radius = editor.pick_radius_m() as f32;
    let reach = editor
        .cluster_robots()
        .map_or([0.0; 2], |r| r.map(|i| editor.robot_reach_m(i) as f32));
    for (k, (w, c)) in waypoints.iter().zip(&centres).enumerate() {
        let color = color_of(EditTarget::Waypoint(k));
        let color = if color == EDIT_SELECTED {
            color
        } else {
            WAYPOINT
        };
        gizmos.circle_2d(Isometry2d::from_translation(*c), radius, color);
        // A pair's waypoint shows its two robots; other kinds' only the centroid.
        let Some(d_m) = w.d_m else {
            continue;
        };
        let t = w.theta_c_deg.to_radians();
        let offset = Vec2::new(t.sin() as f32, t.cos() as f32) * d_m as f32;
        gizmos.line_2d(*c - offset, *c + offset, color.with_alpha(0.5));
        for (end, reach) in [*c + offset, *c - offset].into_iter().zip(reach) {
            gizmos.circle_2d(
                Isometry2d::from_translation(end),
                reach,
                color.with_alpha(0.35),
            );
        }
    }
}
