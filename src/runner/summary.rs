//! The summary of a run as text: the rows the CLI prints after a run and the viewer's
//! panel shows.

use std::fmt::Write as _;

use super::{ClusterReport, Figure, RunReport};

/// The summary's rows, name and value with units, as [`summary_table`] prints them and
/// the viewer's panel shows them.
pub fn summary_rows(report: &RunReport) -> Vec<(&'static str, String)> {
    let mut rows = run_rows(report);
    rows.extend(cluster_rows(&report.cluster));
    rows.extend(event_rows(report));
    rows
}

/// The run's own rows: the scene and seed, then its figures ([`RunReport::FIGURES`]),
/// the contacts by kind after them.
fn run_rows(report: &RunReport) -> Vec<(&'static str, String)> {
    let mut rows = vec![
        ("scene", report.scene.clone()),
        ("seed", report.seed.to_string()),
    ];
    rows.extend(figure_rows(RunReport::FIGURES, report));
    let by_kind = report.collisions_by_kind;
    rows.push((
        "collisions by kind",
        format!(
            "robot-obstacle {}, within clusters {}, between clusters {}",
            by_kind.robot_obstacle, by_kind.within_cluster, by_kind.between_clusters
        ),
    ));
    rows
}

/// The first cluster's rows: its kind, its figures ([`ClusterReport::FIGURES`]) but
/// those it has none of (a separation for a cluster that is not a pair), each shape
/// variable's largest error and where it ended.
fn cluster_rows(c: &ClusterReport) -> Vec<(&'static str, String)> {
    let mut rows = vec![("kind", c.kind.map_or("-".into(), |k| k.to_string()))];
    rows.extend(figure_rows(ClusterReport::FIGURES, c));
    rows.push(("shape variables max error", shape_errors_line(c)));
    rows.push((
        "final centroid",
        format!("({:.3}, {:.3}) m", c.final_centroid[0], c.final_centroid[1]),
    ));
    rows
}

/// A row for each of `figures` that `report` has a value of.
fn figure_rows<R>(figures: &'static [Figure<R>], report: &R) -> Vec<(&'static str, String)> {
    figures
        .iter()
        .filter_map(|f| (f.value)(report).map(|v| (f.info.label, f.info.format(Some(v)))))
        .collect()
}

/// What happened during the run: the faults, the pose filters' errors, a halt.
fn event_rows(report: &RunReport) -> Vec<(&'static str, String)> {
    let mut rows = Vec::new();
    for fault in &report.faults {
        let when = match fault.ended_at_s {
            Some(t) if t == fault.fired_at_s => format!("at {t:.2} s"),
            Some(t) => format!("{:.2} s to {t:.2} s", fault.fired_at_s),
            None => format!("{:.2} s to the end", fault.fired_at_s),
        };
        rows.push(("fault", format!("{} ({when})", fault.fault)));
    }
    for e in &report.estimation {
        rows.push((
            "estimate error rms / max",
            format!(
                "{}: {:.3} / {:.3} m, {:.2} deg (raw {:.3} / {:.3} m, {:.2} deg); NEES mean {:.2}, {:.0} % within 95 % bounds",
                e.robot,
                e.position_rms_m,
                e.position_max_m,
                e.heading_rms_deg,
                e.raw_position_rms_m,
                e.raw_position_max_m,
                e.raw_heading_rms_deg,
                e.mean_nees,
                100.0 * e.nees_within_95
            ),
        ));
    }
    if let Some(halt) = &report.halt {
        rows.push(("HALTED", halt.message.clone()));
    }
    rows
}

/// Each shape variable's largest error, as `d 0.012 m, beta 1.50 deg`.
fn shape_errors_line(c: &ClusterReport) -> String {
    c.shape_errors
        .iter()
        .map(|e| {
            let unit = if e.unit == "1" {
                String::new()
            } else {
                format!(" {}", e.unit)
            };
            format!("{} {:.3}{unit}", e.variable, e.max_abs)
        })
        .collect::<Vec<_>>()
        .join(", ")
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
            "  {:<30} {}: theta_c max {:.2} deg, shape max {:.3} m ({}), ends at ({:.3}, {:.3}) m",
            format!("cluster {}", c.name),
            c.kind.map_or("-", |k| k.as_str()),
            c.max_abs_theta_c_error_deg,
            c.max_shape_error_m,
            shape_errors_line(c),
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
