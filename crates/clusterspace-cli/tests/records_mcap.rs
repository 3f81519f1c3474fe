//! Tests for run records: an MCAP file read back with the `mcap` crate holds Foxglove's
//! schemas on the documented topics, a message a sample, and the run's last pose.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::collections::BTreeMap;

use clusterspace::scene::parse_scene;
use clusterspace_cli::record::{Recording, run_scene_recorded};
use foxglove::messages::{FrameTransforms, PosesInFrame, SceneUpdate};
use prost::Message as _;

#[test]
fn a_recorded_run_reads_back_with_its_channels_counts_and_last_pose() {
    let scene = parse_scene(common::SMALL_SCENE, "small.ron").unwrap();
    let path =
        std::env::temp_dir().join(format!("clusterspace-record-{}.mcap", std::process::id()));
    // One sample a tick, so that the last sample is the run's last tick.
    let rate_hz = scene.file.physics_rate_hz;
    let recording = Recording::create(&path, rate_hz).unwrap();
    let (outcome, record) = run_scene_recorded(&scene, recording, |_| {});
    let samples = record.expect("finished");
    let ticks = outcome.report.steps;
    assert_eq!(samples, ticks, "a sample a tick");

    let bytes = std::fs::read(&path).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut schemas: BTreeMap<String, (String, String)> = BTreeMap::new();
    let mut last: BTreeMap<String, (u64, Vec<u8>)> = BTreeMap::new();
    let mut first_obstacles = None;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let topic = message.channel.topic.clone();
        *counts.entry(topic.clone()).or_default() += 1;
        let schema = message.channel.schema.as_ref().unwrap();
        schemas.insert(
            topic.clone(),
            (
                schema.name.clone(),
                message.channel.message_encoding.clone(),
            ),
        );
        if topic == "/obstacles" && first_obstacles.is_none() {
            first_obstacles = Some(message.data.to_vec());
        }
        last.insert(topic, (message.log_time, message.data.to_vec()));
    }
    let expected = [
        ("/tf", "foxglove.FrameTransforms", "protobuf"),
        ("/robots", "foxglove.PosesInFrame", "protobuf"),
        ("/obstacles", "foxglove.SceneUpdate", "protobuf"),
        ("/avoidance", "foxglove.SceneUpdate", "protobuf"),
        ("/sonar", "foxglove.SceneUpdate", "protobuf"),
        ("/cluster/cluster", "clusterspace.ClusterState", "json"),
    ];
    for (topic, schema, encoding) in expected {
        assert_eq!(
            schemas.get(topic),
            Some(&(schema.to_string(), encoding.to_string())),
            "{topic}: {schemas:?}"
        );
    }
    for topic in ["/tf", "/robots", "/avoidance", "/sonar", "/cluster/cluster"] {
        assert_eq!(counts[topic], ticks, "{topic}: one message a sample");
    }
    assert_eq!(counts["/obstacles"], 1, "the obstacles do not change");
    let obstacles = SceneUpdate::decode(first_obstacles.unwrap().as_slice()).unwrap();
    assert_eq!(obstacles.entities.len(), 1);
    assert!(
        obstacles.entities[0].lines[0].points.len() > 40,
        "the post's outline"
    );

    // The last poses are the run's end: their mean is the report's final centroid.
    let report = &outcome.report;
    let (log_time, data) = &last["/robots"];
    assert!((*log_time as f64 * 1e-9 - report.sim_time_s).abs() < 1e-6);
    let poses = PosesInFrame::decode(data.as_slice()).unwrap();
    assert_eq!((poses.frame_id.as_str(), poses.poses.len()), ("world", 2));
    let mean = |axis: fn(&foxglove::messages::Vector3) -> f64| {
        poses
            .poses
            .iter()
            .map(|p| axis(p.position.as_ref().unwrap()))
            .sum::<f64>()
            / 2.0
    };
    let centroid = report.cluster.final_centroid;
    assert!(
        (mean(|v| v.x) - centroid[0]).abs() < 1e-9 && (mean(|v| v.y) - centroid[1]).abs() < 1e-9,
        "{centroid:?}"
    );
    let tf = FrameTransforms::decode(last["/tf"].1.as_slice()).unwrap();
    let frames: Vec<&str> = tf
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .collect();
    assert_eq!(frames, ["robot/a", "robot/b", "cluster/cluster"]);
    let state: serde_json::Value = serde_json::from_slice(&last["/cluster/cluster"].1).unwrap();
    assert!((state["true"]["xc"].as_f64().unwrap() - centroid[0]).abs() < 1e-9);
    assert_eq!(state["status"], "Tracking");
    assert_eq!(state["escaping"], false);
    assert_eq!(state["escapes"], report.cluster.escapes);
    assert_eq!(
        state["safety_interventions"],
        report.cluster.safety_interventions
    );
    assert!(
        (state["shape_error_m"].as_f64().unwrap() - report.cluster.final_shape_error_m).abs()
            < 1e-9
    );
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_record_names_its_scene_by_the_file_name_not_the_machines_folders() {
    let origin = "/home/someone/private/projects/scenes/small.ron";
    let scene = parse_scene(common::SMALL_SCENE, origin).unwrap();
    let path = std::env::temp_dir().join(format!(
        "clusterspace-record-origin-{}.mcap",
        std::process::id()
    ));
    let recording = Recording::create(&path, 10.0)
        .unwrap()
        .with_scene(&scene, 1.0)
        .unwrap();
    let (_, record) = run_scene_recorded(&scene, recording, |_| {});
    record.expect("finished");
    let bytes = std::fs::read(&path).unwrap();
    let scene_message = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == "/clusterspace/scene")
        .expect("the scene is recorded");
    let saved: serde_json::Value = serde_json::from_slice(&scene_message.data).unwrap();
    assert_eq!(saved["origin"], "small.ron");
    assert!(
        !String::from_utf8_lossy(&bytes).contains("/home/someone"),
        "no folder of the recording machine anywhere in the record"
    );
    std::fs::remove_file(path).ok();
}

#[test]
fn a_record_that_cannot_be_written_is_refused_before_the_run() {
    let error = Recording::create(std::path::Path::new("/nonexistent/dir/run.mcap"), 30.0)
        .err()
        .expect("refused");
    assert!(error.contains("/nonexistent/dir/run.mcap"), "{error}");
    assert!(Recording::create(&std::env::temp_dir().join("x.mcap"), 0.0).is_err());
}

#[test]
fn a_goal_missions_plan_is_recorded_on_the_plan_topic() {
    let scene = common::shipped("narrow_gap_planned.ron");
    let path = std::env::temp_dir().join(format!("clusterspace-plan-{}.mcap", std::process::id()));
    let recording = Recording::create(&path, 10.0).unwrap();
    let (outcome, record) = run_scene_recorded(&scene, recording, |_| {});
    record.expect("finished");
    let bytes = std::fs::read(&path).unwrap();
    let plans: Vec<SceneUpdate> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/plan")
        .map(|m| SceneUpdate::decode(&*m.data).unwrap())
        .collect();
    std::fs::remove_file(&path).ok();
    assert_eq!(
        plans.len() as u64,
        outcome.report.cluster.plans,
        "a message a plan"
    );
    let entity = &plans[0].entities[0];
    assert_eq!(entity.id, "plan/cluster");
    let line = &entity.lines[0].points;
    let (first, last) = (line.first().unwrap(), line.last().unwrap());
    assert!(
        (first.x - 1.0).abs() < 0.01 && (first.y - 2.0).abs() < 0.01,
        "{first:?}"
    );
    assert!(
        (last.x - 6.0).abs() < 1e-9 && (last.y - 2.0).abs() < 1e-9,
        "{last:?}"
    );
    assert_eq!(
        entity.spheres.len(),
        2 * line.len(),
        "both robots at every pose"
    );
}

/// A pair with a Goal through two posts nobody mapped, seen within 3 m.
const UNMAPPED_POSTS: &str = r#"Scene(
    name: "unmapped_posts",
    duration_s: 4.0,
    world: (min: (0.0, 0.0), max: (8.0, 4.0), map: (cell_m: 0.1)),
    obstacles: [
        (name: "first", shape: Circle(radius_m: 0.15), position: (3.0, 2.0), mapped: false),
    ],
    robots: [
        (name: "a", chassis: "omnibot", pose: (x: 1.0, y: 2.3)),
        (name: "b", chassis: "omnibot", pose: (x: 1.0, y: 1.7)),
    ],
    clusters: [(
        name: "pair",
        robots: ["a", "b"],
        mission: Goal(goal: (xc: 7.0, yc: 2.0, d_m: 0.3, speed_m_s: 0.1)),
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
        avoidance: (gain: 0.01, exponent: 2.0, detection_radius_m: 0.4),
        sensing: (obstacles: GroundTruth, scan: (range_m: 3.0)),
    )],
)"#;

#[test]
fn a_goal_missions_map_is_recorded_as_a_grid_once_a_second() {
    let scene = parse_scene(UNMAPPED_POSTS, "unmapped_posts.ron").unwrap();
    let path = std::env::temp_dir().join(format!("clusterspace-map-{}.mcap", std::process::id()));
    let recording = Recording::create(&path, 10.0).unwrap();
    let (_, record) = run_scene_recorded(&scene, recording, |_| {});
    record.expect("finished");
    let bytes = std::fs::read(&path).unwrap();
    let maps: Vec<(u64, foxglove::messages::Grid, String)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/map/pair")
        .map(|m| {
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            (
                m.log_time,
                foxglove::messages::Grid::decode(&*m.data).unwrap(),
                schema,
            )
        })
        .collect();
    std::fs::remove_file(&path).ok();
    assert!((4..=5).contains(&maps.len()), "{} maps in 4 s", maps.len());
    let (time, grid, schema) = maps.last().unwrap();
    assert_eq!(schema, "foxglove.Grid");
    assert!(
        *time >= 3_000_000_000,
        "stamped with simulated time: {time}"
    );
    assert_eq!(
        (grid.column_count, grid.row_stride, grid.cell_stride),
        (80, 80, 1)
    );
    assert_eq!(grid.data.len(), 80 * 40);
    assert_eq!(grid.fields[0].name, "occupancy");
    // The post's cells are likely occupied, the way to it free, behind it unknown.
    let at = |x: f64, y: f64| grid.data[(y / 0.1) as usize * 80 + (x / 0.1) as usize];
    assert!(
        at(2.86, 2.05) > 60,
        "the post's near side: {}",
        at(2.86, 2.05)
    );
    assert!(at(2.0, 2.05) < 50, "the way to it");
    assert_eq!(at(3.5, 2.05), 50, "behind it");
}

#[test]
fn a_recording_dropped_unclosed_still_writes_every_queued_sample() {
    // The samples are logged on the recording's own thread. A sample a tick of twenty
    // robots with every channel taken (a file) is more than that thread keeps up with, so
    // samples are still queued when the run stops; dropping the recording (as a closed
    // window does) must log them before the file ends.
    let scene = common::shipped("crossing.ron");
    let path = std::env::temp_dir().join(format!("clusterspace-drop-{}.mcap", std::process::id()));
    let rate_hz = scene.file.physics_rate_hz;
    let mut sim = clusterspace::runner::HeadlessSim::from_scene(&scene);
    clusterspace_cli::record::install_recording(
        sim.app_mut(),
        Recording::create(&path, rate_hz).unwrap(),
    );
    sim.run_for(0.5);
    let recording = sim.world_mut().remove_resource::<Recording>().unwrap();
    let samples = recording.samples;
    assert_eq!(samples, 120, "a sample a tick");
    drop(recording);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    let poses = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/robots")
        .count() as u64;
    assert_eq!(poses, samples, "every sample's poses in the file");
}

#[test]
fn a_cluster_spawned_mid_run_gets_its_frames_and_topic_from_then_on() {
    use clusterspace::math::ClusterSpacePose;
    use clusterspace::scene::ClusterBlueprint;
    // The recorder names the robots and clusters once and sends numbers after, until the
    // world's robots or clusters change: a cluster spawned mid-run must be named from the
    // sample it first appears in.
    let scene = parse_scene(common::SMALL_SCENE, "small.ron").unwrap();
    let path = std::env::temp_dir().join(format!("clusterspace-spawn-{}.mcap", std::process::id()));
    let mut sim = clusterspace::runner::HeadlessSim::from_scene(&scene);
    clusterspace_cli::record::install_recording(
        sim.app_mut(),
        Recording::create(&path, 10.0).unwrap(),
    );
    sim.run_for(0.5);
    let start = ClusterSpacePose {
        xc: 2.0,
        yc: 8.0,
        d: 0.4,
        ..Default::default()
    };
    sim.spawn_cluster(&ClusterBlueprint::pair("late", "omnibot", start))
        .unwrap();
    sim.run_for(0.5);
    let recording = sim.world_mut().remove_resource::<Recording>().unwrap();
    recording.close().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    let mut frames: Vec<(u64, Vec<String>)> = Vec::new();
    let mut late_states = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        match message.channel.topic.as_str() {
            "/tf" => {
                let tf = FrameTransforms::decode(&*message.data).unwrap();
                let ids = tf.transforms.iter().map(|t| t.child_frame_id.clone());
                frames.push((message.log_time, ids.collect()));
            }
            "/cluster/late" => late_states.push(message.log_time),
            _ => {}
        }
    }
    let before = ["robot/a", "robot/b", "cluster/cluster"];
    // The scene's robots in its order, then the others in entity order, then the clusters.
    let after = [
        "cluster/cluster",
        "cluster/late",
        "robot/a",
        "robot/b",
        "robot/late1",
        "robot/late2",
    ];
    let (first, last) = (&frames[0].1, &frames.last().unwrap().1);
    assert_eq!(first, &before, "the scene's frames");
    assert_eq!(&last[..2], &before[..2], "the scene's robots first");
    let mut sorted = last.clone();
    sorted.sort();
    assert_eq!(sorted, after, "the late pair's frames added");
    let first_late = frames
        .iter()
        .find(|(_, f)| f.len() == after.len())
        .unwrap()
        .0;
    assert!(
        (500_000_000..=600_000_000).contains(&first_late),
        "from the first sample after the spawn: {first_late} ns"
    );
    assert_eq!(
        late_states.first(),
        Some(&first_late),
        "its state from then on"
    );
    assert_eq!(
        late_states.len(),
        frames.iter().filter(|(_, f)| f.len() == 6).count()
    );
}
