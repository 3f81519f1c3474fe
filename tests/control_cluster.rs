//! Tests for the closed loop: the cluster-space controller holds the cluster's shape while
//! it moves, for omniwheel and differential-drive pairs, turns omni robots with their
//! cluster, brings a differential-drive pair to rest on its goal, avoids obstacles, scales
//! commands the wheels cannot follow as one, runs at its own rate and stops the robots when
//! it has no estimate.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use clusterspace::chassis::{ChassisModel, amigobot, omnibot};
use clusterspace::control::{
    AvoidanceLaw, Cluster, ClusterAvoidance, ClusterCommand, ClusterReference, ControlStatus,
    ControllerClock, ControllerRate, Escape, Obstacle, PointOffset, PoseSensing, ProportionalLaw,
    SafetyLayer,
};
use clusterspace::math::{
    AngularLaw, AvoidanceParams, ClusterController, ClusterKind, ClusterSpacePose,
    ClusterSpaceVelocity, Mission, PlacedShape, RobotSpacePose, Shape, Waypoint, angle_difference,
    forward_kinematics, inverse_kinematics,
};
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::parse_scene;
use clusterspace::sim::DEFAULT_PHYSICS_RATE_HZ;
use common::*;
use nalgebra::Point2;

/// Spawns a cluster of two `model` robots at `start` (headings from its phi), moving at
/// `velocity` with that shape, and returns (cluster, robot 1, robot 2).
fn spawn_cluster(
    app: &mut App,
    model: ChassisModel,
    start: ClusterSpacePose,
    velocity: [f64; 2],
    rate_hz: f64,
    avoidance: Option<AvoidanceParams>,
) -> (Entity, Entity, Entity) {
    let r = inverse_kinematics(&start).unwrap();
    let [h1, h2] = r.headings_rad();
    let a = spawn_robot(app, model.clone(), r.x1 as f32, r.y1 as f32, h1 as f32);
    let b = spawn_robot(app, model, r.x2 as f32, r.y2 as f32, h2 as f32);
    let mut law = ClusterController::uniform(&ClusterKind::Pair, 0.4);
    law.gains_per_s[0] = 0.0;
    law.gains_per_s[1] = 0.0;
    let mut cluster = app.world_mut().spawn((
        Cluster {
            kind: ClusterKind::Pair,
            robots: vec![a, b],
            reference: ClusterReference::Mission(Mission::VelocityRegulation {
                start: start.into(),
                centroid_velocity_m_s: velocity,
            }),
        },
        ControllerRate { rate_hz },
        ProportionalLaw {
            law,
            formation_gain_per_s: 0.0,
        },
    ));
    if let Some(avoidance) = avoidance {
        cluster.insert(AvoidanceLaw(avoidance));
    }
    (cluster.id(), a, b)
}

/// The true cluster pose.
fn true_cluster(app: &App, a: Entity, b: Entity) -> ClusterSpacePose {
    let (x1, y1, heading1) = pose(app, a);
    let (x2, y2, heading2) = pose(app, b);
    forward_kinematics(&RobotSpacePose::from_headings(
        [Point2::new(x1, y1), Point2::new(x2, y2)],
        [heading1, heading2],
    ))
    .unwrap()
}

#[test]
fn omni_pair_moves_as_one_holding_its_shape() {
    let mut app = control_app();
    let d = 0.5 * 14.5 * 0.0254;
    let start = ClusterSpacePose {
        d,
        ..Default::default()
    };
    let (_, a, b) = spawn_cluster(&mut app, omnibot(), start, [0.1, 0.0], 2.0, None);
    let mut worst_d: f64 = 0.0;
    let mut worst_theta: f64 = 0.0;
    for _ in 0..ticks(20.0) {
        step(&mut app, 1);
        let c = true_cluster(&app, a, b);
        worst_d = worst_d.max((c.d - d).abs());
        worst_theta = worst_theta.max(c.theta_c.abs());
    }
    let c = true_cluster(&app, a, b);
    assert!(
        (c.xc - 2.0).abs() < 0.1,
        "centroid at x = {} m after 20 s at 0.1 m/s",
        c.xc
    );
    assert!(c.yc.abs() < 0.01, "centroid strayed to y = {}", c.yc);
    assert!(worst_d < 0.01, "d strayed {worst_d} m");
    assert!(
        worst_theta < 1f64.to_radians(),
        "theta_c strayed {worst_theta} rad"
    );
}

#[test]
fn omni_robots_holding_phi_turn_with_their_cluster() {
    let mut app = control_app();
    let d = 0.3;
    let start = ClusterSpacePose {
        d,
        ..Default::default()
    };
    // Abreast (theta_c = 0), both robots facing +x (phi = 0); turn theta_c by +90 deg
    // (clockwise) on the spot, holding phi = 0.
    let (cluster, a, b) = spawn_cluster(&mut app, omnibot(), start, [0.0, 0.0], 2.0, None);
    let turned = ClusterSpacePose {
        theta_c: 90f64.to_radians(),
        ..start
    };
    app.world_mut()
        .get_mut::<Cluster>(cluster)
        .unwrap()
        .reference = ClusterReference::Mission(Mission::Waypoints {
        start: start.into(),
        waypoints: vec![Waypoint {
            pose: turned.into(),
            speed_m_s: 0.05,
        }],
    });
    // The leg takes d * pi/2 / 0.05 = 9.4 s; then settle.
    step(&mut app, ticks(20.0));
    let c = true_cluster(&app, a, b);
    assert!(
        angle_difference(c.theta_c, turned.theta_c).abs() < 2f64.to_radians(),
        "theta_c = {} deg",
        c.theta_c.to_degrees()
    );
    // A clockwise turn of the cluster is a clockwise turn of each robot: its heading
    // (counter-clockwise from +x) goes from 0 to -90 deg.
    for robot in [a, b] {
        let (_, _, heading) = pose(&app, robot);
        assert!(
            angle_difference(heading, -90f64.to_radians()).abs() < 3f64.to_radians(),
            "robot heading {} deg, want -90 deg: it must turn with its cluster",
            heading.to_degrees()
        );
    }
    assert!(
        c.phi1.abs() < 3f64.to_radians() && c.phi2.abs() < 3f64.to_radians(),
        "{c:?}"
    );
}

#[test]
fn a_command_beyond_the_wheels_is_scaled_as_one_and_keeps_the_separation() {
    use clusterspace::control::PilotInput;
    let mut app = control_app();
    let d = 0.5;
    let start = ClusterSpacePose {
        d,
        ..Default::default()
    };
    // A 10 Hz controller, so that the chord of a held command on the turn stays small.
    let (cluster, a, b) = spawn_cluster(&mut app, omnibot(), start, [0.0, 0.0], 10.0, None);
    app.world_mut()
        .get_mut::<Cluster>(cluster)
        .unwrap()
        .reference = ClusterReference::Pilot {
        start: start.into(),
    };
    // Robot 1 is asked for (0.5 + d * 0.6, 0.4) = (0.8, 0.4) m/s, robot 2 for (0.2, 0.4):
    // robot 1 beyond the omnibot's wheels, robot 2 within them. Clipped robot by robot,
    // robot 1 would fall behind across the separation line and d would shrink.
    app.world_mut().entity_mut(cluster).insert(PilotInput(
        ClusterSpaceVelocity {
            xc_dot: 0.5,
            yc_dot: 0.4,
            theta_c_dot: 0.6,
            ..Default::default()
        }
        .into(),
    ));
    // Clipped robot by robot the separation strays by 17 cm in these 4 s; scaled as one,
    // by 2 cm while robot 1 accelerates at its torque limit and about 1 cm after.
    let mut worst_separation_error: f64 = 0.0;
    let mut worst_after_launch: f64 = 0.0;
    let mut scaled = 0;
    for tick in 0..ticks(4.0) {
        step(&mut app, 1);
        let c = true_cluster(&app, a, b);
        let separation_error = 2.0 * (c.d - d).abs();
        worst_separation_error = worst_separation_error.max(separation_error);
        if tick > ticks(0.5) {
            worst_after_launch = worst_after_launch.max(separation_error);
        }
        let command = app.world().get::<ClusterCommand>(cluster).unwrap();
        if command.scale < 1.0 {
            scaled += 1;
        }
    }
    let command = app.world().get::<ClusterCommand>(cluster).unwrap();
    let clock = app.world().get::<ControllerClock>(cluster).unwrap();
    assert!(
        command.scaled_updates >= 30 && scaled > ticks(3.0),
        "the command must have been scaled: {} of {} updates",
        command.scaled_updates,
        clock.updates
    );
    assert!(
        worst_separation_error < 0.025 && worst_after_launch < 0.015,
        "separation strayed {worst_separation_error} m ({worst_after_launch} m after the \
         launch) while the command was scaled"
    );
}

#[test]
fn differential_drive_pair_drives_abreast_with_headings_following() {
    let mut app = control_app();
    // The paper's IV.A: 12 m apart, theta_c = 0 (abreast across +x), 10 m/min along +x.
    let start = ClusterSpacePose {
        d: 6.0,
        ..Default::default()
    };
    let speed = 10.0 / 60.0;
    let (_, a, b) = spawn_cluster(&mut app, amigobot(), start, [speed, 0.0], 3.0, None);
    step(&mut app, ticks(10.0));
    let mut worst_d: f64 = 0.0;
    let mut worst_theta: f64 = 0.0;
    for _ in 0..ticks(30.0) {
        step(&mut app, 1);
        let c = true_cluster(&app, a, b);
        worst_d = worst_d.max((c.d - 6.0).abs());
        worst_theta = worst_theta.max(c.theta_c.abs());
    }
    assert!(worst_d < 0.05, "d strayed {worst_d} m");
    assert!(
        worst_theta < 0.5f64.to_radians(),
        "theta_c strayed {worst_theta} rad"
    );
    for robot in [a, b] {
        let (_, _, heading) = pose(&app, robot);
        assert!(
            heading.abs() < 0.05,
            "heading {heading} should follow the motion (+x)"
        );
        let (forward, _, _) = body_velocity(&app, robot);
        assert!((forward - speed).abs() < 0.01, "forward speed {forward}");
    }
}

/// An AmigoBot pair abreast, sent 1 m east and 0.3 m north, to hold there.
const AMIGOBOT_PAIR_TO_A_POINT: &str = r#"Scene(
    name: "amigobot_pair_to_a_point",
    duration_s: 90.0,
    world: (min: (0.0, 0.0), max: (4.0, 4.0)),
    robots: [
        (name: "left", chassis: "amigobot", pose: (x: 1.0, y: 2.25)),
        (name: "right", chassis: "amigobot", pose: (x: 1.0, y: 1.75)),
    ],
    clusters: [(
        robots: ["left", "right"],
        mission: Waypoints(waypoints: [(xc: 2.0, yc: 2.3, d_m: 0.25, speed_m_s: 0.1)]),
        controller: (rate_hz: 4.0, gains: (xc: 0.5, yc: 0.5, d: 0.5, theta_c: 0.5)),
    )],
)
"#;

#[test]
fn differential_drive_pair_comes_to_rest_on_its_goal_instead_of_circling_it() {
    // The AmigoBot's centre of mass, its position, is 19.5 mm behind its axle: the
    // point-offset mapping alone leaves each robot circling its target some 6 cm off.
    let scene = parse_scene(AMIGOBOT_PAIR_TO_A_POINT, "amigobot_pair_to_a_point.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.run_for(30.0);
    let (mut farthest_m, mut turned_rad) = (0.0f64, 0.0f64);
    let mut headings: Option<[f64; 2]> = None;
    while sim.time_s() < 90.0 {
        sim.run_for(0.5);
        let row = sim.series().clusters[0].rows.last().unwrap().clone();
        let c = &row.true_cluster;
        farthest_m = farthest_m.max((c[0] - 2.0).hypot(c[1] - 2.3));
        let now = [
            row.true_robots[0].heading_rad(),
            row.true_robots[1].heading_rad(),
        ];
        let first = *headings.get_or_insert(now);
        for (a, b) in first.iter().zip(now) {
            turned_rad = turned_rad.max(angle_difference(b, *a).abs());
        }
    }
    assert!(farthest_m < 0.005, "strayed {farthest_m} m from the goal");
    // Circling turns the robots round and round; holding, they creep a few degrees.
    assert!(turned_rad < 0.2, "a robot turned {turned_rad} rad at rest");
}

#[test]
fn avoidance_keeps_the_omni_pair_off_an_obstacle_in_its_path() {
    let d = 0.5 * 14.5 * 0.0254;
    let run = |avoid: bool| {
        let mut app = control_app();
        let start = ClusterSpacePose {
            d,
            ..Default::default()
        };
        // With r = 2 the repulsion K/|P| balances the 0.1 m/s feed-forward at |P| = K / 0.1:
        // 0.25 m from the robot's centre, outside its 0.15 m body.
        let params = AvoidanceParams::paper(0.025, 2.0, AngularLaw::NORMALISED);
        let (_, a, b) = spawn_cluster(
            &mut app,
            omnibot(),
            start,
            [0.1, 0.0],
            2.0,
            avoid.then_some(params),
        );
        // A post of 5 cm radius straight ahead of robot 1 (at y = +d).
        let outline = PlacedShape {
            shape: Shape::Circle { radius_m: 0.05 },
            position_m: Point2::new(1.0, d),
            rotation_rad: 0.0,
        };
        app.world_mut().spawn((
            Obstacle {
                outline: outline.clone(),
                gain: None,
                mapped: true,
            },
            bevy_rapier2d::prelude::RigidBody::Fixed,
            bevy_rapier2d::prelude::Collider::ball(0.05),
            Transform::from_xyz(1.0, d as f32, 0.0),
        ));
        let mut min_clearance = f64::INFINITY;
        for _ in 0..ticks(25.0) {
            step(&mut app, 1);
            for robot in [a, b] {
                let (x, y, _) = pose(&app, robot);
                let clearance = outline.signed_distance(Point2::new(x, y)) - 0.15;
                min_clearance = min_clearance.min(clearance);
            }
        }
        let past = [a, b]
            .map(|robot| pose(&app, robot).0)
            .into_iter()
            .fold(f64::MAX, f64::min);
        (min_clearance, true_cluster(&app, a, b), past)
    };
    let (blocked, _, _) = run(false);
    assert!(
        blocked < 0.0,
        "without avoidance robot 1 should hit the post: {blocked}"
    );
    let (clear, after, rearmost_x) = run(true);
    assert!(
        clear > 0.02,
        "with avoidance the robots keep {clear} m off the post"
    );
    // Velocity regulation has no position feedback on xc: the time spent going round the
    // post is not made up, but both robots must be well past it.
    assert!(
        rearmost_x > 1.0 + 0.05 + 0.15 + 0.1,
        "both robots should be past the post at x = 1 m: the rearmost is at {rearmost_x} m"
    );
    assert!(
        (after.d - d).abs() < 0.02,
        "with its shape: d = {}",
        after.d
    );
}

#[test]
fn removing_the_avoidance_law_switches_avoidance_off_and_inserting_it_back_on() {
    let mut app = control_app();
    let d = 0.25;
    let start = ClusterSpacePose {
        d,
        ..Default::default()
    };
    let params = AvoidanceParams::paper(0.025, 2.0, AngularLaw::Off);
    let (cluster, _, _) = spawn_cluster(&mut app, omnibot(), start, [0.1, 0.0], 2.0, Some(params));
    app.world_mut().spawn((
        Obstacle {
            outline: PlacedShape {
                shape: Shape::Circle { radius_m: 0.05 },
                position_m: Point2::new(0.6, d),
                rotation_rad: 0.0,
            },
            gain: None,
            mapped: true,
        },
        bevy_rapier2d::prelude::RigidBody::Fixed,
        bevy_rapier2d::prelude::Collider::ball(0.05),
        Transform::from_xyz(0.6, d as f32, 0.0),
    ));
    let repulsion = |app: &App| {
        app.world()
            .get::<ClusterAvoidance>(cluster)
            .unwrap()
            .repulsion
            .clone()
    };
    step(&mut app, ticks(1.0));
    assert!(repulsion(&app).is_some(), "the law is on: a repulsion");
    app.world_mut().entity_mut(cluster).remove::<AvoidanceLaw>();
    step(&mut app, ticks(1.0));
    assert_eq!(repulsion(&app), None, "no law, no repulsion");
    app.world_mut()
        .entity_mut(cluster)
        .insert(AvoidanceLaw(params));
    step(&mut app, ticks(1.0));
    assert!(repulsion(&app).is_some(), "on again");
}

#[test]
fn each_setting_component_checks_its_own_rules_at_its_field() {
    let rate = ControllerRate { rate_hz: 0.0 };
    assert_eq!(rate.check()[0].field, ["rate_hz"]);
    assert!(ControllerRate::default().check().is_empty());
    let law = ProportionalLaw::uniform(&ClusterKind::Pair, 0.5);
    assert!(law.check(&ClusterKind::Pair).is_empty());
    let wrong = law.check(&ClusterKind::Triangle);
    assert_eq!(wrong[0].field, ["law"], "{wrong:?}");
    assert!(wrong[0].fix.contains("theta_c"), "{}", wrong[0].fix);
    assert!(
        !ProportionalLaw::default()
            .check(&ClusterKind::Pair)
            .is_empty(),
        "the default law has no gains: a cluster is given its kind's"
    );
    let mut avoidance = AvoidanceLaw::default();
    assert!(avoidance.check().is_empty());
    avoidance.0.exponent = 0.5;
    assert_eq!(avoidance.check()[0].field, ["exponent"]);
    let mut safety = SafetyLayer::default();
    safety.0.rate_per_s = -1.0;
    assert_eq!(safety.check()[0].field, ["rate_per_s"]);
    assert!(Escape::default().check().is_empty());
    let offset = PointOffset { offset_m: f64::NAN };
    assert_eq!(offset.check()[0].field, ["offset_m"]);
}

#[test]
fn controller_runs_at_its_rate_and_commands_are_held_between_updates() {
    let mut app = control_app();
    let start = ClusterSpacePose {
        d: 1.0,
        ..Default::default()
    };
    let (cluster, a, _) = spawn_cluster(&mut app, omnibot(), start, [0.1, 0.0], 2.0, None);
    step(&mut app, ticks(10.0));
    let updates = app.world().get::<ControllerClock>(cluster).unwrap().updates;
    assert!(
        (updates as i64 - 20).abs() <= 1,
        "{updates} updates in 10 s at 2 Hz"
    );
    let command = |app: &App| {
        app.world()
            .get::<clusterspace::chassis::DriveCommand>(a)
            .copied()
    };
    let before = command(&app);
    let mut changes = 0;
    let mut last = before;
    for _ in 0..(DEFAULT_PHYSICS_RATE_HZ as usize) {
        step(&mut app, 1);
        if command(&app) != last {
            changes += 1;
            last = command(&app);
        }
    }
    assert!(
        changes <= 2,
        "the command changed {changes} times in 1 s at 2 Hz"
    );
}

#[test]
fn without_an_estimate_the_robots_are_told_to_stop() {
    let mut app = control_app();
    app.insert_resource(clusterspace::sensors::OverheadTracker {
        footprint_min_m: Vec2::new(100.0, 100.0),
        footprint_max_m: Vec2::new(101.0, 101.0),
        ..Default::default()
    });
    let start = ClusterSpacePose {
        d: 0.5,
        ..Default::default()
    };
    let (cluster, a, b) = spawn_cluster(&mut app, omnibot(), start, [0.2, 0.0], 2.0, None);
    for robot in [a, b] {
        app.world_mut().entity_mut(robot).insert((
            PoseSensing::Vision,
            clusterspace::sensors::VisionTarget::Robot,
        ));
    }
    step(&mut app, ticks(3.0));
    let status = app.world().get::<ControlStatus>(cluster).unwrap();
    assert_eq!(*status, ControlStatus::NoEstimate);
    let c = true_cluster(&app, a, b);
    assert!(
        c.xc.abs() < 1e-3,
        "the cluster moved to {} without an estimate",
        c.xc
    );
    assert!(angle_difference(c.theta_c, 0.0).abs() < 1e-3);
}

#[test]
fn a_pilots_rates_drive_the_cluster_in_cluster_space() {
    use clusterspace::control::PilotInput;
    let mut app = control_app();
    let start = ClusterSpacePose {
        d: 0.5,
        ..Default::default()
    };
    let (cluster, a, b) = spawn_cluster(&mut app, omnibot(), start, [0.0, 0.0], 2.0, None);
    {
        let mut c = app.world_mut().get_mut::<Cluster>(cluster).unwrap();
        c.reference = ClusterReference::Pilot {
            start: start.into(),
        };
    }
    {
        let mut p = app.world_mut().get_mut::<ProportionalLaw>(cluster).unwrap();
        p.law.gains_per_s[0] = 0.5;
        p.law.gains_per_s[1] = 0.5;
    }
    // Forward in +y, turning theta_c at 0.05 rad/s, growing d at 0.01 m/s, for 10 s.
    app.world_mut().entity_mut(cluster).insert(PilotInput(
        ClusterSpaceVelocity {
            yc_dot: 0.1,
            theta_c_dot: 0.05,
            d_dot: 0.01,
            ..Default::default()
        }
        .into(),
    ));
    step(&mut app, ticks(10.0));
    let c = true_cluster(&app, a, b);
    assert!(
        (c.yc - 1.0).abs() < 0.1,
        "yc = {} after 10 s at 0.1 m/s",
        c.yc
    );
    assert!(
        (c.theta_c - 0.5).abs() < 0.08,
        "theta_c = {} after 10 s at 0.05 rad/s",
        c.theta_c
    );
    assert!(
        (c.d - 0.6).abs() < 0.02,
        "d = {} after 10 s at 0.01 m/s",
        c.d
    );
    // Stick released: the cluster holds where the pilot left it.
    app.world_mut()
        .entity_mut(cluster)
        .insert(PilotInput::default());
    step(&mut app, ticks(5.0));
    let held = true_cluster(&app, a, b);
    assert!((held.yc - c.yc).abs() < 0.05, "drifted to yc = {}", held.yc);
}

/// Ticks in which each of a cluster's controller components changed, counted after the
/// controller's last set.
#[derive(Resource, Default, Debug)]
struct ChangedTicks {
    ticks: u32,
    clock: u32,
    desired: u32,
    nominal: u32,
    seen: u32,
    avoidance: u32,
    command: u32,
}

/// A cluster's controller components, with their change ticks.
type ControllerRefs = (
    Ref<'static, ControllerClock>,
    Ref<'static, clusterspace::control::ClusterDesired>,
    Ref<'static, clusterspace::control::NominalCommand>,
    Ref<'static, clusterspace::control::SeenObstacles>,
    Ref<'static, clusterspace::control::ClusterAvoidance>,
    Ref<'static, ClusterCommand>,
);

fn count_changes(mut counts: ResMut<ChangedTicks>, clusters: Query<ControllerRefs>) {
    let (clock, desired, nominal, seen, avoidance, command) = clusters.single().unwrap();
    let c = &mut *counts;
    c.ticks += 1;
    for (changed, count) in [
        (clock.is_changed(), &mut c.clock),
        (desired.is_changed(), &mut c.desired),
        (nominal.is_changed(), &mut c.nominal),
        (seen.is_changed(), &mut c.seen),
        (avoidance.is_changed(), &mut c.avoidance),
        (command.is_changed(), &mut c.command),
    ] {
        *count += u32::from(changed);
    }
}

#[test]
fn each_controller_component_changes_only_when_its_step_writes_it() {
    use clusterspace::control::ControlSystems;
    use clusterspace::runner::HeadlessSim;
    let scene = clusterspace::scene::parse_scene(SMALL_SCENE, "small.ron").unwrap();
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.app_mut()
        .init_resource::<ChangedTicks>()
        .add_systems(FixedUpdate, count_changes.after(ControlSystems::Command));
    sim.run_for(5.0);
    let cluster = sim.scene_entities().unwrap().clusters[0];
    let updates = sim.world().get::<ControllerClock>(cluster).unwrap().updates as u32;
    let c = sim.world().resource::<ChangedTicks>();
    // A 2 Hz controller in a 240 Hz tick: 10 or 11 updates in 5 s.
    assert!((10..=11).contains(&updates), "{updates} updates");
    assert_eq!(
        (c.ticks, c.clock),
        (1200, 1200),
        "the clock runs every tick: {c:?}"
    );
    for (name, count) in [
        ("desired", c.desired),
        ("nominal", c.nominal),
        ("seen", c.seen),
        ("avoidance", c.avoidance),
        ("command", c.command),
    ] {
        assert_eq!(count, updates, "{name} changed in {count} ticks: {c:?}");
    }
}
