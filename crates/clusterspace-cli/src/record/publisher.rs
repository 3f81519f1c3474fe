//! The recording's publisher thread: what the run's thread queues to it ([`Outgoing`]),
//! a sample of numbers ([`Sample`]), and how the thread makes a sample into Foxglove's
//! messages and logs them, so that encoding, writing and serving cost the run only the
//! reading.

use std::sync::Arc;
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

use foxglove::messages::{
    ArrowPrimitive, Color, FrameTransform, FrameTransforms, Pose, PosesInFrame, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use foxglove::{Channel, PartialMetadata, RawChannel};

use super::Roster;
use super::cluster_state::ClusterState;
use super::map;

/// The Foxglove channels of a recording's every sample: the run's thread asks which have
/// sinks, the publisher thread logs on them.
pub(super) struct SampleChannels {
    pub(super) tf: Channel<FrameTransforms>,
    pub(super) robots: Channel<PosesInFrame>,
    pub(super) odometry: Channel<PosesInFrame>,
    pub(super) estimate: Channel<PosesInFrame>,
    pub(super) obstacles: Channel<SceneUpdate>,
    pub(super) avoidance: Channel<SceneUpdate>,
    pub(super) sonar: Channel<SceneUpdate>,
    pub(super) plan: Channel<SceneUpdate>,
}

/// What the run's thread queues to the publisher thread.
pub(super) enum Outgoing {
    /// A sample, made into its messages.
    Sample(Box<Sample>),
    /// A cluster's map, on its channel.
    Map {
        channel: map::MapChannel,
        grid: Box<foxglove::messages::Grid>,
        nanos: u64,
    },
    /// A message already encoded (a state keyframe), logged as it is.
    Encoded {
        channel: Arc<RawChannel>,
        bytes: Vec<u8>,
        nanos: u64,
    },
}

/// Samples queued to the publisher thread at most: a run that gets further ahead of its
/// sinks waits for them rather than dropping messages or growing without bound.
const PUBLISHER_QUEUE_SAMPLES: usize = 4;

/// The thread that makes a recording's samples into messages and logs them (encoding,
/// writing the file, sending to viewers), and the queue to it.
pub(super) struct Publisher {
    pub(super) queue: SyncSender<Outgoing>,
    pub(super) thread: JoinHandle<()>,
}

impl Publisher {
    /// A publisher thread logging on `channels`.
    pub(super) fn start(channels: Arc<SampleChannels>) -> Result<Self, String> {
        let (queue, outgoing) = sync_channel(PUBLISHER_QUEUE_SAMPLES);
        let thread = std::thread::Builder::new()
            .name("clusterspace-record".into())
            .spawn(move || {
                for message in outgoing {
                    match message {
                        Outgoing::Sample(sample) => sample.publish(&channels),
                        Outgoing::Map {
                            channel,
                            grid,
                            nanos,
                        } => channel.log_with_time(&*grid, nanos),
                        Outgoing::Encoded {
                            channel,
                            bytes,
                            nanos,
                        } => channel.log_with_meta(&bytes, PartialMetadata::with_log_time(nanos)),
                    }
                }
            })
            .map_err(|e| format!("cannot start the record's publisher thread: {e}"))?;
        Ok(Self { queue, thread })
    }

    /// Logs what is queued and ends the thread: an error if it died.
    pub(super) fn finish(self) -> Result<(), String> {
        drop(self.queue);
        self.thread.join().map_err(|_| {
            "the record's publisher thread panicked, so the record ends early".to_string()
        })
    }
}

/// A pose in the plane: where, and which way, rad counterclockwise from world x.
#[derive(Debug, Clone, Copy)]
pub(super) struct PlanePose {
    x_m: f64,
    y_m: f64,
    yaw_rad: f64,
}

impl PlanePose {
    /// The pose at (`x_m`, `y_m`) heading `yaw_rad`.
    pub(super) fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// As a Foxglove pose.
    fn pose(self) -> Pose {
        pose(self.x_m, self.y_m, self.yaw_rad)
    }
}

/// An `/avoidance` arrow: a robot's repulsive velocity drawn from where the cluster
/// measures the robot, pointing the way it pushes, 10 s of it long.
#[derive(Debug, Clone, Copy)]
pub(super) struct Arrow {
    pub(super) from: PlanePose,
    pub(super) length_m: f64,
}

/// One sample of the run as the sampling systems ([`super::sample`]) read it on the run's thread: numbers
/// and the few messages that are rare (obstacles, plans), which the publisher thread makes
/// into Foxglove's messages ([`Sample::publish`]). A channel no sink takes is `None`.
#[derive(Default)]
pub(super) struct Sample {
    /// Simulated time, ns.
    pub(super) nanos: u64,
    /// Who the robots and clusters are.
    pub(super) roster: Arc<Roster>,
    /// Every robot's pose in `world`, in the roster's order, when `/tf` or `/robots` is
    /// taken.
    pub(super) robot_poses: Vec<PlanePose>,
    /// Whether `/robots` is taken.
    pub(super) send_robots: bool,
    /// `/tf`: the robots' frames (`robot_poses`) and each cluster's frame pose, by its
    /// place in the roster (a cluster whose robots give no pose has none).
    pub(super) cluster_frames: Option<Vec<(usize, PlanePose)>>,
    /// `/odometry`, sent unless empty.
    pub(super) odometry: Vec<PlanePose>,
    /// `/estimate`, sent unless empty.
    pub(super) estimate: Vec<PlanePose>,
    /// `/avoidance`.
    pub(super) arrows: Option<Vec<Arrow>>,
    /// `/sonar`: echoes in `world`, m.
    pub(super) echoes: Option<Vec<[f64; 2]>>,
    /// `/cluster/<name>`: each watched cluster's state, by its place in the roster.
    pub(super) clusters: Vec<(usize, ClusterState)>,
    /// `/plan`, when a path changed or is sent again.
    pub(super) plans: Option<SceneUpdate>,
    /// `/obstacles`, when they changed or are sent again.
    pub(super) obstacles: Option<SceneUpdate>,
}

impl Sample {
    /// Logs the sample's messages on `channels`, in the order a reader meets them: plans,
    /// obstacles, frames, poses, arrows, echoes, clusters.
    fn publish(self, channels: &SampleChannels) {
        let nanos = self.nanos;
        let ts = stamp(nanos);
        if let Some(update) = &self.plans {
            channels.plan.log_with_time(update, nanos);
        }
        if let Some(update) = &self.obstacles {
            channels.obstacles.log_with_time(update, nanos);
        }
        let roster = &self.roster;
        if let Some(cluster_frames) = &self.cluster_frames {
            let robot_frames = roster.robot_frames.iter().zip(&self.robot_poses);
            let cluster_frames = cluster_frames
                .iter()
                .map(|(k, at)| (&roster.cluster_topics[*k].frame, at));
            let transforms = robot_frames
                .chain(cluster_frames)
                .map(|(frame, at)| FrameTransform {
                    timestamp: Some(ts),
                    parent_frame_id: "world".into(),
                    child_frame_id: frame.clone(),
                    translation: Some(at_xy(at.x_m, at.y_m)),
                    rotation: Some(yaw(at.yaw_rad)),
                })
                .collect();
            channels
                .tf
                .log_with_time(&FrameTransforms { transforms }, nanos);
        }
        let in_world = |poses: &[PlanePose]| PosesInFrame {
            timestamp: Some(ts),
            frame_id: "world".into(),
            poses: poses.iter().map(|p| p.pose()).collect(),
        };
        if self.send_robots {
            channels
                .robots
                .log_with_time(&in_world(&self.robot_poses), nanos);
        }
        if !self.odometry.is_empty() {
            channels
                .odometry
                .log_with_time(&in_world(&self.odometry), nanos);
        }
        if !self.estimate.is_empty() {
            channels
                .estimate
                .log_with_time(&in_world(&self.estimate), nanos);
        }
        let one_entity = |id: &str, entity: SceneEntity| SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: Some(ts),
                frame_id: "world".into(),
                id: id.into(),
                ..entity
            }],
        };
        if let Some(arrows) = self.arrows {
            let arrows = SceneEntity {
                arrows: arrows
                    .into_iter()
                    .map(|arrow| ArrowPrimitive {
                        pose: Some(arrow.from.pose()),
                        shaft_length: 0.8 * arrow.length_m,
                        shaft_diameter: 0.01,
                        head_length: 0.2 * arrow.length_m,
                        head_diameter: 0.03,
                        color: Some(Color {
                            r: 0.9,
                            g: 0.1,
                            b: 0.1,
                            a: 1.0,
                        }),
                    })
                    .collect(),
                ..Default::default()
            };
            channels
                .avoidance
                .log_with_time(&one_entity("avoidance", arrows), nanos);
        }
        if let Some(echoes) = self.echoes {
            let echoes = SceneEntity {
                spheres: echoes
                    .into_iter()
                    .map(|[x, y]| SpherePrimitive {
                        pose: Some(pose(x, y, 0.0)),
                        size: Some(Vector3 {
                            x: 0.04,
                            y: 0.04,
                            z: 0.04,
                        }),
                        color: Some(Color {
                            r: 1.0,
                            g: 0.6,
                            b: 0.0,
                            a: 1.0,
                        }),
                    })
                    .collect(),
                ..Default::default()
            };
            channels
                .sonar
                .log_with_time(&one_entity("sonar", echoes), nanos);
        }
        for (k, state) in &self.clusters {
            let topics = &roster.cluster_topics[*k];
            if let Some(channel) = &topics.channel {
                let bytes = state.to_json(&topics.variables);
                channel.log_with_meta(&bytes, PartialMetadata::with_log_time(nanos));
            }
        }
    }
}

/// `nanos` of simulated time as a Foxglove timestamp.
pub(super) fn stamp(nanos: u64) -> Timestamp {
    Timestamp::new(
        (nanos / 1_000_000_000) as u32,
        (nanos % 1_000_000_000) as u32,
    )
}

/// A rotation by `angle_rad` about z.
pub(super) fn yaw(angle_rad: f64) -> Quaternion {
    let (s, c) = (0.5 * angle_rad).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// The point (x, y) in the ground plane.
pub(super) fn at_xy(x: f64, y: f64) -> Vector3 {
    Vector3 { x, y, z: 0.0 }
}

/// The pose at (x, y) heading `angle_rad`.
pub(super) fn pose(x: f64, y: f64, angle_rad: f64) -> Pose {
    Pose {
        position: Some(at_xy(x, y)),
        orientation: Some(yaw(angle_rad)),
    }
}
