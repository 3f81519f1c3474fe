//! The scene editor's gestures and key actions, driven as the window drives them (press,
//! drag, release at world points), without a window: placing, dragging, resizing,
//! rotating and deleting obstacles of each kind, placing robots and the cluster's start
//! pose, editing waypoints, undo, and a saved edit that `run` replays.

use std::path::Path;

use clusterspace::control::ClusterReference;
use clusterspace::math::Mission;
use clusterspace::runner::run_scene;
use clusterspace::scene::{MissionSpec, ShapeSpec, load_scene};
use clusterspace_cli::editor::{EditTarget, EditTool, Grip, ObstacleKind, SceneEditor};
use nalgebra::Point2;

/// An editor on `tests/fixtures/editor_room.ron`: a 4.572 m square room, posts of 5 cm
/// radius at (2.0, 2.766) and (2.15, 1.766), omnibots (radius 0.15 m) at (0.6, 2.47015)
/// and (0.6, 2.10185).
fn editor() -> SceneEditor {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/editor_room.ron");
    let scene = load_scene(&fixture).unwrap();
    let mut editor = SceneEditor::new(scene, "edited.ron");
    editor.set_pick_radius(0.02);
    editor
}

fn at(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x, y)
}

/// Press at `from`, drag through the middle to `to`, release.
fn drag(editor: &mut SceneEditor, tool: EditTool, from: Point2<f64>, to: Point2<f64>) {
    editor.press(from, tool).unwrap();
    editor.drag_to(Point2::from((from.coords + to.coords) / 2.0));
    editor.drag_to(to);
    editor.release();
}

/// Places an obstacle of `kind` at `p` with a click.
fn place(editor: &mut SceneEditor, kind: ObstacleKind, p: Point2<f64>) {
    drag(editor, EditTool::Place(kind), p, p);
}

fn grip(editor: &SceneEditor, which: Grip) -> Point2<f64> {
    editor
        .grips()
        .into_iter()
        .find(|(g, _)| *g == which)
        .unwrap_or_else(|| panic!("no {which:?} grip in {:?}", editor.grips()))
        .1
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn assert_valid(editor: &SceneEditor) {
    if let Some(errors) = editor.errors() {
        panic!("the draft should check: {errors}");
    }
}

#[test]
fn dragging_an_obstacle_moves_it_by_the_pointer_travel_to_the_millimetre() {
    let mut editor = editor();
    drag(
        &mut editor,
        EditTool::Select,
        at(2.01, 2.77),
        at(2.3104, 2.8703),
    );
    assert_eq!(editor.selected(), Some(EditTarget::Obstacle(0)));
    assert_eq!(editor.draft().obstacles[0].position, (2.3, 2.866));
    assert_valid(&editor);
    assert_eq!(
        editor.scene().obstacles[0].outline.position_m,
        at(2.3, 2.866)
    );
    assert!(editor.is_dirty());
}

#[test]
fn a_press_on_the_floor_selects_nothing_and_changes_nothing() {
    let mut editor = editor();
    editor.select(Some(EditTarget::Obstacle(1)));
    let before = editor.draft().clone();
    drag(&mut editor, EditTool::Select, at(3.5, 0.5), at(3.9, 0.9));
    assert_eq!(editor.selected(), None);
    assert_eq!(editor.draft(), &before);
    assert!(!editor.is_dirty());
    assert!(!editor.undo(), "nothing to undo");
}

#[test]
fn each_kind_of_obstacle_is_placed_where_clicked_and_dragged_into_place() {
    let mut editor = editor();
    let spots = [
        (ObstacleKind::Circle, at(3.0, 1.0)),
        (ObstacleKind::Box, at(3.5, 3.5)),
        (ObstacleKind::Polygon, at(1.2, 0.8)),
        (ObstacleKind::Wall, at(2.5, 4.0)),
    ];
    for (kind, spot) in spots {
        // Press at `spot`, then drag 10 cm right: the new obstacle follows the pointer.
        drag(
            &mut editor,
            EditTool::Place(kind),
            spot,
            spot + nalgebra::Vector2::new(0.1, 0.0),
        );
        assert_valid(&editor);
    }
    let obstacles = &editor.draft().obstacles;
    assert_eq!(obstacles.len(), 6);
    // The room is 4.572 m: new obstacles are 3 % of it, 0.137 m.
    assert!(matches!(obstacles[2].shape, ShapeSpec::Circle { radius_m } if close(radius_m, 0.137)));
    assert!(
        matches!(obstacles[3].shape, ShapeSpec::Box { length_m, width_m } if close(length_m, 0.274) && close(width_m, 0.137))
    );
    assert!(matches!(&obstacles[4].shape, ShapeSpec::Polygon { vertices } if vertices.len() == 3));
    assert!(
        matches!(obstacles[5].shape, ShapeSpec::Wall { from, to } if from == (-0.274, 0.0) && to == (0.274, 0.0))
    );
    let positions: Vec<_> = obstacles[2..].iter().map(|o| o.position).collect();
    assert_eq!(positions, [(3.1, 1.0), (3.6, 3.5), (1.3, 0.8), (2.6, 4.0)]);
    assert_eq!(
        editor.scene().obstacles.len(),
        6,
        "the checked scene has them"
    );
}

#[test]
fn grips_resize_and_rotate_a_box() {
    let mut editor = editor();
    place(&mut editor, ObstacleKind::Box, at(3.5, 1.0));
    // The resize grip is the (+x, +y) corner: (3.5 + 0.137, 1.0 + 0.0685).
    let corner = grip(&editor, Grip::Resize);
    assert!(
        close(corner.x, 3.637) && close(corner.y, 1.0685),
        "{corner}"
    );
    drag(&mut editor, EditTool::Select, corner, at(3.9, 1.2));
    let ShapeSpec::Box { length_m, width_m } = editor.draft().obstacles[2].shape else {
        panic!("not a box");
    };
    assert!(
        close(length_m, 0.8) && close(width_m, 0.4),
        "{length_m} x {width_m}"
    );
    // The rotation grip sits above the box; drag it to the box's left: 90 deg.
    let handle = grip(&editor, Grip::Rotate);
    assert!(close(handle.x, 3.5) && handle.y > 1.2, "{handle}");
    drag(&mut editor, EditTool::Select, handle, at(3.0, 1.0));
    assert_eq!(editor.draft().obstacles[2].rotation_deg, 90.0);
    // Turned, the box's corner grip is where (0.4, 0.2) lands: (3.3, 1.4).
    let corner = grip(&editor, Grip::Resize);
    assert!(close(corner.x, 3.3) && close(corner.y, 1.4), "{corner}");
    assert_eq!(editor.selected(), Some(EditTarget::Obstacle(2)));
    assert_valid(&editor);
}

#[test]
fn grips_resize_a_circle_and_a_polygon_and_move_a_wall_end() {
    let mut editor = editor();
    // The post: its rim grip at (2.05, 2.766); drag it out to a radius of 0.2 m.
    editor.select(Some(EditTarget::Obstacle(0)));
    let rim = grip(&editor, Grip::Resize);
    assert!(close(rim.x, 2.05) && close(rim.y, 2.766), "{rim}");
    drag(&mut editor, EditTool::Select, rim, at(2.0, 2.966));
    assert!(
        matches!(editor.draft().obstacles[0].shape, ShapeSpec::Circle { radius_m } if close(radius_m, 0.2))
    );

    // A triangle of circumradius 0.164 m doubled by its farthest vertex.
    place(&mut editor, ObstacleKind::Polygon, at(3.5, 1.0));
    let vertex = grip(&editor, Grip::Resize);
    drag(
        &mut editor,
        EditTool::Select,
        vertex,
        at(3.5 + 2.0 * (vertex.x - 3.5), 1.0),
    );
    let ShapeSpec::Polygon { vertices } = &editor.draft().obstacles[2].shape else {
        panic!("not a polygon");
    };
    assert!(close(vertices[0].0, 0.328), "{vertices:?}");
    assert_valid(&editor);

    // A wall's `to` end dragged up turns and lengthens it.
    place(&mut editor, ObstacleKind::Wall, at(3.5, 3.5));
    let end = grip(&editor, Grip::WallEnd(true));
    assert!(close(end.x, 3.774) && close(end.y, 3.5), "{end}");
    drag(&mut editor, EditTool::Select, end, at(3.5, 4.0));
    assert!(
        matches!(editor.draft().obstacles[3].shape, ShapeSpec::Wall { from, to } if from == (-0.274, 0.0) && to == (0.0, 0.5))
    );
    assert_valid(&editor);
}

#[test]
fn keys_rotate_resize_and_delete_the_selected_obstacle() {
    let mut editor = editor();
    place(&mut editor, ObstacleKind::Box, at(3.5, 1.0));
    assert!(editor.rotate_selected(15.0));
    assert!(editor.rotate_selected(-30.0));
    assert_eq!(editor.draft().obstacles[2].rotation_deg, 345.0);
    assert!(editor.resize_selected(1.5));
    assert!(
        matches!(editor.draft().obstacles[2].shape, ShapeSpec::Box { length_m, width_m } if close(length_m, 0.411) && close(width_m, 0.206))
    );
    assert_eq!(editor.delete_selected(), Ok(true));
    assert_eq!(editor.draft().obstacles.len(), 2);
    assert_eq!(editor.selected(), None);
    assert_eq!(editor.delete_selected(), Ok(false), "nothing selected");
}

#[test]
fn an_obstacle_dropped_on_a_robot_is_reported_and_the_last_valid_scene_stays() {
    let mut editor = editor();
    let valid_revision = editor.revision();
    let dir = std::env::temp_dir().join(format!("clusterspace-editor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.ron");

    // Drag post_a straight onto robot 1.
    editor.press(at(2.0, 2.766), EditTool::Select).unwrap();
    editor.drag_to(at(0.6, 2.47));
    editor.release();
    let errors = editor
        .errors()
        .expect("a post on a robot is an error")
        .to_string();
    assert!(
        errors.contains("edited.ron:") && errors.contains("obstacles[0]"),
        "{errors}"
    );
    assert_eq!(
        editor.revision(),
        valid_revision,
        "the shown scene did not change"
    );
    assert_eq!(
        editor.scene().obstacles[0].outline.position_m,
        at(2.0, 2.766)
    );
    assert!(editor.save(&path).is_err());
    assert!(!path.exists(), "a draft with errors was written");

    // Dragged clear again, the draft checks and saves.
    drag(&mut editor, EditTool::Select, at(0.6, 2.47), at(1.6, 3.47));
    assert_valid(&editor);
    editor.save(&path).unwrap();
    assert!(!editor.is_dirty());
    assert_eq!(&load_scene(&path).unwrap().file, editor.draft());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn dragging_a_robot_sets_its_start_pose_and_its_grip_turns_its_heading() {
    let mut editor = editor();
    // Press inside robot 2's body, 5 cm off its centre.
    drag(
        &mut editor,
        EditTool::Select,
        at(0.65, 2.10185),
        at(0.95, 1.60185),
    );
    assert_eq!(editor.selected(), Some(EditTarget::Robot(1)));
    let pose = editor.draft().robots[1].pose;
    assert!(close(pose.x, 0.9) && close(pose.y, 1.602), "{pose:?}");
    // The heading grip is ahead of the robot; drag it straight up: 90 deg.
    let handle = grip(&editor, Grip::Rotate);
    assert!(handle.x > 0.9 + 0.15 && close(handle.y, 1.602), "{handle}");
    drag(&mut editor, EditTool::Select, handle, at(0.9, 2.0));
    assert_eq!(editor.draft().robots[1].pose.heading_deg, 90.0);
    assert!(editor.rotate_selected(-100.0));
    assert_eq!(editor.draft().robots[1].pose.heading_deg, -10.0);
    assert_valid(&editor);
    assert!(close(
        editor.scene().robots[1].heading_rad,
        (-10f64).to_radians()
    ));
    assert!(
        editor.delete_selected().is_err(),
        "robots cannot be deleted"
    );
}

#[test]
fn the_cluster_start_moves_turns_and_changes_its_separation_as_one() {
    let mut editor = editor();
    let (c, d, theta_c) = editor.cluster_start().unwrap();
    assert!(close(c.x, 0.6) && close(c.y, 2.286) && close(d, 0.18415) && close(theta_c, 0.0));
    // Drag the centroid (between the robots) 1 m right.
    drag(
        &mut editor,
        EditTool::Select,
        c,
        c + nalgebra::Vector2::new(1.0, 0.0),
    );
    assert_eq!(editor.selected(), Some(EditTarget::Cluster));
    let robots = &editor.draft().robots;
    assert!(close(robots[0].pose.x, 1.6) && close(robots[1].pose.x, 1.6));
    assert!(close(robots[0].pose.y, 2.47) && close(robots[1].pose.y, 2.102));

    // The separation grip, halfway to robot 1: drag it to 0.3 m right of the centroid:
    // theta_c = 90 deg (robot 1 to the right), d = 0.6 m; the robots turn with it.
    let handle = grip(&editor, Grip::Separation);
    drag(&mut editor, EditTool::Select, handle, at(1.9, 2.286));
    let (_, d, theta_c) = editor.cluster_start().unwrap();
    assert!(
        close(d, 0.6) && close(theta_c, 90.0),
        "d {d}, theta_c {theta_c}"
    );
    let robots = &editor.draft().robots;
    assert!(close(robots[0].pose.x, 2.2) && close(robots[0].pose.y, 2.286));
    assert!(close(robots[1].pose.x, 1.0) && close(robots[1].pose.y, 2.286));
    assert_eq!(
        robots[0].pose.heading_deg, -90.0,
        "turned clockwise with the cluster"
    );
    assert_valid(&editor);
    // The mission starts where the robots are.
    let ClusterReference::Mission(Mission::VelocityRegulation { start, .. }) =
        &editor.scene().clusters[0].reference
    else {
        panic!("a velocity mission");
    };
    assert!(close(start.xc(), 1.6) && close(start.yc(), 2.286));

    // Keys: a quarter turn counter-clockwise back to theta_c = 0, half the separation.
    assert!(editor.rotate_selected(90.0));
    assert!(editor.resize_selected(0.5));
    let (c, d, theta_c) = editor.cluster_start().unwrap();
    assert!(
        close(c.x, 1.6) && close(d, 0.3) && close(theta_c, 0.0),
        "{c} {d} {theta_c}"
    );
    assert_eq!(editor.draft().robots[0].pose.heading_deg, 0.0);
}

#[test]
fn waypoints_are_added_dragged_shaped_and_deleted() {
    let mut editor = editor();
    // The scene is a Velocity mission: the first waypoint turns it into a Waypoints one,
    // with the mission's shape (d 0.18415 m, theta_c 0) and speed (0.0254 m/s).
    drag(
        &mut editor,
        EditTool::AddWaypoint,
        at(3.0, 2.3),
        at(3.2, 2.3),
    );
    drag(
        &mut editor,
        EditTool::AddWaypoint,
        at(3.5, 3.5),
        at(3.5, 3.6),
    );
    let MissionSpec::Waypoints { waypoints } = &editor.draft().clusters[0].mission else {
        panic!("a waypoint mission now");
    };
    assert_eq!(waypoints.len(), 2);
    assert_eq!((waypoints[0].xc, waypoints[0].yc), (3.2, 2.3));
    assert_eq!((waypoints[1].xc, waypoints[1].yc), (3.5, 3.6));
    assert!(
        waypoints
            .iter()
            .all(|w| w.d_m == Some(0.18415) && w.speed_m_s == 0.0254)
    );
    assert_valid(&editor);

    // Drag the first; its separation grip sets d and theta_c.
    drag(&mut editor, EditTool::Select, at(3.2, 2.3), at(3.0, 2.0));
    assert_eq!(editor.selected(), Some(EditTarget::Waypoint(0)));
    let handle = grip(&editor, Grip::Separation);
    assert!(
        close(handle.x, 3.0) && close(handle.y, 2.0 + 0.5 * 0.18415),
        "{handle}"
    );
    drag(&mut editor, EditTool::Select, handle, at(2.9, 2.0));
    let w = editor.waypoints()[0];
    assert_eq!(
        (w.xc, w.yc, w.d_m, w.theta_c_deg),
        (3.0, 2.0, Some(0.2), -90.0)
    );
    assert!(editor.rotate_selected(-45.0), "clockwise: theta_c grows");
    assert!(editor.resize_selected(2.0));
    let w = editor.waypoints()[0];
    assert_eq!((w.theta_c_deg, w.d_m), (-45.0, Some(0.4)));
    assert_valid(&editor);
    let ClusterReference::Mission(Mission::Waypoints { waypoints, .. }) =
        &editor.scene().clusters[0].reference
    else {
        panic!("a waypoint mission");
    };
    assert!(
        close(waypoints[0].pose[2], 0.4)
            && close(waypoints[0].pose[3], -std::f64::consts::FRAC_PI_4)
    );

    assert_eq!(editor.delete_selected(), Ok(true));
    editor.select(Some(EditTarget::Waypoint(0)));
    assert!(editor.delete_selected().is_err(), "the last waypoint stays");
    assert_eq!(editor.waypoints().len(), 1);
}

#[test]
fn a_pilot_scene_has_no_waypoints_to_add() {
    let mut editor = editor();
    let mut file = editor.draft().clone();
    file.clusters[0].mission = MissionSpec::Pilot;
    let scene =
        clusterspace::scene::parse_scene(&clusterspace::scene::scene_to_ron(&file), "pilot")
            .unwrap();
    editor.replace(scene, "pilot.ron");
    let message = editor
        .press(at(3.0, 3.0), EditTool::AddWaypoint)
        .unwrap_err();
    assert!(message.contains("Pilot"), "{message}");
    assert!(!editor.is_dirty());
}

#[test]
fn picking_prefers_waypoints_then_the_cluster_then_robots_then_obstacles() {
    let mut editor = editor();
    // A waypoint on top of post_a's centre.
    drag(
        &mut editor,
        EditTool::AddWaypoint,
        at(2.0, 2.766),
        at(2.0, 2.766),
    );
    assert_eq!(editor.pick(at(2.0, 2.766)), Some(EditTarget::Waypoint(0)));
    assert_eq!(editor.pick(at(2.03, 2.766)), Some(EditTarget::Obstacle(0)));
    assert_eq!(editor.pick(at(0.6, 2.286)), Some(EditTarget::Cluster));
    assert_eq!(editor.pick(at(0.6, 2.40)), Some(EditTarget::Robot(0)));
    assert_eq!(editor.pick(at(0.6, 2.0)), Some(EditTarget::Robot(1)));
    assert_eq!(editor.pick(at(4.0, 4.0)), None);
}

#[test]
fn undo_steps_back_through_gestures_and_key_actions_in_order() {
    let mut editor = editor();
    let original = editor.draft().clone();
    drag(
        &mut editor,
        EditTool::Select,
        at(2.0, 2.766),
        at(2.2, 2.766),
    );
    let moved = editor.draft().clone();
    assert!(editor.rotate_selected(10.0));
    drag(
        &mut editor,
        EditTool::Place(ObstacleKind::Circle),
        at(3.5, 1.0),
        at(3.6, 1.0),
    );
    assert_eq!(editor.draft().obstacles.len(), 3);
    assert!(editor.undo());
    assert_eq!(
        editor.draft().obstacles.len(),
        2,
        "the placed circle and its drag are one step"
    );
    assert_eq!(editor.selected(), None, "the selected obstacle is gone");
    assert!(editor.undo());
    assert_eq!(editor.draft(), &moved);
    assert!(editor.undo());
    assert_eq!(editor.draft(), &original);
    assert!(!editor.undo());
    assert!(!editor.is_dirty());
}

#[test]
fn obstacles_added_in_the_editor_save_to_a_scene_that_replays_headless() {
    let dir = std::env::temp_dir().join(format!("clusterspace-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("authored.ron");
    let mut editor = editor();
    // A wall across the cluster's path, well ahead of it, and a box beside the path.
    place(&mut editor, ObstacleKind::Wall, at(1.1, 2.286));
    let end = grip(&editor, Grip::WallEnd(true));
    drag(&mut editor, EditTool::Select, end, at(1.1, 2.786));
    let from = grip(&editor, Grip::WallEnd(false));
    drag(&mut editor, EditTool::Select, from, at(1.1, 1.786));
    place(&mut editor, ObstacleKind::Box, at(3.0, 0.8));
    assert_valid(&editor);
    editor.save(&path).unwrap();

    let loaded = load_scene(&path).unwrap();
    assert_eq!(&loaded.file, editor.draft(), "saved and loaded unchanged");
    let mut short = loaded.clone();
    short.file.duration_s = 40.0;
    let outcome = run_scene(&short, |_| {});
    // The cluster drives into the 1 m wall and stops in front of it (a potential-field
    // deadlock): it never reaches the wall at x = 1.1 m and never collides.
    let report = &outcome.report;
    assert_eq!(report.collisions, 0, "{report:?}");
    let x = report.cluster.final_centroid[0];
    assert!(x > 0.6 && x < 1.1 - 0.15, "final centroid x {x}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_new_seed_is_an_undoable_edit_of_the_scene() {
    let mut editor = editor();
    let revision = editor.revision();
    assert!(editor.set_seed(42));
    assert_eq!(editor.scene().file.seed, 42);
    assert!(
        editor.revision() > revision,
        "the viewer respawns with the new seed"
    );
    assert!(!editor.set_seed(42), "the same seed changes nothing");
    assert!(editor.undo());
    assert_eq!(editor.scene().file.seed, 7);
}

#[test]
fn typed_values_are_checked_and_undoable_like_gestures() {
    let mut editor = editor();
    assert!(editor.edit_draft(|file| file.obstacles[1].position.1 = 1.5));
    assert_valid(&editor);
    assert_eq!(
        editor.scene().obstacles[1].outline.position_m,
        at(2.15, 1.5)
    );
    // A radius below zero: reported at its field, the shown scene unchanged.
    assert!(editor.edit_draft(|file| {
        file.obstacles[1].shape = ShapeSpec::Circle { radius_m: -0.1 };
    }));
    let errors = editor.errors().expect("a negative radius").to_string();
    assert!(errors.contains("obstacles[1].shape.radius_m"), "{errors}");
    assert!(
        matches!(editor.scene().obstacles[1].outline.shape, clusterspace::math::Shape::Circle { radius_m } if radius_m == 0.05)
    );
    assert!(editor.undo());
    assert_valid(&editor);
    assert!(editor.undo());
    assert!(!editor.is_dirty());
}
