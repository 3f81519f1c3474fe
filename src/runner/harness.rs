//! [`HeadlessSim`]: a headless app that tests (the project's and its users') step and
//! question.

use bevy::app::{FixedMainScheduleOrder, Plugins, PluginsState, TaskPoolThreadAssignmentPolicy};
use bevy::ecs::message::message_update_system;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::ecs::schedule::SingleThreadedExecutor;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;

use super::{ExpectationResult, RunReport, judge, with_world_faults};
use crate::metrics::{RunMetrics, RunSeries};
use crate::plugins::ClusterSpacePlugins;
use crate::scene::{
    ClusterBlueprint, ClusterEntities, ExpectationsSpec, ObstacleSpec, Scene, SceneEntities,
    SpecErrors, check_obstacle, spawn_cluster, spawn_scene,
};
use crate::sensors::{SensorSeed, VisionTarget};
use crate::sim::{BodyWriteback, NonFiniteValue, SimulationHalt};

/// A headless simulation for tests: [`ClusterSpacePlugins`] on Bevy's single-threaded
/// executor with a manual clock, so that every [`HeadlessSim::step`] is one physics tick
/// and a run is the same on every machine. A step runs the fixed schedule (`FixedMain`,
/// `FixedFirst` to `FixedLast`, with the tick's systems in `FixedUpdate`) and nothing of the
/// app's other schedules: systems an app adds for every tick belong in `FixedUpdate`;
/// [`HeadlessSim::update`] runs one whole frame (`Main`) instead. Spawn clusters and obstacles from code or a
/// whole scene, step it by ticks or simulated seconds, and read its metrics, its report
/// and the expectations it meets.
///
/// "This formation passes this obstacle course" in a few lines:
///
/// ```
/// use clusterspace::control::AvoidanceLaw;
/// use clusterspace::math::ClusterSpacePose;
/// use clusterspace::runner::HeadlessSim;
/// use clusterspace::scene::{ClusterBlueprint, ExpectationsSpec, MissionSpec, ObstacleSpec};
///
/// let mut sim = HeadlessSim::new(240.0);
/// // Two posts 0.5 m either side of the cluster's line at x = 1.5 m.
/// for y in [0.5, -0.5] {
///     sim.spawn_obstacle(&ObstacleSpec::post((1.5, y), 0.05)).unwrap();
/// }
/// let pair = ClusterBlueprint {
///     mission: MissionSpec::pair_velocity((0.1, 0.0), 0.18),
///     avoidance: Some(AvoidanceLaw::normalised_r2(0.005, 0.6)),
///     ..ClusterBlueprint::pair("pair", "omnibot", ClusterSpacePose { d: 0.18, ..Default::default() })
/// };
/// sim.spawn_cluster(&pair).unwrap();
/// sim.run_for(25.0);
/// let results = sim.check(&ExpectationsSpec {
///     max_collisions: Some(0),
///     min_clearance_m: Some(0.05),
///     max_separation_error_m: Some(0.02),
///     min_final_centroid_x_m: Some(2.0),
///     ..Default::default()
/// });
/// assert!(results.iter().all(|r| r.passed), "{results:?}");
/// ```
pub struct HeadlessSim {
    app: App,
    /// Bevy's message update (swapping every message queue's buffers), which a frame runs
    /// in `First`, in a schedule of its own run after each tick.
    update_messages: Schedule,
    /// The fixed schedules (`FixedFirst` to `FixedLast`, in `FixedMainScheduleOrder`),
    /// held out of the world's `Schedules` while stepping: taking a schedule out of the
    /// world and putting it back costs more than the tick's systems. They go back before
    /// the app is lent out mutably.
    held_fixed: Vec<Schedule>,
}

/// The label of [`HeadlessSim`]'s message update schedule.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
struct UpdateMessages;

impl HeadlessSim {
    /// An empty world ticking at `physics_rate_hz`, past the first update (which runs no
    /// tick), so that the first [`HeadlessSim::step`] is the tick at t = 0.
    pub fn new(physics_rate_hz: f64) -> Self {
        Self::builder(physics_rate_hz).build()
    }

    /// The world of `scene`, spawned (its obstacles, robots and cluster), at its physics
    /// rate.
    pub fn from_scene(scene: &Scene) -> Self {
        Self::scene_builder(scene).build()
    }

    /// A builder of an empty world at `physics_rate_hz`, to add plugins and systems to
    /// before the app finishes ([`HeadlessSimBuilder`]).
    pub fn builder(physics_rate_hz: f64) -> HeadlessSimBuilder {
        HeadlessSimBuilder::new(physics_rate_hz)
    }

    /// A builder of the world of `scene` at its physics rate; the scene is spawned when
    /// it builds, after the plugins added to it.
    pub fn scene_builder(scene: &Scene) -> HeadlessSimBuilder {
        HeadlessSimBuilder {
            scene: Some(scene.clone()),
            ..HeadlessSimBuilder::new(scene.file.physics_rate_hz)
        }
    }

    /// A headless simulation over an app of your own, not yet finished: its plugins, its
    /// Rapier and its systems, with [`ClusterSpacePlugins`] among them (or their members)
    /// and Bevy's `MinimalPlugins` or their equivalent (time, task pools). The clock
    /// becomes manual at the app's `Time<Fixed>` timestep, the app finishes, every
    /// schedule gets the single-threaded executor, and the first update (which runs no
    /// tick) is run, so that the first [`HeadlessSim::step`] is the tick at t = 0.
    ///
    /// With the group's own Rapier the tick is the group's rate (240 Hz unless
    /// `with_physics_rate_hz` says otherwise); with the app's, it is the app's: set it, as
    /// below, for Bevy's default is 64 Hz, too slow for the chassis' wheel loops. An app
    /// left at that default is warned on standard error, with the fix.
    ///
    /// ```
    /// use bevy::prelude::*;
    /// use clusterspace::bevy_rapier2d::prelude::*;
    /// use clusterspace::prelude::*;
    ///
    /// let mut app = App::new();
    /// app.add_plugins((
    ///     MinimalPlugins,
    ///     RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
    ///     ClusterSpacePlugins::default().with_app_rapier(),
    /// ))
    /// .insert_resource(Time::<Fixed>::from_hz(240.0))
    /// .insert_resource(TimestepMode::Fixed { dt: 1.0 / 240.0, substeps: 1 });
    /// let mut sim = HeadlessSim::from_app(app);
    /// assert!((sim.tick_rate_hz() - 240.0).abs() < 1e-3);
    /// sim.spawn_cluster(&ClusterBlueprint::default()).unwrap();
    /// sim.run_for(1.0);
    /// assert!(sim.time_s() > 0.99);
    /// ```
    pub fn from_app(mut app: App) -> Self {
        let timestep = app.world().resource::<Time<Fixed>>().timestep();
        if timestep == Time::<Fixed>::default().timestep() {
            eprintln!(
                "warning: HeadlessSim::from_app: the app's fixed clock is Bevy's default, \
                 {:.0} Hz, so the robots tick at that rate; insert \
                 `Time::<Fixed>::from_hz(240.0)` (and Rapier's `TimestepMode::Fixed {{ dt: \
                 1.0 / 240.0, substeps: 1 }}`) for the rate the chassis are tuned at",
                1.0 / timestep.as_secs_f64()
            );
        }
        app.insert_resource(TimeUpdateStrategy::ManualDuration(timestep));
        if app.plugins_state() != PluginsState::Cleaned {
            while app.plugins_state() == PluginsState::Adding {
                bevy::tasks::tick_global_task_pools_on_main_thread();
            }
            app.finish();
            app.cleanup();
        }
        // Single-threaded whatever features the build has, so that a run is reproducible
        // and costs one core.
        for (_, schedule) in app.world_mut().resource_mut::<Schedules>().iter_mut() {
            schedule.set_executor(SingleThreadedExecutor::new());
        }
        app.update();
        let mut update_messages = Schedule::new(UpdateMessages);
        update_messages
            .set_executor(SingleThreadedExecutor::new())
            .add_systems(message_update_system);
        Self {
            app,
            update_messages,
            held_fixed: Vec::new(),
        }
    }

    /// The app, to add systems or read anything.
    pub fn app(&self) -> &App {
        &self.app
    }

    /// The app, mutably, with all its schedules in place (to add systems, say; plugins go
    /// in before it finishes: [`HeadlessSim::builder`] or [`HeadlessSim::from_app`]).
    pub fn app_mut(&mut self) -> &mut App {
        self.release_fixed_schedules();
        &mut self.app
    }

    /// The world.
    pub fn world(&self) -> &World {
        self.app.world()
    }

    /// The world, mutably, with all its schedules in place.
    pub fn world_mut(&mut self) -> &mut World {
        self.release_fixed_schedules();
        self.app.world_mut()
    }

    /// Seeds every sensor's noise (scenes set it from their file).
    pub fn set_seed(&mut self, seed: u64) {
        self.app.insert_resource(SensorSeed(seed));
    }

    /// Checks `blueprint` and spawns the cluster and its robots, or returns every
    /// problem.
    pub fn spawn_cluster(
        &mut self,
        blueprint: &ClusterBlueprint,
    ) -> Result<ClusterEntities, SpecErrors> {
        let plan = blueprint.check()?;
        Ok(spawn_cluster(self.app.world_mut(), &plan))
    }

    /// Checks `spec` and spawns the obstacle (tracked by the overhead camera), or returns
    /// every problem.
    pub fn spawn_obstacle(&mut self, spec: &ObstacleSpec) -> Result<Entity, SpecErrors> {
        let obstacle = check_obstacle(spec)?;
        Ok(self
            .app
            .world_mut()
            .spawn((obstacle.bundle("obstacle"), VisionTarget::Obstacle))
            .id())
    }

    /// Runs `ticks` physics ticks, or fewer if the run halts at a number that is not
    /// finite ([`HeadlessSim::halted`]): no tick runs after that.
    pub fn step(&mut self, ticks: u64) {
        for _ in 0..ticks {
            if self.halted() {
                return;
            }
            self.tick();
        }
    }

    /// Whether the run has halted at a number that is not finite; [`HeadlessSim::halt`]
    /// says where.
    pub fn halted(&self) -> bool {
        self.halt().is_some()
    }

    /// Where the run halted at a number that was not finite, if it has.
    pub fn halt(&self) -> Option<&NonFiniteValue> {
        self.app
            .world()
            .get_resource::<SimulationHalt>()
            .and_then(|h| h.0.as_ref())
    }

    /// One physics tick, as a frame of the whole app runs it with a manual clock of one
    /// timestep a frame (Bevy's `run_fixed_main_schedule`), without the frame's other
    /// schedules: the virtual clock advances one timestep and the fixed clock takes it,
    /// the fixed schedules run with the fixed clock as `Time`, then messages are swapped
    /// and change trackers cleared as at the end of a frame.
    fn tick(&mut self) {
        self.hold_fixed_schedules();
        let world = self.app.world_mut();
        let timestep = world.resource::<Time<Fixed>>().timestep();
        world.resource_mut::<Time<Virtual>>().advance_by(timestep);
        world
            .resource_mut::<Time<Fixed>>()
            .accumulate_overstep(timestep);
        while world.resource::<Time<Fixed>>().overstep() >= timestep {
            let mut fixed = world.resource_mut::<Time<Fixed>>();
            fixed.discard_overstep(timestep);
            fixed.advance_by(timestep);
            let generic = fixed.as_generic();
            *world.resource_mut::<Time>() = generic;
            for schedule in &mut self.held_fixed {
                schedule.run(world);
            }
        }
        *world.resource_mut::<Time>() = world.resource::<Time<Virtual>>().as_generic();
        self.update_messages.run(world);
        world.clear_trackers();
    }

    /// Takes the fixed schedules out of the world, in their order, to run them directly.
    fn hold_fixed_schedules(&mut self) {
        if !self.held_fixed.is_empty() {
            return;
        }
        let world = self.app.world_mut();
        let labels = world.resource::<FixedMainScheduleOrder>().labels.clone();
        let mut schedules = world.resource_mut::<Schedules>();
        self.held_fixed = labels
            .into_iter()
            .filter_map(|label| schedules.remove(label))
            .collect();
    }

    /// Puts the fixed schedules back into the world.
    fn release_fixed_schedules(&mut self) {
        let mut schedules = self.app.world_mut().resource_mut::<Schedules>();
        for schedule in self.held_fixed.drain(..) {
            schedules.insert(schedule);
        }
    }

    /// Runs one whole frame of the app (`Main`, with every schedule an app added systems
    /// to): one physics tick, as the clock advances one timestep a frame.
    pub fn update(&mut self) {
        self.release_fixed_schedules();
        self.app.update();
    }

    /// Runs the ticks of `seconds` of simulated time (rounded to whole ticks).
    pub fn run_for(&mut self, seconds: f64) {
        let dt = self.app.world().resource::<Time<Fixed>>().timestep();
        self.step((seconds / dt.as_secs_f64()).round() as u64);
    }

    /// The fixed tick's rate, Hz: one over `Time<Fixed>`'s timestep (whole nanoseconds).
    pub fn tick_rate_hz(&self) -> f64 {
        1.0 / self
            .app
            .world()
            .resource::<Time<Fixed>>()
            .timestep()
            .as_secs_f64()
    }

    /// Simulated time of the last tick, s.
    pub fn time_s(&self) -> f64 {
        self.metrics().sim_time_s
    }

    /// The run's metrics so far.
    pub fn metrics(&self) -> &RunMetrics {
        self.app.world().resource::<RunMetrics>()
    }

    /// The run's time series so far.
    pub fn series(&self) -> &RunSeries {
        self.app.world().resource::<RunSeries>()
    }

    /// The entities of the scene this simulation was made from, if it was.
    pub fn scene_entities(&self) -> Option<&SceneEntities> {
        self.app.world().get_resource::<SceneEntities>()
    }

    /// The report so far, named `name`, without expectations, with the faults that have
    /// fired and where the run halted, if it has.
    pub fn report(&self, name: &str) -> RunReport {
        let seed = self.app.world().resource::<SensorSeed>().0;
        with_world_faults(
            RunReport::from_metrics(name, seed, self.metrics(), 0.0),
            self.app.world(),
        )
    }

    /// `expectations` judged on the run so far (on its first cluster).
    pub fn check(&self, expectations: &ExpectationsSpec) -> Vec<ExpectationResult> {
        judge(expectations, &self.report(""))
    }
}

/// Builds a [`HeadlessSim`] with an app's own plugins and systems, added before the app
/// finishes (a plugin cannot be added after): from [`HeadlessSim::builder`] or
/// [`HeadlessSim::scene_builder`].
///
/// ```
/// use bevy::prelude::*;
/// use clusterspace::prelude::*;
///
/// #[derive(Resource, Default)]
/// struct Ticks(u32);
///
/// fn count(mut ticks: ResMut<Ticks>) {
///     ticks.0 += 1;
/// }
///
/// let mut sim = HeadlessSim::builder(240.0)
///     .add_plugins(|app: &mut App| {
///         app.init_resource::<Ticks>().add_systems(FixedUpdate, count);
///     })
///     .build();
/// sim.step(10);
/// assert_eq!(sim.world().resource::<Ticks>().0, 10);
/// ```
pub struct HeadlessSimBuilder {
    app: App,
    scene: Option<Scene>,
}

impl HeadlessSimBuilder {
    /// `MinimalPlugins` (the compute pool on every core, for the per-robot loops that large
    /// worlds split: `sim::RobotParallelism`) and [`ClusterSpacePlugins`] at
    /// `physics_rate_hz`, writing bodies back untracked ([`BodyWriteback::Untracked`]:
    /// nothing draws).
    pub fn new(physics_rate_hz: f64) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let task_pools = TaskPoolPlugin {
            task_pool_options: TaskPoolOptions {
                compute: TaskPoolThreadAssignmentPolicy {
                    min_threads: cores,
                    ..TaskPoolOptions::default().compute
                },
                ..default()
            },
        };
        let mut app = App::new();
        app.add_plugins((
            MinimalPlugins.set(task_pools),
            ClusterSpacePlugins::default()
                .with_physics_rate_hz(physics_rate_hz)
                .with_body_writeback(BodyWriteback::Untracked),
        ));
        Self { app, scene: None }
    }

    /// Adds `plugins` to the app.
    pub fn add_plugins<M>(mut self, plugins: impl Plugins<M>) -> Self {
        self.app.add_plugins(plugins);
        self
    }

    /// The app before it finishes: to add plugins, systems or resources.
    pub fn app_mut(&mut self) -> &mut App {
        &mut self.app
    }

    /// The simulation: the app finished as [`HeadlessSim::from_app`] does, and the scene
    /// spawned if the builder has one.
    pub fn build(self) -> HeadlessSim {
        let mut sim = HeadlessSim::from_app(self.app);
        if let Some(scene) = &self.scene {
            spawn_scene(sim.app.world_mut(), scene);
        }
        sim
    }
}
