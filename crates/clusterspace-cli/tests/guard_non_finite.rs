//! Tests for the guard against numbers that are not finite: the first NaN or infinity in
//! a robot's or cluster's state or command halts the run with the entity, the quantity and
//! the tick; what was recorded before stays, and nothing non-finite reaches a file.

#[path = "../../../tests/common/mod.rs"]
mod common;

use bevy::prelude::*;
use clusterspace::chassis::DriveCommand;
use clusterspace::control::{
    ClusterDesired, ControlSystems, ControllerClock, CustomControlLaw, NominalCommand,
};
use clusterspace::math::ClusterVector;
use clusterspace::runner::{HeadlessSim, play_scene};
use clusterspace::scene::{Scene, parse_scene};
use clusterspace::sim::{TickSystems, state_time_s};
use clusterspace_cli::output::{write_csv, write_json_report};

fn small_scene() -> Scene {
    parse_scene(common::SMALL_SCENE, "small.ron").unwrap()
}

/// A control law that commands rest, and NaN on xc from t = 1 s.
fn law_that_breaks_at_one_second(
    time: Res<Time>,
    mut clusters: Query<
        (&ControllerClock, &ClusterDesired, &mut NominalCommand),
        With<CustomControlLaw>,
    >,
) {
    for (clock, desired, mut nominal) in &mut clusters {
        if clock.due {
            let mut command = ClusterVector::zeros(desired.pose.0.len());
            if state_time_s(&time) >= 1.0 - 1e-9 {
                command[0] = f64::NAN;
            }
            nominal.0 = command;
        }
    }
}

/// Gives the scene's cluster [`law_that_breaks_at_one_second`].
fn break_the_law(sim: &mut HeadlessSim) {
    let cluster = sim.scene_entities().unwrap().clusters[0];
    sim.world_mut().entity_mut(cluster).insert(CustomControlLaw);
    sim.app_mut().add_systems(
        FixedUpdate,
        law_that_breaks_at_one_second.in_set(ControlSystems::Law),
    );
}

#[test]
fn a_nan_command_halts_the_run_at_its_tick_and_keeps_what_came_before() {
    let scene = small_scene();
    let mut sim = HeadlessSim::from_scene(&scene);
    break_the_law(&mut sim);
    let outcome = play_scene(&mut sim, &scene, |_| {});
    let report = &outcome.report;
    let halt = report.halt.as_ref().expect("the run must halt");
    // The 2 Hz controller's update at t = 1 s is the tick that starts at 1 s: tick 241.
    assert_eq!(halt.tick, 241, "{halt:?}");
    assert!((halt.time_s - 241.0 / 240.0).abs() < 1e-6);
    assert!(
        halt.entity == r#"robot "a""# || halt.entity == r#"robot "b""#,
        "the robots hold the NaN first: {halt:?}"
    );
    assert!(halt.message.contains("tick 241") && halt.message.contains(&halt.quantity));
    assert_eq!(halt.value, "NaN");
    assert_eq!(report.steps, 240, "the ticks before the halt are recorded");
    assert!(report.sim_time_s < 1.01);
    assert_eq!(report.exit_status(false), 3);
    assert_eq!(report.exit_status(true), 3);
    let rows = &outcome.series[0].rows;
    assert!(!rows.is_empty() && rows.iter().all(|r| r.time_s <= 1.0 + 1e-6));
    let dir = std::env::temp_dir().join(format!("clusterspace-guard-{}", std::process::id()));
    let written = write_csv(&dir, &outcome.series).expect("what came before is finite");
    let csv = std::fs::read_to_string(&written[0]).unwrap();
    assert!(
        !csv.contains("NaN") && !csv.contains("inf"),
        "nothing non-finite in the CSV"
    );
    let json_path = dir.join("report.json");
    write_json_report(&json_path, report).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(json["halt"]["tick"], 241);
    assert_eq!(json["halt"]["entity"], halt.entity.as_str());
    assert!(all_numbers_finite(&json), "{json}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_csv_writer_refuses_a_value_that_is_not_finite_and_writes_no_file() {
    let mut sim = HeadlessSim::from_scene(&small_scene());
    sim.run_for(1.0);
    let mut series = sim.series().clusters.clone();
    series[0].rows[3].command_scale = f64::NAN;
    let dir = std::env::temp_dir().join(format!("clusterspace-nan-csv-{}", std::process::id()));
    let error = write_csv(&dir, &series).expect_err("NaN must not be written");
    assert!(error.to_string().contains("command_scale"), "{error}");
    assert!(!dir.join("timeseries.csv").exists(), "no half-written file");
    std::fs::remove_dir_all(&dir).ok();
}

/// Whether every number in `value` is finite.
fn all_numbers_finite(value: &serde_json::Value) -> bool {
    match value {
        serde_json::Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        serde_json::Value::Array(a) => a.iter().all(all_numbers_finite),
        serde_json::Value::Object(o) => o.values().all(all_numbers_finite),
        _ => true,
    }
}

/// Sets robot b's lateral command to +inf from t = 0.5 s, after the controller.
fn infinite_lateral_command(time: Res<Time>, mut robots: Query<(&Name, &mut DriveCommand)>) {
    if state_time_s(&time) < 0.5 - 1e-9 {
        return;
    }
    for (name, mut command) in &mut robots {
        if name.as_str() == "b" {
            command.0.lateral_m_s = f64::INFINITY;
        }
    }
}

#[test]
fn the_halt_names_the_robot_the_quantity_and_the_tick_and_no_tick_runs_after_it() {
    let mut sim = HeadlessSim::from_scene(&small_scene());
    sim.app_mut().add_systems(
        FixedUpdate,
        infinite_lateral_command
            .after(TickSystems::Control)
            .before(TickSystems::Actuate),
    );
    sim.run_for(2.0);
    let halt = sim.halt().expect("halted").clone();
    assert_eq!(halt.holder, r#"robot "b""#);
    assert_eq!(halt.quantity, "drive command lateral speed (m/s)");
    assert_eq!(halt.value, f64::INFINITY);
    assert_eq!(halt.tick, 121);
    assert_eq!(
        halt.to_string(),
        r#"tick 121 (t = 0.5042 s): robot "b" has a drive command lateral speed (m/s) of inf"#
    );
    let steps = sim.metrics().steps;
    assert_eq!(steps, 120);
    sim.step(100);
    assert_eq!(sim.metrics().steps, steps, "a halted run does not step");
    assert!(sim.report("small").halt.is_some());
}

#[test]
fn a_run_that_stays_finite_never_halts() {
    let mut sim = HeadlessSim::from_scene(&small_scene());
    sim.run_for(5.0);
    assert!(sim.halt().is_none());
    let report = sim.report("small");
    assert!(report.halt.is_none());
    assert_eq!(report.exit_status(false), 0);
}
