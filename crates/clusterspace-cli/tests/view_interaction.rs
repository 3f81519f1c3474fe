//! Tests that the window answers a user's mouse and keys: under Xvfb with Mesa's software
//! Vulkan, `xdotool` (installed by `.ci/run`) drags a post, places a box and saves with
//! `Ctrl+S`; pilots the cluster with the keyboard; opens another scene; and branches a
//! replay with a stronger repulsion; the last three checked on an `F12` screenshot.
//! The pixel positions follow from the camera's fit of the 4.572 m IV.B room into the
//! 950 x 800 px beside the panel (see `view_screenshot.rs`).
#![cfg(feature = "render")]

#[path = "../../../tests/common/mod.rs"]
mod common;
mod support;

use std::path::{Path, PathBuf};

use std::process::Command;
use support::{pixels_matching, pixels_of, read_rgba};

/// Metres per pixel of the default camera on the IV.B room, and world to pixel.
fn camera() -> (f64, impl Fn(f64, f64) -> (f64, f64)) {
    let free = 1280.0 - f64::from(clusterspace_cli::render::PANEL_WIDTH_PX);
    let s = (4.572 / 800.0f64).max(4.572 / free) * 1.08;
    (s, move |x: f64, y: f64| {
        (free / 2.0 + (x - 2.286) / s, 400.0 - (y - 2.286) / s)
    })
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("clusterspace-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn require(tool: &str) {
    let found = Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .output()
        .unwrap();
    assert!(
        found.status.success(),
        "{tool} not found: install xvfb, xdotool and mesa-vulkan-drivers (.ci/run does)"
    );
}

/// One window at a time: two software-rendered viewers on two cores starve each other.
static ONE_WINDOW: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `script` under a fresh Xvfb display with `$BIN` the clusterspace binary, in `dir`.
fn under_xvfb(dir: &Path, script: &str) -> std::process::Output {
    let _one = ONE_WINDOW.lock().unwrap_or_else(|e| e.into_inner());
    require("xvfb-run");
    require("xdotool");
    Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24", "sh", "-euc", script])
        .env("BIN", env!("CARGO_BIN_EXE_clusterspace"))
        .current_dir(dir)
        .output()
        .unwrap()
}

/// Opens the viewer on `args`, waits for its window and focuses it (there is no window
/// manager), gives it time to draw, and runs `actions`; then waits for `done` to hold (a
/// shell test, at most 60 s) and closes the viewer.
fn session(args: &str, actions: &str, done: &str) -> String {
    format!(
        r#"
"$BIN" view {args} > viewer.log 2>&1 &
viewer=$!
win=$(xdotool search --sync --name clusterspace | head -n 1)
xdotool windowfocus --sync "$win"
sleep 4
{actions}
for i in $(seq 120); do if {done}; then break; fi; sleep 0.5; done
kill $viewer || true
"#
    )
}

#[test]
fn mouse_edits_in_the_window_are_saved_to_a_scene_that_checks() {
    let dir = temp_dir("view-edit");
    let scene = dir.join("scene.ron");
    std::fs::copy(
        common::root().join("scenes/paper_iv_b_rotational.ron"),
        &scene,
    )
    .unwrap();
    let (s, to_px) = camera();
    let (ax, ay) = to_px(2.0, 2.786);
    let (ax, ay) = (ax.round() as i64, ay.round() as i64);
    let (bx, by) = (700, 600);
    // Drag post_a in steps; key 3 takes the box tool; a click places one; Ctrl+S saves.
    // Pauses let the window see each event in its own frame, as a person's hand would.
    let actions = format!(
        "xdotool mousemove {ax} {ay}; sleep 0.5; xdotool mousedown 1; sleep 0.3
         for k in 1 2 3 4 5 6 7 8; do
           xdotool mousemove $(({ax} + k * 20)) $(({ay} - k * 15)); sleep 0.1
         done
         sleep 0.3; xdotool mouseup 1; sleep 0.5
         xdotool key 3; sleep 0.5
         xdotool mousemove {bx} {by}; sleep 0.5; xdotool click 1; sleep 0.5
         xdotool keydown ctrl; sleep 0.3; xdotool key s; sleep 0.3; xdotool keyup ctrl"
    );
    let out = under_xvfb(
        &dir,
        &session("scene.ron --edit", &actions, "grep -q Box scene.ron"),
    );
    assert!(out.status.success(), "{out:?}");

    let saved = clusterspace::scene::load_scene(&scene).unwrap_or_else(|e| panic!("{e}"));
    let log = std::fs::read_to_string(dir.join("viewer.log")).unwrap_or_default();
    assert_eq!(saved.obstacles.len(), 3, "the box was not saved\n{log}");
    let post = saved.obstacles[0].outline.position_m;
    let expected = (2.0 + 160.0 * s, 2.786 + 120.0 * s);
    assert!(
        (post.x - expected.0).abs() < 0.01 && (post.y - expected.1).abs() < 0.01,
        "post_a saved at {post}, expected about {expected:?}"
    );
    let board = saved.obstacles[2].outline.position_m;
    let (bx_m, by_m) = (
        2.286 + (700.0 - to_px(2.286, 2.286).0) * s,
        2.286 - 200.0 * s,
    );
    assert!(
        (board.x - bx_m).abs() < 0.01 && (board.y - by_m).abs() < 0.01,
        "box at {board}, expected about ({bx_m}, {by_m})"
    );
    assert_eq!(
        saved.robots,
        load_default_robots(),
        "the robots did not move"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn load_default_robots() -> Vec<clusterspace::scene::SceneRobot> {
    clusterspace::scene::parse_scene(clusterspace::scene::DEFAULT_SCENE, "default")
        .unwrap()
        .robots
}

/// Opens the default scene, runs `actions` (which end with `F12`), and returns the
/// screenshot F12 saved in `dir`, decoded to RGBA, with its width.
fn f12_screenshot(dir: &Path, actions: &str) -> (Vec<u8>, usize) {
    f12_screenshot_of(dir, "", actions)
}

/// [`f12_screenshot`] of the viewer opened with `args`.
fn f12_screenshot_of(dir: &Path, args: &str, actions: &str) -> (Vec<u8>, usize) {
    let saved = "ls clusterspace-*.png > /dev/null 2>&1 && sleep 1";
    let out = under_xvfb(dir, &session(args, actions, saved));
    assert!(out.status.success(), "{out:?}");
    let shot = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|e| e == "png"))
        .expect("F12 saved no screenshot");
    let (image, width, _) = read_rgba(&shot);
    (image, width)
}

/// Mean pixel position of `color` (within 20 per channel) left of the panel.
fn centre_of(image: &[u8], width: usize, color: bevy::prelude::Color) -> Option<(f64, f64)> {
    let free = width - clusterspace_cli::render::PANEL_WIDTH_PX as usize;
    let (n, x, y) = pixels_of(image, width, color, 20, free);
    (n > 200).then_some((x, y))
}

#[test]
fn the_keyboard_pilots_the_cluster_in_the_window() {
    let dir = temp_dir("view-pilot");
    // P takes the stick; W (up) and X (grow) held together for 4 s; F12 saves a shot.
    let actions = "xdotool key p; sleep 0.3
         xdotool keydown w keydown x; sleep 4; xdotool keyup w keyup x; sleep 0.3
         xdotool key F12";
    let (image, width) = f12_screenshot(&dir, actions);
    let blue = centre_of(&image, width, clusterspace_cli::render::ROBOT_1_COLOR).expect("robot 1");
    let red = centre_of(&image, width, clusterspace_cli::render::ROBOT_2_COLOR).expect("robot 2");
    let (_, to_px) = camera();
    let (_, start_y) = to_px(0.6, 2.486);
    let (_, y1) = to_px(0.6, 2.67015);
    let (_, y2) = to_px(0.6, 2.30185);
    let centroid_y = (blue.1 + red.1) / 2.0;
    // Up is -y in pixels: the pilot's W moved the centroid up, X spread the pair.
    assert!(
        centroid_y < start_y - 30.0,
        "centroid at y = {centroid_y} px, started at {start_y}"
    );
    let separation = (red.1 - blue.1).hypot(red.0 - blue.0);
    assert!(
        separation > (y2 - y1) + 10.0,
        "robots {separation} px apart, started {} px apart",
        y2 - y1
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The bounding box (x0, y0, x1, y1) of `color`'s pixels (within 3 per channel) left of
/// the panel.
fn extent_of(
    image: &[u8],
    width: usize,
    color: bevy::prelude::Color,
) -> (usize, usize, usize, usize) {
    let free = width - clusterspace_cli::render::PANEL_WIDTH_PX as usize;
    pixels_matching(image, width, color, 3, free).fold(
        (usize::MAX, usize::MAX, 0, 0),
        |(x0, y0, x1, y1), (x, y)| (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
    )
}

#[test]
fn opening_another_scene_fits_the_camera_to_its_world() {
    let dir = temp_dir("view-open");
    let scene = common::root().join("scenes/paper_iv_a_diffdrive.ron");
    // Type the IV.A scene's path into the panel's Open field, press Open, then F12.
    let actions = format!(
        "xdotool mousemove 1140 68; sleep 0.4; xdotool click 1; sleep 0.4
         xdotool type --delay 40 '{}'; sleep 0.5
         xdotool mousemove 1252 68; sleep 0.4; xdotool click 1; sleep 2
         xdotool mousemove 400 400; sleep 0.4; xdotool click 1; sleep 0.5
         xdotool key F12",
        scene.display()
    );
    let (image, width) = f12_screenshot(&dir, &actions);
    // The IV.A field is 60 m x 40 m: fitted to the 950 px beside the panel with 8 %
    // margin, 880 px x 587 px (the IV.B room was a 741 px square).
    let (x0, y0, x1, y1) = extent_of(&image, width, clusterspace_cli::render::FLOOR_COLOR);
    let (w, h) = ((x1 - x0) as f64, (y1 - y0) as f64);
    assert!(
        (w - 880.0).abs() < 12.0 && (h - 587.0).abs() < 12.0,
        "the floor spans {w} x {h} px"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_replay_branched_with_a_stronger_repulsion_leaves_the_recordings_ghost() {
    let dir = temp_dir("view-branch");
    // 80 s of the default scene, recorded with its state: the pair comes up to the posts
    // at 1 inch a second, robot 1 moving on in +x from 45 s to the end.
    let record = dir.join("iv_b.mcap");
    let run = support::record_with_state(&common::default_scene_for(80.0), &record, 30.0, 1.0);
    let recorded_x: Vec<f64> = run
        .poses
        .iter()
        .filter(|p| p.time_ns >= 45_000_000_000)
        .map(|p| p.robots[0][0])
        .collect();
    assert!(
        recorded_x.windows(2).all(|w| w[1] >= w[0] - 1e-4),
        "robot 1 moves on in +x"
    );

    // Opened paused at 45 s: drag the panel's K slider to its top (0.5), press "Branch
    // here", play 12 s, F12.
    let actions = "sleep 3; xdotool mousemove 1035 482; sleep 0.3; xdotool mousedown 1; sleep 0.2
         for x in 1045 1055 1065 1075; do xdotool mousemove $x 482; sleep 0.2; done
         xdotool mouseup 1; sleep 0.5
         xdotool mousemove 996 107; sleep 0.4; xdotool click 1; sleep 0.5
         xdotool mousemove 400 600; sleep 0.3; xdotool click 1; sleep 0.3
         xdotool key space; sleep 12
         xdotool key F12";
    let args = format!("--replay '{}' --at 45", record.display());
    let (image, width) = f12_screenshot_of(&dir, &args, actions);
    let blue = centre_of(&image, width, clusterspace_cli::render::ROBOT_1_COLOR).expect("robot 1");
    let (_, to_px) = camera();
    let (px_45, _) = to_px(recorded_x[0], 2.6);
    // A hundred and fifty times the recording's K pushes the pair back from the posts,
    // where the recording (its ghost) went on toward them.
    assert!(
        blue.0 < px_45 - 25.0,
        "robot 1 at x = {} px; the recording had it at {px_45} px at 45 s and on from there",
        blue.0
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
