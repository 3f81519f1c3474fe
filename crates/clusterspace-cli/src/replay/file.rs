//! [`RecordedRun`]: a run record (`run --record`) read back for replay and branching.

use std::collections::BTreeMap;
use std::path::Path;

use foxglove::messages::PosesInFrame;
use prost::Message as _;

use super::{SCENE_TOPIC, STATE_TOPIC, SavedScene, SimState};
use clusterspace::scene::{Scene, SceneErrors, parse_scene};

/// Why a record cannot be replayed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {message}; {help}")]
pub struct RecordError {
    /// The record's file.
    pub file: String,
    /// What is wrong.
    pub message: String,
    /// What to do about it.
    pub help: String,
}

/// Every robot's recorded pose at one sample: (x m, y m, heading rad), scene order.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedPoses {
    /// Simulated time, ns.
    pub time_ns: u64,
    /// Each robot's (x, y, heading), m and rad.
    pub robots: Vec<[f64; 3]>,
}

/// One sample of a cluster's recorded variables (`/cluster/<name>`), by variable name.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedClusterSample {
    /// Simulated time, s.
    pub time_s: f64,
    /// The true cluster variables.
    pub true_values: BTreeMap<String, f64>,
    /// The desired cluster variables.
    pub desired: BTreeMap<String, f64>,
}

/// A run record read back: the scene it ran, its state keyframes, the robots' poses and
/// each cluster's variables at every sample.
#[derive(Debug, Clone)]
pub struct RecordedRun {
    /// The record's file, for messages.
    pub origin: String,
    /// The scene as the run used it.
    pub scene: SavedScene,
    /// The saved states, in time order.
    pub keyframes: Vec<SimState>,
    /// The robots' poses (`/robots`), in time order.
    pub poses: Vec<RecordedPoses>,
    /// Each cluster's samples (`/cluster/<name>`), by cluster name.
    pub clusters: BTreeMap<String, Vec<RecordedClusterSample>>,
    /// Where the file ends early, when it was cut short (a crash, a full disk): what it
    /// holds is replayed up to its last whole message.
    pub cut_short: Option<RecordCut>,
}

/// Where a record cut short ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordCut {
    /// The file's length, bytes.
    pub file_bytes: u64,
    /// The offset where the last whole message ends, bytes.
    pub whole_bytes: u64,
    /// The last whole message's simulated time, ns.
    pub last_message_ns: u64,
}

impl std::fmt::Display for RecordCut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "it ends early, at byte {} without its summary (its whole messages end at byte \
             {}): it replays up to its last whole message, at {:.3} s",
            self.file_bytes,
            self.whole_bytes,
            self.last_message_ns as f64 * 1e-9
        )
    }
}

/// A message read from a record: its topic, log time (ns) and bytes.
struct RecordMessage<'a> {
    topic: std::sync::Arc<str>,
    log_time: u64,
    data: &'a [u8],
}

/// The messages of an uncompressed MCAP file in file order, and where it was cut short if
/// it was: records are read one by one (inside chunks too), so a file that stops part way
/// through a record keeps every message before it.
fn read_messages(bytes: &[u8]) -> Result<(Vec<RecordMessage<'_>>, Option<RecordCut>), String> {
    use mcap::records::{Record, op};
    let mut channels: std::collections::HashMap<u16, std::sync::Arc<str>> = Default::default();
    let mut messages = Vec::new();
    // The end of the last whole message, bytes.
    let mut whole = mcap::MAGIC.len();
    // Walks the records in `bytes[start..end]`: `Ok(true)` at the footer, `Ok(false)` at the
    // end of the bytes or of the last whole record before it.
    fn walk<'a>(
        bytes: &'a [u8],
        start: usize,
        channels: &mut std::collections::HashMap<u16, std::sync::Arc<str>>,
        messages: &mut Vec<RecordMessage<'a>>,
        whole: &mut usize,
    ) -> Result<bool, String> {
        let mut at = start;
        while bytes.len() >= at + 9 {
            let opcode = bytes[at];
            let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
            let body_start = at + 9;
            let body_end = usize::try_from(length)
                .ok()
                .and_then(|l| body_start.checked_add(l))
                .filter(|end| *end <= bytes.len());
            // A chunk's records are walked as far as the bytes hold them: a chunk cut short
            // still has whole messages before the cut.
            if opcode == op::CHUNK {
                let available = &bytes[body_start..body_end.unwrap_or(bytes.len())];
                let records = chunk_records(available)?;
                walk(
                    &bytes[..body_start + records.end],
                    body_start + records.start,
                    channels,
                    messages,
                    whole,
                )?;
                match body_end {
                    Some(end) => {
                        at = end;
                        continue;
                    }
                    None => return Ok(false),
                }
            }
            let Some(body_end) = body_end else {
                return Ok(false);
            };
            let body = &bytes[body_start..body_end];
            match mcap::parse_record(opcode, body)
                .map_err(|e| format!("a record does not read ({e})"))?
            {
                Record::Footer(_) => return Ok(true),
                Record::Channel(channel) => {
                    channels.insert(channel.id, channel.topic.into());
                }
                Record::Message { header, .. } => {
                    let topic = channels.get(&header.channel_id).cloned().ok_or_else(|| {
                        format!(
                            "a message on channel {} comes before its channel",
                            header.channel_id
                        )
                    })?;
                    // The data is the body after the message header's 22 bytes.
                    messages.push(RecordMessage {
                        topic,
                        log_time: header.log_time,
                        data: &body[22..],
                    });
                    *whole = body_end;
                }
                _ => {}
            }
            at = body_end;
        }
        Ok(false)
    }
    let complete = walk(
        bytes,
        mcap::MAGIC.len(),
        &mut channels,
        &mut messages,
        &mut whole,
    )?;
    let cut = (!complete).then(|| RecordCut {
        file_bytes: bytes.len() as u64,
        whole_bytes: whole as u64,
        last_message_ns: messages.iter().map(|m| m.log_time).max().unwrap_or(0),
    });
    Ok((messages, cut))
}

/// Where the records of a chunk's body lie in it (as much of them as `body` holds): past
/// its header (times, sizes, CRC, compression), to its records' end or the body's. An error
/// for a compressed chunk, naming its compression.
fn chunk_records(body: &[u8]) -> Result<std::ops::Range<usize>, String> {
    // message start and end times, uncompressed size, CRC, then the compression's length.
    let fixed = 8 + 8 + 8 + 4;
    let compression_length = body
        .get(fixed..fixed + 4)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize);
    let Some(compression_length) = compression_length else {
        return Ok(0..0);
    };
    let records_length_at = fixed + 4 + compression_length;
    let Some(records_length) = body
        .get(records_length_at..records_length_at + 8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap()))
    else {
        return Ok(0..0);
    };
    if compression_length != 0 {
        let name = body.get(fixed + 4..records_length_at).unwrap_or_default();
        return Err(format!(
            "it has {} compressed chunks, which this build does not read",
            String::from_utf8_lossy(name)
        ));
    }
    let start = records_length_at + 8;
    let end = usize::try_from(records_length)
        .ok()
        .and_then(|l| start.checked_add(l))
        .map_or(body.len(), |end| end.min(body.len()));
    Ok(start..end.max(start))
}

impl RecordedRun {
    /// Reads the record at `path`.
    pub fn read(path: &Path) -> Result<Self, RecordError> {
        let origin = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| RecordError {
            file: origin.clone(),
            message: format!("cannot read it: {e}"),
            help: "give the path of a file written by `clusterspace run --record`".into(),
        })?;
        Self::from_bytes(&bytes, &origin)
    }

    /// Reads a record from its bytes; `origin` names it in messages.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Self, RecordError> {
        let error = |message: String, help: &str| RecordError {
            file: origin.to_string(),
            message,
            help: help.to_string(),
        };
        let not_mcap = "give a file written by `clusterspace run --record`";
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(error("it is not an MCAP file".into(), not_mcap));
        }
        let (stream, cut_short) = read_messages(bytes)
            .map_err(|e| error(format!("it is damaged: {e}"), "record the run again"))?;
        let mut scene = None;
        let mut keyframes = Vec::new();
        let mut poses = Vec::new();
        let mut clusters: BTreeMap<String, Vec<RecordedClusterSample>> = BTreeMap::new();
        for message in stream {
            let topic = &*message.topic;
            let json = |what: &str| {
                serde_json::from_slice::<serde_json::Value>(message.data).map_err(|e| {
                    error(
                        format!(
                            "a {what} message at {} ns is not JSON: {e}",
                            message.log_time
                        ),
                        "record the run again",
                    )
                })
            };
            match topic {
                SCENE_TOPIC => {
                    scene = Some(serde_json::from_value(json("scene")?).map_err(|e| {
                        error(format!("its scene message is not a scene: {e}"), "record the run again")
                    })?)
                }
                STATE_TOPIC => keyframes.push(serde_json::from_value(json("state")?).map_err(|e| {
                    error(
                        format!(
                            "its state at {} ns does not read as this version's state: {e}",
                            message.log_time
                        ),
                        "replay it with the clusterspace version that recorded it, or record it again",
                    )
                })?),
                "/robots" => {
                    let p = PosesInFrame::decode(message.data).map_err(|e| {
                        error(format!("a /robots message does not decode: {e}"), "record the run again")
                    })?;
                    poses.push(RecordedPoses {
                        time_ns: message.log_time,
                        robots: p
                            .poses
                            .iter()
                            .map(|pose| {
                                let at = pose.position.unwrap_or_default();
                                let q = pose.orientation.unwrap_or_default();
                                [at.x, at.y, 2.0 * q.z.atan2(q.w)]
                            })
                            .collect(),
                    });
                }
                _ => {
                    if let Some(name) = topic.strip_prefix("/cluster/") {
                        let value = json("cluster")?;
                        let numbers = |key: &str| -> BTreeMap<String, f64> {
                            value[key]
                                .as_object()
                                .map(|o| {
                                    o.iter()
                                        .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
                                        .collect()
                                })
                                .unwrap_or_default()
                        };
                        clusters.entry(name.to_string()).or_default().push(
                            RecordedClusterSample {
                                time_s: value["time_s"].as_f64().unwrap_or_default(),
                                true_values: numbers("true"),
                                desired: numbers("desired"),
                            },
                        );
                    }
                }
            }
        }
        let scene: SavedScene = scene.ok_or_else(|| {
            error(
                "it has no scene (no /clusterspace/scene message), so it cannot be replayed".into(),
                "record it with `clusterspace run SCENE --record FILE.mcap`, which saves the scene",
            )
        })?;
        if keyframes.is_empty() {
            return Err(error(
                "it has no saved state (/clusterspace/state)".into(),
                "record a run of at least one tick",
            ));
        }
        keyframes.sort_by_key(|k: &SimState| k.elapsed_ns);
        poses.sort_by_key(|p| p.time_ns);
        Ok(Self {
            origin: origin.to_string(),
            scene,
            keyframes,
            poses,
            clusters,
            cut_short,
        })
    }

    /// The recorded scene, parsed and checked.
    pub fn parse_scene(&self) -> Result<Scene, SceneErrors> {
        parse_scene(
            &self.scene.ron,
            &format!("{} (scene {})", self.origin, self.scene.origin),
        )
    }

    /// The last simulated time recorded, s.
    pub fn duration_s(&self) -> f64 {
        let last_pose = self.poses.last().map_or(0, |p| p.time_ns);
        let last_state = self.keyframes.last().map_or(0, |k| k.elapsed_ns);
        last_pose.max(last_state) as f64 * 1e-9
    }

    /// The latest keyframe at or before `time_s` (the first, if `time_s` is before it).
    pub fn keyframe_at(&self, time_s: f64) -> &SimState {
        let ns = (time_s.max(0.0) * 1e9).round() as u64;
        let k = self.keyframes.partition_point(|k| k.elapsed_ns <= ns);
        &self.keyframes[k.saturating_sub(1)]
    }

    /// The latest recorded poses at or before `time_s`, if any sample is that early.
    pub fn poses_at(&self, time_s: f64) -> Option<&RecordedPoses> {
        let ns = (time_s.max(0.0) * 1e9).round() as u64;
        let k = self.poses.partition_point(|p| p.time_ns <= ns);
        k.checked_sub(1).map(|k| &self.poses[k])
    }

    /// The recorded poses taken within `tolerance_s` of `time_s`, if a sample was.
    pub fn sample_near(&self, time_s: f64, tolerance_s: f64) -> Option<&RecordedPoses> {
        self.poses_at(time_s + tolerance_s)
            .filter(|p| (p.time_ns as f64 * 1e-9 - time_s).abs() <= tolerance_s)
    }

    /// Each robot's pose at `time_s`, linear between the samples either side (headings
    /// the short way round); the first or last sample outside them.
    pub fn poses_between_samples(&self, time_s: f64) -> Option<Vec<[f64; 3]>> {
        let before = self.poses_at(time_s).or_else(|| self.poses.first())?;
        let ns = (time_s.max(0.0) * 1e9).round() as u64;
        let after = self
            .poses
            .get(self.poses.partition_point(|p| p.time_ns <= ns));
        let Some(after) = after.filter(|a| a.time_ns > before.time_ns && ns > before.time_ns)
        else {
            return Some(before.robots.clone());
        };
        let f = (ns - before.time_ns) as f64 / (after.time_ns - before.time_ns) as f64;
        Some(
            before
                .robots
                .iter()
                .zip(&after.robots)
                .map(|(a, b)| {
                    let turn = clusterspace::math::wrap_angle(b[2] - a[2]);
                    [
                        a[0] + f * (b[0] - a[0]),
                        a[1] + f * (b[1] - a[1]),
                        a[2] + f * turn,
                    ]
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_with_poses(poses: Vec<RecordedPoses>) -> RecordedRun {
        RecordedRun {
            origin: "test".into(),
            scene: SavedScene {
                origin: "test".into(),
                ron: String::new(),
            },
            keyframes: Vec::new(),
            poses,
            clusters: BTreeMap::new(),
            cut_short: None,
        }
    }

    #[test]
    fn poses_between_samples_are_linear_and_turn_the_short_way() {
        let pi = std::f64::consts::PI;
        let run = run_with_poses(vec![
            RecordedPoses {
                time_ns: 1_000_000_000,
                robots: vec![[0.0, 0.0, pi - 0.1]],
            },
            RecordedPoses {
                time_ns: 2_000_000_000,
                robots: vec![[1.0, -2.0, -pi + 0.1]],
            },
        ]);
        let half = run.poses_between_samples(1.5).unwrap()[0];
        assert!((half[0] - 0.5).abs() < 1e-12 && (half[1] + 1.0).abs() < 1e-12);
        // Through pi, not back through 0.
        assert!((half[2] - pi).abs() < 1e-9, "{}", half[2]);
        assert_eq!(
            run.poses_between_samples(0.2).unwrap()[0][0],
            0.0,
            "before the first"
        );
        assert_eq!(
            run.poses_between_samples(9.0).unwrap()[0][0],
            1.0,
            "after the last"
        );
        assert!(run.sample_near(2.0 + 1e-4, 2e-3).is_some());
        assert!(run.sample_near(1.5, 2e-3).is_none());
        assert_eq!(run.poses_at(1.999).unwrap().time_ns, 1_000_000_000);
        assert!(run.poses_at(0.5).is_none());
    }
}
