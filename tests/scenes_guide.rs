//! Tests that every `ron` code block of the scene authoring guide (scenes/README.md) is
//! what the parser accepts: a whole scene parses and passes every check, and a block for
//! one field (fenced as ```` ```ron mission ````, `avoidance`, `method`, `escape`,
//! `safety`, `sensing`, `tracker`, `robots` or `faults`)
//! passes every check in place of that field of the guide's first, complete example (of
//! its first cluster, for a cluster's fields).
#![cfg(feature = "sim")]

use clusterspace::control::{AvoidanceLaw, AvoidanceMethod, Escape, SafetyLayer};
use clusterspace::scene::{
    FaultSpec, MissionSpec, RobotSpec, SceneFile, SensingSpec, VisionSpec, parse_scene,
    ron_options, scene_to_ron,
};
use serde::de::DeserializeOwned;

const GUIDE: &str = include_str!("../scenes/README.md");

/// Every fenced block whose info string starts with `ron`: (the word after `ron`, or "",
/// the block's text, the guide's line it starts on).
fn ron_blocks(markdown: &str) -> Vec<(String, String, usize)> {
    let mut blocks = Vec::new();
    let mut lines = markdown.lines().enumerate();
    while let Some((number, line)) = lines.next() {
        let Some(info) = line.strip_prefix("```ron") else {
            continue;
        };
        let body: Vec<&str> = lines
            .by_ref()
            .map(|(_, l)| l)
            .take_while(|l| !l.starts_with("```"))
            .collect();
        blocks.push((info.trim().to_string(), body.join("\n"), number + 1));
    }
    blocks
}

/// The value of a `field: value` block, parsed as `T`.
fn field_value<T: DeserializeOwned>(field: &str, block: &str, line: usize) -> T {
    let value = block
        .trim()
        .strip_prefix(field)
        .and_then(|rest| rest.trim_start().strip_prefix(':'))
        .unwrap_or_else(|| panic!("scenes/README.md:{line}: the block must start `{field}:`"));
    ron_options()
        .from_str(value.trim().trim_end_matches(','))
        .unwrap_or_else(|e| panic!("scenes/README.md:{line}: {field}: {e}"))
}

#[test]
fn every_ron_block_of_the_guide_is_accepted() {
    let blocks = ron_blocks(GUIDE);
    let (tag, example, line) = blocks.first().expect("the guide has a complete example");
    assert!(tag.is_empty(), "the first block is a whole scene");
    let base: SceneFile = ron_options()
        .from_str(example)
        .unwrap_or_else(|e| panic!("scenes/README.md:{line}: {e}"));
    let mut kinds = Vec::new();
    for (tag, block, line) in &blocks {
        let mut file = base.clone();
        match tag.as_str() {
            "" => {
                parse_scene(block, &format!("scenes/README.md:{line}"))
                    .unwrap_or_else(|e| panic!("{e}"));
                continue;
            }
            "mission" => file.clusters[0].mission = field_value::<MissionSpec>(tag, block, *line),
            "avoidance" => {
                file.clusters[0].avoidance = Some(field_value::<AvoidanceLaw>(tag, block, *line))
            }
            "method" => file.clusters[0].method = field_value::<AvoidanceMethod>(tag, block, *line),
            "escape" => file.clusters[0].escape = Some(field_value::<Escape>(tag, block, *line)),
            "sensing" => file.clusters[0].sensing = field_value::<SensingSpec>(tag, block, *line),
            "safety" => {
                file.clusters[0].safety = Some(field_value::<SafetyLayer>(tag, block, *line))
            }
            "tracker" => file.tracker = field_value::<VisionSpec>(tag, block, *line),
            "robots" => file.robots = field_value::<Vec<RobotSpec>>(tag, block, *line),
            "faults" => file.faults = field_value::<Vec<FaultSpec>>(tag, block, *line),
            other => panic!("scenes/README.md:{line}: no check for a `ron {other}` block"),
        }
        parse_scene(&scene_to_ron(&file), &format!("scenes/README.md:{line}"))
            .unwrap_or_else(|e| panic!("the {tag} block in the example: {e}"));
        kinds.push(tag.clone());
    }
    for kind in [
        "mission",
        "avoidance",
        "method",
        "escape",
        "sensing",
        "safety",
        "tracker",
        "robots",
        "faults",
    ] {
        assert!(kinds.iter().any(|k| k == kind), "no {kind} block checked");
    }
}

#[test]
fn positional_waypoints_are_refused() {
    let block = "mission: Waypoints(waypoints: [(2.5, 1.5, 0.18, 0.0, 0.0, 0.0, 0.05)])";
    let value = block.strip_prefix("mission:").unwrap();
    assert!(
        ron_options().from_str::<MissionSpec>(value).is_err(),
        "waypoints take named fields"
    );
}

/// The lines of `text` between the line `open` and the next line `close`.
fn section<'a>(text: &'a str, open: &str, close: &str) -> Vec<&'a str> {
    text.lines()
        .skip_while(|l| *l != open)
        .skip(1)
        .take_while(|l| *l != close)
        .collect()
}

#[test]
fn a_written_scene_reads_like_the_guide_and_back_to_the_same_file() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    files.sort();
    assert!(files.len() >= 10, "{files:?}");
    for path in files {
        let scene = clusterspace::scene::load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
        let text = scene_to_ron(&scene.file);
        let name = path.display();
        // Defaults are left out: no field written as `None`, no empty sections.
        assert!(!text.contains("None"), "{name}:\n{text}");
        assert!(
            !text.contains("Overrides(") && !text.contains("limits: ()"),
            "{name}:\n{text}"
        );
        assert!(text.contains("\nScene(\n"), "{name}:\n{text}");
        // One obstacle and one robot a line.
        if !scene.file.obstacles.is_empty() {
            let lines = section(&text, "    obstacles: [", "    ],");
            assert_eq!(lines.len(), scene.file.obstacles.len(), "{name}:\n{text}");
        }
        let lines = section(&text, "    robots: [", "    ],");
        assert_eq!(lines.len(), scene.file.robots.len(), "{name}:\n{text}");
        // Each cluster's sections a line each, under its own `(`.
        let cluster_lines = section(&text, "    clusters: [", "    ],");
        let opened = cluster_lines.iter().filter(|l| **l == "        (").count();
        assert_eq!(opened, scene.file.clusters.len(), "{name}:\n{text}");
        let again = parse_scene(&text, &format!("{name} written"))
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(again.file, scene.file, "{name}");
    }
}

#[test]
fn a_method_escape_and_safety_write_only_what_differs_from_their_defaults() {
    use clusterspace::math::{
        BarrierParams, EkfParams, EscapeField, EscapeMotion, EscapeParams, OrcaParams,
    };
    let base = clusterspace::scene::load_scene(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_iv_b_rotational.ron"),
    )
    .unwrap()
    .file;
    let write = |edit: &dyn Fn(&mut clusterspace::scene::ClusterSpec)| {
        let mut file = base.clone();
        edit(&mut file.clusters[0]);
        let text = scene_to_ron(&file);
        let again = parse_scene(&text, "written").unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(again.file, file, "{text}");
        text
    };
    let text = write(&|c| {
        c.method = AvoidanceMethod::Orca(OrcaParams {
            time_horizon_s: 3.0,
            ..OrcaParams::DEFAULT
        })
    });
    assert!(text.contains("method: Orca(time_horizon_s: 3.0)"), "{text}");
    let text = write(&|c| c.method = AvoidanceMethod::Barrier(BarrierParams::DEFAULT));
    assert!(text.contains("method: Barrier()"), "{text}");
    let text = write(&|c| {
        c.sensing.estimator = clusterspace::control::PoseEstimator::Ekf(EkfParams {
            max_position_sigma_m: 0.2,
            ..EkfParams::DEFAULT
        })
    });
    assert!(
        text.contains("estimator: Ekf(max_position_sigma_m: 0.2)"),
        "{text}"
    );
    let text = write(&|c| {
        c.escape = Some(Escape(EscapeParams {
            field: EscapeField::Dither {
                gain: 2.0,
                period_s: 2.0,
            },
            motion: EscapeMotion::Rotate,
            window_s: clusterspace::math::DEFAULT_DEADLOCK_WINDOW_S,
            stall_fraction: clusterspace::math::DEFAULT_STALL_FRACTION,
        }));
        c.safety = Some(SafetyLayer(BarrierParams {
            rate_per_s: 2.0,
            ..BarrierParams::DEFAULT
        }));
    });
    assert!(
        text.contains("escape: (field: Dither(gain: 2.0), motion: Rotate)"),
        "{text}"
    );
    assert!(text.contains("safety: (rate_per_s: 2.0)"), "{text}");
}
