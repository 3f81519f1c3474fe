//! The Bevy app's backbone: one fixed-rate tick (in `FixedUpdate` unless the app chooses
//! another schedule), its phases as system sets around Rapier's step, and a Rapier world in
//! the plane (no gravity: the floor is implicit and wheel forces come from the chassis
//! model), added by [`SimulationPlugin`] or by the app ([`RapierSetup`]).
//!
//! ```text
//! FixedUpdate: Faults -> Sense -> Estimate -> Control -> Actuate -> [Rapier: SyncBackend
//!              -> StepSimulation -> Writeback] -> Guard -> Record
//! ```
//!
//! When the guard finds a number that is not finite it sets [`SimulationHalt`]: Record
//! skips that tick and every later one, and runners stop stepping.

mod clock;
mod guard;
pub mod serde_vec2;

pub use clock::*;
pub use guard::*;

use bevy::ecs::batching::BatchingStrategy;
use bevy::ecs::query::{ArchetypeFilter, ArchetypeQueryData, IterQueryData, QueryItem};
use bevy::ecs::schedule::{InternedScheduleLabel, ScheduleLabel};
use bevy::prelude::*;
use bevy_rapier2d::prelude::*;
use bevy_rapier2d::rapier::dynamics::IntegrationParameters;

/// Heading of a body rotated about z, rad, counter-clockwise from +x.
pub fn heading_rad(transform: &Transform) -> f64 {
    let q = transform.rotation;
    2.0 * f64::from(q.z).atan2(f64::from(q.w))
}

/// A body's pose as the model's [`RobotPose`](crate::math::RobotPose): its position in
/// the plane, m, and [`heading_rad`].
pub fn robot_pose(transform: &Transform) -> crate::math::RobotPose {
    crate::math::RobotPose::from_heading(
        f64::from(transform.translation.x),
        f64::from(transform.translation.y),
        heading_rad(transform),
    )
}

/// When a per-robot system (the chassis' wheel-speed loops and wheel-ground solve) splits
/// its loop over Bevy's compute task pool (`ComputeTaskPool`). Each robot's work reads and
/// writes only its own components, so the split changes no result; with one compute
/// thread (Bevy's default on two cores; `HeadlessSim` gives the pool every core) the loop
/// stays on the system's thread whatever the size.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Reflect)]
#[reflect(Resource)]
pub struct RobotParallelism {
    /// Robots from which the loop splits, in batches of at least half as many: a smaller
    /// world loops on the system's own thread, where starting tasks would cost more than
    /// the split saves. `usize::MAX` never splits.
    pub min_robots: usize,
}

impl Default for RobotParallelism {
    fn default() -> Self {
        Self { min_robots: 1024 }
    }
}

impl RobotParallelism {
    /// Whether a loop over `robots` robots splits.
    pub fn splits(&self, robots: usize) -> bool {
        robots >= self.min_robots
    }

    /// The batches a split loop runs in.
    pub fn batches(&self) -> BatchingStrategy {
        BatchingStrategy::new().min_batch_size(self.min_robots.div_ceil(2).max(1))
    }

    /// Runs `work` on every item of `robots`: split over the compute task pool when the
    /// query has at least [`RobotParallelism::min_robots`] items, on this thread otherwise.
    pub fn for_each<D, F>(
        &self,
        robots: &mut Query<D, F>,
        work: impl Fn(QueryItem<'_, '_, D>) + Send + Sync + Clone,
    ) where
        D: IterQueryData,
        D::ReadOnly: ArchetypeQueryData,
        F: ArchetypeFilter,
    {
        if self.splits(robots.iter().len()) {
            robots
                .par_iter_mut()
                .batching_strategy(self.batches())
                .for_each(work);
        } else {
            robots.iter_mut().for_each(work);
        }
    }
}

/// Default fixed tick (physics) rate, Hz.
pub const DEFAULT_PHYSICS_RATE_HZ: f64 = 240.0;

/// The phases of one fixed tick, in the order they run (`docs/conventions.md`, "The tick").
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TickSystems {
    /// The faults a scene declares start and end (`faults::FaultSchedule`).
    Faults,
    /// Sensors take measurements (sonar, vision tracker, GPS, compass).
    Sense,
    /// Measured robot poses become the cluster state by forward kinematics.
    Estimate,
    /// The cluster-space controller and the avoidance law, at the controller's own rate.
    Control,
    /// Robot-level velocity control: wheel-speed loops and wheel forces on the bodies.
    Actuate,
    /// After Rapier's step: every robot's and cluster's numbers are checked to be finite
    /// (`chassis::guard_robots`, then `control::guard_clusters`), or the run halts
    /// ([`SimulationHalt`]).
    Guard,
    /// After the guard: ground truth, measurements and metrics are recorded, unless the
    /// run has halted.
    Record,
}

/// A number that is not finite, where the guard found it.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct NonFiniteValue {
    /// The tick it was found after, counted from 1.
    pub tick: u64,
    /// Simulated time at the end of that tick, s.
    pub time_s: f64,
    /// The entity that holds it.
    pub entity: Entity,
    /// What the entity is: `robot "left"`, `cluster "pair"`.
    pub holder: String,
    /// The quantity, with its unit: `drive command forward speed (m/s)`.
    pub quantity: String,
    /// The value (NaN or an infinity).
    pub value: f64,
}

impl std::fmt::Display for NonFiniteValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tick {} (t = {:.4} s): {} has a {} of {}",
            self.tick, self.time_s, self.holder, self.quantity, self.value
        )
    }
}

/// Why the simulation stopped itself, if it has: the first number that was not finite.
/// Once set, [`TickSystems::Record`] no longer runs, so nothing that is not finite reaches
/// the metrics, the series or the files written from them.
#[derive(Resource, Debug, Clone, PartialEq, Default, Reflect)]
#[reflect(Resource)]
pub struct SimulationHalt(pub Option<NonFiniteValue>);

impl SimulationHalt {
    /// Whether the run has halted.
    pub fn halted(&self) -> bool {
        self.0.is_some()
    }
}

/// Run condition: the run has not halted.
pub fn running(halt: Option<Res<SimulationHalt>>) -> bool {
    halt.is_none_or(|h| !h.halted())
}

/// Starts the fixed tick afresh at `physics_rate_hz` (elapsed time zero) with Rapier
/// stepping `1 / physics_rate_hz` s per tick: at start-up, and when a viewer respawns a
/// scene, which may ask for another rate.
pub fn restart_clock(world: &mut World, physics_rate_hz: f64) {
    world.insert_resource(Time::<Fixed>::from_hz(physics_rate_hz));
    world.insert_resource(TimestepMode::Fixed {
        dt: (1.0 / physics_rate_hz) as f32,
        substeps: 1,
    });
}

/// The schedule that returns the simulation's own state to that of a fresh run: each
/// plugin adds the systems that reset what it owns (the metrics, the sensors' shared
/// state). Run it with `world.run_schedule(ResetSimulation)` before respawning a world,
/// as the viewer does; the entities themselves are the spawner's to despawn.
#[derive(ScheduleLabel, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ResetSimulation;

/// Who provides the Rapier world the robots live in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RapierSetup {
    /// [`SimulationPlugin`] adds `RapierPhysicsPlugin` in the tick's schedule, with zero
    /// gravity (the floor is implicit: the wheel model presses the robots onto it), and
    /// sets `Time<Fixed>` and Rapier's timestep to the physics rate.
    #[default]
    Owned,
    /// The app adds its own `RapierPhysicsPlugin`, in the tick's schedule; its gravity,
    /// `Time<Fixed>`, timestep and other settings are left as the app made them. Robots
    /// ignore gravity either way (`GravityScale(0)`): in this top-down plane it points into
    /// the floor.
    App,
}

/// How the moving bodies' poses and velocities come back from Rapier after each step, when
/// [`SimulationPlugin`] owns Rapier ([`RapierSetup::Owned`]). The values are the same
/// either way, so a run moves the same bit for bit; what differs is who hears of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BodyWriteback {
    /// bevy_rapier's own writeback: a moved body's `Transform` and `Velocity` are marked
    /// changed, and Rapier's sync and Bevy's transform propagation follow them (its
    /// `GlobalTransform` is right). What a window, or an app's systems that react to
    /// `Changed<Transform>`, need.
    #[default]
    Tracked,
    /// The same values written without change detection ([`write_back_bodies_untracked`]),
    /// so that neither bevy_rapier's sync of user changes nor the transform propagation
    /// visits every robot each tick: for headless runs, where nothing draws
    /// (`runner::HeadlessSim`). A moving body's `GlobalTransform` keeps its spawn
    /// pose; a `Transform` or `Velocity` the app changes still moves the body.
    Untracked,
}

/// What [`write_back_bodies_untracked`] writes: each body's `Transform` and `Velocity`.
type WrittenBody = (
    &'static RapierRigidBodyHandle,
    &'static RapierContextEntityLink,
    &'static mut Transform,
    Option<&'static mut Velocity>,
);

/// Which bodies [`write_back_bodies_untracked`] writes: enabled ones without a parent.
type WrittenBodyFilter = (
    With<RigidBody>,
    Without<RigidBodyDisabled>,
    Without<ChildOf>,
);

/// [`BodyWriteback::Untracked`]: each moving body's pose and velocity after Rapier's step
/// into its `Transform` and `Velocity`, as bevy_rapier's writeback computes them, without
/// marking either changed. Bodies with a parent are not written.
pub fn write_back_bodies_untracked(
    sets: Query<&RapierRigidBodySet>,
    mut bodies: Query<WrittenBody, WrittenBodyFilter>,
) {
    for (handle, link, mut transform, velocity) in &mut bodies {
        let Some(body) = sets
            .get(link.0)
            .ok()
            .and_then(|set| set.bodies.get(handle.0))
        else {
            continue;
        };
        if body.is_fixed() {
            continue;
        }
        let pose = bevy_rapier2d::utils::iso_to_transform(body.position());
        let transform = transform.bypass_change_detection();
        transform.translation.x = pose.translation.x;
        transform.translation.y = pose.translation.y;
        transform.rotation = pose.rotation;
        if let Some(mut velocity) = velocity {
            *velocity.bypass_change_detection() = Velocity {
                linear: body.linvel(),
                angular: body.angvel(),
            };
        }
    }
}

/// Rapier's systems as the plugin owns it: bevy_rapier's own, less what no robot uses
/// (the character controller, joints), with the writeback `writeback` asks for.
fn add_owned_rapier_systems(
    app: &mut App,
    schedule: InternedScheduleLabel,
    writeback: BodyWriteback,
) {
    use bevy_rapier2d::plugin::systems;
    app.configure_sets(
        schedule,
        (
            PhysicsSet::SyncBackend,
            PhysicsSet::StepSimulation,
            PhysicsSet::Writeback,
        )
            .chain(),
    )
    .configure_sets(
        schedule,
        (RapierTransformPropagateSet, RapierBevyComponentApply)
            .chain()
            .in_set(PhysicsSet::SyncBackend),
    )
    .add_systems(
        schedule,
        (
            (
                bevy::transform::systems::sync_simple_transforms,
                bevy::transform::systems::propagate_parent_transforms,
            )
                .chain()
                .in_set(RapierTransformPropagateSet),
            (
                systems::on_add_entity_with_parent,
                systems::on_change_context,
                systems::sync_removals,
                systems::init_rigid_bodies,
                systems::init_colliders,
            )
                .chain()
                .after(RapierTransformPropagateSet)
                .before(RapierBevyComponentApply)
                .in_set(PhysicsSet::SyncBackend),
            (
                (systems::apply_scale, systems::apply_collider_user_changes).chain(),
                systems::apply_initial_rigid_body_impulses,
                systems::apply_rigid_body_user_changes,
            )
                .chain()
                .in_set(RapierBevyComponentApply),
            RapierPhysicsPlugin::<NoUserData>::get_systems(PhysicsSet::StepSimulation),
        ),
    );
    match writeback {
        BodyWriteback::Tracked => {
            app.add_systems(
                schedule,
                RapierPhysicsPlugin::<NoUserData>::get_systems(PhysicsSet::Writeback),
            );
        }
        BodyWriteback::Untracked => {
            app.add_systems(
                schedule,
                (
                    systems::update_colliding_entities,
                    write_back_bodies_untracked,
                    systems::writeback_mass_properties,
                )
                    .in_set(PhysicsSet::Writeback),
            );
        }
    }
}

/// The schedule the tick's systems run in, as [`SimulationPlugin`] was told: the other
/// plugins of the crate add their systems to it.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickSchedule(pub InternedScheduleLabel);

impl Default for TickSchedule {
    /// `FixedUpdate`.
    fn default() -> Self {
        Self(FixedUpdate.intern())
    }
}

/// The schedule of the tick in `app`: the one [`SimulationPlugin`] chose, or `FixedUpdate`
/// if it has not been added yet.
pub fn tick_schedule(app: &App) -> InternedScheduleLabel {
    app.world()
        .get_resource::<TickSchedule>()
        .copied()
        .unwrap_or_default()
        .0
}

/// Sets up the tick in its schedule (`FixedUpdate` unless told otherwise) and the order of
/// [`TickSystems`] around Rapier's [`PhysicsSet`]s; with [`RapierSetup::Owned`] it also adds
/// Rapier with zero gravity and runs the tick at `physics_rate_hz`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationPlugin {
    /// Fixed tick rate, Hz; Rapier takes one step of `1 / physics_rate_hz` s per tick.
    /// Used with [`RapierSetup::Owned`] only: with the app's Rapier, the app's clock rules.
    pub physics_rate_hz: f64,
    /// The schedule the tick's systems run in.
    pub schedule: InternedScheduleLabel,
    /// Who adds Rapier.
    pub rapier: RapierSetup,
    /// How bodies come back from Rapier's step (with [`RapierSetup::Owned`] only).
    pub writeback: BodyWriteback,
}

impl Default for SimulationPlugin {
    /// [`DEFAULT_PHYSICS_RATE_HZ`] in `FixedUpdate`, with its own Rapier.
    fn default() -> Self {
        Self {
            physics_rate_hz: DEFAULT_PHYSICS_RATE_HZ,
            schedule: FixedUpdate.intern(),
            rapier: RapierSetup::Owned,
            writeback: BodyWriteback::Tracked,
        }
    }
}

impl SimulationPlugin {
    /// The default plugin ticking at `physics_rate_hz`.
    pub fn at_rate(physics_rate_hz: f64) -> Self {
        Self {
            physics_rate_hz,
            ..Self::default()
        }
    }
}

impl Plugin for SimulationPlugin {
    fn build(&self, app: &mut App) {
        assert!(
            self.physics_rate_hz.is_finite() && self.physics_rate_hz > 0.0,
            "SimulationPlugin: physics_rate_hz = {} must be a positive number of ticks per second",
            self.physics_rate_hz
        );
        if !app.is_plugin_added::<TransformPlugin>() {
            app.add_plugins(TransformPlugin);
        }
        app.insert_resource(TickSchedule(self.schedule))
            .register_type::<SimulationHalt>()
            .init_resource::<SimulationHalt>()
            .init_schedule(ResetSimulation)
            .add_systems(ResetSimulation, |mut halt: ResMut<SimulationHalt>| {
                halt.0 = None;
            });
        if self.rapier == RapierSetup::Owned {
            let planar_world = RapierContextInitialization::InitializeDefaultRapierContext {
                integration_parameters: IntegrationParameters::default(),
                rapier_configuration: RapierConfiguration {
                    gravity: Vec2::ZERO,
                    // Untracked, a changed GlobalTransform is always the app's own edit:
                    // bevy_rapier's record of the last pose it wrote is not kept.
                    force_update_from_transform_changes: self.writeback == BodyWriteback::Untracked,
                    ..RapierConfiguration::new(1.0)
                },
            };
            restart_clock(app.world_mut(), self.physics_rate_hz);
            app.add_plugins(
                RapierPhysicsPlugin::<NoUserData>::default()
                    .in_schedule(self.schedule)
                    .with_custom_initialization(planar_world)
                    .with_default_system_setup(false),
            );
            add_owned_rapier_systems(app, self.schedule, self.writeback);
        }
        app.configure_sets(
            self.schedule,
            (
                TickSystems::Faults,
                TickSystems::Sense,
                TickSystems::Estimate,
                TickSystems::Control,
                TickSystems::Actuate,
            )
                .chain()
                .before(PhysicsSet::SyncBackend),
        )
        .configure_sets(
            self.schedule,
            (TickSystems::Guard, TickSystems::Record.run_if(running))
                .chain()
                .after(PhysicsSet::Writeback),
        );
    }

    fn finish(&self, app: &mut App) {
        if self.rapier == RapierSetup::App {
            assert!(
                app.world()
                    .contains_resource::<RapierContextInitialization>(),
                "SimulationPlugin with RapierSetup::App: the app has no RapierPhysicsPlugin; \
                 add one in the tick's schedule ({:?}), or use RapierSetup::Owned",
                self.schedule
            );
            if let Some(rapier_schedule) = app_rapier_elsewhere(app, self.schedule) {
                panic!(
                    "SimulationPlugin with RapierSetup::App: the app's RapierPhysicsPlugin \
                     steps in {rapier_schedule:?}, not in the tick's schedule ({:?}), so the \
                     wheel forces would meet Rapier's step out of order; add it with \
                     `RapierPhysicsPlugin::<NoUserData>::default().in_schedule({:?})` (for \
                     FixedUpdate: `.in_fixed_schedule()`), or run the tick in its schedule \
                     with `ClusterSpacePlugins::default().in_schedule({rapier_schedule:?})`",
                    self.schedule, self.schedule
                );
            }
        }
    }
}

/// The schedule an app's own Rapier steps in when it is not `tick`: the one whose
/// graph holds Rapier's default set-up (its `RapierTransformPropagateSet`). `None` when
/// the tick's schedule holds it, or when no schedule does (an app that wires Rapier's
/// systems itself, `with_default_system_setup(false)`, is trusted to put them in order).
fn app_rapier_elsewhere(app: &App, tick: InternedScheduleLabel) -> Option<InternedScheduleLabel> {
    let schedules = app.world().resource::<Schedules>();
    let holds_rapier = |schedule: &Schedule| {
        schedule
            .graph()
            .system_sets
            .contains(RapierTransformPropagateSet)
    };
    if schedules.get(tick).is_some_and(holds_rapier) {
        return None;
    }
    schedules
        .iter()
        .find(|(_, schedule)| holds_rapier(schedule))
        .map(|(_, schedule)| schedule.label())
}
