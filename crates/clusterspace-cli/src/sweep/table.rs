//! A sweep's table: one row per run (its index, the varied values, the seed and every
//! report key), each run's row kept on disk as it finishes, shards merged, and the
//! summary plots.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::Sweep;
use crate::output::LINE_COLOURS;
use clusterspace::runner::{ClusterReport, RunReport};

/// One run's row of a sweep's table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// The run's index.
    pub k: u64,
    /// Its point's values, in the sweep's field order.
    pub values: Vec<f64>,
    /// Its sensors' seed.
    pub seed: u64,
    /// Every report key and its value as text, in the table's order.
    pub report: Vec<(String, String)>,
}

impl SweepRow {
    /// Writes the row to `path` as JSON, whole or not at all (a temporary file renamed).
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let json = serde_json::to_string(self).map_err(std::io::Error::other)?;
        let partial = path.with_extension("json.partial");
        std::fs::write(&partial, json)?;
        std::fs::rename(&partial, path)
    }

    /// The row written at `path`.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The value of report key `key`, as a number, if it is one.
    pub fn number(&self, key: &str) -> Option<f64> {
        self.report
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.parse().ok())
    }
}

/// Every key of `report` as a table column, its value as text: nested keys joined by `.`
/// (`cluster.max_shape_error_m`), the first cluster's (`cluster`) only, each expectation
/// as `expectations.<name>.value` and `.passed`, each shape variable's errors as
/// `cluster.shape_errors.<variable>.max_abs` and so on, the faults that fired as a count,
/// and `halt` as its message (empty when the run did not halt). The wall times (the run's
/// and the planning's) are left out: they are the values two runs of the same scene do
/// not share.
pub fn report_columns(report: &RunReport) -> Vec<(String, String)> {
    let mut json = serde_json::to_value(report).unwrap_or_default();
    let mut out = Vec::new();
    if let Some(map) = json.as_object_mut() {
        map.remove("wall_time_s");
        map.remove("clusters");
        if let Some(serde_json::Value::Object(cluster)) = map.get_mut("cluster") {
            cluster.remove("planning_time_s");
        }
        let faults = map.remove("faults");
        let halt = map.remove("halt");
        let expectations = map.remove("expectations");
        for (key, value) in map.iter() {
            flatten(key, value, &mut out);
        }
        if let Some(serde_json::Value::Array(list)) = expectations {
            for e in list {
                let name = e["name"].as_str().unwrap_or("?");
                flatten(&format!("expectations.{name}.value"), &e["value"], &mut out);
                flatten(
                    &format!("expectations.{name}.passed"),
                    &e["passed"],
                    &mut out,
                );
            }
        }
        let fired = faults.and_then(|f| f.as_array().map(Vec::len)).unwrap_or(0);
        out.push(("faults_fired".into(), fired.to_string()));
        let message = halt
            .and_then(|h| h["message"].as_str().map(str::to_string))
            .unwrap_or_default();
        out.push(("halt".into(), message));
    }
    out
}

/// `value` under `key` as columns.
fn flatten(key: &str, value: &serde_json::Value, out: &mut Vec<(String, String)>) {
    use serde_json::Value;
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                flatten(&format!("{key}.{k}"), v, out);
            }
        }
        Value::Array(list)
            if list.iter().all(|v| v.get("variable").is_some()) && !list.is_empty() =>
        {
            for v in list {
                let name = v["variable"].as_str().unwrap_or("?");
                for field in ["max_abs", "rms", "final"] {
                    flatten(&format!("{key}.{name}.{field}"), &v[field], out);
                }
            }
        }
        Value::Array(list) => {
            for (i, v) in list.iter().enumerate() {
                flatten(&format!("{key}[{i}]"), v, out);
            }
        }
        Value::Null => out.push((key.into(), String::new())),
        Value::String(s) => out.push((key.into(), s.clone())),
        other => out.push((key.into(), other.to_string())),
    }
}

/// Writes `rows` as a CSV table: `run`, the varied `fields`, `seed`, then the report's
/// columns (the first row's; every row must have the same).
pub fn write_table(path: &Path, fields: &[String], rows: &[SweepRow]) -> Result<(), String> {
    let columns: Vec<&str> = rows
        .first()
        .map(|r| r.report.iter().map(|(k, _)| k.as_str()).collect())
        .unwrap_or_default();
    let mut writer = csv::Writer::from_path(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let fail = |e: csv::Error| format!("cannot write {}: {e}", path.display());
    let header = ["run"]
        .into_iter()
        .chain(fields.iter().map(String::as_str))
        .chain(["seed"])
        .chain(columns.iter().copied());
    writer.write_record(header).map_err(fail)?;
    for row in rows {
        let names: Vec<&str> = row.report.iter().map(|(k, _)| k.as_str()).collect();
        if names != columns {
            return Err(format!(
                "run {}'s report has other keys than run {}'s; a sweep's runs must share one \
                 scene structure",
                row.k, rows[0].k
            ));
        }
        let record = [row.k.to_string()]
            .into_iter()
            .chain(row.values.iter().map(f64::to_string))
            .chain([row.seed.to_string()])
            .chain(row.report.iter().map(|(_, v)| v.clone()));
        writer.write_record(record).map_err(fail)?;
    }
    writer
        .flush()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The rows of a table written by [`write_table`] with `fields` varied.
pub fn read_table(path: &Path, fields: &[String]) -> Result<Vec<SweepRow>, String> {
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut reader = csv::Reader::from_path(path).map_err(|e| at(&e))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| at(&e))?
        .iter()
        .map(str::to_string)
        .collect();
    let report_from = 2 + fields.len();
    if header.len() < report_from
        || header[0] != "run"
        || header[1..=fields.len()] != *fields
        || header[report_from - 1] != "seed"
    {
        return Err(at(&format!(
            "its columns do not start run, {}, seed",
            fields.join(", ")
        )));
    }
    reader
        .records()
        .map(|record| {
            let record = record.map_err(|e| at(&e))?;
            let number = |i: usize| -> Result<f64, String> {
                record[i].parse().map_err(|_| {
                    at(&format!(
                        "{:?} in column {} is not a number",
                        &record[i], header[i]
                    ))
                })
            };
            Ok(SweepRow {
                k: number(0)? as u64,
                values: (1..=fields.len()).map(number).collect::<Result<_, _>>()?,
                seed: record[report_from - 1]
                    .parse()
                    .map_err(|_| at(&"a seed that is not a whole number"))?,
                report: header[report_from..]
                    .iter()
                    .cloned()
                    .zip(record.iter().skip(report_from).map(str::to_string))
                    .collect(),
            })
        })
        .collect()
}

/// What every shard of a sweep writes into its folder, so that `sweep merge` knows the
/// whole: the varied fields and the number of runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPlan {
    /// The sweep file.
    pub sweep: String,
    /// The varied fields.
    pub fields: Vec<String>,
    /// Runs in all.
    pub runs: u64,
}

/// Writes `out/plan.json` for `sweep`.
pub fn write_plan(out: &Path, sweep: &Sweep) -> std::io::Result<()> {
    let plan = SweepPlan {
        sweep: sweep.origin.clone(),
        fields: sweep.fields.clone(),
        runs: sweep.run_count(),
    };
    let json = serde_json::to_string_pretty(&plan).map_err(std::io::Error::other)?;
    std::fs::write(out.join("plan.json"), json + "\n")
}

/// Joins the shard tables in the sweep folder `out` into `out/sweep.csv`, the table the
/// whole sweep on one machine writes, row for row, and its plots; refuses if a run is
/// missing or in two shards. Returns the table's path and its rows.
pub fn merge_shards(out: &Path) -> Result<(PathBuf, Vec<SweepRow>), String> {
    let plan_path = out.join("plan.json");
    let plan: SweepPlan =
        serde_json::from_str(&std::fs::read_to_string(&plan_path).map_err(|e| {
            format!(
                "cannot read {}: {e} (is this a sweep's folder?)",
                plan_path.display()
            )
        })?)
        .map_err(|e| format!("{}: {e}", plan_path.display()))?;
    let mut shards: Vec<PathBuf> = std::fs::read_dir(out)
        .map_err(|e| format!("cannot read {}: {e}", out.display()))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("sweep-shard-") && n.ends_with(".csv"))
        })
        .collect();
    shards.sort();
    if shards.is_empty() {
        return Err(format!("{}: no sweep-shard-*.csv to merge", out.display()));
    }
    let mut by_run: BTreeMap<u64, (SweepRow, PathBuf)> = BTreeMap::new();
    for shard in &shards {
        for row in read_table(shard, &plan.fields)? {
            if let Some((_, first)) = by_run.get(&row.k) {
                return Err(format!(
                    "run {} is in both {} and {}",
                    row.k,
                    first.display(),
                    shard.display()
                ));
            }
            by_run.insert(row.k, (row, shard.clone()));
        }
    }
    let missing: Vec<u64> = (0..plan.runs).filter(|k| !by_run.contains_key(k)).collect();
    if !missing.is_empty() {
        return Err(format!(
            "{} of {} runs are missing from the shards (runs {:?}{}): run the shards that \
             hold them again",
            missing.len(),
            plan.runs,
            &missing[..missing.len().min(10)],
            if missing.len() > 10 { ", ..." } else { "" }
        ));
    }
    let rows: Vec<SweepRow> = by_run.into_values().map(|(row, _)| row).collect();
    let table = out.join("sweep.csv");
    write_table(&table, &plan.fields, &rows)?;
    write_sweep_plots(out, &plan.fields, &rows)?;
    Ok((table, rows))
}

/// The report keys the summary plots show, with their figures' headings as axis labels.
fn plotted() -> [(String, String); 2] {
    let run = &RunReport::figure("min_clearance_m")
        .expect("a run figure")
        .info;
    let cluster = &ClusterReport::figure("max_shape_error_m")
        .expect("a cluster figure")
        .info;
    [
        (run.key.to_string(), run.heading()),
        (format!("cluster.{}", cluster.key), cluster.heading()),
    ]
}

/// Writes `sweep_<key>.png` into `out` for each plotted report key: its mean over the
/// seeds against the first varied field, one line per value of the second (when it takes
/// at most six values).
pub fn write_sweep_plots(out: &Path, fields: &[String], rows: &[SweepRow]) -> Result<(), String> {
    let Some(x_field) = fields.first() else {
        return Ok(());
    };
    crate::output::register_plot_font();
    for (key, label) in plotted() {
        // (line, x) -> values over the seeds and the other fields.
        let mut groups: BTreeMap<(u64, u64), (f64, f64, Vec<f64>)> = BTreeMap::new();
        let line_of = |row: &SweepRow| row.values.get(1).copied();
        let lines: Vec<f64> = {
            let mut v: Vec<f64> = rows.iter().filter_map(line_of).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        };
        let split = (1..=LINE_COLOURS.len()).contains(&lines.len());
        for row in rows {
            let Some(y) = row.number(&key) else {
                continue;
            };
            let line = if split {
                line_of(row).unwrap_or(0.0)
            } else {
                0.0
            };
            let x = row.values[0];
            groups
                .entry((line.to_bits(), x.to_bits()))
                .or_insert((line, x, Vec::new()))
                .2
                .push(y);
        }
        if groups.is_empty() {
            continue;
        }
        let points: Vec<(f64, f64, f64)> = groups
            .values()
            .map(|(line, x, ys)| (*line, *x, ys.iter().sum::<f64>() / ys.len() as f64))
            .collect();
        let (x_lo, x_hi) = points
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (y_lo, y_hi) = points
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.2), b.max(p.2)));
        let (x_pad, y_pad) = (
            ((x_hi - x_lo) * 0.05).max(1e-9),
            ((y_hi - y_lo) * 0.1).max(1e-6),
        );
        let name = key.rsplit('.').next().unwrap_or(&key);
        let path = out.join(format!("sweep_{name}.png"));
        let draw = || -> Result<(), Box<dyn std::error::Error>> {
            let root = BitMapBackend::new(&path, (900, 500)).into_drawing_area();
            root.fill(&WHITE)?;
            let mut chart = ChartBuilder::on(&root)
                .caption(format!("{label} against {x_field}"), ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(x_lo - x_pad..x_hi + x_pad, y_lo - y_pad..y_hi + y_pad)?;
            chart
                .configure_mesh()
                .x_desc(x_field.as_str())
                .y_desc(label)
                .label_style(("sans-serif", 14))
                .draw()?;
            let line_values: Vec<f64> = if split { lines.clone() } else { vec![0.0] };
            for (i, line) in line_values.iter().enumerate() {
                let color = LINE_COLOURS[i % LINE_COLOURS.len()];
                let mut xy: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p| p.0 == *line)
                    .map(|p| (p.1, p.2))
                    .collect();
                xy.sort_by(|a, b| a.0.total_cmp(&b.0));
                let legend = if split {
                    format!("{} = {line}", fields[1])
                } else {
                    "mean over the seeds".to_string()
                };
                chart
                    .draw_series(LineSeries::new(xy.clone(), color.stroke_width(2)))?
                    .label(legend)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                chart.draw_series(xy.iter().map(|p| Circle::new(*p, 3, color.filled())))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()?;
            root.present()?;
            Ok(())
        };
        draw().map_err(|e| format!("cannot draw {}: {e}", path.display()))?;
    }
    Ok(())
}
