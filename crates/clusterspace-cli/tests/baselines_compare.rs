//! Tests of the robot-level baselines and `compare`: the paper's claim (section V) that
//! its cluster-level law keeps the cluster's shape better than robot-level potential
//! fields, measured on its scenes; that every method runs and is tabulated; and the CLI.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::process::Command;

use clusterspace::control::AvoidanceMethod;
use clusterspace::math::AngularLaw;
use clusterspace_cli::compare::{Comparison, Method, RunFigures, summarise, summary_table};

/// The cluster-level method a scene itself uses (its angular law).
fn scene_law(scene: &clusterspace::scene::Scene) -> Method {
    match scene.file.clusters[0].avoidance.unwrap().0.angular {
        AngularLaw::Off => Method::Cluster,
        AngularLaw::Normalised { .. } => Method::ClusterNormalised,
        AngularLaw::PaperMoment { .. } => Method::ClusterMoment,
    }
}

#[test]
fn the_cluster_law_keeps_the_shape_better_than_robot_level_fields_on_the_paper_scenes() {
    for file in [
        "paper_iv_a_diffdrive.ron",
        "paper_iv_b_translational.ron",
        "paper_iv_b_rotational.ron",
    ] {
        let scene = common::shipped(file);
        let law = scene_law(&scene);
        let comparison = Comparison {
            scenes: vec![scene],
            methods: vec![law, Method::RobotFields],
            seeds: 1,
            escape: None,
        };
        let runs = comparison.run().unwrap();
        let figures: Vec<RunFigures> = runs.iter().map(RunFigures::of_run).collect();
        let (cluster, robot) = (&figures[0], &figures[1]);
        assert!(
            cluster.get("max_shape_error_m").unwrap() < robot.get("max_shape_error_m").unwrap(),
            "{file}: shape error {} (cluster law) vs {} (robot fields)",
            cluster.get("max_shape_error_m").unwrap(),
            robot.get("max_shape_error_m").unwrap()
        );
        assert!(
            cluster.get("rms_shape_error_m").unwrap() < robot.get("rms_shape_error_m").unwrap(),
            "{file}: rms shape error {} vs {}",
            cluster.get("rms_shape_error_m").unwrap(),
            robot.get("rms_shape_error_m").unwrap()
        );
        assert!(
            cluster.get("collisions").unwrap() <= robot.get("collisions").unwrap(),
            "{file}: collisions {} vs {}",
            cluster.get("collisions").unwrap(),
            robot.get("collisions").unwrap()
        );
    }
}

#[test]
fn each_method_sets_every_avoiding_cluster_and_runs() {
    let scene = common::shipped("paper_iv_b_translational.ron");
    let methods = Method::defaults(std::slice::from_ref(&scene));
    assert_eq!(
        methods.iter().map(|m| m.name()).collect::<Vec<_>>(),
        [
            "cluster",
            "cluster-normalised",
            "cluster-moment",
            "robot-fields",
            "orca",
            "barrier"
        ],
        "no planner without a Goal mission, no escape unless asked"
    );
    let comparison = Comparison {
        scenes: vec![scene],
        methods,
        seeds: 1,
        escape: None,
    };
    let planned = comparison.runs().unwrap();
    let methods: Vec<AvoidanceMethod> = planned
        .iter()
        .map(|(_, _, _, s)| s.clusters[0].controller.method)
        .collect();
    assert!(matches!(methods[0], AvoidanceMethod::ClusterLaw));
    assert!(matches!(methods[3], AvoidanceMethod::RobotFields));
    assert!(matches!(methods[4], AvoidanceMethod::Orca(_)));
    assert!(matches!(methods[5], AvoidanceMethod::Barrier(_)));
    let runs = comparison.run().unwrap();
    let summaries = summarise(&comparison.methods, &runs);
    assert_eq!(summaries.len(), 6);
    // Each baseline moves the robots its own way: no two methods' shape errors agree.
    for (k, a) in summaries.iter().enumerate() {
        for b in &summaries[k + 1..] {
            if a.method == "cluster" && b.method == "cluster-moment" {
                continue;
            }
            assert!(
                (a.get("rms_shape_error_m").unwrap() - b.get("rms_shape_error_m").unwrap()).abs()
                    > 1e-6,
                "{} and {} ran alike",
                a.method,
                b.method
            );
        }
    }
    let barrier = summaries.iter().find(|s| s.method == "barrier").unwrap();
    assert_eq!(
        barrier.get("collisions"),
        Some(0.0),
        "the barrier filter keeps off the posts"
    );
    let table = summary_table(&summaries);
    for m in &comparison.methods {
        assert!(table.contains(&format!("| {} |", m.name())), "{table}");
    }
}

#[test]
fn a_scene_without_avoidance_cannot_be_compared() {
    let mut scene = common::shipped("paper_iv_b_translational.ron");
    scene.file.clusters[0].avoidance = None;
    let error = Method::RobotFields
        .apply(scene.file.clone(), None)
        .unwrap_err();
    assert!(error.contains("no cluster with avoidance on"), "{error}");
    assert!(
        Method::parse_list("cluster,nope")
            .unwrap_err()
            .contains("robot-fields")
    );
    let file = Method::Orca
        .apply(common::shipped("paper_iv_b_rotational.ron").file, None)
        .unwrap();
    assert!(matches!(file.clusters[0].method, AvoidanceMethod::Orca(_)));
    assert_eq!(
        file.clusters[0].avoidance.unwrap().0.angular,
        AngularLaw::Off
    );
}

#[test]
fn the_compare_command_writes_its_table_runs_and_plots() {
    let out = std::env::temp_dir().join(format!("clusterspace_compare_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scene = common::root().join("scenes/paper_iv_b_translational.ron");
    let output = Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .arg("compare")
        .arg(&scene)
        .args(["--methods", "cluster,robot-fields", "--seeds", "2"])
        .args(["--duration", "60", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = common::stdout_of_success(&output);
    assert!(stdout.contains("| robot-fields | 2 |"), "{stdout}");
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 5, "a header and four runs: {runs}");
    assert!(
        runs.lines()
            .nth(2)
            .unwrap()
            .starts_with(&format!("{},cluster,8,", scene.display())),
        "{runs}"
    );
    for plot in ["overhead.png", "shape_error.png", "theta_c_error.png"] {
        assert!(
            std::fs::metadata(out.join(plot)).unwrap().len() > 1000,
            "{plot}"
        );
    }
    let bad = Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .arg("compare")
        .arg(&scene)
        .args(["--methods", "potential"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown method \"potential\""));
    let _ = std::fs::remove_dir_all(&out);
}
