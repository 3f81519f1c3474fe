//! Tests of generated fields for each formation and of comparisons over many scenes:
//! every formation's field is one the planner finds a path through, a field without one
//! is refused, the methods drive a `Goal` mission as planned or as the straight leg, the
//! escape method takes the escape it is given, and over a few fields the planner reaches
//! every goal with no contact (docs/baselines.md has the hundred fields' table).

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::process::Command;

use clusterspace::math::{EscapeField, EscapeMotion, EscapeParams};
use clusterspace::scene::{MissionSpec, ShapeSpec, check_scene_file, scene_to_ron};
use clusterspace_cli::compare::{
    Comparison, DEFAULT_ESCAPE, Method, RunFigures, summarise, summary_table,
};
use clusterspace_cli::generate::{FieldFormation, FieldMission, FieldParams, obstacle_field};

fn field(formation: FieldFormation, seed: u64) -> FieldParams {
    FieldParams {
        seed,
        formation,
        ..FieldParams::default()
    }
}

#[test]
fn every_formation_gets_fields_its_planner_finds_a_path_through() {
    for (formation, robots) in FieldFormation::ALL.into_iter().zip([2, 3, 5]) {
        for seed in 1..=4 {
            let params = field(formation, seed);
            let file = obstacle_field(&params).unwrap();
            let scene = check_scene_file(file.clone(), "field.ron").unwrap();
            assert_eq!(scene.robots.len(), robots);
            let MissionSpec::Goal { goal, .. } = &file.clusters[0].mission else {
                panic!("a Goal mission by default");
            };
            assert_eq!((goal.xc, goal.yc), (9.0, 3.0));
            for o in &file.obstacles {
                let reach = match o.shape {
                    ShapeSpec::Circle { radius_m } => radius_m,
                    ShapeSpec::Box { length_m, width_m } => 0.5 * length_m.hypot(width_m),
                    _ => unreachable!(),
                };
                let to_goal = (o.position.0 - goal.xc).hypot(o.position.1 - goal.yc);
                assert!(
                    to_goal > params.keep_out_m + reach,
                    "an obstacle at the goal"
                );
            }
            let path = scene.plans_at_start()[0].clone().unwrap().unwrap();
            let end = path.poses.last().unwrap();
            assert!((end.xc() - 9.0).abs() < 1e-9 && (end.yc() - 3.0).abs() < 1e-9);
            assert!(path.length_m >= 8.0 - 1e-9, "{} m", path.length_m);
        }
    }
}

#[test]
fn a_field_the_formation_cannot_cross_is_refused_with_what_to_change() {
    let error = obstacle_field(&FieldParams {
        min_gap_m: 0.8,
        ..field(FieldFormation::Triangle, 43)
    })
    .unwrap_err();
    assert!(
        error.contains("no path for the triangle") && error.contains("--min-gap"),
        "{error}"
    );
    // The same layout drives east with a velocity mission, which plans nothing.
    let file = obstacle_field(&FieldParams {
        min_gap_m: 0.8,
        mission: FieldMission::Velocity,
        ..field(FieldFormation::Triangle, 43)
    })
    .unwrap();
    assert!(matches!(
        file.clusters[0].mission,
        MissionSpec::Velocity { .. }
    ));
    assert_eq!(file.clusters[0].controller.gains.xc, 0.0);
}

#[test]
fn the_methods_drive_a_goal_as_planned_or_as_the_straight_leg() {
    let file = obstacle_field(&field(FieldFormation::Five, 1)).unwrap();
    let planned = Method::Planner.apply(file.clone(), None).unwrap();
    assert!(matches!(
        planned.clusters[0].mission,
        MissionSpec::Goal { .. }
    ));
    assert!(planned.clusters[0].escape.is_none());
    let MissionSpec::Goal { goal, .. } = &file.clusters[0].mission else {
        unreachable!()
    };
    for method in [Method::Cluster, Method::Escape, Method::Orca] {
        let applied = method.apply(file.clone(), None).unwrap();
        assert_eq!(
            applied.clusters[0].mission,
            MissionSpec::Waypoints {
                waypoints: vec![*goal]
            },
            "{}",
            method.name()
        );
    }
    let escaped = Method::Escape.apply(file.clone(), None).unwrap();
    assert_eq!(
        escaped.clusters[0].escape.map(|e| e.0),
        Some(DEFAULT_ESCAPE)
    );
    let dither = EscapeParams {
        field: EscapeField::Dither {
            gain: 2.0,
            period_s: 2.0,
        },
        motion: EscapeMotion::Rotate,
        ..DEFAULT_ESCAPE
    };
    let escaped = Method::Escape.apply(file.clone(), Some(&dither)).unwrap();
    assert_eq!(escaped.clusters[0].escape.map(|e| e.0), Some(dither));
    let error = Method::Planner
        .apply(common::shipped("paper_iv_b_translational.ron").file, None)
        .unwrap_err();
    assert!(error.contains("no cluster with a Goal mission"), "{error}");
}

#[test]
fn over_a_few_fields_the_planner_reaches_every_goal_without_contact() {
    let scenes = (1..=2)
        .map(|seed| {
            let file = obstacle_field(&field(FieldFormation::Pair, seed)).unwrap();
            check_scene_file(file, &format!("field_{seed}.ron")).unwrap()
        })
        .collect::<Vec<_>>();
    assert_eq!(
        Method::defaults(&scenes),
        [
            Method::Cluster,
            Method::ClusterNormalised,
            Method::ClusterMoment,
            Method::Planner,
            Method::RobotFields,
            Method::Orca,
            Method::Barrier
        ]
    );
    let comparison = Comparison {
        scenes,
        methods: vec![Method::Cluster, Method::Planner],
        seeds: 1,
        escape: None,
    };
    let runs = comparison.run().unwrap();
    assert_eq!(runs.len(), 4);
    assert!(runs[0].outcome.series.len() == 1 && runs[2].outcome.series.is_empty());
    for run in runs.iter().filter(|r| r.method == Method::Planner) {
        let figures = RunFigures::of_run(run);
        assert_eq!(figures.success, Some(true), "{figures:?}");
        let ratio = figures.time_ratio.unwrap();
        assert!((0.95..=1.3).contains(&ratio), "time ratio {ratio}");
        assert_eq!(figures.get("deadlock_s"), Some(0.0));
    }
    let summaries = summarise(&comparison.methods, &runs);
    assert_eq!(summaries[1].successes, (2, 2));
    let table = summary_table(&summaries);
    assert!(table.contains("| planner | 2 | 100 % |"), "{table}");
}

#[test]
fn the_compare_command_takes_many_scenes_and_an_escape() {
    let dir = std::env::temp_dir().join(format!("clusterspace_fields_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let paths: Vec<_> = (1..=2)
        .map(|seed| {
            let path = dir.join(format!("field_{seed}.ron"));
            let file = obstacle_field(&field(FieldFormation::Pair, seed)).unwrap();
            std::fs::write(&path, scene_to_ron(&file)).unwrap();
            path
        })
        .collect();
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    let out = dir.join("out");
    let output = Command::new(bin)
        .arg("compare")
        .args(&paths)
        .args(["--methods", "escape", "--duration", "20"])
        .args([
            "--escape",
            "(field: Dither(gain: 2.0), motion: Rotate)",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = common::stdout_of_success(&output);
    assert!(stdout.contains("2 scenes under 1 methods"), "{stdout}");
    assert!(stdout.contains("| escape | 2 | 0 % |"), "{stdout}");
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 3, "{runs}");
    assert!(
        runs.lines()
            .nth(2)
            .unwrap()
            .contains("field_2.ron,escape,2,false")
    );
    for (args, says) in [
        (
            vec!["--escape", "(field: Spin(gain: 1.0))"],
            "write it as a scene's escape",
        ),
        (vec!["--escape", "(field: Vortex(gain: -1.0))"], "--escape"),
        (
            vec!["--methods", "planner"],
            "no cluster with a Goal mission",
        ),
    ] {
        let scene = if says.contains("Goal") {
            common::root().join("scenes/paper_iv_b_translational.ron")
        } else {
            paths[0].clone()
        };
        let bad = Command::new(bin)
            .arg("compare")
            .arg(&scene)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(bad.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&bad.stderr);
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
