//! A run's files: the JSON report, the CSV time series and the PNG plots (overhead view, theta_c(t) and d(t) against their commands, as the paper's
//! Fig. 5).

use std::error::Error;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use clusterspace::control::PlacedObstacle;
use clusterspace::math::{ClusterKind, ClusterVector, PlacedShape, RobotPose, Shape};
use clusterspace::metrics::{ClusterSeries, SeriesRow};
use clusterspace::runner::RunReport;
use clusterspace::scene::Scene;

/// Writes the report as JSON to `path`.
pub fn write_json_report(path: &Path, report: &RunReport) -> std::io::Result<()> {
    let json = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    std::fs::write(path, json + "\n")
}

/// A CSV column's unit suffix for a variable of SI unit `unit` (`m`, `rad`, `1`), as a
/// value or (`rate`) per second.
fn unit_suffix(unit: &str, rate: bool) -> &'static str {
    match (unit, rate) {
        ("m", false) => "_m",
        ("m", true) => "_dot_m_s",
        ("rad", false) => "_rad",
        ("rad", true) => "_dot_rad_s",
        (_, false) => "",
        (_, true) => "_dot_per_s",
    }
}

/// The CSV header of a `kind` cluster's time series.
pub fn csv_header(kind: &ClusterKind) -> String {
    let variables = kind.variables();
    let mut columns = vec!["t_s".to_string()];
    for prefix in ["true", "meas"] {
        for i in 1..=kind.robot_count() {
            columns.extend([
                format!("{prefix}_x{i}_m"),
                format!("{prefix}_y{i}_m"),
                format!("{prefix}_theta{i}_rad"),
            ]);
        }
        for v in &variables {
            columns.push(format!(
                "{prefix}_{}{}",
                v.name,
                unit_suffix(v.role.unit(), false)
            ));
        }
    }
    for (prefix, rate) in [("des", false), ("cmd", true), ("p", true)] {
        for v in &variables {
            columns.push(format!(
                "{prefix}_{}{}",
                v.name,
                unit_suffix(v.role.unit(), rate)
            ));
        }
    }
    columns.extend(
        [
            "avoid_xc_dot_m_s",
            "avoid_yc_dot_m_s",
            "avoid_theta_c_dot_rad_s",
            "command_scale",
            "clearance_m",
        ]
        .map(String::from),
    );
    columns.join(",")
}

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
            write_cluster_csv(&path, cluster).map(|()| path)
        })
        .collect()
}

fn write_cluster_csv(path: &Path, cluster: &ClusterSeries) -> std::io::Result<()> {
    let kind = &cluster.kind;
    // Every line first, so that a value that is not finite leaves no file half-written.
    let mut lines = vec![csv_header(kind)];
    let robots = |poses: &[RobotPose]| -> Vec<Option<f64>> {
        poses
            .iter()
            .flat_map(|r| [r.position_m.x, r.position_m.y, r.theta_rad].map(Some))
            .collect()
    };
    let all = |v: &ClusterVector| v.0.iter().map(|x| Some(*x)).collect::<Vec<_>>();
    for row in &cluster.rows {
        // Every column in header order; `None` for a value the run does not have.
        let mut cells: Vec<Option<f64>> = vec![Some(row.time_s)];
        cells.extend(robots(&row.true_robots));
        cells.extend(all(&row.true_cluster));
        match row
            .measured_cluster
            .as_ref()
            .and_then(|c| kind.inverse_kinematics(c).ok().map(|r| (c, r)))
        {
            Some((c, r)) => {
                cells.extend(robots(&r));
                cells.extend(all(c));
            }
            None => cells.extend(vec![None; 3 * kind.robot_count() + kind.dimension()]),
        }
        cells.extend(all(&row.desired));
        cells.extend(all(&row.command));
        cells.extend(all(&row.proportional));
        cells.extend([
            Some(row.avoidance[0]),
            Some(row.avoidance[1]),
            Some(row.avoidance[kind.theta_c_index()]),
            Some(row.command_scale),
            Some(row.clearance_m).filter(|c| c.is_finite()),
        ]);
        if let Some(k) = cells.iter().position(|c| c.is_some_and(|v| !v.is_finite())) {
            let column = csv_header(kind)
                .split(',')
                .nth(k)
                .unwrap_or("?")
                .to_string();
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "{}: column {column} at t = {} s is not finite; nothing non-finite is \
                     written",
                    path.display(),
                    row.time_s
                ),
            ));
        }
        let line: Vec<String> = cells
            .iter()
            .map(|c| c.map_or(String::new(), |v| v.to_string()))
            .collect();
        lines.push(line.join(","));
    }
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    for line in lines {
        writeln!(out, "{line}")?;
    }
    out.flush()
}

static FONT: Once = Once::new();

/// Registers the embedded font the plots draw their text with (once).
pub(crate) fn register_plot_font() {
    FONT.call_once(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/fonts/DejaVuSans.ttf"),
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

/// What drawing a plot gives.
pub(crate) type PlotResult = Result<(), Box<dyn Error>>;

/// A plot's chart, in metres or seconds on both axes.
pub(crate) type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws a labelled line of `points` in `color` onto `chart`.
pub(crate) fn labelled_line(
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
pub(crate) fn draw_legend(chart: &mut Chart<'_>) -> PlotResult {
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
    for r in clusters
        .iter()
        .flat_map(|c| &c.rows)
        .flat_map(|row| &row.true_robots)
    {
        xs.push(r.position_m.x);
        ys.push(r.position_m.y);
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
    draw_obstacles(&mut chart, &scene.obstacles)?;
    for (k, cluster) in clusters.iter().enumerate() {
        draw_cluster_track(&mut chart, &cluster.rows, k == 0)?;
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}

/// Draws `obstacles` onto an overhead `chart`: filled, and outlined too, so that thin
/// ones (a 2 cm board in a 40 m view) show.
pub(crate) fn draw_obstacles(chart: &mut Chart<'_>, obstacles: &[PlacedObstacle]) -> PlotResult {
    for o in obstacles {
        let points = outline_points(&o.outline);
        if !matches!(o.outline.shape, Shape::Segment { .. }) {
            chart.draw_series(std::iter::once(Polygon::new(
                points.clone(),
                OBSTACLE.filled(),
            )))?;
        }
        chart.draw_series(LineSeries::new(points, OBSTACLE.stroke_width(3)))?;
    }
    Ok(())
}

/// Colours of a plot's lines, one per series (a sweep's values, a comparison's methods).
pub(crate) const LINE_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Colours of robot 1, robot 2 and the robots after them on the overhead view.
const ROBOT_COLOURS: [RGBColor; 5] = [
    ROBOT_1,
    ROBOT_2,
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// One cluster's track on the overhead view: its frame every tenth of the run (the
/// outline through its robots and the centroid) and its robots' paths, labelled when
/// `labelled`.
fn draw_cluster_track(chart: &mut Chart<'_>, series: &[SeriesRow], labelled: bool) -> PlotResult {
    let step = (series.len() / 10).max(1);
    for row in series.iter().step_by(step) {
        let mut outline: Vec<(f64, f64)> = row
            .true_robots
            .iter()
            .map(|r| (r.position_m.x, r.position_m.y))
            .collect();
        if outline.len() > 2 {
            outline.push(outline[0]);
        }
        chart.draw_series(LineSeries::new(outline, FRAME.stroke_width(1)))?;
        chart.draw_series(std::iter::once(Circle::new(
            (row.true_cluster.xc(), row.true_cluster.yc()),
            3,
            FRAME.filled(),
        )))?;
    }
    let robots = series.first().map_or(0, |row| row.true_robots.len());
    for i in 0..robots {
        let color = ROBOT_COLOURS[i % ROBOT_COLOURS.len()];
        let points = series.iter().map(|row| {
            let p = row.true_robots[i].position_m;
            (p.x, p.y)
        });
        if labelled {
            labelled_line(chart, &format!("robot {}", i + 1), points, color)?;
        } else {
            chart.draw_series(LineSeries::new(points, color.stroke_width(2)))?;
        }
    }
    Ok(())
}

/// A plot's line: its name, its points and its colour.
pub(crate) type NamedLine<'a> = (&'a str, Vec<(f64, f64)>, RGBColor);

/// Writes a 1000 x 450 plot over time to `path`, titled `title`: from 0 to `t_end` s, `y`
/// in `y_label`, one labelled line per entry of `lines` (name, points, colour).
pub(crate) fn write_time_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    t_end: f64,
    y: std::ops::Range<f64>,
    lines: Vec<NamedLine<'_>>,
) -> PlotResult {
    let root = BitMapBackend::new(path, (1000, 450)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, y)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()?;
    for (name, points, color) in lines {
        labelled_line(&mut chart, name, points, color)?;
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}

/// A time plot of one cluster variable: true, measured and commanded.
fn time_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    series: &[SeriesRow],
    value: impl Fn(&ClusterVector) -> f64,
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
        .filter_map(|r| r.measured_cluster.as_ref().map(|m| (r.time_s, value(m))))
        .collect();
    let all = truth.iter().chain(&desired).chain(&measured).map(|p| p.1);
    let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let t_end = series.last().map_or(1.0, |r| r.time_s).max(1e-3);

    let lines = vec![
        ("measured", measured, RGBColor(160, 160, 160)),
        ("commanded", desired, BLACK),
        ("true", truth, ROBOT_1),
    ];
    write_time_plot(path, title, y_label, t_end, lo - pad..hi + pad, lines)
}

/// Writes `overhead.png` (every cluster) and, per cluster, `theta_c.png` and one plot
/// per shape variable of its kind (`d.png` for a pair; `p.png`, `q.png`, `beta.png` for
/// a triangle; `scale.png` for a formation), named `<variable>_<name>.png` after the
/// first cluster, into `dir`; returns their paths.
pub fn write_plots(
    dir: &Path,
    scene: &Scene,
    clusters: &[ClusterSeries],
) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    register_plot_font();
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
        let kind = &cluster.kind;
        let theta = dir.join(cluster_file("theta_c", "png", k, &cluster.name));
        let theta_index = kind.theta_c_index();
        time_plot(
            &theta,
            &format!("{title}: cluster heading theta_c"),
            "theta_c (deg)",
            &cluster.rows,
            |c| c[theta_index].to_degrees(),
        )?;
        paths.push(theta);
        for (index, variable) in kind.variables().into_iter().enumerate() {
            if !variable.role.is_shape() {
                continue;
            }
            let file = dir.join(cluster_file(&variable.name, "png", k, &cluster.name));
            let (what, label, factor) = match variable.name.as_str() {
                "d" => (
                    "cluster size d (half the separation)",
                    "d (m)".to_string(),
                    1.0,
                ),
                "beta" => (
                    "angle beta at robot 1",
                    "beta (deg)".to_string(),
                    1f64.to_degrees(),
                ),
                "scale" => ("formation scale", "scale".to_string(), 1.0),
                name => ("side from robot 1", format!("{name} (m)"), 1.0),
            };
            time_plot(
                &file,
                &format!("{title}: {what} {}", variable.name),
                &label,
                &cluster.rows,
                |c| c[index] * factor,
            )?;
            paths.push(file);
        }
    }
    Ok(paths)
}
