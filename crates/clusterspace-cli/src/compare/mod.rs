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

use rayon::prelude::*;

use clusterspace::control::{AvoidanceLaw, AvoidanceMethod, Escape};
use clusterspace::math::{
    AngularLaw, BarrierParams, EscapeField, EscapeMotion, EscapeParams, OrcaParams,
};
use clusterspace::runner::{
    ClusterReport, Combine, Figure, FigureInfo, RunOutcome, RunReport, run_scene,
};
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
            let Some(AvoidanceLaw(law)) = &mut cluster.avoidance else {
                continue;
            };
            any = true;
            let scene_angular = law.angular;
            cluster.method = match self {
                Method::Cluster
                | Method::ClusterNormalised
                | Method::ClusterMoment
                | Method::Escape
                | Method::Planner => AvoidanceMethod::ClusterLaw,
                Method::RobotFields => AvoidanceMethod::RobotFields,
                Method::Orca => AvoidanceMethod::Orca(OrcaParams::DEFAULT),
                Method::Barrier => AvoidanceMethod::Barrier(BarrierParams::DEFAULT),
            };
            law.angular = match (self, scene_angular) {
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
                    let own = cluster.escape.map(|e| e.0);
                    cluster.escape =
                        Some(Escape(escape.copied().or(own).unwrap_or(DEFAULT_ESCAPE)));
                }
                Method::Planner => cluster.escape = None,
                _ if !cluster.method.is_cluster_law() => cluster.escape = None,
                _ => {}
            }
        }
        if !any {
            return Err(format!(
                "scene {:?} has no cluster with avoidance on: a comparison needs one \
                 (give a cluster an `avoidance: (gain: ...)`)",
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

/// A figure compare pools: a run's own ([`RunReport::FIGURES`] pooled over runs), or
/// a cluster's pooled over the run's clusters ([`ClusterReport::FIGURES`] with an
/// `over_clusters`).
#[derive(Debug, Clone, Copy)]
pub enum ComparedFigure {
    /// A run's figure.
    Run(&'static Figure<RunReport>),
    /// A cluster's figure and how a run's clusters pool it.
    Cluster(&'static Figure<ClusterReport>, Combine),
}

impl ComparedFigure {
    /// Every figure compare writes, in its CSV's order: the run's, then the clusters'.
    pub fn all() -> impl Iterator<Item = ComparedFigure> {
        let run = RunReport::FIGURES
            .iter()
            .filter(|f| f.info.over_runs.is_some())
            .map(ComparedFigure::Run);
        let cluster = ClusterReport::FIGURES
            .iter()
            .filter_map(|f| Some(ComparedFigure::Cluster(f, f.info.over_clusters?)));
        run.chain(cluster)
    }

    /// What it is: its key, words, unit, digits and pooling.
    pub fn info(&self) -> &'static FigureInfo {
        match self {
            ComparedFigure::Run(f) => &f.info,
            ComparedFigure::Cluster(f, _) => &f.info,
        }
    }

    /// `value` as the table prints it, with no unit (the heading has it); a mean keeps
    /// two digits at least, so that a mean count still shows.
    fn format(&self, value: f64) -> String {
        let info = self.info();
        let min_digits = if info.over_runs == Some(Combine::Mean) {
            2
        } else {
            0
        };
        info.number(value, min_digits)
    }

    /// Its value for the run `report`; a cluster's pooled over `clusters`, the
    /// report's clusters.
    fn of(&self, report: &RunReport, clusters: &[ClusterReport]) -> Option<f64> {
        match self {
            ComparedFigure::Run(f) => (f.value)(report),
            ComparedFigure::Cluster(f, combine) => combine.of(clusters.iter().map(f.value)),
        }
    }
}

/// One run's figures in a comparison: whether it succeeded, its time ratio, and each
/// [`ComparedFigure`] of the run.
#[derive(Debug, Clone, PartialEq)]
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
    /// Each [`ComparedFigure`]'s key and value, in [`ComparedFigure::all`]'s order.
    pub figures: Vec<(&'static str, Option<f64>)>,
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
        let arrived = clusters.iter().all(|c| c.time_to_goal_s.is_some());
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
            success: goals.then_some(arrived && report.collisions == 0),
            time_ratio,
            figures: ComparedFigure::all()
                .map(|f| (f.info().key, f.of(report, clusters)))
                .collect(),
        }
    }

    /// The figure called `key` (none: null for this run, or no such figure).
    pub fn get(&self, key: &str) -> Option<f64> {
        self.figures
            .iter()
            .find(|(k, _)| *k == key)
            .and_then(|(_, v)| *v)
    }

    /// The CSV's heading: the run's names, then each figure's key.
    fn csv_heading() -> Vec<&'static str> {
        let mut heading = vec!["scene", "method", "seed", "success", "time_ratio"];
        heading.extend(ComparedFigure::all().map(|f| f.info().key));
        heading
    }

    /// The run's CSV record, in [`Self::csv_heading`]'s order (empty for a null).
    fn csv_record(&self) -> Vec<String> {
        let number = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        let mut record = vec![
            self.scene.clone(),
            self.method.clone(),
            self.seed.to_string(),
            self.success.map_or(String::new(), |s| s.to_string()),
            number(self.time_ratio),
        ];
        record.extend(self.figures.iter().map(|(_, v)| number(*v)));
        record
    }
}

/// One method's row of the table: its runs' success and time ratio, and each
/// [`ComparedFigure`] the table shows, pooled over the runs as the figure says.
#[derive(Debug, Clone)]
pub struct MethodSummary {
    /// The method's name.
    pub method: String,
    /// Its runs.
    pub runs: usize,
    /// Runs whose every cluster reached its goal with no contact, and runs with goals.
    pub successes: (usize, usize),
    /// Mean time ratio of the successful runs, and the largest.
    pub time_ratio: Option<(f64, f64)>,
    /// Each figure the table shows, its pooled value and how many runs had one.
    pub figures: Vec<(ComparedFigure, Option<f64>, usize)>,
}

impl MethodSummary {
    /// The summary of `runs`, all of `method`.
    pub fn of(method: Method, runs: &[RunFigures]) -> Self {
        let ratios: Vec<f64> = runs
            .iter()
            .filter(|r| r.success == Some(true))
            .filter_map(|r| r.time_ratio)
            .collect();
        let figures = ComparedFigure::all()
            .filter_map(|f| {
                let combine = f.info().over_runs?;
                let values: Vec<Option<f64>> = runs.iter().map(|r| r.get(f.info().key)).collect();
                let count = values.iter().flatten().count();
                Some((f, combine.of(values), count))
            })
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
            figures,
        }
    }

    /// The pooled figure called `key` (none: no run had one, or the table leaves it
    /// out).
    pub fn get(&self, key: &str) -> Option<f64> {
        self.figures
            .iter()
            .find(|(f, _, _)| f.info().key == key)
            .and_then(|(_, v, _)| *v)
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

/// The table as text (Markdown), one row per method: its runs, success and time ratio,
/// then a column per figure; a figure fewer runs had than ran says how many.
pub fn summary_table(summaries: &[MethodSummary]) -> String {
    let headings: Vec<String> = summaries
        .first()
        .map(|s| {
            s.figures
                .iter()
                .map(|(f, _, _)| f.info().heading())
                .collect()
        })
        .unwrap_or_default();
    let mut out = format!(
        "| method | runs | success | time ratio mean / max | {} |\n|{}\n",
        headings.join(" | "),
        "---|".repeat(4 + headings.len())
    );
    for s in summaries {
        let ratio = s
            .time_ratio
            .map_or("-".into(), |(mean, max)| format!("{mean:.2} / {max:.2}"));
        let success = match s.successes {
            (_, 0) => "-".into(),
            (n, of) => format!("{:.0} %", 100.0 * n as f64 / of as f64),
        };
        let cells: Vec<String> = s
            .figures
            .iter()
            .map(|(f, value, count)| match value {
                None => "-".into(),
                Some(v) if *count == s.runs => f.format(*v),
                Some(v) => format!("{} ({count} of {})", f.format(*v), s.runs),
            })
            .collect();
        let _ = writeln!(
            out,
            "| {} | {} | {success} | {ratio} | {} |",
            s.method,
            s.runs,
            cells.join(" | ")
        );
    }
    out
}

/// Writes every run's figures to `path` as CSV, one row per run.
pub fn write_runs_csv(path: &Path, runs: &[ComparedRun]) -> Result<(), String> {
    let failed = |e: csv::Error| format!("cannot write {}: {e}", path.display());
    let mut writer = csv::Writer::from_path(path).map_err(failed)?;
    writer
        .write_record(RunFigures::csv_heading())
        .map_err(failed)?;
    for run in runs {
        writer
            .write_record(RunFigures::of_run(run).csv_record())
            .map_err(failed)?;
    }
    writer
        .flush()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}
