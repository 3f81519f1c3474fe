//! Running a sweep's runs (all, or one shard's), in parallel, skipping those whose result
//! is already on disk.

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use super::{Sweep, SweepRow, report_columns};
use clusterspace::runner::run_scene;

/// The share of a sweep's runs one process runs: run `k` when `k mod count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: u64,
    /// Shards in all.
    pub count: u64,
}

impl Shard {
    /// Every run.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// `I/N`, 0-based.
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = || format!("--shard {text:?}: give I/N with 0 <= I < N, as 2/8");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        Self::new(index, count).ok_or_else(bad)
    }

    /// Shard `index` of `count`, if `index < count`.
    pub fn new(index: u64, count: u64) -> Option<Self> {
        (index < count).then_some(Self { index, count })
    }

    /// The shard an array job's environment (`var`) gives: Slurm's
    /// `SLURM_ARRAY_TASK_ID` less `SLURM_ARRAY_TASK_MIN` (0 if unset) of
    /// `SLURM_ARRAY_TASK_COUNT`, or a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` of
    /// `shards` (which that environment does not hold); `None` outside an array job.
    pub fn from_env(
        shards: Option<u64>,
        var: impl Fn(&str) -> Option<String>,
    ) -> Result<Option<Self>, String> {
        let number = |name: &str| -> Result<Option<u64>, String> {
            var(name)
                .map(|v| {
                    v.trim()
                        .parse()
                        .map_err(|_| format!("{name}={v:?} is not a whole number"))
                })
                .transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let count = number("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not: run the sweep \
                 as an array job (sbatch --array=0-N)",
            )?;
            let index = id
                .checked_sub(min)
                .ok_or("SLURM_ARRAY_TASK_ID is below its MIN")?;
            return Self::new(index, count).map(Some).ok_or_else(|| {
                format!("Slurm task {index} (ID {id} - MIN {min}) is not below its count {count}")
            });
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = shards.ok_or(
                "JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job): give the job's \
                 completions as --shards N",
            )?;
            return Self::new(index, count).map(Some).ok_or_else(|| {
                format!("JOB_COMPLETION_INDEX {index} is not below --shards {count}")
            });
        }
        Ok(None)
    }

    /// Whether run `k` is this shard's.
    pub fn has(&self, k: u64) -> bool {
        k % self.count == self.index
    }

    /// The name of this shard's table in a sweep's folder: `sweep.csv` for the whole
    /// sweep, `sweep-shard-I-of-N.csv` for a shard.
    pub fn table_name(&self) -> String {
        if *self == Self::WHOLE {
            "sweep.csv".into()
        } else {
            format!("sweep-shard-{}-of-{}.csv", self.index, self.count)
        }
    }
}

/// Where run `k`'s result is kept in the sweep's folder `out`.
pub fn run_result_path(out: &Path, k: u64) -> PathBuf {
    out.join("runs").join(format!("run-{k:06}.json"))
}

/// What [`run_sweep`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepOutcome {
    /// The shard's rows, in run order.
    pub rows: Vec<SweepRow>,
    /// Runs that ran now.
    pub ran: u64,
    /// Runs whose result was already on disk.
    pub skipped: u64,
    /// The shard's table.
    pub table: PathBuf,
}

/// Runs `shard`'s runs of `sweep` on rayon's thread pool, each a single-threaded
/// simulation on one thread, and keeps each result in `out/runs/` as it finishes (a run
/// whose result is there already is skipped, so a re-run task only does what is missing);
/// writes the shard's table into `out` and, for the whole sweep, its plots. `progress`
/// shows a bar of runs done with the time left.
pub fn run_sweep(
    sweep: &Sweep,
    shard: Shard,
    out: &Path,
    progress: bool,
) -> Result<SweepOutcome, String> {
    let io = |what: &str, path: &Path, e: std::io::Error| format!("{what} {}: {e}", path.display());
    std::fs::create_dir_all(out.join("runs")).map_err(|e| io("cannot create", out, e))?;
    super::write_plan(out, sweep).map_err(|e| io("cannot write the plan into", out, e))?;
    let mine: Vec<u64> = (0..sweep.run_count()).filter(|k| shard.has(*k)).collect();
    let done: Vec<u64> = mine
        .iter()
        .copied()
        .filter(|k| SweepRow::read(&run_result_path(out, *k)).is_ok_and(|r| r.k == *k))
        .collect();
    let todo: Vec<u64> = mine.iter().copied().filter(|k| !done.contains(k)).collect();
    let bar = if progress {
        ProgressBar::new(todo.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("  {bar:40} {pos}/{len} runs, {elapsed} so far, {eta} left")
            .map_err(|e| e.to_string())?,
    );
    todo.par_iter()
        .map(|&k| -> Result<(), String> {
            let scene = sweep.scene(k)?;
            let outcome = run_scene(&scene, |_| {});
            let run = sweep.run(k);
            let row = SweepRow {
                k,
                values: run.values,
                seed: run.seed,
                report: report_columns(&outcome.report),
            };
            let path = run_result_path(out, k);
            row.write(&path).map_err(|e| io("cannot write", &path, e))?;
            bar.inc(1);
            Ok(())
        })
        .collect::<Result<Vec<()>, String>>()?;
    bar.finish_and_clear();
    let rows = mine
        .iter()
        .map(|&k| SweepRow::read(&run_result_path(out, k)))
        .collect::<Result<Vec<_>, _>>()?;
    let table = out.join(shard.table_name());
    super::write_table(&table, &sweep.fields, &rows)?;
    if shard == Shard::WHOLE {
        super::write_sweep_plots(out, &sweep.fields, &rows)?;
    }
    Ok(SweepOutcome {
        rows,
        ran: todo.len() as u64,
        skipped: done.len() as u64,
        table,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| {
            vars.iter()
                .find(|(n, _)| *n == name)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shards_come_from_the_flag_or_an_array_jobs_environment() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { index: 1, count: 3 }));
        assert!(Shard::parse("3/3").is_err() && Shard::parse("a/3").is_err());
        assert_eq!(Shard::from_env(None, env(&[])), Ok(None));
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert_eq!(
            Shard::from_env(None, env(&slurm)),
            Ok(Some(Shard { index: 1, count: 3 }))
        );
        assert!(Shard::from_env(None, env(&[("SLURM_ARRAY_TASK_ID", "1")])).is_err());
        let k8s = [("JOB_COMPLETION_INDEX", "2")];
        assert_eq!(
            Shard::from_env(Some(4), env(&k8s)),
            Ok(Some(Shard { index: 2, count: 4 }))
        );
        assert!(
            Shard::from_env(None, env(&k8s))
                .unwrap_err()
                .contains("--shards")
        );
        assert!(Shard::from_env(Some(2), env(&k8s)).is_err());
    }

    #[test]
    fn every_run_is_in_exactly_one_shard() {
        for count in 1..6 {
            for k in 0..40 {
                let owners = (0..count)
                    .filter(|i| Shard::new(*i, count).unwrap().has(k))
                    .count();
                assert_eq!(owners, 1);
            }
        }
    }
}
