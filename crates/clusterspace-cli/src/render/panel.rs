//! The viewer's side panel (bevy_egui) and keyboard shortcuts.

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};
use egui_plot::{Legend, Line, Plot, PlotPoints};

use super::layout::PANEL_WIDTH_PX;
use super::mouse_editing::{Editing, KEY_GROW, KEY_TURN_DEG, TOOLS};
use super::replay::{ReplayMode, ReplayView, replay_controls};
use super::{Overlays, Playback, SceneFileState, ViewedScene};
use crate::editor::SceneEditor;
use clusterspace::control::{
    AvoidanceLaw, Cluster, ClusterDesired, ClusterReference, ControlStatus, ControllerClock,
    PilotInput, PilotSettings, PilotSticks, ProportionalLaw,
};
use clusterspace::faults::FaultSchedule;
use clusterspace::math::AngularLaw;
use clusterspace::math::ClusterKind;
use clusterspace::metrics::{RunMetrics, RunSeries};
use clusterspace::scene::SceneEntities;
use clusterspace::sensors::{Compass, GpsReceiver, OverheadTracker, SonarRing};
use clusterspace::sim::SimulationHalt;

/// Speeds offered, times real time.
const SPEEDS: [f64; 7] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];

/// `Space` play/pause, `.` single step (paused), `R` reset, `F` follow the cluster, `P`
/// pilot, `M` edit (modify) the scene, `Ctrl+S` save it, `F12` save a screenshot to the
/// working directory.
#[allow(
    clippy::too_many_arguments,
    reason = "a Bevy system: each shortcut reaches its own resource"
)]
pub fn keyboard_shortcuts(
    mut commands: Commands,
    keys: Res<ButtonInput<KeyCode>>,
    mut time: ResMut<Time<Virtual>>,
    mut playback: ResMut<Playback>,
    mut editing: ResMut<Editing>,
    mut file: ResMut<SceneFileState>,
    mut screenshots: Local<u32>,
    mut egui: EguiContexts,
    replay: Option<Res<ReplayView>>,
) {
    // Replaying, the world is the recording's: piloting and editing wait for a branch.
    let replaying = replay
        .as_ref()
        .is_some_and(|r| r.mode == ReplayMode::Replaying);
    if egui
        .ctx_mut()
        .is_ok_and(|ctx| ctx.egui_wants_keyboard_input())
    {
        return;
    }
    if keys.just_pressed(KeyCode::Space) {
        if time.is_paused() {
            time.unpause();
        } else {
            time.pause();
        }
    }
    if keys.just_pressed(KeyCode::Period) && time.is_paused() {
        playback.step = true;
    }
    if keys.just_pressed(KeyCode::KeyR) {
        playback.reset = true;
    }
    if keys.just_pressed(KeyCode::KeyF) {
        playback.follow = !playback.follow;
    }
    if keys.just_pressed(KeyCode::KeyP) && !editing.on && !replaying {
        playback.piloting = !playback.piloting;
    }
    if keys.just_pressed(KeyCode::KeyM) && replay.is_none() {
        let on = !editing.on;
        editing.set_on(on, &mut time, &mut playback);
    }
    let control = keys.any_pressed([KeyCode::ControlLeft, KeyCode::ControlRight]);
    if control && keys.just_pressed(KeyCode::KeyS) {
        file.save(&mut editing.editor);
    }
    if keys.just_pressed(KeyCode::F12) {
        *screenshots += 1;
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let path = std::path::PathBuf::from(format!("clusterspace-{stamp}-{}.png", *screenshots));
        file.message = Some((format!("screenshot to {}", path.display()), false));
        commands
            .spawn(bevy::render::view::screenshot::Screenshot::primary_window())
            .observe(bevy::render::view::screenshot::save_to_disk(path));
    }
}

/// While piloting, the keys' stick deflections become the pilot's cluster-space rates,
/// and the cluster follows the pilot; otherwise the scene's own reference is restored.
pub fn pilot_from_keyboard(
    keys: Res<ButtonInput<KeyCode>>,
    playback: Res<Playback>,
    settings: Option<Res<PilotSettings>>,
    scene: Res<ViewedScene>,
    entities: Option<Res<SceneEntities>>,
    mut clusters: Query<(&mut Cluster, &ClusterDesired, &mut PilotInput)>,
    mut egui: EguiContexts,
) {
    // The pilot flies the scene's first cluster.
    let first = entities.and_then(|e| e.clusters.first().copied());
    let Some((mut cluster, desired, mut pilot)) = first.and_then(|e| clusters.get_mut(e).ok())
    else {
        return;
    };
    let is_piloted = matches!(cluster.reference, ClusterReference::Pilot { .. });
    if playback.piloting && !is_piloted {
        cluster.reference = ClusterReference::Pilot {
            start: desired.pose.clone(),
        };
    } else if !playback.piloting && is_piloted {
        cluster.reference = scene.0.clusters[0].reference.clone();
    }
    let typing = egui
        .ctx_mut()
        .is_ok_and(|ctx| ctx.egui_wants_keyboard_input());
    let (Some(settings), true, false) = (settings, playback.piloting, typing) else {
        pilot.0 = Default::default();
        return;
    };
    let axis = |plus: &[KeyCode], minus: &[KeyCode]| {
        f64::from(u8::from(keys.any_pressed(plus.iter().copied())))
            - f64::from(u8::from(keys.any_pressed(minus.iter().copied())))
    };
    let sticks = PilotSticks {
        right: axis(
            &[KeyCode::KeyD, KeyCode::ArrowRight],
            &[KeyCode::KeyA, KeyCode::ArrowLeft],
        ),
        up: axis(
            &[KeyCode::KeyW, KeyCode::ArrowUp],
            &[KeyCode::KeyS, KeyCode::ArrowDown],
        ),
        turn_clockwise: axis(&[KeyCode::KeyE], &[KeyCode::KeyQ]),
        grow: axis(&[KeyCode::KeyX], &[KeyCode::KeyZ]),
    };
    pilot.0 = if desired.pose.0.len() == cluster.kind.dimension() {
        settings.rates(&cluster.kind, &desired.pose, &sticks)
    } else {
        Default::default()
    };
}

fn plot_line(name: &str, points: Vec<[f64; 2]>) -> Line<'static> {
    Line::new(name.to_string(), PlotPoints::from(points))
}

/// Save, Revert, Open and the last file message (reload, save, or a bad file's errors).
fn scene_file_controls(ui: &mut egui::Ui, file: &mut SceneFileState, editing: &mut Editing) {
    ui.horizontal(|ui| {
        let save = if editing.editor.is_dirty() {
            "Save*"
        } else {
            "Save"
        };
        if ui
            .button(save)
            .on_hover_text(format!(
                "Ctrl+S: write the scene to {} (in the canonical layout: comments are not kept)",
                file.save_path.display()
            ))
            .clicked()
        {
            file.save(&mut editing.editor);
        }
        if ui
            .add_enabled(file.watcher.is_some(), egui::Button::new("Revert"))
            .on_hover_text("drop the edits and load the file again")
            .clicked()
        {
            let path = file.save_path.clone();
            file.message = Some(match clusterspace::scene::load_scene(&path) {
                Ok(loaded) => {
                    editing.editor.replace(loaded, path.display().to_string());
                    (format!("reverted to {}", path.display()), false)
                }
                Err(errors) => (errors.to_string(), true),
            });
        }
        ui.add(
            egui::TextEdit::singleline(&mut file.open_path)
                .hint_text("scenes/....ron")
                .desired_width(170.0),
        );
        if ui.button("Open").clicked() {
            let path = std::path::PathBuf::from(file.open_path.trim());
            file.message = Some(match clusterspace::scene::load_scene(&path) {
                Ok(loaded) => {
                    editing.editor.replace(loaded, path.display().to_string());
                    file.watcher = Some(crate::editor::SceneWatcher::new(&path));
                    file.save_path = path.clone();
                    (format!("opened {}", path.display()), false)
                }
                Err(errors) => (errors.to_string(), true),
            });
        }
    });
    if let Some((text, is_error)) = &file.message {
        let color = if *is_error {
            egui::Color32::from_rgb(255, 110, 110)
        } else {
            egui::Color32::from_rgb(140, 220, 140)
        };
        ui.colored_label(color, text);
    }
}

/// A panel button's change to the selection.
type EditStep = fn(&mut SceneEditor);

/// Editing on or off, the tools, the selection and what can be done to it, and the
/// draft's errors.
fn edit_controls(
    ui: &mut egui::Ui,
    editing: &mut Editing,
    time: &mut Time<Virtual>,
    playback: &mut Playback,
    file: &mut SceneFileState,
) {
    let mut on = editing.on;
    ui.checkbox(&mut on, "Edit the scene (M)");
    editing.set_on(on, time, playback);
    if !editing.on {
        return;
    }
    ui.horizontal_wrapped(|ui| {
        for (k, (tool, _, name)) in TOOLS.iter().enumerate() {
            ui.selectable_value(&mut editing.tool, *tool, format!("{} {name}", k + 1));
        }
    });
    ui.label(
        "left drag: move or place; grips: size, turn, separation; \
         [ ] turn, - = size, Del delete, Ctrl+Z undo, Esc drop",
    );
    let editor = &mut editing.editor;
    match editor.describe_selection() {
        Some(text) => {
            ui.label(text);
        }
        None => {
            ui.weak("nothing selected");
        }
    }
    if let Some(target) = editor.selected() {
        let mut file = editor.draft().clone();
        if selection_fields(ui, &mut file, target) {
            editor.edit_draft(|draft| *draft = file);
        }
    }
    ui.horizontal(|ui| {
        let selected = editor.selected().is_some();
        let grow_percent = (KEY_GROW - 1.0) * 100.0;
        let steps: [(String, EditStep); 4] = [
            (format!("⟲ {KEY_TURN_DEG}°"), |e| {
                e.rotate_selected(KEY_TURN_DEG);
            }),
            (format!("⟳ {KEY_TURN_DEG}°"), |e| {
                e.rotate_selected(-KEY_TURN_DEG);
            }),
            (format!("−{grow_percent:.0} %"), |e| {
                e.resize_selected(1.0 / KEY_GROW);
            }),
            (format!("+{grow_percent:.0} %"), |e| {
                e.resize_selected(KEY_GROW);
            }),
        ];
        for (label, step) in steps {
            if ui.add_enabled(selected, egui::Button::new(label)).clicked() {
                step(editor);
            }
        }
        if ui
            .add_enabled(selected, egui::Button::new("Delete"))
            .clicked()
            && let Err(message) = editor.delete_selected()
        {
            file.message = Some((message, true));
        }
        if ui.button("Undo").clicked() {
            editor.undo();
        }
    });
    if let Some(errors) = editor.errors() {
        ui.colored_label(
            egui::Color32::from_rgb(255, 110, 110),
            format!("the draft cannot run or be saved yet:\n{errors}"),
        );
    }
}

/// A labelled number field; true if it changed.
fn field(ui: &mut egui::Ui, name: &str, value: &mut f64, unit: &str, step: f64) -> bool {
    ui.label(name);
    ui.add(
        egui::DragValue::new(value)
            .speed(step)
            .max_decimals(3)
            .suffix(unit),
    )
    .changed()
}

/// Typed values for the selection: an obstacle's place, rotation, size and own gain, a
/// robot's start pose, a waypoint's pose and speed. True if any changed.
fn selection_fields(
    ui: &mut egui::Ui,
    file: &mut clusterspace::scene::SceneFile,
    target: crate::editor::EditTarget,
) -> bool {
    use crate::editor::EditTarget;
    use clusterspace::scene::{MissionSpec, ShapeSpec};
    let mut changed = false;
    let default_gain = file
        .first_cluster()
        .and_then(|c| c.avoidance)
        .map_or(0.0, |a| a.0.gain);
    egui::Grid::new("selection").show(ui, |ui| match target {
        EditTarget::Obstacle(i) => {
            let Some(o) = file.obstacles.get_mut(i) else {
                return;
            };
            changed |= field(ui, "x", &mut o.position.0, " m", 0.01);
            changed |= field(ui, "y", &mut o.position.1, " m", 0.01);
            ui.end_row();
            match &mut o.shape {
                ShapeSpec::Circle { radius_m } => {
                    changed |= field(ui, "radius", radius_m, " m", 0.005);
                }
                ShapeSpec::Box { length_m, width_m } => {
                    changed |= field(ui, "length", length_m, " m", 0.005);
                    changed |= field(ui, "width", width_m, " m", 0.005);
                }
                ShapeSpec::Polygon { .. } | ShapeSpec::Wall { .. } => {}
            }
            ui.end_row();
            changed |= field(ui, "rotation", &mut o.rotation_deg, " deg", 1.0);
            let mut own = o.gain.is_some();
            if ui.checkbox(&mut own, "own K").changed() {
                o.gain = own.then_some(default_gain);
                changed = true;
            }
            if let Some(gain) = &mut o.gain {
                changed |= ui
                    .add(egui::DragValue::new(gain).speed(0.0005).max_decimals(4))
                    .changed();
            }
            ui.end_row();
        }
        EditTarget::Robot(i) => {
            let Some(r) = file.robots.get_mut(i) else {
                return;
            };
            changed |= field(ui, "x", &mut r.pose.x, " m", 0.01);
            changed |= field(ui, "y", &mut r.pose.y, " m", 0.01);
            ui.end_row();
            changed |= field(ui, "heading", &mut r.pose.heading_deg, " deg", 1.0);
            ui.end_row();
        }
        EditTarget::Waypoint(k) => {
            let Some(MissionSpec::Waypoints { waypoints }) =
                file.first_cluster_mut().map(|c| &mut c.mission)
            else {
                return;
            };
            let Some(w) = waypoints.get_mut(k) else {
                return;
            };
            changed |= field(ui, "xc", &mut w.xc, " m", 0.01);
            changed |= field(ui, "yc", &mut w.yc, " m", 0.01);
            ui.end_row();
            if let Some(d_m) = w.d_m.as_mut() {
                changed |= field(ui, "d", d_m, " m", 0.005);
            }
            changed |= field(ui, "theta_c", &mut w.theta_c_deg, " deg", 1.0);
            ui.end_row();
            changed |= field(ui, "speed", &mut w.speed_m_s, " m/s", 0.001);
            ui.end_row();
        }
        EditTarget::Cluster => {}
    });
    changed
}

/// Sets every sensor's ground-truth switch (noise off) or clears it (noise on).
type SensorSwitches<'w, 's> = (
    ResMut<'w, OverheadTracker>,
    Query<'w, 's, &'static mut SonarRing>,
    Query<'w, 's, &'static mut GpsReceiver>,
    Query<'w, 's, &'static mut Compass>,
);

/// The sensors' switches as [`overlay_controls`] takes them.
type SensorSwitchesMut<'a, 'w, 's> = (
    &'a mut ResMut<'w, OverheadTracker>,
    &'a mut Query<'w, 's, &'static mut SonarRing>,
    &'a mut Query<'w, 's, &'static mut GpsReceiver>,
    &'a mut Query<'w, 's, &'static mut Compass>,
);

/// What the panel reads and edits of the first cluster.
type FirstClusterItem = (
    Entity,
    &'static Cluster,
    &'static mut ProportionalLaw,
    Option<&'static AvoidanceLaw>,
    &'static ControlStatus,
    &'static ControllerClock,
);

/// The first cluster's settings the panel edits: its P law and its avoidance law.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerEdit {
    /// The P law (its gains).
    pub law: ProportionalLaw,
    /// The avoidance law; `None`: off.
    pub avoidance: Option<AvoidanceLaw>,
}

impl ControllerEdit {
    /// Gives the cluster `entity` these settings.
    pub fn apply(self, entity: &mut EntityWorldMut) {
        entity.insert(self.law);
        match self.avoidance {
            Some(law) => entity.insert(law),
            None => entity.remove::<AvoidanceLaw>(),
        };
    }
}

/// The side panel: playback, overlays, live gains, metrics and plots.
#[allow(
    clippy::too_many_arguments,
    reason = "a Bevy system reading what the panel shows"
)]
pub fn side_panel(
    mut contexts: EguiContexts,
    mut time: ResMut<Time<Virtual>>,
    fixed: Res<Time<Fixed>>,
    mut playback: ResMut<Playback>,
    mut overlays: ResMut<Overlays>,
    scene: Res<ViewedScene>,
    metrics: Res<RunMetrics>,
    series: Res<RunSeries>,
    (mut clusters, mut commands): (Query<FirstClusterItem>, Commands),
    entities: Option<Res<SceneEntities>>,
    (mut tracker, mut sonars, mut gps, mut compasses): SensorSwitches,
    mut file: ResMut<SceneFileState>,
    mut editing: ResMut<Editing>,
    (faults, halt): (Res<FaultSchedule>, Res<SimulationHalt>),
    mut replay: Option<ResMut<ReplayView>>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let mut root = egui::Ui::new(
        ctx.clone(),
        "viewport".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    egui::Panel::right("clusterspace_panel")
        .exact_size(PANEL_WIDTH_PX)
        .resizable(false)
        .show_inside(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.heading(&scene.0.file.name);
                ui.label(&scene.0.file.description);
                match replay.as_deref_mut() {
                    Some(replay) => replay_controls(ui, replay, fixed.elapsed_secs_f64()),
                    None => {
                        scene_file_controls(ui, &mut file, &mut editing);
                        edit_controls(ui, &mut editing, &mut time, &mut playback, &mut file);
                    }
                }
                ui.separator();

                let replaying = replay
                    .as_ref()
                    .is_some_and(|r| r.mode == ReplayMode::Replaying);
                playback_controls(
                    ui,
                    &mut time,
                    &mut playback,
                    &mut editing,
                    (fixed.elapsed_secs_f64(), scene.0.file.duration_s),
                    replaying,
                    replay.is_none(),
                );
                ui.separator();
                overlay_controls(
                    ui,
                    &mut overlays,
                    (&mut tracker, &mut sonars, &mut gps, &mut compasses),
                    replaying,
                );
                ui.separator();

                let first = entities.as_ref().and_then(|e| e.clusters.first().copied());
                if let Some((entity, cluster, mut law, avoidance, status, clock)) =
                    first.and_then(|e| clusters.get_mut(e).ok())
                {
                    ui.label(format!(
                        "controller: {:?}, {} updates",
                        status, clock.updates
                    ));
                    let kind = cluster.kind.clone();
                    let scene_avoidance = scene
                        .0
                        .file
                        .first_cluster()
                        .and_then(|c| c.avoidance.as_ref());
                    let now = ControllerEdit {
                        law: law.clone(),
                        avoidance: avoidance.copied(),
                    };
                    match replay.as_deref_mut() {
                        Some(replay) if replay.mode == ReplayMode::Replaying => {
                            ui.label("parameters for the next branch:");
                            let edit = replay.branch_controller.get_or_insert(now);
                            controller_controls(ui, &kind, scene_avoidance, edit);
                        }
                        _ => {
                            let mut edit = now;
                            controller_controls(ui, &kind, scene_avoidance, &mut edit);
                            if edit.law != *law {
                                *law = edit.law.clone();
                            }
                            if edit.avoidance != avoidance.copied() {
                                commands
                                    .entity(entity)
                                    .queue(move |mut e: EntityWorldMut| edit.apply(&mut e));
                            }
                        }
                    }
                }
                ui.separator();
                metrics_and_plots(
                    ui,
                    &scene,
                    &metrics,
                    &series,
                    (&faults, &halt),
                    replay.as_deref(),
                );
            });
        });
    Ok(())
}

/// Play, pause, step and reset; follow, pilot (not while `replaying`), the speed, the
/// time `now_s` of `duration_s`, and the noise seed when the run is `editable`.
fn playback_controls(
    ui: &mut egui::Ui,
    time: &mut Time<Virtual>,
    playback: &mut Playback,
    editing: &mut Editing,
    (now_s, duration_s): (f64, f64),
    replaying: bool,
    editable: bool,
) {
    ui.horizontal(|ui| {
        let label = if time.is_paused() { "Play" } else { "Pause" };
        if ui.button(label).clicked() {
            if time.is_paused() {
                time.unpause();
            } else {
                time.pause();
            }
        }
        if ui
            .add_enabled(time.is_paused(), egui::Button::new("Step"))
            .clicked()
        {
            playback.step = true;
        }
        if ui.button("Reset").clicked() {
            playback.reset = true;
        }
        ui.checkbox(&mut playback.follow, "Follow");
    });
    ui.add_enabled(
        !replaying,
        egui::Checkbox::new(
            &mut playback.piloting,
            "Pilot (P): WASD/arrows move, Q/E turn, Z/X size",
        ),
    );
    let mut speed = time.relative_speed_f64();
    egui::ComboBox::from_label("speed")
        .selected_text(format!("x{speed}"))
        .show_ui(ui, |ui| {
            for s in SPEEDS {
                ui.selectable_value(&mut speed, s, format!("x{s}"));
            }
        });
    if speed != time.relative_speed_f64() {
        time.set_relative_speed_f64(speed);
    }
    ui.horizontal(|ui| {
        ui.label(format!("t = {now_s:.1} s of {duration_s:.0} s"));
        let mut seed = editing.editor.draft().seed;
        if editable
            && ui
                .add(egui::DragValue::new(&mut seed).prefix("seed "))
                .on_hover_text("sensor noise seed: a new one restarts the run")
                .changed()
        {
            editing.editor.set_seed(seed);
        }
    });
}

/// The overlays' switches, and sensor noise on or off for every sensor (`switches`: the
/// tracker, the sonar rings, the GPS receivers and the compasses), not while `replaying`.
fn overlay_controls(
    ui: &mut egui::Ui,
    overlays: &mut Overlays,
    switches: SensorSwitchesMut<'_, '_, '_>,
    replaying: bool,
) {
    ui.label("Overlays");
    ui.horizontal_wrapped(|ui| {
        ui.checkbox(&mut overlays.grid, "grid");
        ui.checkbox(&mut overlays.cluster_frame, "cluster frame");
        ui.checkbox(&mut overlays.avoidance, "avoidance");
        ui.checkbox(&mut overlays.sonar, "sonar");
        ui.checkbox(&mut overlays.vision, "vision");
        ui.checkbox(&mut overlays.wheel_forces, "wheel forces");
        ui.checkbox(&mut overlays.paths, "paths");
        ui.checkbox(&mut overlays.maps, "maps");
    });
    let mut noise = !switches.0.ground_truth;
    // Replaying, the world keeps the recording's sensors.
    if ui
        .add_enabled(!replaying, egui::Checkbox::new(&mut noise, "sensor noise"))
        .changed()
    {
        switches.0.ground_truth = !noise;
        switches
            .1
            .iter_mut()
            .for_each(|mut s| s.ground_truth = !noise);
        switches
            .2
            .iter_mut()
            .for_each(|mut g| g.ground_truth = !noise);
        switches
            .3
            .iter_mut()
            .for_each(|mut c| c.ground_truth = !noise);
    }
}

/// The first cluster's gains and avoidance law: `controller` of a cluster of `kind`,
/// whose scene file gives its avoidance law as `scene_avoidance` (taken when the law is
/// switched on in the panel after it was switched off).
fn controller_controls(
    ui: &mut egui::Ui,
    cluster_kind: &ClusterKind,
    scene_avoidance: Option<&AvoidanceLaw>,
    controller: &mut ControllerEdit,
) {
    egui::CollapsingHeader::new("Gains Kp (1/s)").show(ui, |ui| {
        let names = cluster_kind.variables();
        for (variable, value) in names.iter().zip(controller.law.law.gains_per_s.iter_mut()) {
            ui.add(egui::Slider::new(value, 0.0..=2.0).text(&variable.name));
        }
    });
    egui::CollapsingHeader::new("Avoidance")
        .default_open(true)
        .show(ui, |ui| {
            let mut on = controller.avoidance.is_some();
            ui.checkbox(&mut on, "on");
            if on && controller.avoidance.is_none() {
                // The scene's own K, r and radius; a file with no law (or no K) gets the
                // law clusters built in code start with.
                let law = scene_avoidance
                    .filter(|a| a.0.gain > 0.0)
                    .copied()
                    .unwrap_or_default();
                controller.avoidance = Some(law);
            }
            if !on {
                controller.avoidance = None;
            }
            if let Some(AvoidanceLaw(a)) = &mut controller.avoidance {
                angular_law_picker(ui, &mut a.angular);
                ui.add(
                    egui::Slider::new(&mut a.gain, 0.0..=0.5)
                        .logarithmic(true)
                        .text("K"),
                );
                ui.add(egui::Slider::new(&mut a.exponent, 1.0..=3.0).text("r"));
                let mut limited = a.detection_radius_m.is_some();
                ui.checkbox(&mut limited, "detection radius");
                if limited {
                    let r = a.detection_radius_m.get_or_insert(1.0);
                    ui.add(
                        egui::Slider::new(r, 0.05..=20.0)
                            .logarithmic(true)
                            .text("radius (m)"),
                    );
                } else {
                    a.detection_radius_m = None;
                }
            }
        });
}

/// The run's metrics and expectations, and the plots of the first cluster's theta_c, size
/// and clearance; a replay adds the recording's theta_c and size.
fn metrics_and_plots(
    ui: &mut egui::Ui,
    scene: &ViewedScene,
    metrics: &RunMetrics,
    series: &RunSeries,
    (faults, halt): (&FaultSchedule, &SimulationHalt),
    replay: Option<&ReplayView>,
) {
    ui.label("Metrics (ground truth, as `run` reports them; expectations so far)");
    if replay.is_some() {
        ui.weak("counted from the last jump of the slider, or from the branch");
    }
    let report = clusterspace::runner::report_of(&scene.0, metrics, 0.0)
        .with_faults_and_halt(Some(faults), Some(halt));
    egui::Grid::new("metrics").striped(true).show(ui, |ui| {
        for (name, value) in clusterspace::runner::summary_rows(&report) {
            if matches!(name, "scene" | "seed" | "wall time") {
                continue;
            }
            ui.label(name);
            ui.label(value);
            ui.end_row();
        }
        for e in &report.expectations {
            let (verdict, color) = if e.passed {
                ("pass", egui::Color32::from_rgb(140, 220, 140))
            } else {
                ("FAIL", egui::Color32::from_rgb(255, 110, 110))
            };
            ui.label(&e.name);
            ui.colored_label(color, format!("{verdict} {:.3}", e.value))
                .on_hover_text(format!("limit {}", e.limit));
            ui.end_row();
        }
    });
    ui.separator();

    let rows = series.first_rows();
    let first_kind = series
        .clusters
        .first()
        .map(|c| c.kind.clone())
        .unwrap_or_default();
    let theta_index = first_kind.theta_c_index();
    let (size_name, size_index) = first_kind
        .variables()
        .into_iter()
        .enumerate()
        .find(|(_, v)| v.role.is_shape())
        .map_or(("d".to_string(), 2), |(k, v)| (v.name, k));
    let pick = |f: &dyn Fn(&clusterspace::metrics::SeriesRow) -> f64| -> Vec<[f64; 2]> {
        rows.iter().map(|r| [r.time_s, f(r)]).collect()
    };
    let variable_names: Vec<String> = first_kind.variables().into_iter().map(|v| v.name).collect();
    // The recording's true values of variable `index`, scaled by `scale`.
    let recorded = |index: usize, scale: f64| -> Option<Line<'static>> {
        let name = variable_names.get(index)?;
        let points = replay?
            .first_cluster_samples()
            .iter()
            .filter_map(|s| Some([s.time_s, scale * s.true_values.get(name)?]))
            .collect();
        Some(plot_line("recorded", points))
    };
    ui.label("theta_c (deg)");
    Plot::new("theta_c")
        .height(120.0)
        .legend(Legend::default())
        .show(ui, |plot| {
            plot.line(plot_line(
                "true",
                pick(&|r| r.true_cluster[theta_index].to_degrees()),
            ));
            plot.line(plot_line(
                "commanded",
                pick(&|r| r.desired[theta_index].to_degrees()),
            ));
            if let Some(line) = recorded(theta_index, 180.0 / std::f64::consts::PI) {
                plot.line(line);
            }
        });
    ui.label(format!("{size_name} (the cluster's size)"));
    Plot::new("d")
        .height(120.0)
        .legend(Legend::default())
        .show(ui, |plot| {
            plot.line(plot_line("true", pick(&|r| r.true_cluster[size_index])));
            plot.line(plot_line("commanded", pick(&|r| r.desired[size_index])));
            if let Some(line) = recorded(size_index, 1.0) {
                plot.line(line);
            }
        });
    ui.label("clearance (m) and speed (m/s)");
    Plot::new("clearance")
        .height(120.0)
        .legend(Legend::default())
        .show(ui, |plot| {
            plot.line(plot_line(
                "clearance",
                rows.iter()
                    .filter(|r| r.clearance_m.is_finite())
                    .map(|r| [r.time_s, r.clearance_m])
                    .collect(),
            ));
            plot.line(plot_line(
                "centroid speed cmd",
                pick(&|r| r.command[0].hypot(r.command[1])),
            ));
            plot.line(plot_line(
                "centroid speed",
                rows.windows(2)
                    .map(|w| {
                        let (a, b) = (&w[0].true_cluster, &w[1].true_cluster);
                        let dt = w[1].time_s - w[0].time_s;
                        [w[1].time_s, (b.xc() - a.xc()).hypot(b.yc() - a.yc()) / dt]
                    })
                    .collect(),
            ));
        });
}

/// The angular term's law (off, normalised, the paper's moment law) and its gain.
fn angular_law_picker(ui: &mut egui::Ui, law: &mut AngularLaw) {
    let choices = [
        ("off", AngularLaw::Off),
        ("normalised", AngularLaw::NORMALISED),
        ("paper moment", AngularLaw::PaperMoment { gain_per_m2: 1.0 }),
    ];
    let kind = std::mem::discriminant(law);
    let current = choices
        .iter()
        .find(|(_, c)| std::mem::discriminant(c) == kind)
        .map_or("off", |(name, _)| name);
    egui::ComboBox::from_label("angular term")
        .selected_text(current)
        .show_ui(ui, |ui| {
            for (name, choice) in choices {
                let selected = std::mem::discriminant(&choice) == kind;
                if ui.selectable_label(selected, name).clicked() && !selected {
                    *law = choice;
                }
            }
        });
    match law {
        AngularLaw::Off => {}
        AngularLaw::Normalised { gain } => {
            ui.add(
                egui::Slider::new(gain, 0.0..=20.0)
                    .logarithmic(true)
                    .text("k_w"),
            );
        }
        AngularLaw::PaperMoment { gain_per_m2 } => {
            ui.add(
                egui::Slider::new(gain_per_m2, 0.0..=2000.0)
                    .logarithmic(true)
                    .text("K_w (1/m²)"),
            );
        }
    }
}
