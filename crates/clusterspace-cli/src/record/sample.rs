//! The samples' systems, one per topic group, in `TickSystems::Record` at the
//! recording's rate: [`begin_sample`] decides that a sample is due and what its sinks
//! take; [`sample_robots`] (`/tf`'s robot frames, `/robots`, `/odometry`, `/estimate`,
//! `/sonar`), [`sample_clusters`] (`/tf`'s cluster frames, `/avoidance`,
//! `/cluster/<name>`), [`sample_plans`] (`/plan`) and [`sample_obstacles`] (`/obstacles`)
//! read the world into it; [`queue_sample`] hands it to the publisher thread. Only what a
//! sink takes is read: a file takes every channel, a live server the ones its viewers
//! subscribe to.

use bevy::ecs::query::QueryData;
use bevy::prelude::*;
use foxglove::RawChannel;
use foxglove::messages::{
    Color, LinePrimitive, Point3, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive,
    Vector3,
};

use super::cluster_state::ClusterState;
use super::publisher::{Arrow, Outgoing, PlanePose, Sample, pose, stamp};
use super::{LIVE_RESEND_PERIOD_S, Recording, name_of};
use clusterspace::chassis::{Chassis, OdometryReading};
use clusterspace::control::{ClusterRead, ClusterReadItem, Obstacle, RobotFilter};
use clusterspace::math::{ClusterVector, RobotPose, wrap_angle};
use clusterspace::scene::SceneEntities;
use clusterspace::sensors::{SonarReadings, SonarRing};
use clusterspace::sim::{SampleClock, heading_rad, robot_pose};

/// What the recorder reads of each robot.
#[derive(QueryData)]
pub(super) struct RecordedRobot {
    entity: Entity,
    name: Option<&'static Name>,
    transform: &'static Transform,
    ring: Option<&'static SonarRing>,
    readings: Option<&'static SonarReadings>,
    odometry: Option<&'static OdometryReading>,
    filter: Option<&'static RobotFilter>,
}

/// A sample being read: what its sinks take, and whether the rare messages (`/plan`,
/// `/obstacles`) are due again for viewers that joined late.
pub(super) struct PendingSample {
    sample: Sample,
    now_s: f64,
    resend: bool,
    tf: bool,
    odometry: bool,
    estimate: bool,
    avoidance: bool,
    obstacles: bool,
    plan: bool,
}

/// Whether a sample is being read this tick: the run condition of the steps after
/// [`begin_sample`].
pub(super) fn sample_pending(recording: Option<Res<Recording>>) -> bool {
    recording.is_some_and(|r| r.pending.is_some())
}

/// `TickSystems::Record`, first: when a sample is due at the recording's rate, starts
/// it, stamped with simulated time, with the roster of the robots (a scene's in its
/// order, then any others in entity order) and clusters.
pub(super) fn begin_sample(
    time: Res<Time>,
    recording: Option<ResMut<Recording>>,
    robots: Query<(Entity, Option<&Name>), With<Chassis>>,
    clusters: Query<ClusterRead>,
    scene: Option<Res<SceneEntities>>,
) {
    let Some(mut recording) = recording else {
        return;
    };
    let now_s = time.elapsed_secs_f64();
    let rate = recording.rate_hz;
    if !recording
        .clock
        .get_or_insert_with(|| SampleClock::new(rate, now_s))
        .due(now_s)
    {
        return;
    }
    let resend = recording.live.is_some()
        && recording
            .resend_clock
            .get_or_insert_with(|| SampleClock::new(1.0 / LIVE_RESEND_PERIOD_S, now_s))
            .due(now_s);
    let channels = &*recording.channels;
    let (tf, send_robots, odometry, estimate, sonar) = (
        channels.tf.has_sinks(),
        channels.robots.has_sinks(),
        channels.odometry.has_sinks(),
        channels.estimate.has_sinks(),
        channels.sonar.has_sinks(),
    );
    let (avoidance, obstacles, plan) = (
        channels.avoidance.has_sinks(),
        channels.obstacles.has_sinks(),
        channels.plan.has_sinks(),
    );
    let mut robot_list = Vec::new();
    if tf || send_robots || odometry || estimate || sonar {
        let in_scene = scene.as_deref().map_or(&[][..], |s| &s.robots[..]);
        robot_list.extend(in_scene.iter().filter_map(|e| robots.get(*e).ok()));
        if robot_list.len() < robots.iter().len() {
            let mut others: Vec<_> = robots.iter().filter(|r| !in_scene.contains(&r.0)).collect();
            others.sort_by_key(|r| r.0);
            robot_list.extend(others);
        }
    }
    if !recording.roster_is(&robot_list, &clusters) {
        recording.make_roster(&robot_list, &clusters);
    }
    let roster = recording.roster.clone();
    let robot_count = robot_list.len();
    fn wanted<T>(want: bool, n: usize) -> Option<Vec<T>> {
        want.then(|| Vec::with_capacity(n))
    }
    let sample = Sample {
        nanos: (now_s.max(0.0) * 1e9).round() as u64,
        robot_poses: wanted(tf || send_robots, robot_count).unwrap_or_default(),
        send_robots,
        cluster_frames: wanted(tf, roster.clusters.len()),
        odometry: wanted(odometry, robot_count).unwrap_or_default(),
        estimate: wanted(estimate, robot_count).unwrap_or_default(),
        arrows: wanted(avoidance, robot_count),
        echoes: wanted(sonar, 0),
        roster,
        ..Sample::default()
    };
    recording.pending = Some(PendingSample {
        sample,
        now_s,
        resend,
        tf,
        odometry,
        estimate,
        avoidance,
        obstacles,
        plan,
    });
}

/// `TickSystems::Record`, while a sample is read: each robot of the roster's pose (for
/// `/tf` and `/robots`), dead-reckoned pose, filtered pose and sonar echoes of its last
/// ring cycle.
pub(super) fn sample_robots(mut recording: ResMut<Recording>, robots: Query<RecordedRobot>) {
    let Some(pending) = recording.pending.as_mut() else {
        return;
    };
    let roster = pending.sample.roster.clone();
    let poses = pending.tf || pending.sample.send_robots;
    let now_s = pending.now_s;
    let sample = &mut pending.sample;
    for robot in roster.robots.iter().filter_map(|e| robots.get(*e).ok()) {
        if pending.odometry
            && let Some(p) = robot.odometry.and_then(|o| o.pose)
        {
            let at = PlanePose::new(p.position_m.x, p.position_m.y, p.heading_rad());
            sample.odometry.push(at);
        }
        if pending.estimate
            && let Some(b) = robot
                .filter
                .and_then(|f| f.filter.as_ref())
                .map(|f| f.belief())
        {
            sample
                .estimate
                .push(PlanePose::new(b.mean.x, b.mean.y, b.mean.z));
        }
        if poses {
            let t = robot.transform;
            sample.robot_poses.push(PlanePose::new(
                f64::from(t.translation.x),
                f64::from(t.translation.y),
                heading_rad(t),
            ));
        }
        if let (Some(echoes), Some(ring), Some(readings)) =
            (&mut sample.echoes, robot.ring, robot.readings)
        {
            let cycle_s = ring.firing_interval_s * ring.transducers.len() as f64;
            echoes.extend(
                readings
                    .echoes_world_since(now_s - cycle_s)
                    .map(|echo| [f64::from(echo.x), f64::from(echo.y)]),
            );
        }
    }
}

/// `TickSystems::Record`, while a sample is read: each cluster's frame at its true
/// pose, its robots' repulsive velocities as arrows, and its state when its
/// `/cluster/<name>` topic is taken.
pub(super) fn sample_clusters(
    mut recording: ResMut<Recording>,
    robots: Query<&Transform, With<Chassis>>,
    clusters: Query<ClusterRead>,
) {
    let Some(pending) = recording.pending.as_mut() else {
        return;
    };
    let roster = pending.sample.roster.clone();
    let mut truth: Vec<RobotPose> = Vec::new();
    for (k, (c, topics)) in clusters.iter().zip(&roster.cluster_topics).enumerate() {
        let want_state = topics.channel.as_deref().is_some_and(RawChannel::has_sinks);
        if !(pending.tf || pending.avoidance || want_state) {
            continue;
        }
        let cluster = c.cluster;
        truth.clear();
        truth.extend(
            cluster
                .robots
                .iter()
                .map_while(|robot| robots.get(*robot).ok().map(robot_pose)),
        );
        let kind = &cluster.kind;
        let Some(true_cluster) = (truth.len() == cluster.robots.len())
            .then(|| kind.forward_kinematics(&truth).ok())
            .flatten()
        else {
            continue;
        };
        let sample = &mut pending.sample;
        if let Some(frames) = &mut sample.cluster_frames {
            // theta_c is clockwise from +y; the cluster frame's x is world x at theta_c = 0.
            let theta = true_cluster[kind.theta_c_index()];
            frames.push((
                k,
                PlanePose::new(true_cluster.xc(), true_cluster.yc(), -theta),
            ));
        }
        if let Some(arrows) = &mut sample.arrows {
            arrows.extend(avoidance_arrows(&c));
        }
        if want_state {
            sample
                .clusters
                .push((k, cluster_state(&c, true_cluster, pending.now_s)));
        }
    }
}

/// The arrows of `c`'s robots' repulsive velocities, each from where the cluster
/// measures the robot, 10 s of it long (none shorter than a micrometre).
fn avoidance_arrows<'a>(c: &'a ClusterReadItem<'_, '_>) -> impl Iterator<Item = Arrow> + 'a {
    let repulsion = c.avoidance.repulsion.as_ref();
    let velocities = repulsion.map_or(&[][..], |r| &r.robot_repulsion_m_s[..]);
    velocities.iter().enumerate().filter_map(|(k, v)| {
        let Some(Some(measured)) = c.estimate.robots.get(k) else {
            return None;
        };
        let length_m = 10.0 * v.norm();
        (length_m >= 1e-6).then(|| Arrow {
            from: PlanePose::new(measured.position_m.x, measured.position_m.y, v.y.atan2(v.x)),
            length_m,
        })
    })
}

/// `c`'s `/cluster/<name>` state at `now_s`, its true pose `true_cluster`.
fn cluster_state(
    c: &ClusterReadItem<'_, '_>,
    true_cluster: ClusterVector,
    now_s: f64,
) -> ClusterState {
    let kind = &c.cluster.kind;
    let theta = kind.theta_c_index();
    let desired = &c.desired.pose;
    let (theta_error, shape_error) = if desired.0.len() == kind.dimension() {
        (
            wrap_angle(true_cluster[theta] - desired[theta]).to_degrees(),
            kind.shape_error_m(&true_cluster, desired).unwrap_or(0.0),
        )
    } else {
        (0.0, 0.0)
    };
    let avoidance = c
        .avoidance
        .repulsion
        .as_ref()
        .map_or(ClusterVector::zeros(kind.dimension()), |a| {
            a.to_cluster_vector(kind)
        });
    ClusterState {
        avoidance,
        command: c.command.total.clone(),
        command_scale: c.command.scale,
        desired: desired.clone(),
        escapes: c.escape.escapes,
        escaping: c.escape.current.is_some(),
        measured: c.estimate.pose.clone(),
        proportional: c.nominal.0.clone(),
        safety_interventions: c.command.safety_interventions,
        shape_error_m: shape_error,
        status: *c.status,
        theta_c_error_deg: theta_error,
        time_s: now_s,
        truth: true_cluster,
    }
}

/// `TickSystems::Record`, while a sample is read and `/plan` is taken: each `Goal`
/// mission's path when it planned again since it was last sent (or the live server
/// sends it again): the centroid's line and the robots' places at each of its poses.
pub(super) fn sample_plans(mut recording: ResMut<Recording>, clusters: Query<ClusterRead>) {
    let Some(pending) = recording.pending.as_ref() else {
        return;
    };
    if !pending.plan {
        return;
    }
    let (resend, ts) = (pending.resend, stamp(pending.sample.nanos));
    let mut plans = Vec::new();
    for c in &clusters {
        let Some(path) = &c.plan.path else {
            continue;
        };
        let sent = recording
            .published_plans
            .iter()
            .find(|(e, _)| *e == c.entity)
            .map(|(_, n)| *n);
        if sent == Some(c.plan.plans) && !resend {
            continue;
        }
        recording.published_plans.retain(|(e, _)| *e != c.entity);
        recording.published_plans.push((c.entity, c.plan.plans));
        let point = |x: f64, y: f64| Point3 { x, y, z: 0.0 };
        let places = path
            .poses
            .iter()
            .filter_map(|p| c.cluster.kind.inverse_kinematics(p).ok())
            .flatten()
            .map(|r| SpherePrimitive {
                pose: Some(pose(r.position_m.x, r.position_m.y, 0.0)),
                size: Some(Vector3 {
                    x: 0.05,
                    y: 0.05,
                    z: 0.05,
                }),
                color: Some(Color {
                    r: 0.1,
                    g: 0.6,
                    b: 0.2,
                    a: 0.6,
                }),
            })
            .collect();
        plans.push(SceneEntity {
            timestamp: Some(ts),
            frame_id: "world".into(),
            id: recording
                .cluster_topics(c.entity, || name_of(c.entity, c.name), &c.cluster.kind)
                .plan_id
                .clone(),
            lines: vec![LinePrimitive {
                pose: Some(pose(0.0, 0.0, 0.0)),
                thickness: 0.02,
                points: path.poses.iter().map(|p| point(p.xc(), p.yc())).collect(),
                color: Some(Color {
                    r: 0.1,
                    g: 0.6,
                    b: 0.2,
                    a: 1.0,
                }),
                ..Default::default()
            }],
            spheres: places,
            ..Default::default()
        });
    }
    if !plans.is_empty()
        && let Some(pending) = recording.pending.as_mut()
    {
        pending.sample.plans = Some(SceneUpdate {
            deletions: Vec::new(),
            entities: plans,
        });
    }
}

/// `TickSystems::Record`, while a sample is read and `/obstacles` is taken: every
/// obstacle's outline, at the first sample, when obstacles came or went (those gone
/// deleted), and when the live server sends them again.
pub(super) fn sample_obstacles(
    mut recording: ResMut<Recording>,
    obstacles: Query<(Entity, Option<&Name>, &Obstacle)>,
) {
    let Some(pending) = recording.pending.as_ref().filter(|p| p.obstacles) else {
        return;
    };
    let mut current: Vec<Entity> = obstacles.iter().map(|(e, ..)| e).collect();
    current.sort();
    if !(recording.samples == 0 || pending.resend || current != recording.published_obstacles) {
        return;
    }
    let ts = stamp(pending.sample.nanos);
    let deletions = recording
        .published_obstacles
        .iter()
        .filter(|e| !current.contains(e))
        .map(|e| SceneEntityDeletion {
            timestamp: Some(ts),
            id: format!("obstacle/{e}"),
            ..Default::default()
        })
        .collect();
    let entities = current
        .iter()
        .filter_map(|e| obstacles.get(*e).ok())
        .map(|(entity, name, obstacle)| obstacle_outline(entity, name, obstacle, ts))
        .collect();
    recording.published_obstacles = current;
    if let Some(pending) = recording.pending.as_mut() {
        pending.sample.obstacles = Some(SceneUpdate {
            deletions,
            entities,
        });
    }
}

/// Obstacle `entity`'s outline as a closed grey line in `world`, with its name.
fn obstacle_outline(
    entity: Entity,
    name: Option<&Name>,
    obstacle: &Obstacle,
    ts: foxglove::messages::Timestamp,
) -> SceneEntity {
    let mut points: Vec<Point3> = obstacle
        .outline
        .outline_points(48)
        .into_iter()
        .map(|p| Point3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        })
        .collect();
    if let Some(first) = points.first().copied()
        && points.len() > 2
    {
        points.push(first);
    }
    let mut scene_entity = SceneEntity {
        timestamp: Some(ts),
        frame_id: "world".into(),
        id: format!("obstacle/{entity}"),
        lines: vec![LinePrimitive {
            pose: Some(pose(0.0, 0.0, 0.0)),
            thickness: 0.02,
            points,
            color: Some(Color {
                r: 0.3,
                g: 0.3,
                b: 0.3,
                a: 1.0,
            }),
            ..Default::default()
        }],
        ..Default::default()
    };
    if let Some(name) = name {
        scene_entity
            .metadata
            .push(foxglove::messages::KeyValuePair {
                key: "name".into(),
                value: name.to_string(),
            });
    }
    scene_entity
}

/// `TickSystems::Record`, last of the sample's steps: queues the sample read to the
/// recording's publisher thread, which makes it into messages.
pub(super) fn queue_sample(mut recording: ResMut<Recording>) {
    let Some(pending) = recording.pending.take() else {
        return;
    };
    if recording.publish(Outgoing::Sample(Box::new(pending.sample))) {
        recording.samples += 1;
    }
}
