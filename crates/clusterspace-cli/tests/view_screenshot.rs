//! Tests that the viewer draws the default scene: it opens a real window under Xvfb with
//! Mesa's software Vulkan (`xvfb` and `mesa-vulkan-drivers`, which `.ci/run` installs),
//! saves a screenshot, and the background, both robots and the obstacles appear in their
//! colours where the camera puts them; a replay opened at a moment of a record shows the
//! recorded robots there. And without a display the program says so.
#![cfg(feature = "render")]

#[path = "../../../tests/common/mod.rs"]
mod common;
mod support;

use std::path::Path;
use std::process::Command;

use support::{pixels_of, read_rgba};

/// Runs the viewer with `args` under a 1280 x 800 Xvfb display until it has saved its
/// `--screenshot` to `shot`.
fn screenshot(args: &[&str], shot: &Path) {
    let out = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_clusterspace"))
        .args(args)
        .arg("--screenshot")
        .arg(shot)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the viewer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Where world (x, y), m, lands in the 1280 x 800 px window: the camera fits the 4.572 m
/// IV.B workspace into the 950 x 800 px beside the panel with 8 % margin, so
/// px = 475 + (x - 2.286) / s, py = 400 - (y - 2.286) / s.
fn to_px(x: f64, y: f64) -> (f64, f64) {
    let free = 1280.0 - f64::from(clusterspace_cli::render::PANEL_WIDTH_PX);
    let s = (4.572 / 800.0f64).max(4.572 / free) * 1.08;
    (free / 2.0 + (x - 2.286) / s, 400.0 - (y - 2.286) / s)
}

#[test]
fn the_default_scene_renders_background_robots_and_obstacles_in_place() {
    let xvfb = Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .unwrap();
    assert!(
        xvfb.status.success(),
        "xvfb-run not found: install xvfb and mesa-vulkan-drivers (.ci/run does) to run this test"
    );
    let dir = std::env::temp_dir().join(format!("clusterspace-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shot = dir.join("view.png");
    screenshot(&["view", "--frames", "200"], &shot);

    let (rgba, width, height) = read_rgba(&shot);
    assert_eq!((width, height), (1280, 800), "window size");
    let free = width - clusterspace_cli::render::PANEL_WIDTH_PX as usize;

    let (background, ..) = pixels_of(&rgba, width, clusterspace_cli::render::BACKGROUND, 6, free);
    assert!(
        background > 20_000,
        "the background colour covers only {background} px: a blank or wrong frame"
    );
    let robots = [
        (
            clusterspace_cli::render::ROBOT_1_COLOR,
            2.67015,
            "robot 1 (blue)",
        ),
        (
            clusterspace_cli::render::ROBOT_2_COLOR,
            2.30185,
            "robot 2 (red)",
        ),
    ];
    for (color, y, name) in robots {
        let (n, cx, cy) = pixels_of(&rgba, width, color, 20, free);
        // A 0.15 m disc is about 24 px across: over 300 px of it must show.
        assert!(n > 300, "{name}: only {n} px of its colour");
        // It starts at x = 0.6 m and moves at 1 in/s, the simulation in step with the
        // wall clock: after 200 frames (20 to 35 s of software rendering, depending on the
        // machine) it is past its start and short of the posts at x = 2 m.
        let (px0, py0) = to_px(0.6, y);
        let (px1, _) = to_px(1.8, y);
        assert!(
            cx > px0 - 15.0 && cx < px1,
            "{name} at x = {cx} px, expected {px0} to {px1}"
        );
        assert!(
            (cy - py0).abs() < 20.0,
            "{name} at y = {cy} px, expected about {py0}"
        );
    }
    let (n, cx, cy) = pixels_of(
        &rgba,
        width,
        clusterspace_cli::render::OBSTACLE_COLOR,
        20,
        free,
    );
    assert!(n > 150, "only {n} px of the obstacles' colour");
    let (ax, ay) = to_px(2.0, 2.786);
    let (bx, by) = to_px(2.0, 1.786);
    let (mx, my) = ((ax + bx) / 2.0, (ay + by) / 2.0);
    assert!(
        (cx - mx).abs() < 15.0 && (cy - my).abs() < 15.0,
        "the two posts' colour centres at ({cx}, {cy}) px, expected about ({mx}, {my})"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_replay_opened_at_a_moment_shows_the_robots_where_the_recording_has_them() {
    let dir = std::env::temp_dir().join(format!("clusterspace-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("iv_b.mcap");
    // 60 s of the default scene, recorded with its state.
    let run = support::record_with_state(&common::default_scene_for(60.0), &record, 30.0, 1.0);
    let at_s = 50.3;
    let robot_1 = run.poses_at(at_s).unwrap().robots[0];
    assert!(
        robot_1[0] > 1.6,
        "robot 1 has moved on from x = 0.6 m: {robot_1:?}"
    );

    let shot = dir.join("replay.png");
    let record = record.to_str().unwrap();
    let at = at_s.to_string();
    screenshot(
        &["view", "--replay", record, "--at", &at, "--frames", "60"],
        &shot,
    );
    let (rgba, width, _) = read_rgba(&shot);
    let free = width - clusterspace_cli::render::PANEL_WIDTH_PX as usize;
    let (px, py) = to_px(robot_1[0], robot_1[1]);
    let (n, cx, cy) = pixels_of(
        &rgba,
        width,
        clusterspace_cli::render::ROBOT_1_COLOR,
        20,
        free,
    );
    assert!(n > 200, "robot 1: only {n} px of its colour");
    // Paused where the recording had it, under its ghost: within a few pixels (1 px is
    // about 5 mm).
    assert!(
        (cx - px).abs() < 5.0 && (cy - py).abs() < 5.0,
        "robot 1 drawn at ({cx}, {cy}) px, recorded at ({px}, {py}) px"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn without_a_display_the_main_command_says_so_and_plays_the_default_headless() {
    let out = Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    assert!(stdout.contains("no display"), "{stdout}");
    assert!(
        stdout.contains("paper_iv_b_rotational") && stdout.contains("pass max_collisions"),
        "the default scene's headless summary: {stdout}"
    );

    let out = Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .arg("view")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(4), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no display") && stderr.contains("clusterspace run"),
        "{stderr}"
    );
}

#[test]
fn view_live_serves_the_windows_run_to_a_client() {
    use std::io::{BufRead, BufReader};
    use tungstenite::client::IntoClientRequest;

    let shot = std::env::temp_dir().join(format!("clusterspace-live-{}.png", std::process::id()));
    let mut viewer = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_clusterspace"))
        .args([
            "view",
            "--live",
            "127.0.0.1:0",
            "--frames",
            "600",
            "--screenshot",
        ])
        .arg(&shot)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = BufReader::new(viewer.stdout.take().unwrap());
    let address = stdout
        .lines()
        .map_while(Result::ok)
        .find_map(|line| line.trim().strip_prefix("live: ws://").map(str::to_owned))
        .expect("the viewer prints where it serves");
    let address = address.split_whitespace().next().unwrap().to_owned();
    let mut request = format!("ws://{address}").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut client, _) = tungstenite::connect(request).expect("the viewer's server accepts");
    let mut robots_channel = None;
    let mut robots = None;
    while robots.is_none() {
        match client.read().expect("messages while the window runs") {
            tungstenite::Message::Text(text) => {
                let json: serde_json::Value = serde_json::from_str(&text).unwrap();
                if json["op"] == "serverInfo" {
                    assert_eq!(json["capabilities"], serde_json::json!([]), "read-only");
                }
                if json["op"] != "advertise" {
                    continue;
                }
                if let Some(channel) = json["channels"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|c| c["topic"] == "/robots")
                {
                    robots_channel = Some(channel["id"].clone());
                    let subscribe = serde_json::json!({
                        "op": "subscribe",
                        "subscriptions": [{"id": 1, "channelId": channel["id"]}],
                    });
                    client
                        .send(tungstenite::Message::text(subscribe.to_string()))
                        .unwrap();
                }
            }
            tungstenite::Message::Binary(frame) if robots_channel.is_some() => {
                use prost::Message as _;
                let poses = foxglove::messages::PosesInFrame::decode(&frame[13..]).unwrap();
                robots = Some(poses);
            }
            _ => {}
        }
    }
    let poses = robots.unwrap();
    assert_eq!(poses.poses.len(), 2, "the default scene's two robots");
    assert!(viewer.wait().unwrap().success());
    std::fs::remove_file(&shot).ok();
}
