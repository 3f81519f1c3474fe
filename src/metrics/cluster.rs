//! A cluster's running metrics: its errors against the reference, its path, progress,
//! plans, escapes and contacts.

use bevy::prelude::*;

use crate::control::ClusterReadItem;
use crate::math::{ClusterKind, ClusterKindName, ClusterVector, MissionSchedule, ProgressMonitor};

use super::goal_tolerance_m;

/// Running statistics of one error over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Reflect)]
pub struct ErrorStats {
    /// Largest |error| so far.
    pub max_abs: f64,
    /// Sum of squared errors.
    sum_sq: f64,
    /// Samples so far.
    samples: u64,
    /// The error at the last sample.
    pub last: f64,
}

impl ErrorStats {
    /// Adds one sample.
    pub fn add(&mut self, error: f64) {
        self.max_abs = self.max_abs.max(error.abs());
        self.sum_sq += error * error;
        self.samples += 1;
        self.last = error;
    }

    /// RMS over the samples (0 before the first).
    pub fn rms(&self) -> f64 {
        (self.sum_sq / self.samples.max(1) as f64).sqrt()
    }
}

/// The error statistics of one shape variable of a cluster's kind.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ShapeVariableMetrics {
    /// The variable's name (`d`, `p`, `q`, `beta`, `scale`).
    pub variable: String,
    /// Its SI unit (`m`, `rad`, `1`).
    pub unit: &'static str,
    /// Its error against the reference.
    pub error: ErrorStats,
}

/// One cluster's running metrics, from ground truth against its reference.
#[derive(Debug, Clone, PartialEq, Reflect)]
pub struct ClusterMetrics {
    /// The cluster's entity.
    pub cluster: Entity,
    /// Its name.
    pub name: String,
    /// Its kind (`None` before the first tick).
    pub kind: Option<ClusterKindName>,
    /// Ticks recorded for it.
    pub steps: u64,
    /// Each shape variable's error, in the kind's order.
    pub shape_variables: Vec<ShapeVariableMetrics>,
    /// The largest distance from a robot to its place in the reference's shape, m.
    pub shape_error_m: ErrorStats,
    /// Largest |theta_c error| so far, rad.
    pub max_abs_theta_c_error_rad: f64,
    /// Sum of squared theta_c errors, rad².
    sum_sq_theta_c_error: f64,
    /// Largest |separation error| so far, m.
    pub max_abs_separation_error_m: f64,
    /// Sum of squared separation errors, m².
    sum_sq_separation_error: f64,
    /// theta_c error at the last tick, rad.
    pub final_theta_c_error_rad: f64,
    /// Separation error at the last tick, m.
    pub final_separation_error_m: f64,
    /// The true centroid at the last tick, m.
    pub final_centroid_m: [f64; 2],
    /// Length of the centroid's path, m.
    pub path_length_m: f64,
    /// Controller updates so far.
    pub controller_updates: u64,
    /// Controller updates whose command was scaled down to the robots' wheel-speed limits.
    pub scaled_updates: u64,
    /// Progress along the mission, from ground truth.
    #[reflect(ignore)]
    pub progress: ProgressMonitor,
    /// Time deadlocked so far, s.
    pub deadlock_s: f64,
    /// When a waypoint mission's goal was reached, mission time, s.
    pub time_to_goal_s: Option<f64>,
    /// Escapes the controller started.
    pub escapes: u64,
    /// Contact starts of this cluster's robots (with an obstacle, with each other, or with
    /// another robot), counted as the run's `collisions` are.
    pub collisions: u32,
    /// Paths a `Goal` mission's planner made, the first included.
    pub plans: u64,
    /// Of those, repairs of its kept search.
    pub repairs: u64,
    /// Lattice states its plans and repairs expanded.
    pub planning_states: u64,
    /// Wall time its planning took, s.
    pub planning_time_s: f64,
    /// The length of a `Goal` mission's first planned path, m.
    pub planned_length_m: Option<f64>,
    /// The mission's own speed, m/s (`math::Mission::cruise_speed_m_s`).
    pub cruise_speed_m_s: Option<f64>,
    /// Robot commands the safety layer changed.
    pub safety_interventions: u64,
}

impl ClusterMetrics {
    /// Nothing recorded yet for `cluster`, called `name`.
    pub fn new(cluster: Entity, name: String) -> Self {
        Self {
            cluster,
            name,
            kind: None,
            steps: 0,
            shape_variables: Vec::new(),
            shape_error_m: ErrorStats::default(),
            max_abs_theta_c_error_rad: 0.0,
            sum_sq_theta_c_error: 0.0,
            max_abs_separation_error_m: 0.0,
            sum_sq_separation_error: 0.0,
            final_theta_c_error_rad: 0.0,
            final_separation_error_m: 0.0,
            final_centroid_m: [0.0, 0.0],
            path_length_m: 0.0,
            controller_updates: 0,
            scaled_updates: 0,
            progress: ProgressMonitor::default(),
            deadlock_s: 0.0,
            time_to_goal_s: None,
            escapes: 0,
            collisions: 0,
            plans: 0,
            repairs: 0,
            planning_states: 0,
            planning_time_s: 0.0,
            planned_length_m: None,
            cruise_speed_m_s: None,
            safety_interventions: 0,
        }
    }

    /// RMS of the theta_c error over the run, rad.
    pub fn rms_theta_c_error_rad(&self) -> f64 {
        (self.sum_sq_theta_c_error / self.steps.max(1) as f64).sqrt()
    }

    /// RMS of the separation error over the run, m.
    pub fn rms_separation_error_m(&self) -> f64 {
        (self.sum_sq_separation_error / self.steps.max(1) as f64).sqrt()
    }

    /// The fraction of controller updates whose command was scaled down so that every
    /// robot's wheels stay within their speed limit (0 before the first update).
    pub fn saturated_fraction(&self) -> f64 {
        self.scaled_updates as f64 / self.controller_updates.max(1) as f64
    }

    /// Adds one tick at `now_s` of `true_cluster` against `desired` of the cluster `c`,
    /// its progress against the nominal command, and the controller's counts.
    pub(super) fn record(
        &mut self,
        now_s: f64,
        c: &ClusterReadItem,
        true_cluster: &ClusterVector,
        desired: &ClusterVector,
    ) {
        let kind = &c.cluster.kind;
        self.record_progress(now_s, c, true_cluster);
        let error = kind.difference(true_cluster, desired);
        let theta_error = error[kind.theta_c_index()];
        // A pair's separation is 2d: twice its d error.
        let separation_error = match kind {
            ClusterKind::Pair => 2.0 * error[2],
            _ => 0.0,
        };
        if self.kind.is_none() {
            self.kind = Some(kind.kind_name());
            self.shape_variables = kind
                .variables()
                .into_iter()
                .filter(|v| v.role.is_shape())
                .map(|v| ShapeVariableMetrics {
                    variable: v.name,
                    unit: v.role.unit(),
                    error: ErrorStats::default(),
                })
                .collect();
        }
        let shape_indices = (0..kind.dimension()).filter(|k| kind.role(*k).is_shape());
        for (metrics, k) in self.shape_variables.iter_mut().zip(shape_indices) {
            metrics.error.add(error[k]);
        }
        if let Ok(distance) = kind.shape_error_m(true_cluster, desired) {
            self.shape_error_m.add(distance);
        }
        if self.steps > 0 {
            self.path_length_m += (true_cluster.xc() - self.final_centroid_m[0])
                .hypot(true_cluster.yc() - self.final_centroid_m[1]);
        }
        self.steps += 1;
        self.max_abs_theta_c_error_rad = self.max_abs_theta_c_error_rad.max(theta_error.abs());
        self.sum_sq_theta_c_error += theta_error * theta_error;
        self.max_abs_separation_error_m =
            self.max_abs_separation_error_m.max(separation_error.abs());
        self.sum_sq_separation_error += separation_error * separation_error;
        self.final_theta_c_error_rad = theta_error;
        self.final_separation_error_m = separation_error;
        self.final_centroid_m = [true_cluster.xc(), true_cluster.yc()];
        self.controller_updates = c.clock.updates;
        self.scaled_updates = c.command.scaled_updates;
        self.escapes = c.escape.escapes;
        self.plans = c.plan.plans;
        self.repairs = c.plan.repairs;
        self.planning_states = c.plan.expanded;
        self.planning_time_s = c.plan.planning_time_s;
        if self.planned_length_m.is_none() {
            self.planned_length_m = c.plan.path.as_ref().map(|p| p.length_m);
        }
        self.safety_interventions = c.command.safety_interventions;
    }

    /// The tick's progress and deadlock time, and a waypoint mission's arrival.
    fn record_progress(&mut self, now_s: f64, c: &ClusterReadItem, true_cluster: &ClusterVector) {
        let kind = &c.cluster.kind;
        let centroid = true_cluster.centroid();
        let nominal = &c.nominal.0;
        let commanded = match nominal.0.len() {
            n if n == kind.dimension() => nalgebra::Vector2::new(nominal[0], nominal[1]),
            _ => nalgebra::Vector2::zeros(),
        };
        if self.steps == 0 {
            self.cruise_speed_m_s = c.cluster.reference.cruise_speed_m_s();
            self.progress =
                ProgressMonitor::default().for_mission(c.cluster.reference.cruise_speed_m_s());
        }
        self.progress.add(now_s, centroid, commanded);
        self.deadlock_s = self.progress.deadlock_s;
        if self.time_to_goal_s.is_none()
            && let (Some(MissionSchedule::Legs { legs, end }), Some(started_s)) =
                (&c.desired.schedule, c.clock.started_at_s)
        {
            let t = now_s - started_s;
            let arrived = (centroid - end.centroid()).norm() <= goal_tolerance_m(kind, end);
            if arrived && t >= legs.last().map_or(0.0, |leg| leg.end_s) {
                self.time_to_goal_s = Some(t);
            }
        }
    }

    /// Progress over commanded distance over the run (`None` before any command).
    pub fn efficacy(&self) -> Option<f64> {
        self.progress.efficacy()
    }
}
