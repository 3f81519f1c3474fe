//! Replay and branching: a run record (`run --record`, `record::Recording`) carries
//! the scene it ran (`/clusterspace/scene`) and the world's whole state once a simulated
//! second (`/clusterspace/state`, a [`SimState`]). [`RecordedRun`] reads it back; a
//! fresh spawn of the recorded scene with a keyframe restored ([`restore_state`]) and
//! stepped on ([`branch_sim`]) goes on exactly as the recording did, and with changed
//! parameters shows what they would have done from there. `clusterspace view --replay`
//! is built on it (docs/records.md).

mod file;
mod state;

pub use file::*;
pub use state::*;

use bevy::prelude::*;
use bevy_rapier2d::plugin::PhysicsSet;
use serde::{Deserialize, Serialize};

use clusterspace::runner::HeadlessSim;
use clusterspace::scene::Scene;

/// The topic of the record's scene: one [`SavedScene`] at time 0.
pub const SCENE_TOPIC: &str = "/clusterspace/scene";
/// The topic of the record's state keyframes: a [`SimState`] each.
pub const STATE_TOPIC: &str = "/clusterspace/state";
/// Default simulated time between state keyframes, s.
pub const DEFAULT_KEYFRAME_PERIOD_S: f64 = 1.0;

/// Puts bodies restored from saved state ([`restore_state`]) where Rapier held them,
/// rotation to the bit: between Rapier's sync of the app's changes and its step.
#[derive(Debug, Default, Clone, Copy)]
pub struct ReplayPlugin;

impl Plugin for ReplayPlugin {
    fn build(&self, app: &mut App) {
        let schedule = clusterspace::sim::tick_schedule(app);
        app.add_systems(
            schedule,
            place_restored_bodies
                .after(PhysicsSet::SyncBackend)
                .before(PhysicsSet::StepSimulation),
        );
    }
}

/// The scene a record was made from: the scene file's text as the run used it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedScene {
    /// Where the scene came from when it was recorded, by its file name alone (a record
    /// does not carry the folders of the machine that made it).
    pub origin: String,
    /// The scene file, RON (`scenes/README.md`).
    pub ron: String,
}

impl SavedScene {
    /// The file of `scene`, as `scene::scene_to_ron` writes it.
    pub fn of(scene: &Scene) -> Self {
        Self {
            origin: file_name(&scene.origin),
            ron: clusterspace::scene::scene_to_ron(&scene.file),
        }
    }
}

/// The file name of a scene's `origin` (`x.ron` for `/home/me/scenes/x.ron`); an origin
/// that is no path (the embedded default scene's `<embedded ...>`) as it is.
fn file_name(origin: &str) -> String {
    if origin.starts_with('<') {
        return origin.to_string();
    }
    std::path::Path::new(origin)
        .file_name()
        .and_then(|name| name.to_str())
        .map_or_else(|| origin.to_string(), str::to_string)
}

/// A headless simulation of `scene` (the recorded scene, or it with changed parameters)
/// from `keyframe` on, then stepped to the first tick at or after `at_s`: its next tick is
/// the one the recording ran next.
pub fn branch_sim(
    scene: &Scene,
    keyframe: &SimState,
    at_s: f64,
) -> Result<HeadlessSim, StateMismatch> {
    let mut sim = HeadlessSim::scene_builder(scene)
        .add_plugins(ReplayPlugin)
        .build();
    restore_state(sim.world_mut(), keyframe)?;
    let dt_s = 1.0 / scene.file.physics_rate_hz;
    let from_s = keyframe.elapsed_ns as f64 * 1e-9;
    sim.step(ticks_between(from_s, at_s, dt_s));
    Ok(sim)
}

/// The ticks of `dt_s` from `from_s` to the first tick at or after `to_s` (none if
/// `to_s` is not later).
pub fn ticks_between(from_s: f64, to_s: f64, dt_s: f64) -> u64 {
    ((to_s - from_s) / dt_s - 1e-6).ceil().max(0.0) as u64
}
