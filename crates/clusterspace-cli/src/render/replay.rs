//! Replaying a run record in the viewer (`clusterspace view --replay FILE.mcap`) and
//! branching from it.
//!
//! The window shows the recorded scene's world restored from the record's state keyframe
//! at or before the slider's time and stepped on to it (`replay`), so every overlay and
//! plot is the live viewer's own; the recording's robots are drawn over it as a ghost,
//! and the panel says how far apart the two are (0 mm while the world replays the
//! recording). "Branch here" gives the first cluster the gains, K, r and angular law set
//! in the panel and runs on live from that tick, the ghost going on along the recording.

use bevy::app::FixedMain;
use bevy::prelude::*;
use bevy_egui::egui;

use super::Playback;
use super::panel::ControllerEdit;
use crate::replay::{RecordedClusterSample, RecordedRun, restore_state, ticks_between};
use clusterspace::chassis::Chassis;

use clusterspace::scene::SceneEntities;

/// The ghost of the recording's robots.
const GHOST: Color = Color::srgba(0.85, 0.85, 0.85, 0.55);

/// Whether the world replays the recording or runs a branch of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplayMode {
    /// The world is the recording, restored and stepped on.
    Replaying,
    /// The world runs on live from `from_s` with the panel's parameters.
    Branched {
        /// When the branch left the recording, s.
        from_s: f64,
    },
}

/// The record on view and what the panel asks of it.
#[derive(Resource, Debug)]
pub struct ReplayView {
    /// The record.
    pub run: RecordedRun,
    /// Replaying or branched.
    pub mode: ReplayMode,
    /// The time the slider asked for, s, until the world is there.
    pub seek_to: Option<f64>,
    /// The first cluster's controller for the next branch, as set in the panel while
    /// replaying (`None`: the recording's).
    pub branch_controller: Option<ControllerEdit>,
    /// A branch asked for in the panel, applied before the next tick.
    pub branch_requested: bool,
    /// Draw the recording's robots.
    pub ghost: bool,
    /// The largest distance between a robot and its recorded pose, m, at the last tick the
    /// world shared with a recorded sample, s.
    pub apart: Option<(f64, f64)>,
}

impl ReplayView {
    /// A replay of `run` from its start.
    pub fn new(run: RecordedRun) -> Self {
        Self {
            run,
            mode: ReplayMode::Replaying,
            seek_to: None,
            branch_controller: None,
            branch_requested: false,
            ghost: true,
            apart: None,
        }
    }

    /// The first cluster's recorded samples.
    pub fn first_cluster_samples(&self) -> &[RecordedClusterSample] {
        self.run.clusters.values().next().map_or(&[], Vec::as_slice)
    }
}

/// Runs one fixed tick now, as a frame's fixed loop does: the fixed clock advances a
/// timestep and `FixedMain` runs with it as `Time`.
fn run_fixed_tick(world: &mut World) {
    let timestep = world.resource::<Time<Fixed>>().timestep();
    world.resource_mut::<Time<Fixed>>().advance_by(timestep);
    let fixed = world.resource::<Time<Fixed>>().as_generic();
    *world.resource_mut::<Time>() = fixed;
    world.run_schedule(FixedMain);
    let frame = world.resource::<Time<Virtual>>().as_generic();
    *world.resource_mut::<Time>() = frame;
}

/// Seeks, branches, pauses at the recording's end and measures how far the world is from
/// the recording; `R` goes back to the recording's start. Runs before the viewer's
/// playback requests.
pub fn apply_replay(world: &mut World) {
    if !world.contains_resource::<ReplayView>() {
        return;
    }
    if world.resource::<Playback>().reset {
        world.resource_mut::<Playback>().reset = false;
        world.resource_mut::<ReplayView>().seek_to = Some(0.0);
    }
    if let Some(to_s) = world.resource_mut::<ReplayView>().seek_to.take() {
        seek(world, to_s);
    }
    if world.resource::<ReplayView>().branch_requested {
        world.resource_mut::<ReplayView>().branch_requested = false;
        branch(world);
    }
    let now_s = world.resource::<Time<Fixed>>().elapsed_secs_f64();
    let replay = world.resource::<ReplayView>();
    if replay.mode == ReplayMode::Replaying && now_s >= replay.run.duration_s() {
        world.resource_mut::<Time<Virtual>>().pause();
    }
    if let Some(apart_m) = apart_from_recording(world, now_s) {
        world.resource_mut::<ReplayView>().apart = Some((now_s, apart_m));
    }
}

/// Puts the world at `to_s` of the recording: the scene spawned afresh, the keyframe at or
/// before `to_s` restored, and the ticks from there to `to_s` run.
fn seek(world: &mut World, to_s: f64) {
    super::respawn_viewed_scene(world);
    let (keyframe, from_s) = {
        let replay = world.resource::<ReplayView>();
        let first_s = replay.run.keyframes[0].elapsed_ns as f64 * 1e-9;
        if to_s + 1e-9 < first_s {
            (None, 0.0)
        } else {
            let keyframe = replay.run.keyframe_at(to_s).clone();
            let from_s = keyframe.elapsed_ns as f64 * 1e-9;
            (Some(keyframe), from_s)
        }
    };
    if let Some(keyframe) = keyframe
        && let Err(e) = restore_state(world, &keyframe)
    {
        error!("cannot replay the record: {e}");
        return;
    }
    let dt_s = world.resource::<Time<Fixed>>().timestep().as_secs_f64();
    for _ in 0..ticks_between(from_s, to_s, dt_s) {
        run_fixed_tick(world);
    }
    let mut replay = world.resource_mut::<ReplayView>();
    replay.mode = ReplayMode::Replaying;
    replay.apart = None;
}

/// Leaves the recording at the world's tick: the first cluster takes the panel's
/// parameters, and the world runs on live.
fn branch(world: &mut World) {
    let now_s = world.resource::<Time<Fixed>>().elapsed_secs_f64();
    let controller = world.resource_mut::<ReplayView>().branch_controller.take();
    let first = world
        .get_resource::<SceneEntities>()
        .and_then(|e| e.clusters.first().copied());
    if let (Some(controller), Some(cluster)) = (controller, first)
        && let Ok(mut cluster) = world.get_entity_mut(cluster)
    {
        controller.apply(&mut cluster);
    }
    world.resource_mut::<ReplayView>().mode = ReplayMode::Branched { from_s: now_s };
}

/// The largest distance between a scene robot and its recorded pose at `now_s`, m, if a
/// sample was recorded at that tick.
fn apart_from_recording(world: &mut World, now_s: f64) -> Option<f64> {
    let robots = world.get_resource::<SceneEntities>()?.robots.clone();
    let half_tick_s = 0.5 * world.resource::<Time<Fixed>>().timestep().as_secs_f64();
    let replay = world.resource::<ReplayView>();
    let recorded = replay.run.sample_near(now_s, half_tick_s)?;
    robots
        .iter()
        .zip(&recorded.robots)
        .map(|(r, p)| {
            let at = world.get::<Transform>(*r)?.translation;
            Some((f64::from(at.x) - p[0]).hypot(f64::from(at.y) - p[1]))
        })
        .try_fold(0.0f64, |m, d| Some(m.max(d?)))
}

/// The recording's robots at the world's time (between its samples), outlined: a circle
/// of each robot's bounding radius and its heading.
pub fn draw_ghost(
    mut gizmos: Gizmos,
    replay: Option<Res<ReplayView>>,
    fixed: Res<Time<Fixed>>,
    entities: Option<Res<SceneEntities>>,
    chassis: Query<&Chassis>,
) {
    let (Some(replay), Some(entities)) = (replay, entities) else {
        return;
    };
    if !replay.ghost {
        return;
    }
    let Some(recorded) = replay.run.poses_between_samples(fixed.elapsed_secs_f64()) else {
        return;
    };
    for (robot, pose) in entities.robots.iter().zip(&recorded) {
        let radius = chassis
            .get(*robot)
            .map_or(0.15, |c| c.0.bounding_radius_m()) as f32;
        let p = Vec2::new(pose[0] as f32, pose[1] as f32);
        gizmos.circle_2d(Isometry2d::from_translation(p), radius, GHOST);
        gizmos.line_2d(
            p,
            p + Vec2::from_angle(pose[2] as f32) * radius * 1.3,
            GHOST,
        );
    }
}

/// The replay's part of the panel: the time slider, branch and back, the ghost, and how
/// far the world is from the recording.
pub fn replay_controls(ui: &mut egui::Ui, replay: &mut ReplayView, now_s: f64) {
    let file_name = std::path::Path::new(&replay.run.origin)
        .file_name()
        .map_or_else(
            || replay.run.origin.clone(),
            |n| n.to_string_lossy().into_owned(),
        );
    ui.label(format!("replay of {file_name}"))
        .on_hover_text(&replay.run.origin);
    let duration_s = replay.run.duration_s();
    let mut t_s = now_s;
    // No rounding of the value: the slider would move it off the world's tick every frame.
    let slider = egui::Slider::new(&mut t_s, 0.0..=duration_s).text("t (s)");
    if ui.add(slider).changed() && (t_s - now_s).abs() > 1e-9 {
        replay.seek_to = Some(t_s);
    }
    ui.horizontal(|ui| match replay.mode {
        ReplayMode::Replaying => {
            if ui
                .button("Branch here")
                .on_hover_text("run on live from this tick with the parameters below")
                .clicked()
            {
                replay.branch_requested = true;
            }
            ui.label("replaying the recording");
        }
        ReplayMode::Branched { from_s } => {
            if ui.button("Back to the recording").clicked() {
                replay.seek_to = Some(now_s);
            }
            ui.label(format!("branched at {from_s:.2} s"));
        }
    });
    ui.horizontal(|ui| {
        ui.checkbox(&mut replay.ghost, "recording's ghost");
        if let Some((at_s, apart_m)) = replay.apart {
            ui.label(format!("{:.1} mm from it at {at_s:.2} s", apart_m * 1e3));
        }
    });
}
