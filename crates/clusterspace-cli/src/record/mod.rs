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

mod cluster_state;
mod keyframes;
mod map;
mod pacing;
mod publisher;
mod sample;

pub use keyframes::record_state_keyframes;
pub use map::{MAP_RATE_HZ, grid_message, record_cluster_maps};
pub use pacing::{LIVE_SPEED_RANGE, RealTimePace, install_real_time_pace};

use std::fs::File;
use std::io::BufWriter;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use std::sync::Arc;

use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use foxglove::{
    Context, McapWriterHandle, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};

use crate::replay::{SCENE_TOPIC, STATE_TOPIC, SavedScene};
use cluster_state::CLUSTER_STATE_SCHEMA;
use clusterspace::control::ClusterRead;
use clusterspace::runner::{HeadlessSim, RunOutcome, play_scene};
use clusterspace::scene::Scene;
use clusterspace::sim::{ResetSimulation, SampleClock, TickSystems, tick_schedule};
use publisher::{Outgoing, Publisher, SampleChannels};
use sample::PendingSample;

/// Default samples per second of a record.
pub const DEFAULT_RECORD_RATE_HZ: f64 = 30.0;

/// Where a live run is served unless an address is given: loopback, Foxglove's usual port.
pub const DEFAULT_LIVE_ADDRESS: &str = "127.0.0.1:8765";

/// Simulated seconds between the live server's resends of `/obstacles` and `/plan`.
const LIVE_RESEND_PERIOD_S: f64 = 1.0;

/// A run's messages on Foxglove's channels, going to an MCAP file, a live WebSocket
/// server, or both: a resource; the sample's systems (`record/sample.rs`) read each
/// sample on the run's thread in `TickSystems::Record`, and the recording's publisher
/// thread makes it into messages and logs them, in order, so that encoding, writing and
/// serving cost the run only the reading.
#[derive(Resource)]
pub struct Recording {
    context: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    /// The live server and the address it listens on.
    live: Option<(WebSocketServerHandle, SocketAddr)>,
    /// The scene, sent to each viewer that subscribes to it.
    latched_scene: Arc<LatchedScene>,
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
    /// The sample being read this tick, between `begin_sample` and
    /// `queue_sample`.
    pending: Option<PendingSample>,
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
            .listener(self.latched_scene.clone())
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
            latched_scene: Arc::default(),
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
            pending: None,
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
        self.pending = None;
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
        self.latched_scene.hold(scene_channel, saved);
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

    /// Logs what is still queued, finishes the file, then stops the live server, waiting
    /// for its viewers at most [`LIVE_STOP_GRACE`]: a viewer that stopped reading cannot
    /// hold the file open or the run past its end.
    pub fn close(mut self) -> Result<(), String> {
        let published = self.publisher.take().map_or(Ok(()), Publisher::finish);
        let closed = match self.writer.take() {
            Some(writer) => writer.close().map(|_| ()).map_err(|e| e.to_string()),
            None => Ok(()),
        };
        if let Some((handle, _)) = self.live.take() {
            stop_within(handle, LIVE_STOP_GRACE);
        }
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
    fn roster_is(&self, robots: &[(Entity, Option<&Name>)], clusters: &Query<ClusterRead>) -> bool {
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
    fn make_roster(&mut self, robots: &[(Entity, Option<&Name>)], clusters: &Query<ClusterRead>) {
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

/// How long a run's end waits for the live server to let its viewers go.
pub const LIVE_STOP_GRACE: std::time::Duration = std::time::Duration::from_secs(1);

/// Stops the live server `handle`, waiting for it at most `grace`: a viewer that does not
/// read holds the server's send to it, and so its stop, for as long as it stays; past the
/// grace the stop goes on on its own thread, which the process's exit ends.
fn stop_within(handle: WebSocketServerHandle, grace: std::time::Duration) {
    let (stopped, wait) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        handle.stop().wait_blocking();
        stopped.send(()).ok();
    });
    if wait.recv_timeout(grace).is_err() {
        eprintln!(
            "warning: a live viewer that stopped reading was still connected {} s after the \
             run's end; the run ends without it",
            grace.as_secs_f64()
        );
    }
}

/// The run's scene for the live server, a latched topic: logged once at the start, before
/// any viewer can have subscribed, it is sent again to each viewer when it subscribes to
/// `/clusterspace/scene` (a listener on the server's client loop; it queues and does not
/// block).
#[derive(Default)]
struct LatchedScene {
    /// The scene's channel and its message, once the scene is saved.
    scene: std::sync::Mutex<Option<(Arc<RawChannel>, Vec<u8>)>>,
}

impl LatchedScene {
    /// Holds `message`, the scene on `channel`, for the viewers to come.
    fn hold(&self, channel: Arc<RawChannel>, message: Vec<u8>) {
        if let Ok(mut scene) = self.scene.lock() {
            *scene = Some((channel, message));
        }
    }
}

impl foxglove::websocket::ServerListener for LatchedScene {
    fn on_subscribe(
        &self,
        client: foxglove::websocket::Client,
        channel: foxglove::websocket::ChannelView,
    ) {
        if channel.topic() != SCENE_TOPIC {
            return;
        }
        if let Ok(scene) = self.scene.lock()
            && let Some((channel, message)) = scene.as_ref()
        {
            channel.log_with_meta_to_sink(
                message,
                PartialMetadata::with_log_time(0),
                client.sink_id(),
            );
        }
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

/// Starts `recording` the app's world: inserts it and adds the sample's systems
/// (`record/sample.rs`), the maps and the keyframes to the tick (after the metrics), and
/// [`Recording::restart`] to `ResetSimulation`.
/// [`Recording::close`] finishes the file at the end of the run ([`run_scene_recorded`]).
pub fn install_recording(app: &mut App, recording: Recording) {
    let schedule = tick_schedule(app);
    app.insert_resource(recording)
        .add_systems(
            schedule,
            (
                sample::begin_sample,
                (
                    sample::sample_robots,
                    sample::sample_clusters,
                    sample::sample_plans,
                    sample::sample_obstacles,
                    sample::queue_sample,
                )
                    .chain()
                    .run_if(sample::sample_pending),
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

/// What `entity` is called: its name, or the entity's id without one.
fn name_of(entity: Entity, name: Option<&Name>) -> String {
    name.map_or_else(|| format!("{entity}"), |n| n.to_string())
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
