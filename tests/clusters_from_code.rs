//! Tests for clusters built in code: blueprints checked by the scene files' rules with
//! field paths, spawned with one call from `Commands` or the test harness, measured in the
//! report however many there are, piloted by an app's own input system, and placed and
//! tuned per kind so that a pair, a triangle and a formation pass a post out of the box;
//! a mission built for another kind is named with the right constructor.
#![cfg(feature = "sim")]

use bevy::prelude::*;
use clusterspace::control::{
    AvoidanceLaw, Cluster, ClusterCommand, ClusterEstimate, ControllerClock, PilotInput,
};
use clusterspace::math::{ClusterSpacePose, ClusterSpaceVelocity};
use clusterspace::runner::{HeadlessSim, RunReport};
use clusterspace::scene::{
    ClusterBlueprint, ControllerSpec, MissionSpec, ObstacleSpec, SpawnClusterExt, parse_scene,
};

/// A pair called `name` abreast about (x, y), 0.6 m apart, driving +x at `speed_m_s`.
fn pair(name: &str, x: f64, y: f64, speed_m_s: f64) -> ClusterBlueprint {
    ClusterBlueprint {
        mission: MissionSpec::Velocity {
            centroid_velocity_m_s: (speed_m_s, 0.0),
            d_m: Some(0.3),
            theta_c_deg: 0.0,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            scale: None,
            phi_deg: None,
        },
        ..ClusterBlueprint::pair(
            name,
            "omnibot",
            ClusterSpacePose {
                xc: x,
                yc: y,
                d: 0.3,
                ..Default::default()
            },
        )
    }
}

#[test]
fn a_bad_blueprint_gets_the_scene_files_messages_with_its_field_paths() {
    let mut bad = pair("bad", 0.0, 0.0, 0.1);
    bad.robots[1].pose.x = f64::NAN;
    bad.controller.rate_hz = 0.0;
    let mut law = AvoidanceLaw::default();
    law.0.exponent = 0.5;
    bad.avoidance = Some(law);
    bad.robots[0].chassis = "tank".into();
    let errors = bad.check().unwrap_err();
    let paths: Vec<String> = errors.0.iter().map(|e| e.path.to_string()).collect();
    for path in [
        "robots[0].chassis",
        "robots[1].pose.x",
        "controller.rate_hz",
        "avoidance.exponent",
    ] {
        assert!(paths.iter().any(|p| p == path), "{path} not in {paths:?}");
    }
    // The same fault in a scene file gets the same message, located in the file.
    let scene = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_iv_b_rotational.ron"),
    )
    .unwrap()
    .replace("rate_hz: 2.0", "rate_hz: 0.0");
    let file_errors = parse_scene(&scene, "edited.ron").unwrap_err();
    let from_file = file_errors
        .0
        .iter()
        .find(|e| e.field == "clusters[0].controller.rate_hz")
        .expect("the file's rate error");
    let from_code = errors
        .0
        .iter()
        .find(|e| e.path.to_string() == "controller.rate_hz")
        .unwrap();
    assert_eq!(from_file.message, from_code.message);
    assert_eq!(from_file.help, from_code.help);
    assert!(from_file.line > 1 && from_file.to_string().starts_with("edited.ron:"));
    // A bad obstacle too.
    let errors =
        clusterspace::scene::check_obstacle(&ObstacleSpec::post((1.0, 1.0), -0.1)).unwrap_err();
    assert_eq!(errors.0[0].path.to_string(), "shape.radius_m");
}

#[test]
fn two_clusters_spawned_from_code_are_both_in_the_report() {
    let mut sim = HeadlessSim::new(240.0);
    let a = sim.spawn_cluster(&pair("north", 0.0, 2.0, 0.1)).unwrap();
    let b = sim.spawn_cluster(&pair("south", 0.0, -2.0, 0.05)).unwrap();
    sim.run_for(10.0);
    let report = sim.report("two pairs");
    let names: Vec<&str> = report.clusters.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["north", "south"]);
    assert_eq!(report.cluster, report.clusters[0]);
    let [north, south] = [&report.clusters[0], &report.clusters[1]];
    assert!(
        (north.final_centroid[0] - 1.0).abs() < 0.1 && (north.final_centroid[1] - 2.0).abs() < 0.05,
        "{north:?}"
    );
    assert!(
        (south.final_centroid[0] - 0.5).abs() < 0.1 && (south.final_centroid[1] + 2.0).abs() < 0.05,
        "{south:?}"
    );
    assert!(
        north.max_abs_separation_error_m < Some(0.02)
            && south.max_abs_separation_error_m < Some(0.02)
    );
    // Their state is readable as components.
    for cluster in [a.cluster, b.cluster] {
        let estimate = sim.world().get::<ClusterEstimate>(cluster).unwrap();
        assert!(
            estimate
                .pose
                .as_ref()
                .is_some_and(|c| (c[2] - 0.3).abs() < 0.01)
        );
        let updates = sim.world().get::<ControllerClock>(cluster).unwrap().updates;
        assert!(updates >= 19, "{updates} controller updates");
        let command = sim.world().get::<ClusterCommand>(cluster).unwrap();
        assert!(command.total[0] > 0.0);
    }
    // And in the time series, one per cluster.
    let series = sim.series();
    assert_eq!(series.clusters.len(), 2);
    assert!(series.clusters.iter().all(|c| c.rows.len() >= 99));
}

#[test]
fn clusters_and_obstacles_spawn_from_commands_and_avoid() {
    use bevy::ecs::system::RunSystemOnce;
    let mut sim = HeadlessSim::new(240.0);
    let spawn = sim.world_mut().run_system_once(|mut commands: Commands| {
        // A post just beside robot 1's line, and a pair with the avoidance law on.
        commands
            .spawn_obstacle(&ObstacleSpec::post((1.0, 0.42), 0.05).named("post"))
            .unwrap();
        let mut avoiding = pair("avoiding", 0.0, 0.0, 0.1);
        // r = 2: the repulsion balances the 0.1 m/s drive 0.3 m from a robot's centre.
        let mut law = AvoidanceLaw::default();
        law.0.gain = 0.03;
        avoiding.avoidance = Some(law);
        commands.spawn_cluster(&avoiding).unwrap()
    });
    // The same entities as HeadlessSim::spawn_cluster returns: the cluster and its robots.
    let entities = spawn.unwrap();
    let cluster = sim
        .world()
        .get::<Cluster>(entities.cluster)
        .expect("spawned at once");
    assert_eq!(cluster.robots, entities.robots);
    assert!(entities.robots.iter().all(|&r| {
        sim.world()
            .get::<clusterspace::chassis::Chassis>(r)
            .is_some()
    }));
    sim.run_for(20.0);
    let report = sim.report("post");
    assert_eq!(report.collisions, 0, "{report:?}");
    let clearance = report.min_clearance_m.expect("an obstacle");
    assert!(clearance > 0.05, "clearance {clearance}");
    assert!(
        report.cluster.final_centroid[0] > 1.5,
        "{:?}",
        report.cluster
    );
    // Without avoidance the same pair hits the post.
    let mut sim = HeadlessSim::new(240.0);
    sim.spawn_obstacle(&ObstacleSpec::post((1.0, 0.42), 0.05))
        .unwrap();
    let mut blind = pair("blind", 0.0, 0.0, 0.1);
    blind.avoidance = None;
    sim.spawn_cluster(&blind).unwrap();
    sim.run_for(20.0);
    assert!(sim.report("post").collisions > 0);
}

/// The app's own input: a "stick" resource that a game would fill from a gamepad.
#[derive(Resource, Default)]
struct Stick(f64);

fn drive_from_stick(stick: Res<Stick>, mut pilots: Query<&mut PilotInput, With<Cluster>>) {
    for mut pilot in &mut pilots {
        pilot.0 = ClusterSpaceVelocity {
            yc_dot: 0.1 * stick.0,
            ..Default::default()
        }
        .into();
    }
}

#[test]
fn an_apps_own_input_system_pilots_a_cluster() {
    let mut sim = HeadlessSim::new(240.0);
    sim.app_mut()
        .init_resource::<Stick>()
        .add_systems(FixedUpdate, drive_from_stick);
    let piloted = ClusterBlueprint::default();
    assert_eq!(piloted.mission, MissionSpec::Pilot);
    let entities = sim.spawn_cluster(&piloted).unwrap();
    sim.run_for(5.0);
    let yc = |sim: &HeadlessSim| {
        sim.world()
            .get::<ClusterEstimate>(entities.cluster)
            .unwrap()
            .pose
            .as_ref()
            .unwrap()
            .yc()
    };
    assert!(
        yc(&sim).abs() < 0.01,
        "holds still without input: {}",
        yc(&sim)
    );
    sim.world_mut().resource_mut::<Stick>().0 = 1.0;
    sim.run_for(10.0);
    let moved = yc(&sim);
    assert!(
        (moved - 1.0).abs() < 0.15,
        "10 s at 0.1 m/s took it to y = {moved}"
    );
}

/// A post of 5 cm radius at `post`, `blueprint` driving +x for `seconds`: the report.
fn past_a_post(blueprint: &ClusterBlueprint, post: (f64, f64), seconds: f64) -> RunReport {
    let mut sim = HeadlessSim::new(240.0);
    sim.spawn_obstacle(&ObstacleSpec::post(post, 0.05)).unwrap();
    sim.spawn_cluster(blueprint).unwrap();
    sim.run_for(seconds);
    sim.report("post")
}

/// Asserts that `report`'s cluster passed its post (at x = 1.5 m) with no contact.
fn assert_passed_without_contact(report: &RunReport, what: &str) {
    let clearance_m = report.min_clearance_m.expect("an obstacle");
    let x_m = report.cluster.final_centroid[0];
    assert!(
        report.collisions == 0 && clearance_m > 0.02 && x_m > 2.0,
        "{what}: {} contacts, {clearance_m:.3} m clear, ends at x = {x_m:.2} m",
        report.collisions
    );
}

#[test]
fn a_pairs_defaults_take_it_round_a_post_anywhere_across_its_path() {
    let pair = ClusterBlueprint {
        mission: MissionSpec::pair_velocity((0.1, 0.0), 0.25),
        ..ClusterBlueprint::default()
    };
    for y in [0.4, 0.3, 0.2, 0.15, 0.05, 0.0, -0.25] {
        let report = past_a_post(&pair, (1.5, y), 30.0);
        assert_passed_without_contact(&report, &format!("post at y = {y} m"));
    }
    // The same pair with a scene file's defaults (0.5/s on xc and yc, no avoidance)
    // touches the post in robot 1's path.
    let stiff = ClusterBlueprint {
        controller: ControllerSpec::default(),
        avoidance: None,
        ..pair
    };
    assert!(past_a_post(&stiff, (1.5, 0.3), 30.0).collisions > 0);
}

#[test]
fn a_triangles_and_a_formations_defaults_take_them_round_a_post() {
    let mut triangle =
        ClusterBlueprint::triangle("tri", "omnibot", (0.8, 0.8, 60.0), (0.0, 0.0), 90.0).unwrap();
    triangle.mission = MissionSpec::velocity((0.1, 0.0), 90.0);
    // Posts off the centre line: one dead ahead of a lone leading robot is the symmetric
    // field's local minimum (the limits the paper lists), which an `escape` gets out of.
    for y in [0.1, 0.3, -0.3] {
        let report = past_a_post(&triangle, (1.5, y), 40.0);
        assert_passed_without_contact(&report, &format!("triangle, post at y = {y} m"));
    }
    let offsets = [
        (0.0, 0.5),
        (0.4, 0.0),
        (-0.4, 0.0),
        (0.4, -0.5),
        (-0.4, -0.5),
    ];
    let mut formation =
        ClusterBlueprint::formation("five", "omnibot", &offsets, (0.0, 0.0), 90.0).unwrap();
    formation.mission = MissionSpec::velocity((0.1, 0.0), 90.0);
    for y in [0.1, 0.45] {
        let report = past_a_post(&formation, (1.5, y), 40.0);
        assert_passed_without_contact(&report, &format!("formation, post at y = {y} m"));
    }
}

#[test]
fn triangle_and_formation_blueprints_place_their_robots_from_the_kinds_geometry() {
    // An equilateral triangle of side 0.8 m heading +x (theta_c = 90 deg) about (1, 2):
    // robot 1 leads by two thirds of the median, robots 2 and 3 trail 0.4 m either side.
    let triangle =
        ClusterBlueprint::triangle("tri", "omnibot", (0.8, 0.8, 60.0), (1.0, 2.0), 90.0).unwrap();
    let plan = triangle.check().unwrap_or_else(|e| panic!("{e}"));
    let median_m = 0.8 * 3f64.sqrt() / 2.0;
    let [r1, r2, r3] = [0, 1, 2].map(|i| plan.robots[i].position_m);
    assert!((r1.0 - (1.0 + 2.0 * median_m / 3.0)).abs() < 1e-9 && (r1.1 - 2.0).abs() < 1e-9);
    assert!((r2.0 - r3.0).abs() < 1e-9 && (r2.1 - r3.1).abs() > 0.8 - 1e-9);
    assert_eq!(triangle.robots[2].name, "tri3");
    // A formation's robots land at its offsets, rotated by theta_c, about the centroid.
    let formation = ClusterBlueprint::formation(
        "line",
        "omnibot",
        &[(0.0, 0.6), (0.0, 0.0), (0.0, -0.6)],
        (3.0, 1.0),
        90.0,
    )
    .unwrap();
    let plan = formation.check().unwrap_or_else(|e| panic!("{e}"));
    let xs: Vec<f64> = plan.robots.iter().map(|r| r.position_m.0).collect();
    assert!(
        (xs[0] - 3.6).abs() < 1e-9 && (xs[2] - 2.4).abs() < 1e-9,
        "{xs:?}"
    );
    // Shapes that place no robots are refused at the kind.
    let flat = ClusterBlueprint::triangle("flat", "omnibot", (0.8, 0.8, 180.0), (0.0, 0.0), 0.0);
    let errors = flat.unwrap_err();
    assert_eq!(errors.0[0].path.to_string(), "kind", "{errors}");
    let stacked =
        ClusterBlueprint::formation("one", "omnibot", &[(0.0, 0.0), (0.0, 0.0)], (0.0, 0.0), 0.0);
    assert!(
        stacked.unwrap_err().0[0]
            .path
            .to_string()
            .starts_with("kind")
    );
}

#[test]
fn a_triangle_given_a_pairs_gains_is_refused_naming_each_of_its_gains_once() {
    let mut triangle =
        ClusterBlueprint::triangle("tri", "omnibot", (0.8, 0.8, 60.0), (0.0, 0.0), 0.0).unwrap();
    triangle.controller = ControllerSpec::default();
    let errors = triangle.check().unwrap_err();
    let d = errors
        .0
        .iter()
        .find(|e| e.path.to_string() == "controller.gains.d")
        .unwrap_or_else(|| panic!("{errors}"));
    assert_eq!(
        d.help, "its gains are xc, yc, theta_c, phi, p, q, beta",
        "{errors}"
    );
}

#[test]
fn a_mission_built_for_another_kind_names_the_constructor_of_the_right_one() {
    let mut triangle =
        ClusterBlueprint::triangle("t", "omnibot", (0.5, 0.5, 60.0), (0.0, 0.0), 0.0).unwrap();
    triangle.mission = MissionSpec::pair_velocity((0.1, 0.0), 0.25);
    let text = triangle.check().unwrap_err().to_string();
    assert!(
        text.contains("mission.d_m") && text.contains("MissionSpec::velocity("),
        "{text}"
    );
    let pair = ClusterBlueprint {
        mission: MissionSpec::velocity((0.1, 0.0), 0.0),
        ..default()
    };
    let text = pair.check().unwrap_err().to_string();
    assert!(text.contains("MissionSpec::pair_velocity("), "{text}");
}
