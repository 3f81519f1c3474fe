//! Comparisons: scenes under each avoidance method (the paper's cluster-level law with
//! each angular law, with an escape, on a planned reference, and the robot-level
//! baselines), over several seeds, in parallel; a table of what each did over every scene
//! and seed, and plots of the first scene's runs overlaid (`docs/baselines.md`).
//!
//! A method is applied to every cluster of a scene whose avoidance is on, with the
//! scene's own gain, exponent, detection radius and speed cap, so that the cluster law
//! and robot-level potential fields see the same field; the scene's escape stays with the
//! cluster law (the baselines have none) and its safety layer with every method. A `Goal`
//! mission is planned only under `planner`; every other method drives it as the straight
//! leg to the goal at the cruise speed.

mod plots;

pub use plots::*;

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use rayon::prelude::*;

use clusterspace::control::AvoidanceMethod;
use clusterspace::math::{
    AngularLaw, BarrierParams, EscapeField, EscapeMotion, EscapeParams, OrcaParams,
};
use clusterspace::runner::{ClusterReport, RunOutcome, RunReport, run_scene};
use clusterspace::scene::{MissionSpec, Scene, SceneFile, check_scene_file};

/// The escape the `escape` method gives a cluster whose scene has none: the mode that did
/// best on the generated fields (`docs/baselines.md`).
pub const DEFAULT_ESCAPE: EscapeParams = EscapeParams {
    field: EscapeField::Vortex { gain: 1.0 },
    motion: EscapeMotion::Translate,
    window_s: 5.0,
    stall_fraction: 0.2,
};

/// An avoidance method a comparison runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// The paper's cluster-level law, translation only (its IV.A and Fig. 6).
    Cluster,
    /// The cluster-level law with the normalised angular law (the scene's k_w, else 1).
    ClusterNormalised,
    /// The cluster-level law with eq. (5)'s moment law as printed (the scene's K_w, else
    /// 1 / m²: the law in metres).
    ClusterMoment,
    /// The cluster-level law, translation only, with a local-minimum escape (the
    /// comparison's, else the scene's, else [`DEFAULT_ESCAPE`]).
    Escape,
    /// The cluster-level law, translation only, on the reference a `Goal` mission's
    /// planner makes.
    Planner,
    /// Robot-level potential fields on the formation controller.
    RobotFields,
    /// ORCA per robot (RVO2), the formation controller's velocity preferred.
    Orca,
    /// A barrier filter per robot on the formation controller's velocity.
    Barrier,
}

impl Method {
    /// Every method, in the table's order.
    pub const ALL: [Method; 8] = [
        Method::Cluster,
        Method::ClusterNormalised,
        Method::ClusterMoment,
        Method::Escape,
        Method::Planner,
        Method::RobotFields,
        Method::Orca,
        Method::Barrier,
    ];

    /// The methods a comparison of `scenes` runs when none are named: the cluster law
    /// with each angular law and the robot-level baselines, and the planner when every
    /// scene has a `Goal` mission.
    pub fn defaults(scenes: &[Scene]) -> Vec<Method> {
        let planned = !scenes.is_empty() && scenes.iter().all(|s| has_goal(&s.file));
        Self::ALL
            .into_iter()
            .filter(|m| match m {
                Method::Escape => false,
                Method::Planner => planned,
                _ => true,
            })
            .collect()
    }

    /// Its name on the command line and in the table.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Cluster => "cluster",
            Method::ClusterNormalised => "cluster-normalised",
            Method::ClusterMoment => "cluster-moment",
            Method::Escape => "escape",
            Method::Planner => "planner",
            Method::RobotFields => "robot-fields",
            Method::Orca => "orca",
            Method::Barrier => "barrier",
        }
    }

    /// The method called `name`.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == name.trim())
            .ok_or_else(|| {
                format!(
                    "unknown method {name:?}: use one or more of {}",
                    Self::ALL.map(|m| m.name()).join(", ")
                )
            })
    }

    /// The methods of a comma-separated list (`cluster,robot-fields`).
    pub fn parse_list(list: &str) -> Result<Vec<Self>, String> {
        let methods = list
            .split(',')
            .filter(|s| !s.trim().is_empty())
            .map(Self::parse)
            .collect::<Result<Vec<_>, _>>()?;
        if methods.is_empty() {
            return Err(format!("--methods {list:?} names no method"));
        }
        Ok(methods)
    }

    /// `file` with this method on every cluster whose avoidance is on (`escape`, when
    /// given, for the `escape` method), and every `Goal` mission planned only under
    /// `planner`; an error when no cluster has avoidance on, or `planner` meets a scene
    /// without a `Goal` mission.
    pub fn apply(
        &self,
        mut file: SceneFile,
        escape: Option<&EscapeParams>,
    ) -> Result<SceneFile, String> {
        if *self == Method::Planner && !has_goal(&file) {
            return Err(format!(
                "scene {:?} has no cluster with a Goal mission: the planner method plans \
                 one (see scenes/README.md, \"Goal\"), or leave `planner` out of --methods",
                file.name
            ));
        }
        let mut any = false;
        for cluster in &mut file.clusters {
            if *self != Method::Planner
                && let MissionSpec::Goal { goal, .. } = &cluster.mission
            {
                cluster.mission = MissionSpec::Waypoints {
                    waypoints: vec![*goal],
                };
            }
            if !cluster.avoidance.enabled {
                continue;
            }
            any = true;
            let a = &mut cluster.avoidance;
            let scene_angular = a.angular;
            a.method = match self {
                Method::Cluster
                | Method::ClusterNormalised
                | Method::ClusterMoment
                | Method::Escape
                | Method::Planner => AvoidanceMethod::ClusterLaw,
                Method::RobotFields => AvoidanceMethod::RobotFields,
                Method::Orca => AvoidanceMethod::Orca(OrcaParams::DEFAULT),
                Method::Barrier => AvoidanceMethod::Barrier(BarrierParams::DEFAULT),
            };
            a.angular = match (self, scene_angular) {
                (Method::ClusterNormalised, AngularLaw::Normalised { gain }) => {
                    AngularLaw::Normalised { gain }
                }
                (Method::ClusterNormalised, _) => AngularLaw::Normalised { gain: 1.0 },
                (Method::ClusterMoment, AngularLaw::PaperMoment { gain_per_m2 }) => {
                    AngularLaw::PaperMoment { gain_per_m2 }
                }
                (Method::ClusterMoment, _) => AngularLaw::PaperMoment { gain_per_m2: 1.0 },
                _ => AngularLaw::Off,
            };
            match self {
                Method::Escape => {
                    a.escape = Some(escape.copied().or(a.escape).unwrap_or(DEFAULT_ESCAPE));
                }
                Method::Planner => a.escape = None,
                _ if !a.method.is_cluster_law() => a.escape = None,
                _ => {}
            }
        }
        if !any {
            return Err(format!(
                "scene {:?} has no cluster with avoidance on: a comparison needs one \
                 (set a cluster's `avoidance: (enabled: true, gain: ...)`)",
                file.name
            ));
        }
        Ok(file)
    }
}

/// Whether some cluster of `file` has a `Goal` mission.
fn has_goal(file: &SceneFile) -> bool {
    file.clusters
        .iter()
        .any(|c| matches!(c.mission, MissionSpec::Goal { .. }))
}

/// What a comparison runs: scenes, methods, and seeds per method.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The scenes as loaded (at least one).
    pub scenes: Vec<Scene>,
    /// The methods, in the table's order.
    pub methods: Vec<Method>,
    /// Runs per scene and method, with seeds `scene seed + k`.
    pub seeds: u64,
    /// The `escape` method's escape (`None`: each scene's own, else [`DEFAULT_ESCAPE`]).
    pub escape: Option<EscapeParams>,
}

/// One run of a comparison.
#[derive(Debug, Clone)]
pub struct ComparedRun {
    /// Its method.
    pub method: Method,
    /// Its seed.
    pub seed: u64,
    /// The index of its scene in the comparison's.
    pub scene_index: usize,
    /// The scene it ran (the method applied).
    pub scene: Scene,
    /// Per cluster, the time the path its `Goal` mission's planner finds at the start
    /// through every obstacle of the scene (its map, and what it has not mapped) takes at
    /// the cruise speed, s (the time ratio's yardstick for every method).
    pub planned_time_s: Vec<Option<f64>>,
    /// What it did (its time series only for the first scene's runs, which the plots
    /// draw).
    pub outcome: RunOutcome,
}

impl Comparison {
    /// The scene of each scene, method and seed, checked, in the order scenes, methods,
    /// seeds, with its scene's index.
    pub fn runs(&self) -> Result<Vec<(usize, Method, u64, Scene)>, String> {
        let mut runs = Vec::new();
        for (index, original) in self.scenes.iter().enumerate() {
            for &method in &self.methods {
                let file = method
                    .apply(original.file.clone(), self.escape.as_ref())
                    .map_err(|e| format!("{}: {e}", original.origin))?;
                for k in 0..self.seeds {
                    let mut file = file.clone();
                    file.seed = original.file.seed + k;
                    let seed = file.seed;
                    let scene = check_scene_file(file, &original.origin).map_err(|e| {
                        format!(
                            "{} under method {}: {}",
                            original.origin,
                            method.name(),
                            e.0.iter()
                                .map(|e| e.to_string())
                                .collect::<Vec<_>>()
                                .join("; ")
                        )
                    })?;
                    runs.push((index, method, seed, scene));
                }
            }
        }
        Ok(runs)
    }

    /// Runs every scene, method and seed in parallel (rayon's current pool).
    pub fn run(&self) -> Result<Vec<ComparedRun>, String> {
        let planned = self.runs()?;
        let planned_times: Vec<Vec<Option<f64>>> = self
            .scenes
            .par_iter()
            .map(|scene| {
                scene
                    .plans_knowing_every_obstacle()
                    .into_iter()
                    .zip(&scene.clusters)
                    .map(|(plan, cluster)| {
                        let length_m = plan?.ok()?.length_m;
                        Some(length_m / cluster.reference.cruise_speed_m_s()?)
                    })
                    .collect()
            })
            .collect();
        Ok(planned
            .into_par_iter()
            .map(|(scene_index, method, seed, scene)| {
                let mut outcome = run_scene(&scene, |_| {});
                if scene_index > 0 {
                    outcome.series.clear();
                }
                ComparedRun {
                    method,
                    seed,
                    scene_index,
                    planned_time_s: planned_times[scene_index].clone(),
                    scene,
                    outcome,
                }
            })
            .collect())
    }
}

/// One run's figures in a comparison's table: the worst of its clusters (largest error,
/// most deadlocked, slowest to its goal), their mean efficacy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunFigures {
    /// The scene it ran (its file).
    pub scene: String,
    /// The method's name.
    pub method: String,
    /// The run's seed.
    pub seed: u64,
    /// Whether every cluster reached its goal with no contact (null: a cluster has no
    /// goal, as under a velocity mission).
    pub success: Option<bool>,
    /// The slowest cluster's time to goal over the time its start's planned path takes
    /// at the cruise speed (null: a cluster did not reach its goal or has no plan).
    pub time_ratio: Option<f64>,
    /// Contact starts with obstacles and robots.
    pub collisions: u32,
    /// Smallest robot-obstacle distance, m (null without obstacles).
    pub min_clearance_m: Option<f64>,
    /// Smallest distance between robots of different clusters, or a cluster's and a
    /// robot in none, m (null without such robots).
    pub min_robot_clearance_m: Option<f64>,
    /// Largest distance from a robot to its place in the reference's shape, m.
    pub max_shape_error_m: f64,
    /// RMS of that distance, m (the clusters' root mean square).
    pub rms_shape_error_m: f64,
    /// Largest |theta_c error|, deg.
    pub max_theta_c_error_deg: f64,
    /// RMS of the theta_c error, deg.
    pub rms_theta_c_error_deg: f64,
    /// The last cluster's time to its goal, s (null: a cluster did not reach it, or has
    /// no goal).
    pub time_to_goal_s: Option<f64>,
    /// The most time a cluster was deadlocked, s.
    pub deadlock_s: f64,
    /// Mean progress over commanded distance (null: nothing commanded).
    pub efficacy: Option<f64>,
    /// Robot commands the safety layer changed.
    pub safety_interventions: u64,
    /// Paths the clusters' `Goal` planners made, repairs included.
    pub plans: u64,
    /// Wall time their planning took, s.
    pub planning_time_s: f64,
}

impl RunFigures {
    /// The figures of `run`.
    pub fn of_run(run: &ComparedRun) -> Self {
        let goals = run.scene.file.clusters.iter().all(|c| {
            matches!(
                c.mission,
                MissionSpec::Waypoints { .. } | MissionSpec::Goal { .. }
            )
        });
        Self::of(
            run.method,
            &run.scene.origin,
            &run.outcome.report,
            &run.planned_time_s,
            goals,
        )
    }

    /// The figures of `report`, a run of `method` on the scene from `origin` whose
    /// clusters' planned paths at the start take `planned_time_s` at the cruise speed, and
    /// which all have a goal (`goals`) or not.
    pub fn of(
        method: Method,
        origin: &str,
        report: &RunReport,
        planned_time_s: &[Option<f64>],
        goals: bool,
    ) -> Self {
        let clusters: &[ClusterReport] = if report.clusters.is_empty() {
            std::slice::from_ref(&report.cluster)
        } else {
            &report.clusters
        };
        let max = |f: fn(&ClusterReport) -> f64| clusters.iter().map(f).fold(0.0, f64::max);
        let rms = |f: fn(&ClusterReport) -> f64| {
            (clusters.iter().map(|c| f(c).powi(2)).sum::<f64>() / clusters.len().max(1) as f64)
                .sqrt()
        };
        let efficacies: Vec<f64> = clusters.iter().filter_map(|c| c.efficacy).collect();
        let time_to_goal_s = clusters
            .iter()
            .map(|c| c.time_to_goal_s)
            .collect::<Option<Vec<f64>>>()
            .map(|t| t.into_iter().fold(0.0, f64::max));
        let time_ratio = clusters
            .iter()
            .enumerate()
            .map(|(k, c)| Some(c.time_to_goal_s? / planned_time_s.get(k).copied().flatten()?))
            .collect::<Option<Vec<f64>>>()
            .map(|r| r.into_iter().fold(0.0, f64::max));
        Self {
            scene: origin.to_string(),
            method: method.name().to_string(),
            seed: report.seed,
            success: goals.then_some(time_to_goal_s.is_some() && report.collisions == 0),
            time_ratio,
            collisions: report.collisions,
            min_clearance_m: report.min_clearance_m,
            min_robot_clearance_m: report.min_robot_clearance_m,
            max_shape_error_m: max(|c| c.max_shape_error_m),
            rms_shape_error_m: rms(|c| c.rms_shape_error_m),
            max_theta_c_error_deg: max(|c| c.max_abs_theta_c_error_deg),
            rms_theta_c_error_deg: rms(|c| c.rms_theta_c_error_deg),
            time_to_goal_s,
            deadlock_s: max(|c| c.deadlock_s),
            efficacy: (!efficacies.is_empty())
                .then(|| efficacies.iter().sum::<f64>() / efficacies.len() as f64),
            safety_interventions: clusters.iter().map(|c| c.safety_interventions).sum(),
            plans: clusters.iter().map(|c| c.plans).sum(),
            planning_time_s: clusters.iter().map(|c| c.planning_time_s).sum(),
        }
    }
}

/// One method's row of the table: its runs' figures combined (means over seeds; the
/// smallest clearance; the time to goal over the runs that reached it).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodSummary {
    /// The method's name.
    pub method: String,
    /// Its runs.
    pub runs: usize,
    /// Runs whose every cluster reached its goal with no contact, and runs with goals.
    pub successes: (usize, usize),
    /// Mean time ratio of the successful runs, and the largest.
    pub time_ratio: Option<(f64, f64)>,
    /// Mean collisions per run.
    pub collisions: f64,
    /// Smallest clearance of any run, m.
    pub min_clearance_m: Option<f64>,
    /// Smallest robot clearance of any run, m.
    pub min_robot_clearance_m: Option<f64>,
    /// Mean of the runs' largest shape errors, m.
    pub max_shape_error_m: f64,
    /// Mean RMS shape error, m.
    pub rms_shape_error_m: f64,
    /// Mean of the runs' largest theta_c errors, deg.
    pub max_theta_c_error_deg: f64,
    /// Mean RMS theta_c error, deg.
    pub rms_theta_c_error_deg: f64,
    /// Mean time to goal of the runs that reached it, s, and how many did.
    pub time_to_goal_s: Option<f64>,
    /// Runs that reached their goal.
    pub reached_goal: usize,
    /// Mean time deadlocked, s.
    pub deadlock_s: f64,
    /// Mean efficacy.
    pub efficacy: Option<f64>,
    /// Mean safety-layer interventions per run.
    pub safety_interventions: f64,
}

impl MethodSummary {
    /// The summary of `runs`, all of `method`.
    pub fn of(method: Method, runs: &[RunFigures]) -> Self {
        let n = runs.len().max(1) as f64;
        let mean = |f: fn(&RunFigures) -> f64| runs.iter().map(f).sum::<f64>() / n;
        let times: Vec<f64> = runs.iter().filter_map(|r| r.time_to_goal_s).collect();
        let efficacies: Vec<f64> = runs.iter().filter_map(|r| r.efficacy).collect();
        let ratios: Vec<f64> = runs
            .iter()
            .filter(|r| r.success == Some(true))
            .filter_map(|r| r.time_ratio)
            .collect();
        Self {
            method: method.name().to_string(),
            runs: runs.len(),
            successes: (
                runs.iter().filter(|r| r.success == Some(true)).count(),
                runs.iter().filter(|r| r.success.is_some()).count(),
            ),
            time_ratio: (!ratios.is_empty()).then(|| {
                (
                    ratios.iter().sum::<f64>() / ratios.len() as f64,
                    ratios.iter().copied().fold(0.0, f64::max),
                )
            }),
            collisions: mean(|r| f64::from(r.collisions)),
            min_clearance_m: runs
                .iter()
                .filter_map(|r| r.min_clearance_m)
                .reduce(f64::min),
            min_robot_clearance_m: runs
                .iter()
                .filter_map(|r| r.min_robot_clearance_m)
                .reduce(f64::min),
            max_shape_error_m: mean(|r| r.max_shape_error_m),
            rms_shape_error_m: mean(|r| r.rms_shape_error_m),
            max_theta_c_error_deg: mean(|r| r.max_theta_c_error_deg),
            rms_theta_c_error_deg: mean(|r| r.rms_theta_c_error_deg),
            time_to_goal_s: (!times.is_empty())
                .then(|| times.iter().sum::<f64>() / times.len() as f64),
            reached_goal: times.len(),
            deadlock_s: mean(|r| r.deadlock_s),
            efficacy: (!efficacies.is_empty())
                .then(|| efficacies.iter().sum::<f64>() / efficacies.len() as f64),
            safety_interventions: mean(|r| r.safety_interventions as f64),
        }
    }
}

/// Each method's summary, in `methods`' order.
pub fn summarise(methods: &[Method], runs: &[ComparedRun]) -> Vec<MethodSummary> {
    methods
        .iter()
        .map(|&m| {
            let figures: Vec<RunFigures> = runs
                .iter()
                .filter(|r| r.method == m)
                .map(RunFigures::of_run)
                .collect();
            MethodSummary::of(m, &figures)
        })
        .collect()
}

/// The table as text (Markdown), one row per method.
pub fn summary_table(summaries: &[MethodSummary]) -> String {
    let opt =
        |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |v| format!("{v:.digits$}"));
    let mut out = String::from(
        "| method | runs | success | collisions | min clearance (m) | shape error max / rms (m) | \
         theta_c error max / rms (deg) | time to goal (s) | time ratio mean / max | \
         deadlocked (s) | efficacy | safety interventions |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in summaries {
        let goal = match s.time_to_goal_s {
            Some(t) if s.reached_goal == s.runs => format!("{t:.1}"),
            Some(t) => format!("{t:.1} ({} of {})", s.reached_goal, s.runs),
            None => "-".into(),
        };
        let ratio = s
            .time_ratio
            .map_or("-".into(), |(mean, max)| format!("{mean:.2} / {max:.2}"));
        let success = match s.successes {
            (_, 0) => "-".into(),
            (n, of) => format!("{:.0} %", 100.0 * n as f64 / of as f64),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {success} | {:.2} | {} | {:.4} / {:.4} | {:.2} / {:.2} | {goal} | {ratio} | \
             {:.1} | {} | {:.0} |",
            s.method,
            s.runs,
            s.collisions,
            opt(s.min_clearance_m, 3),
            s.max_shape_error_m,
            s.rms_shape_error_m,
            s.max_theta_c_error_deg,
            s.rms_theta_c_error_deg,
            s.deadlock_s,
            opt(s.efficacy, 2),
            s.safety_interventions,
        );
    }
    out
}

/// Writes every run's figures to `path` as CSV, one row per run.
pub fn write_runs_csv(path: &Path, runs: &[ComparedRun]) -> Result<(), String> {
    let mut writer = csv::Writer::from_path(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    for run in runs {
        writer
            .serialize(RunFigures::of_run(run))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    writer
        .flush()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}
