//! The runner's outputs: the summary table, the JSON report, the CSV time series and the
//! PNG plots (overhead view, theta_c(t) and d(t) against their commands, as the paper's
//! Fig. 5).

use std::error::Error;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use super::RunReport;
use crate::math::{PlacedShape, Shape, inverse_kinematics};
use crate::metrics::{ClusterSeries, SeriesRow};
use crate::scene::Scene;

/// The summary's rows, name and value with units, as [`summary_table`] prints them and
/// the viewer's panel shows them.
pub fn summary_rows(report: &RunReport) -> Vec<(&'static str, String)> {
    let c = &report.cluster;
    vec![
        ("scene", report.scene.clone()),
        ("seed", report.seed.to_string()),
        ("simulated time", format!("{:.1} s", report.sim_time_s)),
        ("wall time", format!("{:.2} s", report.wall_time_s)),
        ("physics steps", report.steps.to_string()),
        (
            "collisions",
            format!(
                "{} (robot-obstacle {}, within clusters {}, between clusters {})",
                report.collisions,
                report.collisions_by_kind.robot_obstacle,
                report.collisions_by_kind.within_cluster,
                report.collisions_by_kind.between_clusters
            ),
        ),
        (
            "min clearance",
            report
                .min_clearance_m
                .map_or("no obstacles".into(), |m| format!("{m:.3} m")),
        ),
        (
            "theta_c error max / rms",
            format!(
                "{:.2} / {:.2} deg",
                c.max_abs_theta_c_error_deg, c.rms_theta_c_error_deg
            ),
        ),
        (
            "separation error max / rms",
            format!(
                "{:.3} / {:.3} m",
                c.max_abs_separation_error_m, c.rms_separation_error_m
            ),
        ),
        (
            "final errors theta_c / sep.",
            format!(
                "{:.2} deg / {:.3} m",
                c.final_theta_c_error_deg, c.final_separation_error_m
            ),
        ),
        (
            "final centroid",
            format!("({:.3}, {:.3}) m", c.final_centroid[0], c.final_centroid[1]),
        ),
        ("centroid path length", format!("{:.3} m", c.path_length_m)),
        (
            "commands scaled to the wheels",
            format!("{:.1} % of updates", 100.0 * c.saturated_fraction),
        ),
    ]
}

/// The summary table printed after a run: the first cluster's rows, then a line for
/// each further cluster.
pub fn summary_table(report: &RunReport) -> String {
    let mut out = String::new();
    for (name, value) in summary_rows(report) {
        let _ = writeln!(out, "  {name:<30} {value}");
    }
    for c in report.clusters.iter().skip(1) {
        let _ = writeln!(
            out,
            "  {:<30} theta_c max {:.2} deg, separation max {:.3} m, ends at ({:.3}, {:.3}) m",
            format!("cluster {}", c.name),
            c.max_abs_theta_c_error_deg,
            c.max_abs_separation_error_m,
            c.final_centroid[0],
            c.final_centroid[1]
        );
    }
    if !report.expectations.is_empty() {
        let _ = writeln!(out, "  expectations:");
        for e in &report.expectations {
            let _ = writeln!(
                out,
                "    {} {:<30} value {:.4}, limit {:.4}",
                if e.passed { "pass" } else { "FAIL" },
                e.name,
                e.value,
                e.limit
            );
        }
    }
    out
}

/// Writes the report as JSON to `path`.
pub fn write_json_report(path: &Path, report: &RunReport) -> std::io::Result<()> {
    let json = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    std::fs::write(path, json + "\n")
}

const CSV_HEADER: &str = "t_s,\
true_x1_m,true_x2_m,true_y1_m,true_y2_m,true_theta1_rad,true_theta2_rad,\
true_xc_m,true_yc_m,true_d_m,true_theta_c_rad,true_phi1_rad,true_phi2_rad,\
meas_x1_m,meas_x2_m,meas_y1_m,meas_y2_m,meas_theta1_rad,meas_theta2_rad,\
meas_xc_m,meas_yc_m,meas_d_m,meas_theta_c_rad,meas_phi1_rad,meas_phi2_rad,\
des_xc_m,des_yc_m,des_d_m,des_theta_c_rad,des_phi1_rad,des_phi2_rad,\
cmd_xc_dot_m_s,cmd_yc_dot_m_s,cmd_d_dot_m_s,cmd_theta_c_dot_rad_s,cmd_phi1_dot_rad_s,cmd_phi2_dot_rad_s,\
p_xc_dot_m_s,p_yc_dot_m_s,p_d_dot_m_s,p_theta_c_dot_rad_s,\
avoid_xc_dot_m_s,avoid_yc_dot_m_s,avoid_theta_c_dot_rad_s,command_scale,clearance_m";

/// The file name for cluster `k` called `name`: `{stem}.{ext}` for the first cluster,
/// `{stem}_{name}.{ext}` (with anything but letters, digits, `-` and `_` as `_`) after it.
fn cluster_file(stem: &str, ext: &str, k: usize, name: &str) -> String {
    if k == 0 {
        return format!("{stem}.{ext}");
    }
    let safe: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{stem}_{safe}.{ext}")
}

/// Writes each cluster's time series into `dir`: `timeseries.csv` for the first,
/// `timeseries_<name>.csv` for the others; returns their paths. Measured values are empty
/// while the controller has no estimate.
pub fn write_csv(dir: &Path, series: &[ClusterSeries]) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    series
        .iter()
        .enumerate()
        .map(|(k, cluster)| {
            let path = dir.join(cluster_file("timeseries", "csv", k, &cluster.name));
            write_cluster_csv(&path, &cluster.rows).map(|()| path)
        })
        .collect()
}

fn write_cluster_csv(path: &Path, series: &[SeriesRow]) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(out, "{CSV_HEADER}")?;
    for row in series {
        // Every column in header order; `None` for a value the run does not have.
        let mut cells: Vec<Option<f64>> = vec![Some(row.time_s)];
        let all = |v: nalgebra::Vector6<f64>| v.iter().map(|x| Some(*x)).collect::<Vec<_>>();
        cells.extend(all(row.true_robots.to_vector()));
        cells.extend(all(row.true_cluster.to_vector()));
        match row.measured_cluster {
            Some(c) => {
                let r = inverse_kinematics(&c)
                    .map(|r| r.to_vector())
                    .unwrap_or_default();
                cells.extend(all(r));
                cells.extend(all(c.to_vector()));
            }
            None => cells.extend([None; 12]),
        }
        cells.extend(all(row.desired.to_vector()));
        cells.extend(all(row.command.to_vector()));
        cells.extend(all(row.proportional.to_vector()).into_iter().take(4));
        cells.extend([
            Some(row.avoidance.xc_dot),
            Some(row.avoidance.yc_dot),
            Some(row.avoidance.theta_c_dot),
            Some(row.command_scale),
            Some(row.clearance_m).filter(|c| c.is_finite()),
        ]);
        let line: Vec<String> = cells
            .iter()
            .map(|c| c.map_or(String::new(), |v| v.to_string()))
            .collect();
        writeln!(out, "{}", line.join(","))?;
    }
    out.flush()
}

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/fonts/DejaVuSans.ttf"),
        )
        .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font is a valid TTF"));
    });
}

/// Outline points of an obstacle, for drawing, world frame.
fn outline_points(outline: &PlacedShape) -> Vec<(f64, f64)> {
    outline
        .outline_points(48)
        .into_iter()
        .map(|p| (p.x, p.y))
        .collect()
}

type PlotResult = Result<(), Box<dyn Error>>;

type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws a labelled line of `points` in `color` onto `chart`.
fn labelled_line(
    chart: &mut Chart<'_>,
    name: &str,
    points: impl IntoIterator<Item = (f64, f64)>,
    color: RGBColor,
) -> PlotResult {
    chart
        .draw_series(LineSeries::new(points, color.stroke_width(2)))?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    Ok(())
}

/// The legend box of a chart.
fn draw_legend(chart: &mut Chart<'_>) -> PlotResult {
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

const ROBOT_1: RGBColor = RGBColor(31, 119, 180);
const ROBOT_2: RGBColor = RGBColor(214, 39, 40);
const OBSTACLE: RGBColor = RGBColor(230, 170, 20);
const FRAME: RGBColor = RGBColor(90, 90, 90);

fn overhead_plot(path: &Path, scene: &Scene, clusters: &[ClusterSeries]) -> PlotResult {
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for row in clusters.iter().flat_map(|c| &c.rows) {
        let r = &row.true_robots;
        xs.extend([r.x1, r.x2]);
        ys.extend([r.y1, r.y2]);
    }
    for o in &scene.obstacles {
        for (x, y) in outline_points(&o.outline) {
            xs.push(x);
            ys.push(y);
        }
    }
    let (x0, x1) = xs
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let (y0, y1) = ys
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
    let span = (x1 - x0).max(y1 - y0).max(0.1) * 1.1;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (xr, yr) = (
        cx - span / 2.0..cx + span / 2.0,
        cy - span / 2.0..cy + span / 2.0,
    );

    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: overhead view", scene.file.name),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(xr, yr)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 15))
        .draw()?;
    for o in &scene.obstacles {
        let points = outline_points(&o.outline);
        if !matches!(o.outline.shape, Shape::Segment { .. }) {
            chart.draw_series(std::iter::once(Polygon::new(
                points.clone(),
                OBSTACLE.filled(),
            )))?;
        }
        // The outline too, so that thin obstacles (a 2 cm board in a 40 m view) show.
        chart.draw_series(LineSeries::new(points, OBSTACLE.stroke_width(3)))?;
    }
    for (k, cluster) in clusters.iter().enumerate() {
        draw_cluster_track(&mut chart, &cluster.rows, k == 0)?;
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}

/// One cluster's track on the overhead view: its frame every tenth of the run (the
/// separation line and the centroid) and its robots' paths, labelled when `labelled`.
fn draw_cluster_track(chart: &mut Chart<'_>, series: &[SeriesRow], labelled: bool) -> PlotResult {
    let step = (series.len() / 10).max(1);
    for row in series.iter().step_by(step) {
        let r = &row.true_robots;
        chart.draw_series(LineSeries::new(
            [(r.x1, r.y1), (r.x2, r.y2)],
            FRAME.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Circle::new(
            (row.true_cluster.xc, row.true_cluster.yc),
            3,
            FRAME.filled(),
        )))?;
    }
    for (name, color, pick) in [("robot 1", ROBOT_1, 0usize), ("robot 2", ROBOT_2, 1usize)] {
        let points = series.iter().map(|row| {
            let r = &row.true_robots;
            if pick == 0 {
                (r.x1, r.y1)
            } else {
                (r.x2, r.y2)
            }
        });
        if labelled {
            labelled_line(chart, name, points, color)?;
        } else {
            chart.draw_series(LineSeries::new(points, color.stroke_width(2)))?;
        }
    }
    Ok(())
}

/// A time plot of one cluster variable: true, measured and commanded.
fn time_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    series: &[SeriesRow],
    value: impl Fn(&crate::math::ClusterSpacePose) -> f64,
) -> PlotResult {
    let truth: Vec<(f64, f64)> = series
        .iter()
        .map(|r| (r.time_s, value(&r.true_cluster)))
        .collect();
    let desired: Vec<(f64, f64)> = series
        .iter()
        .map(|r| (r.time_s, value(&r.desired)))
        .collect();
    let measured: Vec<(f64, f64)> = series
        .iter()
        .filter_map(|r| r.measured_cluster.map(|m| (r.time_s, value(&m))))
        .collect();
    let all = truth.iter().chain(&desired).chain(&measured).map(|p| p.1);
    let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let t_end = series.last().map_or(1.0, |r| r.time_s).max(1e-3);

    let root = BitMapBackend::new(path, (1000, 450)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, lo - pad..hi + pad)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()?;
    let lines = [
        ("measured", measured, RGBColor(160, 160, 160)),
        ("commanded", desired, BLACK),
        ("true", truth, ROBOT_1),
    ];
    for (name, points, color) in lines {
        labelled_line(&mut chart, name, points, color)?;
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}

/// Writes `overhead.png` (every cluster) and, per cluster, `theta_c.png` and `d.png`
/// (`theta_c_<name>.png` and `d_<name>.png` after the first) into `dir`; returns their
/// paths.
pub fn write_plots(
    dir: &Path,
    scene: &Scene,
    clusters: &[ClusterSeries],
) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    register_font();
    std::fs::create_dir_all(dir)?;
    let overhead = dir.join("overhead.png");
    overhead_plot(&overhead, scene, clusters)?;
    let mut paths = vec![overhead];
    for (k, cluster) in clusters.iter().enumerate() {
        let title = if k == 0 {
            scene.file.name.clone()
        } else {
            format!("{} ({})", scene.file.name, cluster.name)
        };
        let theta = dir.join(cluster_file("theta_c", "png", k, &cluster.name));
        let d = dir.join(cluster_file("d", "png", k, &cluster.name));
        time_plot(
            &theta,
            &format!("{title}: cluster heading theta_c"),
            "theta_c (deg)",
            &cluster.rows,
            |c| c.theta_c.to_degrees(),
        )?;
        time_plot(
            &d,
            &format!("{title}: cluster size d (half the separation)"),
            "d (m)",
            &cluster.rows,
            |c| c.d,
        )?;
        paths.extend([theta, d]);
    }
    Ok(paths)
}
