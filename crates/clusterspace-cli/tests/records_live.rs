//! Tests for the live view (`run --live`): a WebSocket client on loopback is offered the
//! record's channels with their schemas and no capability to act, and the poses it is sent
//! are the run's, with the record's stamps; the options refuse what they cannot serve.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::net::{SocketAddr, TcpStream};
use std::process::Command;
use std::time::{Duration, Instant};

use clusterspace::runner::HeadlessSim;
use clusterspace::scene::parse_scene;
use clusterspace::sim::heading_rad;
use clusterspace_cli::record::{
    RealTimePace, Recording, exposed_address_warning, install_real_time_pace, install_recording,
};
use foxglove::messages::{PosesInFrame, SceneUpdate};
use prost::Message as _;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

/// A client connected to `address` with the Foxglove SDK's subprotocol.
fn connect(address: SocketAddr) -> Client {
    let mut request = format!("ws://{address}").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (client, _) = tungstenite::connect(request).expect("the server accepts a client");
    if let MaybeTlsStream::Plain(stream) = client.get_ref() {
        stream
            .set_read_timeout(Some(Duration::from_secs(20)))
            .unwrap();
    }
    client
}

/// The next text message as JSON.
fn next_json(client: &mut Client) -> serde_json::Value {
    loop {
        match client.read().expect("a message before the timeout") {
            Message::Text(text) => return serde_json::from_str(&text).unwrap(),
            Message::Binary(_) => panic!("a binary message before any subscription"),
            _ => {}
        }
    }
}

/// Sets how long a read waits.
fn set_read_timeout(client: &Client, timeout: Duration) {
    if let MaybeTlsStream::Plain(stream) = client.get_ref() {
        stream.set_read_timeout(Some(timeout)).unwrap();
    }
}

/// Hands every binary message already come to `take`, until a read would wait: how many.
fn take_waiting(client: &mut Client, take: &mut impl FnMut(&[u8])) -> usize {
    let mut taken = 0;
    loop {
        match client.read() {
            Ok(Message::Binary(frame)) => {
                take(&frame);
                taken += 1;
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return taken;
            }
            Err(e) => panic!("the connection failed: {e}"),
        }
    }
}

/// A message data frame: subscription id, log time in ns, payload.
fn message_data(frame: &[u8]) -> (u32, u64, Vec<u8>) {
    assert_eq!(frame[0], 1, "opcode 1: message data");
    let id = u32::from_le_bytes(frame[1..5].try_into().unwrap());
    let time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
    (id, time, frame[13..].to_vec())
}

#[test]
fn a_live_client_sees_the_records_channels_and_the_runs_poses() {
    let scene = parse_scene(common::SMALL_SCENE, "small.ron").unwrap();
    let path = std::env::temp_dir().join(format!("clusterspace-live-{}.mcap", std::process::id()));
    // A sample a tick, so that the last message is the last tick's.
    let rate_hz = scene.file.physics_rate_hz;
    let recording = Recording::create(&path, rate_hz)
        .unwrap()
        .serve("127.0.0.1:0")
        .unwrap()
        .with_scene(&scene, 1.0)
        .unwrap();
    let address = recording.live_address().unwrap();
    assert_ne!(address.port(), 0, "port 0 picks a free port");
    let mut sim = HeadlessSim::from_scene(&scene);
    install_recording(sim.app_mut(), recording);
    sim.run_for(0.1);

    let mut client = connect(address);
    let info = next_json(&mut client);
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "clusterspace");
    assert_eq!(
        info["capabilities"],
        serde_json::json!([]),
        "read-only: no publishing, services, parameters or playback control"
    );
    let mut channels: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    while channels.len() < 10 {
        let message = next_json(&mut client);
        if message["op"] == "advertise" {
            for channel in message["channels"].as_array().unwrap() {
                channels.insert(channel["topic"].as_str().unwrap().into(), channel.clone());
            }
        }
    }
    let topics: BTreeSet<&str> = channels.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        BTreeSet::from([
            "/tf",
            "/robots",
            "/odometry",
            "/estimate",
            "/obstacles",
            "/avoidance",
            "/sonar",
            "/plan",
            "/cluster/cluster",
            "/clusterspace/scene",
        ]),
        "the record's topics but its state keyframes"
    );
    for (topic, schema, encoding) in [
        ("/tf", "foxglove.FrameTransforms", "protobuf"),
        ("/robots", "foxglove.PosesInFrame", "protobuf"),
        ("/obstacles", "foxglove.SceneUpdate", "protobuf"),
        ("/cluster/cluster", "clusterspace.ClusterState", "json"),
    ] {
        let channel = &channels[topic];
        assert_eq!(channel["schemaName"], schema, "{topic}");
        assert_eq!(channel["encoding"], encoding, "{topic}");
        assert!(
            !channel["schema"].as_str().unwrap().is_empty(),
            "{topic} carries its schema"
        );
    }
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            {"id": 1, "channelId": channels["/robots"]["id"]},
            {"id": 2, "channelId": channels["/obstacles"]["id"]},
        ],
    });
    client.send(Message::text(subscribe.to_string())).unwrap();
    let mut poses_seen: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let mut obstacles_seen = 0;
    let mut take = |frame: &[u8]| {
        let (id, time, payload) = message_data(frame);
        match id {
            1 => {
                poses_seen.insert(time, payload);
            }
            2 => {
                let update = SceneUpdate::decode(payload.as_slice()).unwrap();
                assert_eq!(update.entities.len(), 1, "the scene's one obstacle");
                obstacles_seen += 1;
            }
            _ => panic!("subscription {id} was never made"),
        }
    };
    // Tick until the subscription shows (the server takes it on its own thread), reading
    // what has come after each step.
    set_read_timeout(&client, Duration::from_millis(20));
    let subscribed = Instant::now();
    while take_waiting(&mut client, &mut take) == 0 {
        assert!(
            subscribed.elapsed() < Duration::from_secs(20),
            "no poses after subscribing"
        );
        sim.run_for(0.05);
    }
    // Then a simulated second more, the last tick's poses compared with the world's.
    sim.run_for(1.0);
    let end_ns = sim
        .world()
        .resource::<bevy::prelude::Time>()
        .elapsed()
        .as_nanos() as u64;
    let truth: Vec<(f64, f64, f64)> = sim
        .scene_entities()
        .unwrap()
        .robots
        .clone()
        .iter()
        .map(|robot| {
            let t = sim.world().get::<bevy::prelude::Transform>(*robot).unwrap();
            (
                f64::from(t.translation.x),
                f64::from(t.translation.y),
                heading_rad(t),
            )
        })
        .collect();
    let recording = sim.world_mut().remove_resource::<Recording>().unwrap();
    set_read_timeout(&client, Duration::from_secs(20));
    let mut last_ns = 0;
    while last_ns < end_ns {
        if let Message::Binary(frame) = client.read().expect("the last tick's poses") {
            take(&frame);
            last_ns = last_ns.max(message_data(&frame).1);
        }
    }

    recording.close().unwrap();
    assert!(
        obstacles_seen >= 1,
        "obstacles sent again for a viewer that joined after the start"
    );
    let last = PosesInFrame::decode(poses_seen[&end_ns].as_slice()).unwrap();
    assert_eq!(last.poses.len(), truth.len());
    for (pose, (x, y, heading)) in last.poses.iter().zip(&truth) {
        let p = pose.position.as_ref().unwrap();
        let q = pose.orientation.as_ref().unwrap();
        assert!((p.x - x).abs() < 1e-6 && (p.y - y).abs() < 1e-6);
        assert!((2.0 * q.z.atan2(q.w) - heading).abs() < 1e-6);
    }
    // The same messages, stamped alike, as the record's.
    let bytes = std::fs::read(&path).unwrap();
    let recorded: BTreeMap<u64, Vec<u8>> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/robots")
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect();
    for (time, payload) in &poses_seen {
        assert_eq!(
            recorded.get(time),
            Some(payload),
            "the record's at {time} ns"
        );
    }
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_viewer_that_joins_late_is_sent_the_scene_when_it_subscribes() {
    let scene = parse_scene(common::SMALL_SCENE, "/home/someone/scenes/small.ron").unwrap();
    let recording = Recording::live("127.0.0.1:0", 30.0)
        .unwrap()
        .with_scene(&scene, 1.0)
        .unwrap();
    let address = recording.live_address().unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    install_recording(sim.app_mut(), recording);
    // The scene was logged before the run; the viewer comes a second in.
    sim.run_for(1.0);
    for viewer in 0..2 {
        let mut client = connect(address);
        let scene_channel = loop {
            let message = next_json(&mut client);
            if message["op"] == "advertise"
                && let Some(channel) = message["channels"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|c| c["topic"] == "/clusterspace/scene")
            {
                break channel["id"].clone();
            }
        };
        let subscribe = serde_json::json!({
            "op": "subscribe",
            "subscriptions": [{"id": 7, "channelId": scene_channel}],
        });
        client.send(Message::text(subscribe.to_string())).unwrap();
        let frame = loop {
            if let Message::Binary(frame) = client.read().expect("the scene before the timeout") {
                break frame;
            }
        };
        let (id, time, payload) = message_data(&frame);
        assert_eq!(
            (id, time),
            (7, 0),
            "viewer {viewer}: the scene, stamped at t = 0"
        );
        let saved: serde_json::Value = serde_json::from_slice(&payload).unwrap();
        assert_eq!(saved["origin"], "small.ron", "viewer {viewer}");
        assert!(
            saved["ron"].as_str().unwrap().contains("Scene("),
            "viewer {viewer}: {saved}"
        );
        sim.run_for(0.1);
    }
}

#[test]
fn a_live_run_is_held_to_the_wall_clock_at_its_speed() {
    let scene = parse_scene(common::SMALL_SCENE, "small.ron").unwrap();
    for speed in [1.0, 4.0] {
        let mut sim = HeadlessSim::from_scene(&scene);
        install_recording(sim.app_mut(), Recording::live("127.0.0.1:0", 30.0).unwrap());
        install_real_time_pace(sim.app_mut(), RealTimePace::new(speed).unwrap());
        let start = Instant::now();
        sim.run_for(0.5);
        let wall_s = start.elapsed().as_secs_f64();
        // The first tick starts the clock, so the run is paced for one tick less.
        let paced_s = (0.5 - 1.0 / scene.file.physics_rate_hz) / speed;
        assert!(wall_s >= paced_s, "speed {speed}: {wall_s} s of wall time");
    }
}

#[test]
fn live_options_refuse_what_they_cannot_serve() {
    let error = Recording::live("localhost:8765", 30.0).err().unwrap();
    assert!(
        error.contains("localhost:8765") && error.contains("127.0.0.1:8765"),
        "{error}"
    );
    assert!(RealTimePace::new(0.0).is_err() && RealTimePace::new(f64::NAN).is_err());
    // A pace near 0 would hold the run for ever; one far above what the machine keeps up
    // with would not pace it.
    for speed in [1e-9, 0.009, 1000.5, f64::INFINITY] {
        let error = RealTimePace::new(speed).err().unwrap();
        assert!(error.contains("from 0.01 to 1000"), "{speed}: {error}");
    }
    assert!(RealTimePace::new(0.01).is_ok() && RealTimePace::new(1000.0).is_ok());
    assert!(exposed_address_warning("127.0.0.1:8765".parse().unwrap()).is_none());
    assert!(exposed_address_warning("[::1]:8765".parse().unwrap()).is_none());
    let warning = exposed_address_warning("0.0.0.0:8765".parse().unwrap()).unwrap();
    assert!(warning.contains("anyone who can reach"), "{warning}");
    // Taken: the second server on one port says which.
    let first = Recording::live("127.0.0.1:0", 30.0).unwrap();
    let taken = first.live_address().unwrap().to_string();
    let error = Recording::live(&taken, 30.0).err().unwrap();
    assert!(error.contains(&taken), "{error}");
    first.close().unwrap();
}

#[test]
fn run_live_prints_where_it_serves_and_checks_its_speed() {
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    let output = Command::new(bin)
        .args([
            "run",
            "--duration",
            "0.3",
            "--live",
            "127.0.0.1:0",
            "--live-speed",
            "3",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("live: ws://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no live address in\n{stdout}"));
    assert!(
        !line.contains("127.0.0.1:0 "),
        "{line}: the port picked is printed"
    );
    assert!(stdout.contains("samples served"), "{stdout}");
    let bad = Command::new(bin)
        .args(["run", "--duration", "0.3", "--live", "--live-speed", "0"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("--live-speed") && stderr.contains("from 0.01 to 1000"),
        "{stderr}"
    );
    // The scene after a bare --live is taken as its address: said so, with the fix.
    let swapped = Command::new(bin)
        .args(["run", "--live", "scenes/paper_iv_a_ekf.ron"])
        .output()
        .unwrap();
    assert_eq!(swapped.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&swapped.stderr);
    assert!(stderr.contains("put the scene before --live"), "{stderr}");
}

#[test]
fn a_viewer_that_never_reads_does_not_hold_the_run_past_its_end() {
    use std::io::BufRead as _;
    let dir = std::env::temp_dir().join(format!("clusterspace-stall-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (report, record) = (dir.join("report.json"), dir.join("run.mcap"));
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    // 20 simulated seconds at 20 times real time, a sample a tick: far more than a socket
    // holds for a viewer that takes nothing.
    let mut child = Command::new(bin)
        .args([
            "run",
            "--duration",
            "20",
            "--record-rate",
            "240",
            "--report",
        ])
        .arg(&report)
        .arg("--record")
        .arg(&record)
        .args(["--live", "127.0.0.1:0", "--live-speed", "20"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    let address: SocketAddr = loop {
        let mut line = String::new();
        assert!(stdout.read_line(&mut line).unwrap() > 0, "no live address");
        if let Some(rest) = line.trim_start().strip_prefix("live: ws://") {
            break rest.split_whitespace().next().unwrap().parse().unwrap();
        }
    };
    // Subscribe to everything, then never read again.
    let mut client = connect(address);
    let mut ids = Vec::new();
    while ids.len() < 10 {
        let message = next_json(&mut client);
        if message["op"] == "advertise" {
            ids.extend(
                message["channels"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c["id"].clone()),
            );
        }
    }
    let subscriptions: Vec<serde_json::Value> = ids
        .iter()
        .enumerate()
        .map(|(k, id)| serde_json::json!({"id": k, "channelId": id}))
        .collect();
    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
    client.send(Message::text(subscribe.to_string())).unwrap();
    // The run takes about a second of wall time; it must end with its files written.
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("the run was still held by its viewer 30 s on");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
    // A second of run, a second of grace at most for the viewer, and slack for a slow
    // machine; before the grace the run waited as long as the viewer stayed.
    let held = start.elapsed();
    assert!(held < Duration::from_secs(15), "the run ended {held:?} on");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(written["steps"].as_u64().unwrap() > 0);
    let bytes = std::fs::read(&record).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "the record is closed"
    );
    drop(client);
    std::fs::remove_dir_all(&dir).unwrap();
}
