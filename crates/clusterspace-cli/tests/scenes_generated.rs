//! Tests for generated scenes: `generate field` writes obstacle fields that `check`
//! accepts, keep their minimum gap and the keep-out zone round the start, are the same for
//! the same seed, read like the guide's scenes, and refuse parameters that cannot be met.

use clusterspace::scene::{ShapeSpec, parse_scene, scene_to_ron};
use clusterspace_cli::generate::{FieldParams, obstacle_field};

fn reach(shape: &ShapeSpec) -> f64 {
    match shape {
        ShapeSpec::Circle { radius_m } => *radius_m,
        ShapeSpec::Box { length_m, width_m } => 0.5 * length_m.hypot(*width_m),
        other => panic!("a generated field has posts and boxes, not {other:?}"),
    }
}

#[test]
fn generated_fields_check_and_keep_their_gaps() {
    for seed in 0..30 {
        let params = FieldParams {
            seed,
            ..FieldParams::default()
        };
        let file = obstacle_field(&params).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let scene = parse_scene(&scene_to_ron(&file), &format!("field_{seed}.ron"))
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert_eq!(scene.obstacles.len(), params.posts + params.boxes);
        let start = (1.0, 0.5 * params.size_m.1);
        let placed: Vec<((f64, f64), f64)> = file
            .obstacles
            .iter()
            .map(|o| (o.position, reach(&o.shape)))
            .collect();
        for (i, &(p, r)) in placed.iter().enumerate() {
            let to_start = (p.0 - start.0).hypot(p.1 - start.1);
            assert!(
                to_start > params.keep_out_m + r,
                "seed {seed}: obstacle {i} in the keep-out"
            );
            for &(q, s) in &placed[..i] {
                let gap = (p.0 - q.0).hypot(p.1 - q.1) - r - s;
                assert!(
                    gap > params.min_gap_m,
                    "seed {seed}: gap {gap} < {}",
                    params.min_gap_m
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_field_and_another_seed_another() {
    let field = |seed| {
        obstacle_field(&FieldParams {
            seed,
            ..FieldParams::default()
        })
        .unwrap()
    };
    assert_eq!(scene_to_ron(&field(7)), scene_to_ron(&field(7)));
    assert_ne!(field(7).obstacles, field(8).obstacles);
}

#[test]
fn a_field_too_crowded_for_its_room_is_refused_with_what_to_change() {
    let error = obstacle_field(&FieldParams {
        posts: 200,
        ..FieldParams::default()
    })
    .unwrap_err();
    assert!(
        error.contains("no room") && error.contains("--min-gap"),
        "{error}"
    );
    let error = obstacle_field(&FieldParams {
        min_gap_m: -1.0,
        ..FieldParams::default()
    })
    .unwrap_err();
    assert!(error.contains("minimum gap"), "{error}");
}

#[test]
fn the_cli_writes_a_scene_that_check_accepts() {
    let dir = std::env::temp_dir().join(format!("clusterspace-field-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("field.ron");
    let bin = env!("CARGO_BIN_EXE_clusterspace");
    let out = std::process::Command::new(bin)
        .args([
            "generate", "field", "--seed", "3", "--posts", "8", "--boxes", "2", "--out",
        ])
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let out = std::process::Command::new(bin)
        .arg("check")
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("10 obstacles"));
    let out = std::process::Command::new(bin)
        .args(["generate", "field", "--posts", "500"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no room"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_generated_field_of_sixteen_obstacles_is_written_one_obstacle_a_line_without_defaults() {
    let file = obstacle_field(&FieldParams {
        posts: 10,
        boxes: 6,
        ..FieldParams::default()
    })
    .unwrap();
    let text = scene_to_ron(&file);
    // The scene's fields, 16 obstacle lines, two robot lines and the cluster's sections:
    // 311 lines (79 of them `None`) before defaults were left out.
    let lines = text.lines().count();
    assert!(lines <= 45, "{lines} lines:\n{text}");
    assert!(!text.contains("None"), "{text}");
    let obstacle_lines = text
        .lines()
        .filter(|l| l.starts_with("        (name: \"post") || l.starts_with("        (name: \"box"))
        .count();
    assert_eq!(obstacle_lines, 16, "{text}");
    assert_eq!(parse_scene(&text, "field.ron").unwrap().file, file);
}

#[test]
fn an_unmapped_field_is_sensed_as_asked_and_sonar_is_for_amigobot_pairs() {
    use clusterspace::control::{ObstacleSensing, PoseSensing};
    use clusterspace_cli::generate::{FIELD_SCAN_RANGE_M, FieldFormation, FieldSensing};
    let field = |formation, sensing| {
        obstacle_field(&FieldParams {
            seed: 4,
            formation,
            sensing,
            unmapped: true,
            ..FieldParams::default()
        })
    };
    for sensing in FieldSensing::ALL {
        let file = field(FieldFormation::Pair, sensing).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            file.obstacles.iter().all(|o| !o.mapped),
            "every obstacle unmapped"
        );
        let text = scene_to_ron(&file);
        let scene = parse_scene(&text, "field.ron").unwrap_or_else(|e| panic!("{e}"));
        let cluster = &scene.clusters[0];
        let spec = &file.clusters[0].sensing;
        match sensing {
            FieldSensing::Overhead => assert!(spec.scan.is_none()),
            FieldSensing::GroundTruth | FieldSensing::Vision => {
                assert_eq!(spec.scan.map(|s| s.range_m), Some(FIELD_SCAN_RANGE_M));
            }
            FieldSensing::Sonar => {
                assert_eq!(spec.obstacles, ObstacleSensing::Sonar);
                assert!(cluster.robots.iter().all(|r| r.model.name == "amigobot"));
                assert!(cluster.sensing.sonar.is_some(), "the preset's ring");
            }
        }
        if sensing == FieldSensing::Vision {
            assert_eq!(spec.robots, PoseSensing::Vision);
        }
        assert!(text.contains("mapped: false"), "{text}");
    }
    let error = field(FieldFormation::Triangle, FieldSensing::Sonar).unwrap_err();
    assert!(error.contains("--formation pair"), "{error}");
    // The command line takes the same.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .args(["generate", "field", "--unmapped", "--sensing", "radar"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ground-truth"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clusterspace"))
        .args([
            "generate",
            "field",
            "--seed",
            "2",
            "--unmapped",
            "--sensing",
            "vision",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("scan: (") && text.contains("range_m: 3.0"),
        "{text}"
    );
}
