//! Tests for replay and branching: a record carries its scene and the world's state once
//! a second; a fresh world restored from a keyframe and stepped on writes, from that tick
//! on, the same messages byte for byte as the recording did; changed parameters make it
//! go another way; a state that does not fit its scene, and a record without a scene, are
//! refused with what to do.

#[path = "../../../tests/common/mod.rs"]
mod common;
mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clusterspace::control::AvoidanceLaw;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{Scene, check_scene_file, load_scene, parse_scene};
use clusterspace_cli::record::{Recording, install_recording, run_scene_recorded};
use clusterspace_cli::replay::{RecordedRun, SimState, branch_sim, restore_state};

/// A path in the temporary folder for this test process.
fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("clusterspace-{}-{name}", std::process::id()))
}

/// The scene of `scene_file`, run for `duration_s` only.
fn shortened(scene_file: &str, duration_s: f64) -> Scene {
    let mut file = load_scene(common::root().join(scene_file)).unwrap().file;
    file.duration_s = duration_s;
    check_scene_file(file, scene_file).unwrap()
}

/// Records `scene` to `path` with a sample every tick and keyframes every `period_s`.
fn record(scene: &Scene, path: &Path, period_s: f64) -> RecordedRun {
    support::record_with_state(scene, path, scene.file.physics_rate_hz, period_s)
}

/// Steps `sim` to the end of `scene` while recording it to `path`, a sample every tick.
fn record_to_end(mut sim: HeadlessSim, scene: &Scene, path: &Path) {
    let recording = Recording::create(path, scene.file.physics_rate_hz).unwrap();
    install_recording(sim.app_mut(), recording);
    let dt_s = 1.0 / scene.file.physics_rate_hz;
    let left = ((scene.file.duration_s
        - sim
            .world()
            .resource::<bevy::prelude::Time<bevy::prelude::Fixed>>()
            .elapsed_secs_f64())
        / dt_s)
        .round();
    sim.step(left as u64);
    sim.world_mut()
        .remove_resource::<Recording>()
        .unwrap()
        .close()
        .unwrap();
}

/// The messages of `topics` (a prefix each) in the record at `path`, from `from_ns` on,
/// by (topic, log time).
fn messages(path: &Path, from_ns: u64) -> BTreeMap<(String, u64), Vec<u8>> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.log_time >= from_ns)
        .filter(|m| {
            [
                "/tf",
                "/robots",
                "/odometry",
                "/estimate",
                "/avoidance",
                "/sonar",
                "/cluster/",
            ]
            .iter()
            .any(|t| m.channel.topic.starts_with(t))
        })
        .map(|m| ((m.channel.topic.clone(), m.log_time), m.data.to_vec()))
        .collect()
}

/// Records `scene_file`, branches with unchanged parameters at `at_s` (between
/// keyframes), records the branch, and checks that every message from the branch's first
/// tick on is the recording's, byte for byte.
fn branching_reproduces(scene_file: &str, at_s: f64) {
    let scene = shortened(scene_file, at_s + 8.0);
    let name = Path::new(scene_file).file_stem().unwrap().to_str().unwrap();
    let original = temp(&format!("{name}-original.mcap"));
    let branched = temp(&format!("{name}-branch.mcap"));
    let run = record(&scene, &original, 1.0);
    assert_eq!(
        run.parse_scene().unwrap().file,
        scene.file,
        "the scene is saved whole"
    );
    let keyframe = run.keyframe_at(at_s);
    assert!(
        keyframe.elapsed_ns < (at_s * 1e9) as u64 && keyframe.elapsed_ns > 0,
        "{}",
        keyframe.elapsed_ns
    );
    let sim = branch_sim(&run.parse_scene().unwrap(), keyframe, at_s).unwrap();
    let branch_ns = sim
        .world()
        .resource::<bevy::prelude::Time<bevy::prelude::Fixed>>()
        .elapsed()
        .as_nanos() as u64;
    assert!(branch_ns as f64 * 1e-9 >= at_s - 1e-9);
    record_to_end(sim, &scene, &branched);

    let expected = messages(&original, branch_ns + 1);
    let got = messages(&branched, 0);
    assert!(expected.len() > 1000, "{} messages", expected.len());
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        expected.keys().collect::<Vec<_>>(),
        "the same topics at the same ticks"
    );
    for (key, bytes) in &expected {
        assert!(
            got[key] == *bytes,
            "{scene_file}: {} at {} ns differs from the recording",
            key.0,
            key.1
        );
    }
    std::fs::remove_file(original).ok();
    std::fs::remove_file(branched).ok();
}

#[test]
fn branching_with_unchanged_parameters_reproduces_a_sonar_gps_compass_run() {
    branching_reproduces("scenes/paper_iv_a_diffdrive.ron", 12.3);
}

#[test]
fn branching_with_unchanged_parameters_reproduces_a_filtered_run() {
    // After the filters have started (about 25 s) and the cluster moves on their poses.
    branching_reproduces("scenes/paper_iv_a_ekf.ron", 31.3);
}

#[test]
fn branching_with_unchanged_parameters_reproduces_a_vision_tracked_run() {
    branching_reproduces("scenes/paper_iv_b_rotational.ron", 17.05);
}

#[test]
fn branching_with_unchanged_parameters_reproduces_a_run_with_faults_acting() {
    // The crate has appeared (at 35 s); the weak wheel and the shove are over.
    branching_reproduces("scenes/faults_demo.ron", 36.5);
}

#[test]
fn a_branch_with_a_stronger_repulsion_goes_another_way() {
    // The pair, at 1 inch a second, nears the posts after 40 s.
    let scene = shortened("scenes/paper_iv_b_rotational.ron", 60.0);
    let path = temp("stronger.mcap");
    let run = record(&scene, &path, 1.0);
    let at_s = 40.0;
    let mut sim = branch_sim(&run.parse_scene().unwrap(), run.keyframe_at(at_s), at_s).unwrap();
    let cluster = sim.scene_entities().unwrap().clusters[0];
    let mut entity = sim.world_mut().entity_mut(cluster);
    let mut avoidance = entity.get_mut::<AvoidanceLaw>().expect("the scene avoids");
    avoidance.0.gain *= 10.0;
    sim.run_for(15.0);
    let t_s = sim.time_s();
    let recorded = run.poses_at(t_s).unwrap();
    let robots = sim.scene_entities().unwrap().robots.clone();
    let apart_m = robots
        .iter()
        .zip(&recorded.robots)
        .map(|(r, p)| {
            let at = sim
                .world()
                .get::<bevy::prelude::Transform>(*r)
                .unwrap()
                .translation;
            (f64::from(at.x) - p[0]).hypot(f64::from(at.y) - p[1])
        })
        .fold(0.0, f64::max);
    assert!(
        apart_m > 0.02,
        "15 s after the branch the robots are {apart_m} m from the recording"
    );
    std::fs::remove_file(path).ok();
}

#[test]
fn a_state_restored_into_another_scene_is_refused_with_what_differs() {
    let scene = shortened("scenes/paper_iv_b_rotational.ron", 6.0);
    let path = temp("mismatch.mcap");
    let run = record(&scene, &path, 5.0);
    let state: SimState = run.keyframe_at(5.0).clone();
    std::fs::remove_file(path).ok();

    let text =
        clusterspace::scene::scene_to_ron(&scene.file).replace("\"omni1\"", "\"someone else\"");
    let other = parse_scene(&text, "renamed.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&other);
    let error = restore_state(sim.world_mut(), &state)
        .unwrap_err()
        .to_string();
    assert!(error.contains("someone else"), "{error}");

    let fewer = load_scene(common::root().join("scenes/triangle_posts.ron")).unwrap();
    let mut sim = HeadlessSim::from_scene(&fewer);
    let error = restore_state(sim.world_mut(), &state)
        .unwrap_err()
        .to_string();
    assert!(error.contains("robots"), "{error}");
}

#[test]
fn a_record_without_its_scene_cannot_be_replayed_and_says_how_to_record_one() {
    let scene = shortened("scenes/paper_iv_b_rotational.ron", 2.0);
    let path = temp("no-scene.mcap");
    let recording = Recording::create(&path, 10.0).unwrap();
    let (_, record) = run_scene_recorded(&scene, recording, |_| {});
    record.expect("finished");
    let error = RecordedRun::read(&path).unwrap_err().to_string();
    assert!(
        error.contains("no scene") && error.contains("--record"),
        "{error}"
    );
    let error = RecordedRun::read(Path::new("Cargo.toml"))
        .unwrap_err()
        .to_string();
    assert!(error.contains("not an MCAP file"), "{error}");
    std::fs::remove_file(path).ok();
}

#[test]
fn a_record_cut_short_replays_up_to_its_last_whole_message_and_says_where_it_ends() {
    let scene = shortened("scenes/paper_iv_b_rotational.ron", 6.0);
    let path = temp("whole.mcap");
    let run = support::record_with_state(&scene, &path, 30.0, 1.0);
    assert_eq!(run.cut_short, None, "a finished record is whole");
    let bytes = std::fs::read(&path).unwrap();
    // Cut in the middle (inside a chunk's records) and near the start (after the scene and
    // the first keyframe).
    for share in [0.5, 0.2] {
        let cut_at = (bytes.len() as f64 * share) as usize;
        let cut = RecordedRun::from_bytes(&bytes[..cut_at], "cut.mcap")
            .unwrap_or_else(|e| panic!("cut at {share}: {e}"));
        let end = cut.cut_short.expect("the cut is reported");
        assert_eq!(end.file_bytes, cut_at as u64);
        assert!(end.whole_bytes <= cut_at as u64);
        assert!(
            cut.duration_s() < run.duration_s() && cut.duration_s() > 0.0,
            "cut at {share}: {} s of {} s",
            cut.duration_s(),
            run.duration_s()
        );
        assert!((end.last_message_ns as f64 * 1e-9 - cut.duration_s()).abs() < 0.05);
        // What it kept is the whole record's, sample for sample.
        assert_eq!(cut.poses[..], run.poses[..cut.poses.len()]);
        let message = end.to_string();
        assert!(message.contains("last whole message"), "{message}");
    }
    // Cut before any state: nothing to replay from, and it says so.
    let error = RecordedRun::from_bytes(&bytes[..600], "early.mcap")
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("early.mcap") && error.contains("no"),
        "{error}"
    );
    std::fs::remove_file(path).ok();
}
