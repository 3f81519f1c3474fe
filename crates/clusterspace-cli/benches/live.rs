//! Wall-clock cost of serving a run live (`run --live`): a crowd of 1,000 robots (the
//! library's crowd benchmark) ticked with no recording, served with no viewer connected,
//! and served to a WebSocket client subscribed to every channel, at the record's default
//! 30 samples a simulated second. One sample is 0.1 s of simulated time (24 ticks).

#[path = "../../../benches/support/crowd.rs"]
mod crowd;

use std::net::SocketAddr;
use std::thread::JoinHandle;

use clusterspace::runner::HeadlessSim;
use clusterspace::scene::SensingSpec;
use clusterspace_cli::record::{
    DEFAULT_RECORD_RATE_HZ, RealTimePace, Recording, install_real_time_pace, install_recording,
};
use divan::Bencher;
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

fn main() {
    print_paired_overhead();
    print_paced_speed();
    divan::main();
}

/// Prints the speed a run served to a 3D panel keeps when paced as `run --live` paces it
/// (real time, or a given factor): simulated seconds per wall-clock second over 3 s of
/// simulated time, against the pace asked for.
fn print_paced_speed() {
    println!("serving 1,000 robots at 30 Hz to a 3D panel, paced as run --live paces it");
    for speed in [1.0, 2.0, 3.0] {
        let (mut served, viewer) = served_crowd("served to a 3D panel");
        install_real_time_pace(served.app_mut(), RealTimePace::new(speed).unwrap());
        // The pace's clock starts at its first tick.
        served.step(1);
        let start = std::time::Instant::now();
        served.run_for(3.0);
        let kept = 3.0 / start.elapsed().as_secs_f64();
        println!(
            "  asked {speed:.1}x real time: kept {kept:.2}x ({:+.1} %)",
            100.0 * (kept / speed - 1.0)
        );
        finish(served, viewer);
    }
}

/// Prints each way of serving's cost over the plain run, from paired samples: two crowds
/// ticked by turns, 0.1 s each, so that the machine's drift falls on both alike; the median
/// of 30 pairs' ratios.
fn print_paired_overhead() {
    println!(
        "serving 1,000 robots at 30 Hz: wall time over the unserved run's, median of 30 paired 0.1 s samples"
    );
    for how in [
        "served, no viewer",
        "served to a 3D panel",
        "served, every channel watched",
    ] {
        let mut plain = crowd::crowd(500, &SensingSpec::default());
        let (mut served, viewer) = served_crowd(how);
        let mut ratios: Vec<f64> = (0..30)
            .map(|_| {
                let start = std::time::Instant::now();
                plain.run_for(SAMPLE_S);
                let plain_s = start.elapsed().as_secs_f64();
                let start = std::time::Instant::now();
                served.run_for(SAMPLE_S);
                start.elapsed().as_secs_f64() / plain_s
            })
            .collect();
        ratios.sort_by(f64::total_cmp);
        println!("  {how}: {:+.1} %", 100.0 * (ratios[15] - 1.0));
        finish(served, viewer);
    }
}

/// A crowd served as `how` says (see [`a_thousand_robots`]), and its viewer's thread.
fn served_crowd(how: &str) -> (HeadlessSim, Option<JoinHandle<u64>>) {
    let mut sim: HeadlessSim = crowd::crowd(500, &SensingSpec::default());
    let mut viewer = None;
    if how != "not served" {
        let recording = Recording::live("127.0.0.1:0", DEFAULT_RECORD_RATE_HZ).unwrap();
        let address = recording.live_address().unwrap();
        install_recording(sim.app_mut(), recording);
        if how != "served, no viewer" {
            let topics = (how == "served to a 3D panel").then_some(THREE_D_PANEL);
            viewer = Some(watch(address, topics));
            // The client's subscriptions, before the samples.
            sim.run_for(0.5);
        }
    }
    (sim, viewer)
}

/// Closes the crowd's server and waits for its viewer.
fn finish(mut sim: HeadlessSim, viewer: Option<JoinHandle<u64>>) {
    if let Some(recording) = sim.world_mut().remove_resource::<Recording>() {
        recording.close().unwrap();
    }
    if let Some(viewer) = viewer {
        viewer.join().unwrap();
    }
}

/// Simulated time per sample, s.
const SAMPLE_S: f64 = 0.1;

/// A client that subscribes to the channels the server at `address` advertises on
/// `topics` (every one for `None`) and reads every message until the server goes: the
/// bytes it read.
fn watch(address: SocketAddr, topics: Option<&'static [&'static str]>) -> JoinHandle<u64> {
    let mut request = format!("ws://{address}").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut client, _) = tungstenite::connect(request).unwrap();
    std::thread::spawn(move || {
        let mut next_id = 0;
        let mut bytes = 0u64;
        while let Ok(message) = client.read() {
            match message {
                Message::Text(text) => {
                    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
                    if json["op"] != "advertise" {
                        continue;
                    }
                    let subscriptions: Vec<serde_json::Value> = json["channels"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .filter(|c| {
                            topics.is_none_or(|t| t.iter().any(|topic| c["topic"] == *topic))
                        })
                        .map(|c| {
                            next_id += 1;
                            serde_json::json!({"id": next_id, "channelId": c["id"]})
                        })
                        .collect();
                    let subscribe =
                        serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
                    client.send(Message::text(subscribe.to_string())).unwrap();
                }
                Message::Binary(frame) => bytes += frame.len() as u64,
                _ => {}
            }
        }
        bytes
    })
}

/// What Foxglove's 3D panel subscribes to for the scene: frames, poses, obstacles,
/// avoidance arrows and sonar echoes.
const THREE_D_PANEL: &[&str] = &["/tf", "/robots", "/obstacles", "/avoidance", "/sonar"];

/// 1,000 robots, ticked as `how` says: `"not served"`, `"served, no viewer"`, `"served to
/// a 3D panel"` ([`THREE_D_PANEL`]'s topics) or `"served, every channel watched"` (every
/// cluster's state too).
#[divan::bench(
    args = [
        "not served",
        "served, no viewer",
        "served to a 3D panel",
        "served, every channel watched",
    ],
    sample_count = 20
)]
fn a_thousand_robots(bencher: Bencher, how: &str) {
    let (mut sim, viewer) = served_crowd(how);
    bencher.bench_local(|| sim.run_for(SAMPLE_S));
    finish(sim, viewer);
}

/// Encoding one sample's `/tf` for 1,000 robots and 500 clusters.
#[divan::bench(sample_count = 50)]
fn encode_frames(bencher: Bencher) {
    use foxglove::Encode;
    use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3};
    let message = FrameTransforms {
        transforms: (0..1500)
            .map(|k| FrameTransform {
                timestamp: Some(Timestamp::new(12, 345_678_901)),
                parent_frame_id: "world".into(),
                child_frame_id: format!("robot/robot{k}"),
                translation: Some(Vector3 {
                    x: 1.0 + k as f64,
                    y: 2.5,
                    z: 0.0,
                }),
                rotation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.3,
                    w: 0.95,
                }),
            })
            .collect(),
    };
    let mut buffer = Vec::new();
    bencher.bench_local(|| {
        buffer.clear();
        message.encode(&mut buffer).unwrap();
        buffer.len()
    });
}
