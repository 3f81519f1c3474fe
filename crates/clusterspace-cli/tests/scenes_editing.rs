//! Tests for the scene model the interactive editor uses: save/load round trips, edits
//! that `run` and `check` accept, and hot reload that reports errors instead of failing.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::PathBuf;

use clusterspace::scene::{
    PoseSpec, Scene, ShapeSpec, load_scene, parse_scene, save_scene, scene_to_ron,
};
use clusterspace_cli::editor::{
    SceneChange, SceneWatcher, add_obstacle, delete_obstacle, move_obstacle, obstacle_at,
    resize_obstacle, rotate_obstacle, set_robot_pose,
};
use nalgebra::Point2;

fn scenes_dir() -> PathBuf {
    common::root().join("scenes")
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("clusterspace-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn every_shipped_scene_survives_a_save_and_load_unchanged() {
    for entry in std::fs::read_dir(scenes_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "ron") {
            continue;
        }
        let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
        let text = scene_to_ron(&scene.file);
        let again = parse_scene(&text, "round trip").unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(
            again.file,
            scene.file,
            "{} changed in a round trip",
            path.display()
        );
        assert_eq!(
            again,
            Scene {
                origin: again.origin.clone(),
                ..scene
            },
            "{}",
            path.display()
        );
    }
}

#[test]
fn an_edited_scene_saves_to_a_file_that_check_and_run_accept() {
    let dir = temp_dir("edit");
    let mut scene = load_scene(scenes_dir().join("paper_iv_b_translational.ron")).unwrap();
    let file = &mut scene.file;
    let post = add_obstacle(file, ShapeSpec::Circle { radius_m: 0.08 }, (3.2, 2.9));
    let wall = add_obstacle(
        file,
        ShapeSpec::Wall {
            from: (-0.5, 0.0),
            to: (0.5, 0.0),
        },
        (3.5, 1.0),
    );
    let board = add_obstacle(
        file,
        ShapeSpec::Box {
            length_m: 0.4,
            width_m: 0.1,
        },
        (1.0, 1.0),
    );
    move_obstacle(file, post, (0.1, -0.1));
    rotate_obstacle(file, board, 30.0);
    resize_obstacle(file, wall, 2.0);
    delete_obstacle(file, 0);
    assert!(set_robot_pose(
        file,
        "omni1",
        PoseSpec {
            x: 0.7,
            y: 2.67015,
            heading_deg: 5.0
        }
    ));
    assert!(!set_robot_pose(
        file,
        "nobody",
        PoseSpec {
            x: 0.0,
            y: 0.0,
            heading_deg: 0.0
        }
    ));
    file.duration_s = 3.0;
    let path = dir.join("edited.ron");
    let saved = save_scene(&scene.file, &path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        saved.obstacles.len(),
        4,
        "2 in the scene + 3 added - 1 deleted"
    );
    let loaded = load_scene(&path).unwrap();
    assert_eq!(loaded.file, scene.file);
    let moved = loaded.file.obstacles[post - 1].position;
    assert!(
        (moved.0 - 3.3).abs() < 1e-12 && (moved.1 - 2.8).abs() < 1e-12,
        "{moved:?}"
    );
    assert_eq!(loaded.file.obstacles[board - 1].rotation_deg, 30.0);
    assert!(matches!(
        loaded.file.obstacles[wall - 1].shape,
        ShapeSpec::Wall {
            from: (-1.0, 0.0),
            to: (1.0, 0.0)
        }
    ));
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    for args in [vec!["check"], vec!["run"]] {
        let out = std::process::Command::new(bin)
            .args(&args)
            .arg(&path)
            .output()
            .unwrap();
        assert!(out.status.success(), "{args:?}: {out:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_edit_that_breaks_the_scene_is_not_saved() {
    let dir = temp_dir("bad-edit");
    let mut scene = load_scene(scenes_dir().join("paper_iv_b_rotational.ron")).unwrap();
    // A post dropped on robot 1.
    add_obstacle(
        &mut scene.file,
        ShapeSpec::Circle { radius_m: 0.1 },
        (0.6, 2.47),
    );
    let path = dir.join("bad.ron");
    let errors = save_scene(&scene.file, &path).unwrap_err();
    assert!(
        errors.to_string().contains("starts inside obstacles[2]"),
        "{errors}"
    );
    assert!(!path.exists(), "a scene with errors was written");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn picking_finds_the_obstacle_under_the_pointer() {
    let scene = load_scene(scenes_dir().join("paper_iv_a_diffdrive.ron")).unwrap();
    // The cardboard is a 2 cm box at (25, 26.7) turned 90 deg.
    assert_eq!(obstacle_at(&scene, Point2::new(25.0, 26.0), 0.0), Some(0));
    assert_eq!(obstacle_at(&scene, Point2::new(25.05, 26.0), 0.0), None);
    assert_eq!(obstacle_at(&scene, Point2::new(25.05, 26.0), 0.1), Some(0));
}

#[test]
fn hot_reload_picks_up_changes_and_reports_errors_without_losing_the_scene() {
    let dir = temp_dir("watch");
    let path = dir.join("watched.ron");
    let good = std::fs::read_to_string(scenes_dir().join("paper_iv_b_rotational.ron")).unwrap();
    std::fs::write(&path, &good).unwrap();
    let mut watcher = SceneWatcher::new(&path);
    assert!(watcher.poll().is_none(), "nothing changed yet");

    // Modification times can be coarse: make each write visibly newer.
    let touch = |text: &str, step: u64| {
        std::fs::write(&path, text).unwrap();
        let later = std::time::SystemTime::now() + std::time::Duration::from_secs(step);
        std::fs::File::options()
            .write(true)
            .open(&path)
            .unwrap()
            .set_modified(later)
            .unwrap();
    };
    touch(&good.replace("duration_s: 140.0", "duration_s: 30.0"), 1);
    match watcher.poll() {
        Some(SceneChange::Reloaded(scene)) => assert_eq!(scene.file.duration_s, 30.0),
        other => panic!("expected a reload, got {other:?}"),
    }
    touch(&good.replace("duration_s: 140.0", "duraton_s: 30.0"), 2);
    match watcher.poll() {
        Some(SceneChange::Failed(errors)) => {
            let text = errors.to_string();
            assert!(
                text.contains("watched.ron:") && text.contains("duraton_s"),
                "{text}"
            );
        }
        other => panic!("expected the parse error, got {other:?}"),
    }
    assert!(
        watcher.poll().is_none(),
        "an unchanged bad file is reported once"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
