//! Run records: an MCAP file with Foxglove's message schemas, that Foxglove and Lichtblick
//! open, and the same channels served live over Foxglove's WebSocket protocol, read-only
//! (docs/records.md). Every message is stamped with simulated time.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | `world` -> `robot/<name>` for every robot, `world` -> `cluster/<name>` (the cluster frame: y along theta_c) |
//! | `/robots` | `foxglove.PosesInFrame` | every robot's pose in `world`, a scene's robots in its order |
//! | `/odometry` | `foxglove.PosesInFrame` | every robot's pose dead-reckoned from its wheel encoders, in `world` (robots with odometry, in scene order) |
//! | `/estimate` | `foxglove.PosesInFrame` | every filtered robot's pose as its filter believes it (robots with `estimator: Ekf`, once started) |
//! | `/obstacles` | `foxglove.SceneUpdate` | each obstacle's outline, sent at the start and whenever obstacles come or go |
//! | `/avoidance` | `foxglove.SceneUpdate` | an arrow per robot: its repulsive velocity (eq. 4), 10 s of it |
//! | `/sonar` | `foxglove.SceneUpdate` | a sphere at every sonar echo of the last ring cycle |
//! | `/plan` | `foxglove.SceneUpdate` | a `Goal` mission's planned path: the centroid's line and the robots' places at each of its poses, sent whenever the cluster plans |
//! | `/map/<name>` | `foxglove.Grid` | a `Goal` mission's occupancy map, once a simulated second: an `occupancy` byte a cell, the probability in percent (50: unknown) |
//! | `/cluster/<name>` | JSON | the cluster's variables (true, measured, desired), commands, errors and status, for plots |
//! | `/clusterspace/scene` | JSON | the scene file the run played, once at t = 0 ([`Recording::with_scene`]) |
//! | `/clusterspace/state` | JSON | the world's whole state once a simulated second, for replay and branching (`replay::SimState`); in the file only, not served live |
//!
//! Served live, `/obstacles` and `/plan` are sent again once a simulated second, so that a
//! viewer that connects during the run sees them.

mod map;

pub use map::{MAP_RATE_HZ, grid_message, record_cluster_maps};

use std::fs::File;
use std::io::BufWriter;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use foxglove::messages::{
    ArrowPrimitive, Color, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose,
    PosesInFrame, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive,
    Timestamp, Vector3,
};
use foxglove::{
    Channel, Context, McapWriterHandle, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};

use crate::replay::{SCENE_TOPIC, STATE_TOPIC, SavedScene, capture_state};
use clusterspace::chassis::{Chassis, OdometryReading};
use clusterspace::control::{ClusterRead, ControlStatus, Obstacle, RobotFilter};
use clusterspace::math::{ClusterVector, RobotPose, wrap_angle};
use clusterspace::runner::{HeadlessSim, RunOutcome, play_scene};
use clusterspace::scene::{Scene, SceneEntities};
use clusterspace::sensors::{SonarReadings, SonarRing};
use clusterspace::sim::{
    ResetSimulation, SampleClock, TickSystems, heading_rad, robot_pose, tick_schedule,
};

/// Default samples per second of a record.
pub const DEFAULT_RECORD_RATE_HZ: f64 = 30.0;

/// Where a live run is served unless an address is given: loopback, Foxglove's usual port.
pub const DEFAULT_LIVE_ADDRESS: &str = "127.0.0.1:8765";

/// Simulated seconds between the live server's resends of `/obstacles` and `/plan`.
const LIVE_RESEND_PERIOD_S: f64 = 1.0;

/// A run's messages on Foxglove's channels, going to an MCAP file, a live WebSocket
/// server, or both: a resource; [`record_run_messages`] reads each sample on the run's
/// thread in `TickSystems::Record`, and the recording's publisher thread makes it into
/// messages and logs them, in order, so that encoding, writing and serving cost the run
/// only the reading.
#[derive(Resource)]
pub struct Recording {
    context: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    /// The live server and the address it listens on.
    live: Option<(WebSocketServerHandle, SocketAddr)>,
    /// When `/obstacles` and `/plan` are next sent again for viewers that joined late.
    resend_clock: Option<SampleClock>,
    /// The channels every sample is logged on.
    channels: Arc<SampleChannels>,
    /// The thread that logs the samples, until the recording is closed.
    publisher: Option<Publisher>,
    /// Each planning cluster's plans when its path was last sent.
    published_plans: Vec<(Entity, u64)>,
    /// Each cluster's channel, by name (a respawned cluster keeps its topic).
    clusters: HashMap<String, Arc<RawChannel>>,
    /// Each cluster's map channel, `/map/<name>`, by name.
    maps: HashMap<String, map::MapChannel>,
    /// When the maps are next sent.
    map_clock: Option<SampleClock>,
    /// What each cluster met so far is recorded as, by entity (cleared by a restart).
    cluster_entities: HashMap<Entity, ClusterTopics>,
    /// Each robot's frame, `robot/<name>`, by entity (cleared by a restart).
    robot_frames: HashMap<Entity, String>,
    /// The robots and clusters of the last sample, as they are recorded.
    roster: Arc<Roster>,
    clock: Option<SampleClock>,
    rate_hz: f64,
    published_obstacles: Vec<Entity>,
    /// The state keyframes' channel and clock, once a scene is saved.
    keyframes: Option<(Arc<RawChannel>, SampleClock)>,
    /// Samples written so far.
    pub samples: u64,
    /// State keyframes written so far.
    pub keyframes_written: u64,
}

/// The Foxglove channels of a recording's every sample: the run's thread asks which have
/// sinks, the publisher thread logs on them.
struct SampleChannels {
    tf: Channel<FrameTransforms>,
    robots: Channel<PosesInFrame>,
    odometry: Channel<PosesInFrame>,
    estimate: Channel<PosesInFrame>,
    obstacles: Channel<SceneUpdate>,
    avoidance: Channel<SceneUpdate>,
    sonar: Channel<SceneUpdate>,
    plan: Channel<SceneUpdate>,
}

/// What the run's thread queues to the publisher thread.
enum Outgoing {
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
struct Publisher {
    queue: SyncSender<Outgoing>,
    thread: JoinHandle<()>,
}

impl Publisher {
    /// A publisher thread logging on `channels`.
    fn start(channels: Arc<SampleChannels>) -> Result<Self, String> {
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
    fn finish(self) -> Result<(), String> {
        drop(self.queue);
        self.thread.join().map_err(|_| {
            "the record's publisher thread panicked, so the record ends early".to_string()
        })
    }
}

impl Recording {
    /// A recording into a new file at `path`, sampled at `rate_hz`.
    pub fn create(path: &Path, rate_hz: f64) -> Result<Self, String> {
        let mut recording = Self::with_rate(rate_hz)?;
        let writer = recording
            .context
            .mcap_writer()
            .create_new_buffered_file(path)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        recording.writer = Some(writer);
        Ok(recording)
    }

    /// A run served live on `address` (host:port; port 0 picks a free one), sampled at
    /// `rate_hz`, and written nowhere.
    pub fn live(address: &str, rate_hz: f64) -> Result<Self, String> {
        Self::with_rate(rate_hz)?.serve(address)
    }

    /// The recording also served live on `address` (host:port; port 0 picks a free one)
    /// over Foxglove's WebSocket protocol, read-only: the server advertises no capability,
    /// so clients can subscribe but not publish, call services or set parameters.
    pub fn serve(mut self, address: &str) -> Result<Self, String> {
        let parsed: SocketAddr = address.parse().map_err(|_| {
            format!(
                "the address {address:?} is not host:port with a numeric host; give one such \
                 as {DEFAULT_LIVE_ADDRESS} (port 0 picks a free port)"
            )
        })?;
        let handle = WebSocketServer::new()
            .name("clusterspace")
            .bind(parsed.ip().to_string(), parsed.port())
            .context(&self.context)
            .channel_filter_fn(|channel| channel.topic() != crate::replay::STATE_TOPIC)
            .start_blocking()
            .map_err(|e| format!("cannot serve on {address}: {e}"))?;
        let bound = SocketAddr::new(parsed.ip(), handle.port());
        self.live = Some((handle, bound));
        Ok(self)
    }

    /// The address the live server listens on, if the run is served.
    pub fn live_address(&self) -> Option<SocketAddr> {
        self.live.as_ref().map(|(_, address)| *address)
    }

    /// Every channel, no sink yet.
    fn with_rate(rate_hz: f64) -> Result<Self, String> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(format!(
                "a record rate of {rate_hz} Hz: give a rate above 0"
            ));
        }
        let context = Context::new();
        let channels = Arc::new(SampleChannels {
            tf: context.channel_builder("/tf").build(),
            robots: context.channel_builder("/robots").build(),
            odometry: context.channel_builder("/odometry").build(),
            estimate: context.channel_builder("/estimate").build(),
            obstacles: context.channel_builder("/obstacles").build(),
            avoidance: context.channel_builder("/avoidance").build(),
            sonar: context.channel_builder("/sonar").build(),
            plan: context.channel_builder("/plan").build(),
        });
        Ok(Self {
            publisher: Some(Publisher::start(channels.clone())?),
            channels,
            published_plans: Vec::new(),
            context,
            writer: None,
            live: None,
            resend_clock: None,
            clusters: HashMap::new(),
            maps: HashMap::new(),
            map_clock: None,
            cluster_entities: HashMap::new(),
            robot_frames: HashMap::new(),
            roster: Arc::default(),
            clock: None,
            rate_hz,
            published_obstacles: Vec::new(),
            keyframes: None,
            samples: 0,
            keyframes_written: 0,
        })
    }

    /// Starts the samples afresh at the next tick, for a world whose clock went back to 0
    /// (the viewer's reset): the next sample sends the obstacles and plans again.
    pub fn restart(&mut self) {
        self.clock = None;
        self.resend_clock = None;
        self.map_clock = None;
        self.published_obstacles.clear();
        self.published_plans.clear();
        self.cluster_entities.clear();
        self.robot_frames.clear();
        self.roster = Arc::default();
        if let Some((_, clock)) = &mut self.keyframes {
            *clock = SampleClock::new(1.0 / clock.period_s, 0.0);
        }
    }

    /// The recording with `scene` saved in it, and, in a file, the world's state every
    /// `keyframe_period_s` of simulated time (from the first tick), so that `view
    /// --replay` can play it and branch from it (`replay`).
    pub fn with_scene(mut self, scene: &Scene, keyframe_period_s: f64) -> Result<Self, String> {
        if !(keyframe_period_s.is_finite() && keyframe_period_s > 0.0) {
            return Err(format!(
                "a keyframe period of {keyframe_period_s} s: give a period above 0"
            ));
        }
        let channel = |topic: &str, schema_name: &str| {
            json_channel(&self.context, topic, schema_name, OBJECT_SCHEMA)
                .map_err(|e| format!("cannot add the channel {topic}: {e}"))
        };
        let scene_channel = channel(SCENE_TOPIC, "clusterspace.Scene")?;
        let state_channel = channel(STATE_TOPIC, "clusterspace.SimState")?;
        let saved = serde_json::to_vec(&SavedScene::of(scene)).map_err(|e| e.to_string())?;
        scene_channel.log_with_meta(&saved, PartialMetadata::with_log_time(0));
        if self.writer.is_none() {
            return Ok(self);
        }
        // Due at once: the clock starts at the first tick it is asked at.
        self.keyframes = Some((
            state_channel,
            SampleClock::new(1.0 / keyframe_period_s, 0.0),
        ));
        Ok(self)
    }

    /// Logs what is still queued, finishes the file and stops the live server.
    pub fn close(mut self) -> Result<(), String> {
        let published = self.publisher.take().map_or(Ok(()), Publisher::finish);
        if let Some((handle, _)) = self.live.take() {
            handle.stop().wait_blocking();
        }
        let closed = match self.writer.take() {
            Some(writer) => writer.close().map(|_| ()).map_err(|e| e.to_string()),
            None => Ok(()),
        };
        published.and(closed)
    }

    /// Queues `message` to the publisher thread, waiting while the queue is full: false if
    /// the thread is gone (closed, or died; [`Recording::close`] says which).
    fn publish(&self, message: Outgoing) -> bool {
        self.publisher
            .as_ref()
            .is_some_and(|publisher| publisher.queue.send(message).is_ok())
    }

    /// Whether the roster is of `robots` and `clusters`, in their order.
    fn roster_is(
        &self,
        robots: &[RecordedRobotItem<'_, '_>],
        clusters: &Query<ClusterRead>,
    ) -> bool {
        self.roster
            .robots
            .iter()
            .copied()
            .eq(robots.iter().map(|r| r.0))
            && self
                .roster
                .clusters
                .iter()
                .copied()
                .eq(clusters.iter().map(|c| c.entity))
    }

    /// Makes the roster of `robots` and `clusters`, naming what it has not met before.
    fn make_roster(&mut self, robots: &[RecordedRobotItem<'_, '_>], clusters: &Query<ClusterRead>) {
        let robot_frames = robots
            .iter()
            .map(|(entity, name, ..)| {
                self.robot_frames
                    .entry(*entity)
                    .or_insert_with(|| format!("robot/{}", name_of(*entity, *name)))
                    .clone()
            })
            .collect();
        let cluster_topics = clusters
            .iter()
            .map(|c| {
                self.cluster_topics(c.entity, || name_of(c.entity, c.name), &c.cluster.kind)
                    .clone()
            })
            .collect();
        self.roster = Arc::new(Roster {
            robots: robots.iter().map(|r| r.0).collect(),
            clusters: clusters.iter().map(|c| c.entity).collect(),
            robot_frames,
            cluster_topics,
        });
    }

    /// What cluster `entity`, called `name()`, of `kind` is recorded as.
    fn cluster_topics(
        &mut self,
        entity: Entity,
        name: impl FnOnce() -> String,
        kind: &clusterspace::math::ClusterKind,
    ) -> &ClusterTopics {
        if !self.cluster_entities.contains_key(&entity) {
            let name = name();
            let channel = match self.clusters.get(&name) {
                Some(channel) => Some(channel.clone()),
                None => json_channel(
                    &self.context,
                    &format!("/cluster/{name}"),
                    "clusterspace.ClusterState",
                    CLUSTER_STATE_SCHEMA,
                )
                .ok(),
            };
            if let Some(channel) = &channel {
                self.clusters.insert(name.clone(), channel.clone());
            }
            let mut variables: Vec<(String, usize)> = kind
                .variables()
                .into_iter()
                .enumerate()
                .map(|(k, v)| (v.name, k))
                .collect();
            variables.sort();
            let topics = ClusterTopics {
                frame: format!("cluster/{name}"),
                plan_id: format!("plan/{name}"),
                channel,
                variables: variables.into(),
            };
            self.cluster_entities.insert(entity, topics);
        }
        &self.cluster_entities[&entity]
    }
}

impl Drop for Recording {
    /// A recording dropped unclosed (a window closed) still logs what it queued.
    fn drop(&mut self) {
        if let Some(publisher) = self.publisher.take() {
            // Nothing is left to tell of a thread that died.
            let _ = publisher.finish();
        }
    }
}

/// What a cluster is recorded as: its frame, its plan's entity id, its state's channel and
/// its variables' names with their indices, in name order.
#[derive(Clone)]
struct ClusterTopics {
    frame: String,
    plan_id: String,
    channel: Option<Arc<RawChannel>>,
    variables: Arc<[(String, usize)]>,
}

/// Who a sample's robots and clusters are, in the order the run reads them, and what each
/// is recorded as: made again only when they change, and shared with the publisher
/// thread, so that a sample carries numbers.
#[derive(Default)]
struct Roster {
    robots: Vec<Entity>,
    clusters: Vec<Entity>,
    /// Each robot's frame, `robot/<name>`, in `robots`' order.
    robot_frames: Vec<String>,
    /// What each cluster is recorded as, in `clusters`' order.
    cluster_topics: Vec<ClusterTopics>,
}

/// A cluster's state at a sample: what its `/cluster/<name>` message says.
struct ClusterState {
    avoidance: ClusterVector,
    command: ClusterVector,
    command_scale: f64,
    desired: ClusterVector,
    escapes: u64,
    escaping: bool,
    measured: Option<ClusterVector>,
    proportional: ClusterVector,
    safety_interventions: u64,
    shape_error_m: f64,
    status: ControlStatus,
    theta_c_error_deg: f64,
    time_s: f64,
    truth: ClusterVector,
}

impl ClusterState {
    /// The `/cluster/<name>` message, its cluster vectors by the names in `variables`.
    fn to_json(&self, variables: &[(String, usize)]) -> Vec<u8> {
        serde_json::to_vec(&ClusterStateMessage {
            state: self,
            variables,
        })
        .expect("a cluster's state writes as JSON")
    }
}

/// A `/cluster/<name>` message, serialised without building a JSON value; its keys in name
/// order, as a JSON object's are.
struct ClusterStateMessage<'a> {
    state: &'a ClusterState,
    variables: &'a [(String, usize)],
}

impl serde::Serialize for ClusterStateMessage<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let s = self.state;
        let named = |values| Named {
            variables: self.variables,
            values,
        };
        let mut map = serializer.serialize_map(Some(14))?;
        map.serialize_entry("avoidance", &named(&s.avoidance))?;
        map.serialize_entry("command", &named(&s.command))?;
        map.serialize_entry("command_scale", &s.command_scale)?;
        map.serialize_entry("desired", &named(&s.desired))?;
        map.serialize_entry("escapes", &s.escapes)?;
        map.serialize_entry("escaping", &s.escaping)?;
        map.serialize_entry("measured", &s.measured.as_ref().map(named))?;
        map.serialize_entry("proportional", &named(&s.proportional))?;
        map.serialize_entry("safety_interventions", &s.safety_interventions)?;
        map.serialize_entry("shape_error_m", &s.shape_error_m)?;
        map.serialize_entry("status", &s.status)?;
        map.serialize_entry("theta_c_error_deg", &s.theta_c_error_deg)?;
        map.serialize_entry("time_s", &s.time_s)?;
        map.serialize_entry("true", &named(&s.truth))?;
        map.end()
    }
}

/// A cluster vector as a JSON object by variable name, in name order.
struct Named<'a> {
    variables: &'a [(String, usize)],
    values: &'a ClusterVector,
}

impl serde::Serialize for Named<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(None)?;
        for (name, k) in self.variables {
            if let Some(value) = self.values.0.get(*k) {
                map.serialize_entry(name, value)?;
            }
        }
        map.end()
    }
}

/// A JSON channel on `topic` in `context`, its messages described by the JSON schema
/// `schema` called `schema_name`.
fn json_channel(
    context: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: &'static str,
) -> Result<Arc<RawChannel>, foxglove::FoxgloveError> {
    context
        .channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", schema.as_bytes()))
        .build_raw()
}

/// The JSON schema of the scene and state messages: objects (`replay` reads them).
const OBJECT_SCHEMA: &str = r#"{"type": "object"}"#;

/// The JSON schema of a `/cluster/<name>` message: objects of numbers by variable name.
const CLUSTER_STATE_SCHEMA: &str = r#"{
  "type": "object",
  "properties": {
    "time_s": {"type": "number"},
    "status": {"type": "string"},
    "true": {"type": "object", "additionalProperties": {"type": "number"}},
    "measured": {"type": ["object", "null"], "additionalProperties": {"type": "number"}},
    "desired": {"type": "object", "additionalProperties": {"type": "number"}},
    "command": {"type": "object", "additionalProperties": {"type": "number"}},
    "proportional": {"type": "object", "additionalProperties": {"type": "number"}},
    "avoidance": {"type": "object", "additionalProperties": {"type": "number"}},
    "theta_c_error_deg": {"type": "number"},
    "shape_error_m": {"type": "number"},
    "command_scale": {"type": "number"},
    "escaping": {"type": "boolean"},
    "escapes": {"type": "integer"},
    "safety_interventions": {"type": "integer"}
  }
}"#;

/// Starts `recording` the app's world: inserts it and adds [`record_run_messages`] to the
/// tick (after the metrics), and [`Recording::restart`] to `ResetSimulation`.
/// [`Recording::close`] finishes the file at the end of the run ([`run_scene_recorded`]).
pub fn install_recording(app: &mut App, recording: Recording) {
    let schedule = tick_schedule(app);
    app.insert_resource(recording)
        .add_systems(
            schedule,
            (
                record_run_messages,
                record_cluster_maps,
                record_state_keyframes,
            )
                .chain()
                .in_set(TickSystems::Record)
                .after(clusterspace::metrics::record_run),
        )
        .add_systems(ResetSimulation, |mut recording: ResMut<Recording>| {
            recording.restart();
        });
}

/// A warning for a live server listening beyond loopback: anyone who can reach the
/// address can watch the run. `None` on loopback.
pub fn exposed_address_warning(address: SocketAddr) -> Option<String> {
    let loopback = match address.ip() {
        IpAddr::V4(ip) => ip.is_loopback(),
        IpAddr::V6(ip) => ip.is_loopback(),
    };
    (!loopback).then(|| {
        format!(
            "warning: the live run is served on {address}, beyond this machine's loopback: \
             anyone who can reach that address can watch it (the server is read-only)"
        )
    })
}

/// Holds a headless run to the wall clock (`run --live`): a resource; each tick waits
/// until the wall time since the first tick reaches the simulated time since it, divided
/// by `speed`.
#[derive(Resource, Debug, Clone, Copy)]
pub struct RealTimePace {
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// The wall clock and simulated time at the first tick paced.
    start: Option<(Instant, f64)>,
}

impl RealTimePace {
    /// A pace of `speed` simulated seconds per wall-clock second; an error unless it is
    /// above 0 and finite.
    pub fn new(speed: f64) -> Result<Self, String> {
        if !(speed.is_finite() && speed > 0.0) {
            return Err(format!(
                "a speed of {speed}: give simulated seconds per wall-clock second above 0 (1 \
                 is real time)"
            ));
        }
        Ok(Self { speed, start: None })
    }
}

/// Paces the app's tick to `pace`, last in [`TickSystems::Record`].
pub fn install_real_time_pace(app: &mut App, pace: RealTimePace) {
    let schedule = tick_schedule(app);
    app.insert_resource(pace).add_systems(
        schedule,
        hold_to_real_time
            .in_set(TickSystems::Record)
            .after(record_run_messages)
            .after(record_state_keyframes),
    );
}

/// [`TickSystems::Record`]: sleeps until the wall clock catches up with simulated time.
fn hold_to_real_time(time: Res<Time>, mut pace: ResMut<RealTimePace>) {
    let now_s = time.elapsed_secs_f64();
    let (wall_start, sim_start) = *pace.start.get_or_insert((Instant::now(), now_s));
    let due = Duration::from_secs_f64(((now_s - sim_start) / pace.speed).max(0.0));
    if let Some(wait) = due.checked_sub(wall_start.elapsed()) {
        std::thread::sleep(wait);
    }
}

/// [`TickSystems::Record`], last, once a keyframe period when the recording saves its
/// scene: the world's whole state ([`capture_state`]) on `/clusterspace/state`.
pub fn record_state_keyframes(world: &mut World) {
    let now_s = world.resource::<Time>().elapsed_secs_f64();
    let Some(mut recording) = world.get_resource_mut::<Recording>() else {
        return;
    };
    let Some((_, clock)) = recording.keyframes.as_mut() else {
        return;
    };
    if !clock.due(now_s) {
        return;
    }
    let Some(state) = capture_state(world) else {
        return;
    };
    let nanos = state.elapsed_ns;
    let bytes = serde_json::to_vec(&state).expect("a state has no maps, so it writes as JSON");
    let mut recording = world.resource_mut::<Recording>();
    let Some(channel) = recording.keyframes.as_ref().map(|(c, _)| c.clone()) else {
        return;
    };
    if recording.publish(Outgoing::Encoded {
        channel,
        bytes,
        nanos,
    }) {
        recording.keyframes_written += 1;
    }
}

/// `nanos` of simulated time as a Foxglove timestamp.
fn stamp(nanos: u64) -> Timestamp {
    Timestamp::new(
        (nanos / 1_000_000_000) as u32,
        (nanos % 1_000_000_000) as u32,
    )
}

/// A rotation by `angle_rad` about z.
fn yaw(angle_rad: f64) -> Quaternion {
    let (s, c) = (0.5 * angle_rad).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// The point (x, y) in the ground plane.
fn at_xy(x: f64, y: f64) -> Vector3 {
    Vector3 { x, y, z: 0.0 }
}

/// The pose at (x, y) heading `angle_rad`.
fn pose(x: f64, y: f64, angle_rad: f64) -> Pose {
    Pose {
        position: Some(at_xy(x, y)),
        orientation: Some(yaw(angle_rad)),
    }
}

/// What the recorder reads of each robot.
type RecordedRobot = (
    Entity,
    Option<&'static Name>,
    &'static Transform,
    Option<&'static SonarRing>,
    Option<&'static SonarReadings>,
    Option<&'static OdometryReading>,
    Option<&'static RobotFilter>,
);

/// One robot as the recorder reads it.
type RecordedRobotItem<'w, 's> = bevy::ecs::query::ROQueryItem<'w, 's, RecordedRobot>;

/// What `entity` is called: its name, or the entity's id without one.
fn name_of(entity: Entity, name: Option<&Name>) -> String {
    name.map_or_else(|| format!("{entity}"), |n| n.to_string())
}

/// [`TickSystems::Record`], at the recording's rate: reads the robots' frames and poses,
/// the obstacles (when they change), avoidance arrows, sonar echoes and each cluster's
/// state into a sample stamped with simulated time, and queues it to the
/// [`Recording`]'s publisher thread, which makes it into messages.
pub fn record_run_messages(
    time: Res<Time>,
    recording: Option<ResMut<Recording>>,
    robots: Query<RecordedRobot, With<Chassis>>,
    clusters: Query<ClusterRead>,
    obstacles: Query<(Entity, Option<&Name>, &Obstacle)>,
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
    let nanos = (now_s.max(0.0) * 1e9).round() as u64;
    let ts = stamp(nanos);
    let resend = recording.live.is_some()
        && recording
            .resend_clock
            .get_or_insert_with(|| SampleClock::new(1.0 / LIVE_RESEND_PERIOD_S, now_s))
            .due(now_s);
    // Only what a sink takes is read: a file takes every channel, a live server the ones
    // its viewers subscribe to.
    let channels = &*recording.channels;
    let (want_tf, want_robots, want_odometry, want_estimate) = (
        channels.tf.has_sinks(),
        channels.robots.has_sinks(),
        channels.odometry.has_sinks(),
        channels.estimate.has_sinks(),
    );
    let (want_obstacles, want_avoidance, want_sonar, want_plan) = (
        channels.obstacles.has_sinks(),
        channels.avoidance.has_sinks(),
        channels.sonar.has_sinks(),
        channels.plan.has_sinks(),
    );
    let want_robot_loop = want_tf || want_robots || want_odometry || want_estimate || want_sonar;
    // A scene's robots in its order, then any others in entity order.
    let mut robot_list = Vec::new();
    if want_robot_loop {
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
    let mut sample = Sample {
        nanos,
        robot_poses: wanted(want_tf || want_robots, robot_count).unwrap_or_default(),
        send_robots: want_robots,
        cluster_frames: wanted(want_tf, roster.clusters.len()),
        odometry: wanted(want_odometry, robot_count).unwrap_or_default(),
        estimate: wanted(want_estimate, robot_count).unwrap_or_default(),
        arrows: wanted(want_avoidance, robot_count),
        echoes: wanted(want_sonar, 0),
        roster: roster.clone(),
        ..Sample::default()
    };
    for (_, _, transform, ring, readings, odometry, filter) in &robot_list {
        if want_odometry && let Some(p) = odometry.and_then(|o| o.pose) {
            sample.odometry.push(PlanePose::new(
                p.position_m.x,
                p.position_m.y,
                p.heading_rad(),
            ));
        }
        if want_estimate && let Some(b) = filter.and_then(|f| f.filter.as_ref()).map(|f| f.belief())
        {
            sample
                .estimate
                .push(PlanePose::new(b.mean.x, b.mean.y, b.mean.z));
        }
        if want_tf || want_robots {
            sample.robot_poses.push(PlanePose::new(
                f64::from(transform.translation.x),
                f64::from(transform.translation.y),
                heading_rad(transform),
            ));
        }
        if let (Some(echoes), Some(ring), Some(readings)) = (&mut sample.echoes, ring, readings) {
            let cycle_s = ring.firing_interval_s * ring.transducers.len() as f64;
            echoes.extend(
                readings
                    .echoes_world_since(now_s - cycle_s)
                    .map(|echo| [f64::from(echo.x), f64::from(echo.y)]),
            );
        }
    }
    let mut truth: Vec<RobotPose> = Vec::new();
    for (k, (c, topics)) in clusters.iter().zip(&roster.cluster_topics).enumerate() {
        let want_state = topics.channel.as_deref().is_some_and(RawChannel::has_sinks);
        if !(want_tf || want_avoidance || want_state) {
            continue;
        }
        let (cluster, estimate) = (c.cluster, c.estimate);
        truth.clear();
        for robot in &cluster.robots {
            match robots.get(*robot) {
                Ok((_, _, transform, ..)) => truth.push(robot_pose(transform)),
                Err(_) => break,
            }
        }
        let kind = &cluster.kind;
        let Some(true_cluster) = (truth.len() == cluster.robots.len())
            .then(|| kind.forward_kinematics(&truth).ok())
            .flatten()
        else {
            continue;
        };
        let theta = kind.theta_c_index();
        if let Some(frames) = &mut sample.cluster_frames {
            // theta_c is clockwise from +y; the cluster frame's x is world x at theta_c = 0.
            let at = PlanePose::new(true_cluster.xc(), true_cluster.yc(), -true_cluster[theta]);
            frames.push((k, at));
        }
        if let (Some(arrows), Some(repulsion)) = (&mut sample.arrows, &c.avoidance.repulsion) {
            for (k, v) in repulsion.robot_repulsion_m_s.iter().enumerate() {
                let Some(Some(measured)) = estimate.robots.get(k) else {
                    continue;
                };
                let length_m = 10.0 * v.norm();
                if length_m < 1e-6 {
                    continue;
                }
                let from =
                    PlanePose::new(measured.position_m.x, measured.position_m.y, v.y.atan2(v.x));
                arrows.push(Arrow { from, length_m });
            }
        }
        if !want_state {
            continue;
        }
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
        let state = ClusterState {
            avoidance,
            command: c.command.total.clone(),
            command_scale: c.command.scale,
            desired: desired.clone(),
            escapes: c.escape.escapes,
            escaping: c.escape.current.is_some(),
            measured: estimate.pose.clone(),
            proportional: c.nominal.0.clone(),
            safety_interventions: c.command.safety_interventions,
            shape_error_m: shape_error,
            status: *c.status,
            theta_c_error_deg: theta_error,
            time_s: now_s,
            truth: true_cluster,
        };
        sample.clusters.push((k, state));
    }
    let mut plans = Vec::new();
    for c in clusters.iter().filter(|_| want_plan) {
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
    if !plans.is_empty() {
        sample.plans = Some(SceneUpdate {
            deletions: Vec::new(),
            entities: plans,
        });
    }
    let mut current: Vec<Entity> = obstacles.iter().map(|(e, ..)| e).collect();
    current.sort();
    if want_obstacles
        && (recording.samples == 0 || resend || current != recording.published_obstacles)
    {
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
            .map(|(entity, name, obstacle)| {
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
            })
            .collect();
        sample.obstacles = Some(SceneUpdate {
            deletions,
            entities,
        });
        recording.published_obstacles = current;
    }
    if recording.publish(Outgoing::Sample(Box::new(sample))) {
        recording.samples += 1;
    }
}

/// A pose in the plane: where, and which way, rad counterclockwise from world x.
#[derive(Debug, Clone, Copy)]
struct PlanePose {
    x_m: f64,
    y_m: f64,
    yaw_rad: f64,
}

impl PlanePose {
    fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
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
struct Arrow {
    from: PlanePose,
    length_m: f64,
}

/// One sample of the run as [`record_run_messages`] reads it on the run's thread: numbers
/// and the few messages that are rare (obstacles, plans), which the publisher thread makes
/// into Foxglove's messages ([`Sample::publish`]). A channel no sink takes is `None`.
#[derive(Default)]
struct Sample {
    /// Simulated time, ns.
    nanos: u64,
    /// Who the robots and clusters are.
    roster: Arc<Roster>,
    /// Every robot's pose in `world`, in the roster's order, when `/tf` or `/robots` is
    /// taken.
    robot_poses: Vec<PlanePose>,
    /// Whether `/robots` is taken.
    send_robots: bool,
    /// `/tf`: the robots' frames (`robot_poses`) and each cluster's frame pose, by its
    /// place in the roster (a cluster whose robots give no pose has none).
    cluster_frames: Option<Vec<(usize, PlanePose)>>,
    /// `/odometry`, sent unless empty.
    odometry: Vec<PlanePose>,
    /// `/estimate`, sent unless empty.
    estimate: Vec<PlanePose>,
    /// `/avoidance`.
    arrows: Option<Vec<Arrow>>,
    /// `/sonar`: echoes in `world`, m.
    echoes: Option<Vec<[f64; 2]>>,
    /// `/cluster/<name>`: each watched cluster's state, by its place in the roster.
    clusters: Vec<(usize, ClusterState)>,
    /// `/plan`, when a path changed or is sent again.
    plans: Option<SceneUpdate>,
    /// `/obstacles`, when they changed or are sent again.
    obstacles: Option<SceneUpdate>,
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

/// Plays `scene` for its duration with `recording` installed, as `run --record` does, then
/// closes the record: the run's outcome, and the record's samples or why the file could
/// not be finished.
pub fn run_scene_recorded(
    scene: &Scene,
    recording: Recording,
    progress: impl FnMut(f64),
) -> (RunOutcome, Result<u64, String>) {
    let mut sim = HeadlessSim::from_scene(scene);
    install_recording(sim.app_mut(), recording);
    let outcome = play_scene(&mut sim, scene, progress);
    let recording = sim
        .world_mut()
        .remove_resource::<Recording>()
        .expect("the recording stays in the world until it is closed");
    let samples = recording.samples;
    (outcome, recording.close().map(|()| samples))
}
