//! [`HeadlessSim`]: a headless app that tests (the project's and its users') step and
//! question.

use std::time::Duration;

use bevy::app::{FixedMainScheduleOrder, TaskPoolThreadAssignmentPolicy};
use bevy::ecs::message::message_update_system;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::ecs::schedule::SingleThreadedExecutor;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;

use super::{ExpectationResult, RunReport, judge, with_world_faults};
use crate::ClusterSpacePlugins;
use crate::metrics::{RunMetrics, RunSeries};
use crate::scene::{
    ClusterBlueprint, ClusterEntities, ExpectationsSpec, ObstacleSpec, Scene, SceneEntities,
    SpecErrors, check_obstacle, obstacle_bundle, spawn_cluster, spawn_scene,
};
use crate::sensors::{SensorSeed, VisionTarget};
use crate::sim::{NonFiniteValue, SimulationHalt};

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
/// use clusterspace::math::ClusterSpacePose;
/// use clusterspace::runner::HeadlessSim;
/// use clusterspace::scene::{
///     AvoidanceSpec, ClusterBlueprint, ExpectationsSpec, MissionSpec, ObstacleSpec,
/// };
///
/// let mut sim = HeadlessSim::new(240.0);
/// // Two posts 0.5 m either side of the cluster's line at x = 1.5 m.
/// for y in [0.5, -0.5] {
///     sim.spawn_obstacle(&ObstacleSpec::post((1.5, y), 0.05)).unwrap();
/// }
/// let pair = ClusterBlueprint {
///     mission: MissionSpec::pair_velocity((0.1, 0.0), 0.18),
///     avoidance: AvoidanceSpec::normalised_r2(0.005, 0.6),
///     ..ClusterBlueprint::placed("pair", "omnibot", ClusterSpacePose { d: 0.18, ..Default::default() })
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
        let mut app = App::new();
        // The compute pool gets every core (Bevy's default leaves it one of two), for the
        // per-robot loops that large worlds split (`sim::RobotParallelism`).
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
        app.add_plugins((
            MinimalPlugins.set(task_pools),
            ClusterSpacePlugins::default().with_physics_rate_hz(physics_rate_hz),
        ))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / physics_rate_hz,
        )));
        app.finish();
        app.cleanup();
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

    /// The world of `scene`, spawned (its obstacles, robots and cluster), at its physics
    /// rate.
    pub fn from_scene(scene: &Scene) -> Self {
        let mut sim = Self::new(scene.file.physics_rate_hz);
        spawn_scene(sim.app.world_mut(), scene);
        sim
    }

    /// The app, to add systems or read anything.
    pub fn app(&self) -> &App {
        &self.app
    }

    /// The app, mutably, with all its schedules in place (to add systems, say).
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
        let name = obstacle.name.clone().unwrap_or_else(|| "obstacle".into());
        Ok(self
            .app
            .world_mut()
            .spawn((obstacle_bundle(&obstacle, name), VisionTarget::Obstacle))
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
