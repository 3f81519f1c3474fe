//! The interactive viewer (`clusterspace view`, feature `render`): a 2-D top-down window
//! on a scene, with a side panel (bevy_egui) to play, pause, step, change speed, reset,
//! switch overlays and watch live plots and the run's metrics.
//!
//! | part | shows |
//! |---|---|
//! | meshes | obstacles (amber), robot 1 (blue) and robot 2 (red) bodies, world floor |
//! | gizmos | grid and scale bar, headings, the cluster frame (centroid, separation line, theta_c), a `Goal` mission's planned path, sonar rays and echoes, the tracker's measurements, avoidance vectors |
//! | panel | controls, overlay toggles, metrics, theta_c(t) and d(t) against their commands, clearance |
//!
//! Camera: drag with the right or middle mouse button to pan, scroll to zoom, `F` to
//! follow the cluster. Keys: `Space` play/pause, `.` single step, `R` reset, `Ctrl+S`
//! save, `F12` screenshot. Piloting (`P`, or a scene whose mission is `Pilot`): `W A S D`
//! or the arrows move the centroid, `Q`/`E` turn theta_c counter-clockwise/clockwise,
//! `Z`/`X` shrink/grow the separation; the avoidance law assists the pilot, as in the
//! paper. Editing (`M`): the left button places, drags and reshapes obstacles, robots, the
//! cluster's start and waypoints through a [`crate::editor::SceneEditor`] (see `mouse_editing.rs`).
//! Replay (`view --replay FILE.mcap`, [`run_replay_viewer`]): a time slider over a run
//! record, the recording's ghost, and "Branch here" (see `replay.rs`).

mod draw;
mod layout;
mod mouse_editing;
mod panel;
mod replay;

pub use layout::PANEL_WIDTH_PX;
pub use mouse_editing::Editing;
pub use panel::ControllerEdit;
pub use replay::{ReplayMode, ReplayView};

use std::path::PathBuf;

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy::window::{PrimaryWindow, WindowResolution};
use bevy_egui::EguiPlugin;

use crate::editor::{SceneChange, SceneWatcher};
use crate::record::{Recording, install_recording};
use crate::replay::{RecordedRun, ReplayPlugin};
use clusterspace::ClusterSpacePlugins;
use clusterspace::control::{ClusterReference, PilotSettings};
use clusterspace::scene::{Scene, SceneEntities, SceneErrors, spawn_scene};
use clusterspace::sim::{ResetSimulation, SimulationHalt, restart_clock};

/// The window's background colour.
pub const BACKGROUND: Color = Color::srgb(0.11, 0.12, 0.14);
/// The world's floor (inside its bounds).
pub const FLOOR_COLOR: Color = Color::srgb(0.17, 0.18, 0.21);
/// Obstacles' colour.
pub const OBSTACLE_COLOR: Color = Color::srgb(0.90, 0.67, 0.08);
/// Robot 1's colour.
pub const ROBOT_1_COLOR: Color = Color::srgb(0.12, 0.47, 0.85);
/// Robot 2's colour.
pub const ROBOT_2_COLOR: Color = Color::srgb(0.86, 0.16, 0.18);

/// How the viewer was asked to run.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewOptions {
    /// The scene's file, watched for changes and saved to; `None` for the embedded one.
    pub scene_path: Option<PathBuf>,
    /// Save a screenshot here after `frames` frames, then exit.
    pub screenshot: Option<PathBuf>,
    /// Frames to render before the screenshot.
    pub frames: u32,
    /// Start in editing mode.
    pub edit: bool,
}

/// The scene on view, as loaded (reset spawns it again).
#[derive(Resource, Debug, Clone)]
pub struct ViewedScene(pub Scene);

/// Which overlays are drawn.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Reflect)]
#[reflect(Resource)]
pub struct Overlays {
    /// The grid and scale bar.
    pub grid: bool,
    /// The cluster frame: centroid, separation line, theta_c.
    pub cluster_frame: bool,
    /// Sonar rays and echoes.
    pub sonar: bool,
    /// Where the overhead tracker thinks things are.
    pub vision: bool,
    /// Avoidance vectors, per robot and for the cluster.
    pub avoidance: bool,
    /// Wheel ground forces.
    pub wheel_forces: bool,
    /// Robot paths.
    pub paths: bool,
    /// Each `Goal` mission's map: its occupied cells.
    pub maps: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Self {
            grid: true,
            cluster_frame: true,
            sonar: true,
            vision: true,
            avoidance: true,
            wheel_forces: false,
            paths: true,
            maps: true,
        }
    }
}

/// Requests from the panel and keys, applied once a frame before the camera and drawing.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Default, Reflect)]
#[reflect(Resource)]
pub struct Playback {
    /// Run one physics tick while paused.
    pub step: bool,
    /// Respawn the scene from the start.
    pub reset: bool,
    /// Keep the camera on the cluster's centroid.
    pub follow: bool,
    /// The keyboard pilots the cluster ([`ClusterReference::Pilot`]).
    pub piloting: bool,
}

/// The scene file behind the view: where Save writes, what hot reload watches, and the
/// last message for the panel (a reload, a save, or the errors of a bad file).
#[derive(Resource, Debug)]
pub struct SceneFileState {
    /// The file, if the scene came from one.
    pub watcher: Option<SceneWatcher>,
    /// Where Save writes (the file; for the embedded scene `scenes/untitled.ron`, or
    /// `untitled.ron` where there is no `scenes/` folder).
    pub save_path: PathBuf,
    /// The path typed into the panel's Open field.
    pub open_path: String,
    /// The last message, and whether it is an error.
    pub message: Option<(String, bool)>,
    /// Time since the file was last polled, s.
    since_poll_s: f32,
}

impl SceneFileState {
    /// Saves the editor's draft to [`Self::save_path`] (only a draft that checks), watching
    /// the file from then on, and says how it went in the panel.
    pub fn save(&mut self, editor: &mut crate::editor::SceneEditor) {
        self.message = Some(match editor.save(&self.save_path) {
            Ok(()) => {
                let watcher = self
                    .watcher
                    .get_or_insert_with(|| SceneWatcher::new(&self.save_path));
                watcher.mark_current();
                (format!("saved {}", self.save_path.display()), false)
            }
            Err(errors) => (errors.to_string(), true),
        });
    }
}

/// Counts frames for `--screenshot`.
#[derive(Resource, Debug, Clone)]
struct ScreenshotPlan {
    path: PathBuf,
    frames: u32,
    rendered: u32,
    requested_at: Option<u32>,
}

/// Opens a window on `scene` and runs until it is closed (or the screenshot is saved),
/// serving what it shows on `live`'s server if given.
pub fn run_viewer(scene: Scene, options: ViewOptions, live: Option<Recording>) -> AppExit {
    let title = format!("clusterspace: {}", scene.file.name);
    let mut app = viewer_app(scene, options, title);
    if let Some(live) = live {
        install_recording(&mut app, live);
    }
    app.run()
}

/// Opens a window on the run record `run`: its scene replayed with a time slider, the
/// recording's ghost and "Branch here", from its start or paused at `at_s`; runs until it
/// is closed (or the screenshot is saved), serving what it shows on `live`'s server if
/// given. The recorded scene's errors, if this version does not accept it, come back.
pub fn run_replay_viewer(
    run: RecordedRun,
    options: ViewOptions,
    at_s: Option<f64>,
    live: Option<Recording>,
) -> Result<AppExit, SceneErrors> {
    let scene = run.parse_scene()?;
    let title = format!(
        "clusterspace: replay of {} ({})",
        run.origin, scene.file.name
    );
    let options = ViewOptions {
        scene_path: None,
        edit: false,
        ..options
    };
    let mut app = viewer_app(scene, options, title);
    let mut replay = ReplayView::new(run);
    if let Some(at_s) = at_s {
        replay.seek_to = Some(at_s);
        app.world_mut().resource_mut::<Time<Virtual>>().pause();
    }
    app.insert_resource(replay);
    if let Some(live) = live {
        install_recording(&mut app, live);
    }
    Ok(app.run())
}

/// The viewer's app on `scene`, its window called `title`.
fn viewer_app(scene: Scene, options: ViewOptions, title: String) -> App {
    let mut app = App::new();
    let save_path = options.scene_path.clone().unwrap_or_else(|| {
        let scenes = std::path::Path::new("scenes");
        if scenes.is_dir() {
            scenes.join("untitled.ron")
        } else {
            PathBuf::from("untitled.ron")
        }
    });
    app.insert_resource(ClearColor(BACKGROUND))
        .add_plugins(DefaultPlugins.set(WindowPlugin {
            primary_window: Some(Window {
                title,
                resolution: WindowResolution::new(1280, 800),
                ..default()
            }),
            ..default()
        }))
        .add_plugins((
            ClusterSpacePlugins::default().with_physics_rate_hz(scene.file.physics_rate_hz),
            ReplayPlugin,
            EguiPlugin::default(),
        ))
        .insert_resource(Editing::new(
            scene.clone(),
            &save_path.display().to_string(),
            options.edit,
        ))
        .insert_resource(SceneFileState {
            watcher: options.scene_path.as_deref().map(SceneWatcher::new),
            save_path,
            open_path: String::new(),
            message: None,
            since_poll_s: 0.0,
        })
        .insert_resource(ViewedScene(scene))
        .init_resource::<Overlays>()
        .init_resource::<Playback>()
        .register_type::<Overlays>()
        .register_type::<Playback>()
        .add_systems(Startup, (spawn_viewed_scene, draw::setup_view).chain())
        .add_systems(
            Update,
            (
                panel::keyboard_shortcuts,
                panel::pilot_from_keyboard,
                hot_reload,
                mouse_editing::edit_with_mouse,
                mouse_editing::edit_keys,
                mouse_editing::show_edited_scene,
                replay::apply_replay,
                apply_playback,
                pause_on_halt,
                draw::refit_view,
                draw::camera_controls,
                (
                    draw::draw_world,
                    draw::draw_cluster,
                    draw::draw_plans,
                    draw::draw_maps,
                    draw::draw_sensors,
                    draw::draw_wheels,
                    mouse_editing::draw_editor,
                    replay::draw_ghost,
                ),
            )
                .chain(),
        )
        .add_systems(bevy_egui::EguiPrimaryContextPass, panel::side_panel);
    if options.edit {
        app.world_mut().resource_mut::<Time<Virtual>>().pause();
    }
    if let Some(path) = options.screenshot {
        app.insert_resource(ScreenshotPlan {
            path,
            frames: options.frames.max(1),
            rendered: 0,
            requested_at: None,
        })
        .add_systems(Last, take_screenshot);
    }
    app
}

/// Spawns the viewed scene and its meshes, and sets the pilot's stick rates for it.
fn spawn_viewed_scene(world: &mut World) {
    let scene = world.resource::<ViewedScene>().0.clone();
    spawn_scene(world, &scene);
    draw::add_meshes(world);
    // The pilot flies the scene's first cluster.
    let Some(plan) = scene.clusters.first() else {
        return;
    };
    let top_speed = plan
        .robots
        .iter()
        .map(|r| r.model.top_speed_m_s())
        .fold(f64::INFINITY, f64::min);
    let start = match &plan.reference {
        ClusterReference::Pilot { start } => start.clone(),
        ClusterReference::Mission(mission) => mission.reference(&plan.kind, 0.0).0,
    };
    let arm = plan.kind.largest_arm_m(&start);
    world.insert_resource(PilotSettings::for_cluster(arm, top_speed));
    let editing = world.get_resource::<Editing>().is_some_and(|e| e.on);
    if matches!(plan.reference, ClusterReference::Pilot { .. }) && !editing {
        world.resource_mut::<Playback>().piloting = true;
    }
}

/// Pauses the run when it halts at a number that is not finite (the panel says where);
/// `R` starts it afresh.
fn pause_on_halt(halt: Res<SimulationHalt>, mut time: ResMut<Time<Virtual>>) {
    if halt.is_changed()
        && let Some(value) = &halt.0
    {
        error!("the run halted at a number that is not finite: {value}");
        time.pause();
    }
}

/// Applies step and reset requests.
fn apply_playback(world: &mut World) {
    let playback = *world.resource::<Playback>();
    if playback.step {
        let step = world.resource::<Time<Fixed>>().timestep();
        world
            .resource_mut::<Time<Fixed>>()
            .accumulate_overstep(step);
        world.resource_mut::<Playback>().step = false;
    }
    if playback.reset {
        world.resource_mut::<Playback>().reset = false;
        respawn_viewed_scene(world);
    }
}

/// Despawns the scene's entities and floor, resets the simulation's state and clock, and
/// spawns the viewed scene afresh.
fn respawn_viewed_scene(world: &mut World) {
    if let Some(entities) = world.remove_resource::<SceneEntities>() {
        for entity in entities
            .robots
            .iter()
            .chain(&entities.obstacles)
            .chain(&entities.clusters)
        {
            world.despawn(*entity);
        }
    }
    let floors: Vec<Entity> = world
        .query_filtered::<Entity, With<draw::FloorMarker>>()
        .iter(world)
        .collect();
    for floor in floors {
        world.despawn(floor);
    }
    world.run_schedule(ResetSimulation);
    let rate_hz = world.resource::<ViewedScene>().0.file.physics_rate_hz;
    restart_clock(world, rate_hz);
    spawn_viewed_scene(world);
}

/// Polls the scene file twice a second; a good change replaces the scene and resets the
/// run, a bad one leaves the run alone and puts its errors in the panel. A change on disk
/// never replaces unsaved edits: the panel says so, and Save or Revert settles it.
fn hot_reload(
    time: Res<Time<Real>>,
    mut file: ResMut<SceneFileState>,
    mut editing: ResMut<Editing>,
) {
    file.since_poll_s += time.delta_secs();
    if file.since_poll_s < 0.5 {
        return;
    }
    file.since_poll_s = 0.0;
    let Some(change) = file.watcher.as_mut().and_then(SceneWatcher::poll) else {
        return;
    };
    file.message = Some(match change {
        SceneChange::Reloaded(_) if editing.editor.is_dirty() => (
            "the file changed on disk; your unsaved edits are kept (Save overwrites the \
             file, Revert loads it)"
                .into(),
            true,
        ),
        SceneChange::Reloaded(scene) => {
            let origin = file.save_path.display().to_string();
            editing.editor.replace(*scene, origin);
            ("reloaded the scene from its file".into(), false)
        }
        SceneChange::Failed(errors) => (errors.to_string(), true),
    });
}

/// Takes the `--screenshot` after its frames, and exits once it is on disk.
fn take_screenshot(
    mut commands: Commands,
    mut plan: ResMut<ScreenshotPlan>,
    mut exit: MessageWriter<AppExit>,
    window: Query<(), With<PrimaryWindow>>,
) {
    plan.rendered += 1;
    if window.is_empty() {
        return;
    }
    match plan.requested_at {
        None if plan.rendered >= plan.frames => {
            commands
                .spawn(Screenshot::primary_window())
                .observe(save_to_disk(plan.path.clone()));
            plan.requested_at = Some(plan.rendered);
        }
        Some(at) if plan.rendered >= at + 10 && plan.path.exists() => {
            exit.write(AppExit::Success);
        }
        Some(at) if plan.rendered > at + 600 => {
            error!("the screenshot {} was never written", plan.path.display());
            exit.write(AppExit::from_code(1));
        }
        _ => {}
    }
}
