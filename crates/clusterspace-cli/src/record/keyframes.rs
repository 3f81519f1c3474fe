//! `/clusterspace/state`: the world's whole state once a keyframe period, in the file only,
//! for replay and branching.

use bevy::prelude::*;

use super::{Outgoing, Recording};
use crate::replay::capture_state;

/// [`TickSystems::Record`](clusterspace::sim::TickSystems::Record), last, once a keyframe period when the recording saves its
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
