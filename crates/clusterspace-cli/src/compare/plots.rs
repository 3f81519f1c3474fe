//! A comparison's plots: every method's run overlaid, one colour a method.

use std::error::Error;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::ComparedRun;
use crate::output::{
    Chart, LINE_COLOURS, PlotResult, draw_legend, draw_obstacles, labelled_line,
    register_plot_font, write_time_plot,
};
use clusterspace::math::{ClusterKind, ClusterVector};
use clusterspace::metrics::SeriesRow;

/// The first seed's run of each method, in order.
fn first_runs(runs: &[ComparedRun]) -> Vec<&ComparedRun> {
    let mut firsts: Vec<&ComparedRun> = Vec::new();
    for run in runs {
        if !firsts.iter().any(|r| r.method == run.method) {
            firsts.push(run);
        }
    }
    firsts
}

/// Writes `overhead.png` (each method's robot paths over the obstacles),
/// `shape_error.png` and `theta_c_error.png` (the first cluster's errors over time), each
/// method's first seed, into `dir`; returns their paths.
pub fn write_comparison_plots(
    dir: &Path,
    runs: &[ComparedRun],
) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    register_plot_font();
    std::fs::create_dir_all(dir)?;
    let firsts = first_runs(runs);
    let overhead = dir.join("overhead.png");
    overhead_plot(&overhead, &firsts)?;
    let shape = dir.join("shape_error.png");
    error_plot(&shape, &firsts, "shape error (m)", |row, kind| {
        kind.shape_error_m(&row.true_cluster, &row.desired).ok()
    })?;
    let theta = dir.join("theta_c_error.png");
    error_plot(&theta, &firsts, "theta_c error (deg)", |row, kind| {
        let e: ClusterVector = kind.difference(&row.true_cluster, &row.desired);
        Some(e[kind.theta_c_index()].to_degrees())
    })?;
    Ok(vec![overhead, shape, theta])
}

/// Method `k`'s colour, in the table's order.
fn colour(k: usize) -> RGBColor {
    LINE_COLOURS[k % LINE_COLOURS.len()]
}

fn overhead_plot(path: &Path, runs: &[&ComparedRun]) -> PlotResult {
    let Some(first) = runs.first() else {
        return Ok(());
    };
    let obstacles = &first.scene.obstacles;
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for run in runs {
        for r in run
            .outcome
            .series
            .iter()
            .flat_map(|c| &c.rows)
            .flat_map(|row| &row.true_robots)
        {
            xs.push(r.position_m.x);
            ys.push(r.position_m.y);
        }
    }
    for o in obstacles {
        let (lo, hi) = o.outline.bounding_box();
        xs.extend([lo.x, hi.x]);
        ys.extend([lo.y, hi.y]);
    }
    let range = |v: &[f64]| {
        v.iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)))
    };
    let ((x0, x1), (y0, y1)) = (range(&xs), range(&ys));
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(0.1);
    let root = BitMapBackend::new(path, (1200, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart: Chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: robot paths by method", first.scene.file.name),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - pad..x1 + pad, y0 - pad..y1 + pad)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 15))
        .draw()?;
    draw_obstacles(&mut chart, obstacles)?;
    for (k, run) in runs.iter().enumerate() {
        let colour = colour(k);
        for cluster in &run.outcome.series {
            let robots = cluster.rows.first().map_or(0, |r| r.true_robots.len());
            for i in 0..robots {
                let points = cluster.rows.iter().map(|row| {
                    let p = row.true_robots[i].position_m;
                    (p.x, p.y)
                });
                if i == 0 && std::ptr::eq(cluster, &run.outcome.series[0]) {
                    labelled_line(&mut chart, run.method.name(), points, colour)?;
                } else {
                    chart.draw_series(LineSeries::new(points, colour.stroke_width(2)))?;
                }
            }
        }
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}

fn error_plot(
    path: &Path,
    runs: &[&ComparedRun],
    label: &str,
    error: impl Fn(&SeriesRow, &ClusterKind) -> Option<f64>,
) -> PlotResult {
    let lines: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|run| {
            run.outcome.series.first().map_or(Vec::new(), |c| {
                c.rows
                    .iter()
                    .filter_map(|row| error(row, &c.kind).map(|e| (row.time_s, e)))
                    .collect()
            })
        })
        .collect();
    let values = lines.iter().flatten().map(|p| p.1);
    let (lo, hi) = values.fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let pad = ((hi - lo) * 0.1).max(1e-4);
    let t_end = lines.iter().flatten().map(|p| p.0).fold(1e-3, f64::max);
    let name = runs.first().map_or("", |r| r.scene.file.name.as_str());
    let title = format!("{name}: {label} by method");
    let lines = runs
        .iter()
        .zip(lines)
        .enumerate()
        .map(|(k, (run, points))| (run.method.name(), points, colour(k)))
        .collect();
    write_time_plot(path, &title, label, t_end, lo - pad..hi + pad, lines)
}
