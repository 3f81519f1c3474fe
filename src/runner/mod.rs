//! The headless runner: plays a checked scene with Bevy's single-threaded executor and no
//! renderer, and reports what happened.

mod output;

pub use output::*;

use std::time::{Duration, Instant};

use bevy::ecs::schedule::SingleThreadedExecutor;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use serde::Serialize;

use crate::ClusterSpacePlugins;
use crate::metrics::{RunMetrics, RunSeries, SeriesRow};
use crate::scene::{Scene, spawn_scene};

/// A headless app for `scene` on Bevy's single-threaded executor, spawned and ready to
/// step one physics tick per `update()`.
pub fn headless_app(scene: &Scene) -> App {
    let rate = scene.file.physics_rate_hz;
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        ClusterSpacePlugins::default().with_physics_rate_hz(rate),
    ))
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / rate,
    )));
    app.finish();
    app.cleanup();
    // Headless runs are single-threaded whatever features the build has, so that a run
    // is reproducible and costs one core.
    for (_, schedule) in app.world_mut().resource_mut::<Schedules>().iter_mut() {
        schedule.set_executor(SingleThreadedExecutor::new());
    }
    // The first update runs no fixed tick; spawn after it so that tick 1 is t = 0.
    app.update();
    spawn_scene(app.world_mut(), scene);
    app
}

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

/// The cluster part of a [`RunReport`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClusterReport {
    /// Largest |theta_c - theta_c_des|, deg.
    pub max_abs_theta_c_error_deg: f64,
    /// RMS of theta_c - theta_c_des, deg.
    pub rms_theta_c_error_deg: f64,
    /// Largest |2d - 2d_des|, m.
    pub max_abs_separation_error_m: f64,
    /// RMS of 2d - 2d_des, m.
    pub rms_separation_error_m: f64,
    /// theta_c - theta_c_des at the end, deg.
    pub final_theta_c_error_deg: f64,
    /// 2d - 2d_des at the end, m.
    pub final_separation_error_m: f64,
    /// The true centroid at the end [x, y], m.
    pub final_centroid: [f64; 2],
    /// Length of the centroid's path, m.
    pub path_length_m: f64,
    /// Fraction of controller updates whose command was scaled down, as one factor for the
    /// whole cluster command, so that every robot's wheels stay within their speed limit.
    pub saturated_fraction: f64,
}

/// What a run did: the JSON report's content (keys documented in README.md).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// The scene's name.
    pub scene: String,
    /// The seed used.
    pub seed: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall-clock time of the run, s.
    pub wall_time_s: f64,
    /// Physics ticks run.
    pub steps: u64,
    /// Contact starts between a robot and an obstacle or another robot.
    pub collisions: u32,
    /// Smallest distance between a robot's body and an obstacle, m (null without
    /// obstacles).
    pub min_clearance_m: Option<f64>,
    /// Cluster errors against the reference, from ground truth.
    pub cluster: ClusterReport,
    /// The scene's expectations and how the run met them.
    pub expectations: Vec<ExpectationResult>,
}

impl RunReport {
    /// Whether every expectation passed.
    pub fn passed(&self) -> bool {
        self.expectations.iter().all(|e| e.passed)
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The report.
    pub report: RunReport,
    /// The time series.
    pub series: Vec<SeriesRow>,
}

fn expectations(scene: &Scene, report: &RunReport) -> Vec<ExpectationResult> {
    let e = &scene.file.expectations;
    let c = &report.cluster;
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
        at_most(
            "max_theta_c_error_deg",
            e.max_theta_c_error_deg,
            c.max_abs_theta_c_error_deg,
        ),
        at_most(
            "max_separation_error_m",
            e.max_separation_error_m,
            c.max_abs_separation_error_m,
        ),
        at_least(
            "min_peak_theta_c_error_deg",
            e.min_peak_theta_c_error_deg,
            c.max_abs_theta_c_error_deg,
        ),
        at_most(
            "max_final_theta_c_error_deg",
            e.max_final_theta_c_error_deg,
            c.final_theta_c_error_deg.abs(),
        ),
        at_most(
            "max_final_separation_error_m",
            e.max_final_separation_error_m,
            c.final_separation_error_m.abs(),
        ),
        at_least(
            "min_final_centroid_x_m",
            e.min_final_centroid_x_m,
            c.final_centroid[0],
        ),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The report on `scene` from its run's `metrics` so far, with the scene's expectations
/// judged on them; `wall_time_s` is the run's wall-clock time.
pub fn report_of(scene: &Scene, metrics: &RunMetrics, wall_time_s: f64) -> RunReport {
    let mut report = RunReport {
        scene: scene.file.name.clone(),
        seed: scene.file.seed,
        sim_time_s: metrics.sim_time_s,
        wall_time_s,
        steps: metrics.steps,
        collisions: metrics.collisions,
        min_clearance_m: metrics
            .min_clearance_m
            .is_finite()
            .then_some(metrics.min_clearance_m),
        cluster: ClusterReport {
            max_abs_theta_c_error_deg: metrics.max_abs_theta_c_error_rad.to_degrees(),
            rms_theta_c_error_deg: metrics.rms_theta_c_error_rad().to_degrees(),
            max_abs_separation_error_m: metrics.max_abs_separation_error_m,
            rms_separation_error_m: metrics.rms_separation_error_m(),
            final_theta_c_error_deg: metrics.final_theta_c_error_rad.to_degrees(),
            final_separation_error_m: metrics.final_separation_error_m,
            final_centroid: metrics.final_centroid_m,
            path_length_m: metrics.path_length_m,
            saturated_fraction: metrics.saturated_fraction(),
        },
        expectations: Vec::new(),
    };
    report.expectations = expectations(scene, &report);
    report
}

/// Plays `scene` for its duration, calling `progress` with the fraction done about a
/// hundred times along the way.
pub fn run_scene(scene: &Scene, mut progress: impl FnMut(f64)) -> RunOutcome {
    let started = Instant::now();
    let mut app = headless_app(scene);
    let steps = (scene.file.duration_s * scene.file.physics_rate_hz).round() as u64;
    let every = (steps / 100).max(1);
    for step in 0..steps {
        app.update();
        if step % every == 0 {
            progress(step as f64 / steps as f64);
        }
    }
    progress(1.0);
    let wall_time_s = started.elapsed().as_secs_f64();
    let world = app.world_mut();
    let metrics = world.resource::<RunMetrics>().clone();
    let series = std::mem::take(&mut world.resource_mut::<RunSeries>().rows);
    let report = report_of(scene, &metrics, wall_time_s);
    RunOutcome { report, series }
}
