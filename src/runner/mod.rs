//! The headless runner: plays a checked scene (or a world built in code, [`HeadlessSim`])
//! with Bevy's single-threaded executor and no renderer, and reports what happened.

mod figures;
mod harness;
mod summary;

pub use figures::{Combine, Figure, FigureInfo, FigureValue};
pub use harness::*;
pub use summary::*;

use figures::report_with_figures;

use std::time::Instant;

use bevy::prelude::*;
use serde::Serialize;

use crate::faults::FaultSchedule;
use crate::math::ClusterKindName;
use crate::metrics::{
    ClusterMetrics, ClusterSeries, CollisionCounts, RobotEstimationMetrics, RunMetrics, RunSeries,
    SeriesRow,
};
use crate::scene::{ExpectationsSpec, Scene};
use crate::sim::{NonFiniteValue, SimulationHalt};

/// One expectation's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExpectationResult {
    /// The expectation's field name in the scene.
    pub name: String,
    /// Its limit.
    pub limit: f64,
    /// The run's value.
    pub value: f64,
    /// Whether the value keeps within the limit.
    pub passed: bool,
}

/// One shape variable's errors in a [`ClusterReport`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShapeErrorReport {
    /// The variable (`d`, `p`, `q`, `beta`, `scale`).
    pub variable: String,
    /// The unit of the errors (`m`, `deg`, `1`).
    pub unit: String,
    /// Largest |error|.
    pub max_abs: f64,
    /// RMS of the error.
    pub rms: f64,
    /// The error at the end.
    #[serde(rename = "final")]
    pub final_error: f64,
}

report_with_figures! {
    /// One cluster's part of a [`RunReport`].
    #[derive(Debug, Clone, PartialEq, Serialize)]
    pub struct ClusterReport {
        /// The cluster's name.
        pub name: String,
        /// Its kind: `pair`, `triangle` or `rigid` (null for a cluster that never ticked).
        pub kind: Option<ClusterKindName>,
        /// Each shape variable's errors against the reference, in the kind's own variables.
        pub shape_errors: Vec<ShapeErrorReport>,
        /// Largest distance from a robot to where the reference's shape, placed at the true
        /// centroid and heading, puts it, m (any kind; |d - d_des| for a pair).
        ["max shape error", "m", 4, Max, Mean]
        pub max_shape_error_m: f64,
        /// RMS of that distance, m.
        ["rms shape error", "m", 4, Rms, Mean]
        pub rms_shape_error_m: f64,
        /// That distance at the end, m.
        ["final shape error", "m", 4, None, None]
        pub final_shape_error_m: f64,
        /// Largest |theta_c - theta_c_des|, deg.
        ["max theta_c error", "deg", 2, Max, Mean]
        pub max_abs_theta_c_error_deg: f64,
        /// RMS of theta_c - theta_c_des, deg.
        ["rms theta_c error", "deg", 2, Rms, Mean]
        pub rms_theta_c_error_deg: f64,
        /// A pair's largest |2d - 2d_des|, m (null for other kinds).
        ["max separation error", "m", 3, None, None]
        pub max_abs_separation_error_m: Option<f64>,
        /// A pair's RMS of 2d - 2d_des, m (null for other kinds).
        ["rms separation error", "m", 3, None, None]
        pub rms_separation_error_m: Option<f64>,
        /// theta_c - theta_c_des at the end, deg.
        ["final theta_c error", "deg", 2, None, None]
        pub final_theta_c_error_deg: f64,
        /// A pair's 2d - 2d_des at the end, m (null for other kinds).
        ["final separation error", "m", 3, None, None]
        pub final_separation_error_m: Option<f64>,
        /// The true centroid at the end [x, y], m.
        pub final_centroid: [f64; 2],
        /// Length of the centroid's path, m.
        ["centroid path length", "m", 3, None, None]
        pub path_length_m: f64,
        /// Fraction of controller updates whose command was scaled down, as one factor for the
        /// whole cluster command, so that every robot's wheels stay within their speed limit.
        ["commands scaled to the wheels", "%", 1, None, None]
        pub saturated_fraction: f64,
        /// Time deadlocked: progress below a fifth of the commanded distance over the last
        /// 5 s while told to move, s.
        ["deadlocked", "s", 1, Max, Mean]
        pub deadlock_s: f64,
        /// Progress along the nominal command over the distance it commanded (null before
        /// any command).
        ["efficacy", "", 2, Mean, Mean]
        pub efficacy: Option<f64>,
        /// A waypoint or goal mission's time to reach its last waypoint, s (null: not
        /// reached, or no such mission).
        ["time to goal", "s", 1, MaxOfAll, Mean]
        pub time_to_goal_s: Option<f64>,
        /// Paths a `Goal` mission's planner made, the first included (0 for other missions).
        ["plans", "", 0, Sum, None]
        pub plans: u64,
        /// Of those, repairs of its kept search from the cluster's state (the rest searched
        /// from nothing).
        ["repairs", "", 0, None, None]
        pub repairs: u64,
        /// Lattice states its plans and repairs expanded.
        ["planning states", "", 0, None, None]
        pub planning_states: u64,
        /// Wall time its planning took, s (the only figure that differs between two runs of
        /// one scene and seed, besides the run's wall time).
        ["planning time", "s", 3, Sum, None]
        pub planning_time_s: f64,
        /// The length of a `Goal` mission's first planned path, m (null for other missions,
        /// or when none was found).
        ["planned path length", "m", 2, None, None]
        pub planned_length_m: Option<f64>,
        /// The time to goal over the first planned path's length at the cruise speed (null
        /// without both).
        ["time ratio to planned path", "", 2, None, None]
        pub time_to_goal_ratio: Option<f64>,
        /// Escapes from a deadlock the controller started.
        ["escapes from deadlock", "", 0, Sum, None]
        pub escapes: u64,
        /// Robot commands the safety layer changed (one per robot and controller update).
        ["safety interventions", "", 0, Sum, Mean]
        pub safety_interventions: u64,
        /// Contact starts of this cluster's robots: with an obstacle, with each other, or with
        /// another robot.
        ["collisions of its robots", "", 0, None, None]
        pub collisions: u32,
    }
}

report_with_figures! {
    /// What a run did: the JSON report's content (keys documented in README.md).
    #[derive(Debug, Clone, PartialEq, Serialize)]
    pub struct RunReport {
        /// The scene's name.
        pub scene: String,
        /// The seed used.
        pub seed: u64,
        /// Simulated time, s.
        ["simulated time", "s", 1, None, None]
        pub sim_time_s: f64,
        /// Wall-clock time of the run, s.
        ["wall time", "s", 2, None, None]
        pub wall_time_s: f64,
        /// Physics ticks run.
        ["physics steps", "", 0, None, None]
        pub steps: u64,
        /// Contact starts between a robot and an obstacle or another robot.
        ["collisions", "", 0, None, Mean]
        pub collisions: u32,
        /// The same, by kind: `robot_obstacle`, `within_cluster`, `between_clusters`.
        pub collisions_by_kind: CollisionCounts,
        /// Smallest distance between a robot's body and an obstacle, m (null without
        /// obstacles).
        ["min clearance", "m", 3, None, Min]
        pub min_clearance_m: Option<f64>,
        /// Smallest distance between the bodies of robots of different clusters, or of a
        /// cluster's robot and a robot in no cluster, m (null without such a pair).
        ["min robot clearance", "m", 3, None, Min]
        pub min_robot_clearance_m: Option<f64>,
        /// The first cluster's errors against its reference, from ground truth (a scene's
        /// cluster; the expectations judge it).
        pub cluster: ClusterReport,
        /// Every cluster's, in the order they were spawned (the first is `cluster`).
        pub clusters: Vec<ClusterReport>,
        /// The scene's expectations and how the run met them.
        pub expectations: Vec<ExpectationResult>,
        /// The faults that fired, in the scene's order.
        pub faults: Vec<FaultReport>,
        /// Where the run stopped at a number that was not finite, if it did; the report and
        /// the series cover the ticks before it.
        pub halt: Option<HaltReport>,
        /// Each filtered robot's estimation errors next to its raw readings', and its filter's
        /// consistency (absent when no robot is filtered).
        #[serde(skip_serializing_if = "Vec::is_empty")]
        pub estimation: Vec<EstimationReport>,
    }
}

/// One filtered robot's estimation, in a [`RunReport`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimationReport {
    /// The robot.
    pub robot: String,
    /// The filter's position error, RMS and largest, m.
    pub position_rms_m: f64,
    /// The largest.
    pub position_max_m: f64,
    /// The raw readings' position error, RMS, m.
    pub raw_position_rms_m: f64,
    /// The largest.
    pub raw_position_max_m: f64,
    /// The filter's heading error, RMS, deg.
    pub heading_rms_deg: f64,
    /// The raw readings', deg.
    pub raw_heading_rms_deg: f64,
    /// The filter's mean NEES (3 when it is consistent).
    pub mean_nees: f64,
    /// The share of its NEES samples within their 95 % bounds (0.95 when it is
    /// consistent).
    pub nees_within_95: f64,
}

impl EstimationReport {
    /// The report of `m`.
    pub fn of(m: &RobotEstimationMetrics) -> Self {
        Self {
            robot: m.robot.clone(),
            position_rms_m: m.position_m.rms(),
            position_max_m: m.position_m.max_abs,
            raw_position_rms_m: m.raw_position_m.rms(),
            raw_position_max_m: m.raw_position_m.max_abs,
            heading_rms_deg: m.heading_rad.rms().to_degrees(),
            raw_heading_rms_deg: m.raw_heading_rad.rms().to_degrees(),
            mean_nees: m.mean_nees(),
            nees_within_95: m.share_within_95(),
        }
    }
}

/// A fault that fired, in a [`RunReport`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultReport {
    /// Its kind as in the scene file (`DeadWheel`, `Blackout`, ...).
    pub kind: String,
    /// What it was: `dead wheel 0 of robot "left"`.
    pub fault: String,
    /// When it started, s.
    pub fired_at_s: f64,
    /// When it ended, s (null: it lasted to the end of the run).
    pub ended_at_s: Option<f64>,
}

/// Where a run halted, in a [`RunReport`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HaltReport {
    /// The tick whose result held the value, counted from 1.
    pub tick: u64,
    /// Simulated time at the end of that tick, s.
    pub time_s: f64,
    /// What held it: `robot "left"`.
    pub entity: String,
    /// The quantity, with its unit.
    pub quantity: String,
    /// The value, as text (`NaN`, `inf`, `-inf`): JSON has no number for it.
    pub value: String,
    /// The whole message.
    pub message: String,
}

impl HaltReport {
    /// The report of `halt`.
    pub fn of(halt: &NonFiniteValue) -> Self {
        Self {
            tick: halt.tick,
            time_s: halt.time_s,
            entity: halt.holder.clone(),
            quantity: halt.quantity.clone(),
            value: halt.value.to_string(),
            message: halt.to_string(),
        }
    }
}

/// The faults of `schedule` that have fired.
pub fn fault_reports(schedule: &FaultSchedule) -> Vec<FaultReport> {
    schedule
        .0
        .iter()
        .filter_map(|f| {
            f.fired_at_s.map(|fired_at_s| FaultReport {
                kind: f.kind.to_string(),
                fault: f.label.clone(),
                fired_at_s,
                ended_at_s: f.ended_at_s,
            })
        })
        .collect()
}

impl RunReport {
    /// Whether every expectation passed.
    pub fn passed(&self) -> bool {
        self.expectations.iter().all(|e| e.passed)
    }

    /// The report with its wall-clock figures zeroed (the run's and each cluster's
    /// planning time): what two runs of one scene and seed share.
    pub fn timeless(mut self) -> Self {
        self.wall_time_s = 0.0;
        for cluster in std::iter::once(&mut self.cluster).chain(&mut self.clusters) {
            cluster.planning_time_s = 0.0;
        }
        self
    }

    /// The CLI's exit status for this run: 3 when it halted at a number that was not
    /// finite, 1 when `check` is asked for and an expectation failed, else 0.
    pub fn exit_status(&self, check: bool) -> u8 {
        if self.halt.is_some() {
            3
        } else if check && !self.passed() {
            1
        } else {
            0
        }
    }

    /// The same report with the faults of `faults` that fired and where `halt` says the
    /// run halted, if it did.
    pub fn with_faults_and_halt(
        mut self,
        faults: Option<&FaultSchedule>,
        halt: Option<&SimulationHalt>,
    ) -> Self {
        self.faults = faults.map(fault_reports).unwrap_or_default();
        self.halt = halt.and_then(|h| h.0.as_ref()).map(HaltReport::of);
        self
    }
}

/// [`RunReport::with_faults_and_halt`] with the resources of `world`.
pub(crate) fn with_world_faults(report: RunReport, world: &World) -> RunReport {
    report.with_faults_and_halt(
        world.get_resource::<FaultSchedule>(),
        world.get_resource::<SimulationHalt>(),
    )
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The report.
    pub report: RunReport,
    /// Each cluster's time series, in the order of the report's `clusters`.
    pub series: Vec<ClusterSeries>,
}

impl RunOutcome {
    /// The first cluster's time series.
    pub fn first_rows(&self) -> &[SeriesRow] {
        self.series.first().map_or(&[], |c| &c.rows)
    }
}

/// The expectations `e` judged on `report`: the world's (collisions, clearance), and the
/// cluster ones on every cluster, the worst counting (the largest error, the smallest
/// peak turn, the smallest final x).
pub fn judge(e: &ExpectationsSpec, report: &RunReport) -> Vec<ExpectationResult> {
    let clusters: &[ClusterReport] = if report.clusters.is_empty() {
        std::slice::from_ref(&report.cluster)
    } else {
        &report.clusters
    };
    let largest = |f: fn(&ClusterReport) -> f64| clusters.iter().map(f).fold(f64::MIN, f64::max);
    // Separation is a pair's; the check refuses its expectations in a scene without one.
    let largest_of_pairs =
        |f: fn(&ClusterReport) -> Option<f64>| clusters.iter().filter_map(f).fold(0.0, f64::max);
    let smallest = |f: fn(&ClusterReport) -> f64| clusters.iter().map(f).fold(f64::MAX, f64::min);
    let at_most = |name: &str, limit: Option<f64>, value: f64| {
        limit.map(|limit| ExpectationResult {
            name: name.into(),
            limit,
            value,
            passed: value <= limit,
        })
    };
    let at_least = |name: &str, limit: Option<f64>, value: f64| {
        limit.map(|limit| ExpectationResult {
            name: name.into(),
            limit,
            value,
            passed: value >= limit,
        })
    };
    [
        at_most(
            "max_collisions",
            e.max_collisions.map(f64::from),
            f64::from(report.collisions),
        ),
        at_least(
            "min_clearance_m",
            e.min_clearance_m,
            report.min_clearance_m.unwrap_or(f64::INFINITY),
        ),
        at_least(
            "min_robot_clearance_m",
            e.min_robot_clearance_m,
            report.min_robot_clearance_m.unwrap_or(f64::INFINITY),
        ),
        at_most(
            "max_theta_c_error_deg",
            e.max_theta_c_error_deg,
            largest(|c| c.max_abs_theta_c_error_deg),
        ),
        at_most(
            "max_separation_error_m",
            e.max_separation_error_m,
            largest_of_pairs(|c| c.max_abs_separation_error_m),
        ),
        at_least(
            "min_peak_theta_c_error_deg",
            e.min_peak_theta_c_error_deg,
            smallest(|c| c.max_abs_theta_c_error_deg),
        ),
        at_most(
            "max_final_theta_c_error_deg",
            e.max_final_theta_c_error_deg,
            largest(|c| c.final_theta_c_error_deg.abs()),
        ),
        at_most(
            "max_final_separation_error_m",
            e.max_final_separation_error_m,
            largest_of_pairs(|c| c.final_separation_error_m.map(f64::abs)),
        ),
        at_most(
            "max_shape_error_m",
            e.max_shape_error_m,
            largest(|c| c.max_shape_error_m),
        ),
        at_most(
            "max_final_shape_error_m",
            e.max_final_shape_error_m,
            largest(|c| c.final_shape_error_m),
        ),
        at_most(
            "max_deadlock_s",
            e.max_deadlock_s,
            largest(|c| c.deadlock_s),
        ),
        at_most(
            "max_time_to_goal_ratio",
            e.max_time_to_goal_ratio,
            // Over the clusters that planned: one that planned and never arrived is
            // infinite, and so is a scene where none planned.
            clusters
                .iter()
                .filter(|c| c.planned_length_m.is_some())
                .map(|c| c.time_to_goal_ratio.unwrap_or(f64::INFINITY))
                .reduce(f64::max)
                .unwrap_or(f64::INFINITY),
        ),
        at_least(
            "min_final_centroid_x_m",
            e.min_final_centroid_x_m,
            smallest(|c| c.final_centroid[0]),
        ),
    ]
    .into_iter()
    .flatten()
    .collect()
}

impl ClusterReport {
    /// The report of one cluster's metrics.
    pub fn of(m: &ClusterMetrics) -> Self {
        let pair = m.kind == Some(ClusterKindName::Pair);
        let shape_errors = m
            .shape_variables
            .iter()
            .map(|v| {
                let (unit, k) = match v.unit {
                    "rad" => ("deg", 1f64.to_degrees()),
                    unit => (unit, 1.0),
                };
                ShapeErrorReport {
                    variable: v.variable.clone(),
                    unit: unit.to_string(),
                    max_abs: v.error.max_abs * k,
                    rms: v.error.rms() * k,
                    final_error: v.error.last * k,
                }
            })
            .collect();
        Self {
            name: m.name.clone(),
            kind: m.kind,
            shape_errors,
            max_shape_error_m: m.shape_error_m.max_abs,
            rms_shape_error_m: m.shape_error_m.rms(),
            final_shape_error_m: m.shape_error_m.last,
            max_abs_theta_c_error_deg: m.max_abs_theta_c_error_rad.to_degrees(),
            rms_theta_c_error_deg: m.rms_theta_c_error_rad().to_degrees(),
            max_abs_separation_error_m: pair.then_some(m.max_abs_separation_error_m),
            rms_separation_error_m: pair.then(|| m.rms_separation_error_m()),
            final_theta_c_error_deg: m.final_theta_c_error_rad.to_degrees(),
            final_separation_error_m: pair.then_some(m.final_separation_error_m),
            final_centroid: m.final_centroid_m,
            path_length_m: m.path_length_m,
            saturated_fraction: m.saturated_fraction(),
            deadlock_s: m.deadlock_s,
            efficacy: m.efficacy(),
            time_to_goal_s: m.time_to_goal_s,
            plans: m.plans,
            repairs: m.repairs,
            planning_states: m.planning_states,
            planning_time_s: m.planning_time_s,
            planned_length_m: m.planned_length_m,
            time_to_goal_ratio: match (m.time_to_goal_s, m.planned_length_m, m.cruise_speed_m_s) {
                (Some(t), Some(length), Some(speed)) if length > 0.0 && speed > 0.0 => {
                    Some(t / (length / speed))
                }
                _ => None,
            },
            escapes: m.escapes,
            safety_interventions: m.safety_interventions,
            collisions: m.collisions,
        }
    }
}

impl RunReport {
    /// The report on a run called `scene` with `seed` from its `metrics` so far, without
    /// expectations; `wall_time_s` is the run's wall-clock time.
    pub fn from_metrics(scene: &str, seed: u64, metrics: &RunMetrics, wall_time_s: f64) -> Self {
        let clusters: Vec<ClusterReport> = metrics.clusters.iter().map(ClusterReport::of).collect();
        let cluster = clusters.first().cloned().unwrap_or_else(|| {
            ClusterReport::of(&ClusterMetrics::new(Entity::PLACEHOLDER, String::new()))
        });
        Self {
            scene: scene.to_string(),
            seed,
            sim_time_s: metrics.sim_time_s,
            wall_time_s,
            steps: metrics.steps,
            collisions: metrics.collisions,
            collisions_by_kind: metrics.collisions_by_kind,
            min_clearance_m: metrics
                .min_clearance_m
                .is_finite()
                .then_some(metrics.min_clearance_m),
            min_robot_clearance_m: metrics
                .min_robot_clearance_m
                .is_finite()
                .then_some(metrics.min_robot_clearance_m),
            cluster,
            clusters,
            expectations: Vec::new(),
            faults: Vec::new(),
            halt: None,
            estimation: metrics
                .estimation
                .iter()
                .map(EstimationReport::of)
                .collect(),
        }
    }
}

/// The report on `scene` from its run's `metrics` so far, with the scene's expectations
/// judged on them; `wall_time_s` is the run's wall-clock time.
pub fn report_of(scene: &Scene, metrics: &RunMetrics, wall_time_s: f64) -> RunReport {
    let mut report =
        RunReport::from_metrics(&scene.file.name, scene.file.seed, metrics, wall_time_s);
    report.expectations = judge(&scene.file.expectations, &report);
    report
}

/// Plays `scene` for its duration, calling `progress` with the fraction done about a
/// hundred times along the way; a run that halts at a number that is not finite stops
/// there, its report saying where ([`RunReport::halt`]).
pub fn run_scene(scene: &Scene, progress: impl FnMut(f64)) -> RunOutcome {
    play_scene(&mut HeadlessSim::from_scene(scene), scene, progress)
}

/// [`run_scene`] on `sim`, a simulation of `scene` (from [`HeadlessSim::from_scene`] or
/// [`HeadlessSim::scene_builder`], with an app's own systems or plugins added):
/// steps it for the scene's duration and takes its series. The world stays for the caller
/// to read (a recording of the run to close, say).
pub fn play_scene(
    sim: &mut HeadlessSim,
    scene: &Scene,
    mut progress: impl FnMut(f64),
) -> RunOutcome {
    let started = Instant::now();
    let steps = (scene.file.duration_s * scene.file.physics_rate_hz).round() as u64;
    let every = (steps / 100).max(1);
    for step in 0..steps {
        sim.step(1);
        if sim.halted() {
            break;
        }
        if step % every == 0 {
            progress(step as f64 / steps as f64);
        }
    }
    progress(1.0);
    let wall_time_s = started.elapsed().as_secs_f64();
    let world = sim.world_mut();
    let metrics = world.resource::<RunMetrics>().clone();
    let series = std::mem::take(&mut world.resource_mut::<RunSeries>().clusters);
    let report = with_world_faults(report_of(scene, &metrics, wall_time_s), world);
    RunOutcome { report, series }
}
