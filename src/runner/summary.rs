//! The summary of a run as text: the rows the CLI prints after a run and the viewer's
//! panel shows.

use std::fmt::Write as _;

use super::{ClusterReport, RunReport};

/// The summary's rows, name and value with units, as [`summary_table`] prints them and
/// the viewer's panel shows them.
pub fn summary_rows(report: &RunReport) -> Vec<(&'static str, String)> {
    let mut rows = run_rows(report);
    rows.extend(cluster_rows(&report.cluster));
    rows.extend(event_rows(report));
    rows
}

/// The run's own rows: the scene, the times, the contacts and the clearances.
fn run_rows(report: &RunReport) -> Vec<(&'static str, String)> {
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
            "min robot clearance",
            report
                .min_robot_clearance_m
                .map_or("no robots of other clusters".into(), |m| {
                    format!("{m:.3} m")
                }),
        ),
    ]
}

/// The first cluster's rows: its errors, its path and progress, and its plans, escapes
/// and safety interventions when it had any.
fn cluster_rows(c: &ClusterReport) -> Vec<(&'static str, String)> {
    let mut rows = vec![
        (
            "theta_c error max / rms",
            format!(
                "{:.2} / {:.2} deg",
                c.max_abs_theta_c_error_deg, c.rms_theta_c_error_deg
            ),
        ),
        ("kind", c.kind.map_or("-".into(), |k| k.to_string())),
        (
            "separation error max / rms",
            match (c.max_abs_separation_error_m, c.rms_separation_error_m) {
                (Some(max), Some(rms)) => format!("{max:.3} / {rms:.3} m"),
                _ => "not a pair".into(),
            },
        ),
        (
            "shape error max / rms / final",
            format!(
                "{:.3} / {:.3} / {:.3} m",
                c.max_shape_error_m, c.rms_shape_error_m, c.final_shape_error_m
            ),
        ),
        ("shape variables max error", shape_errors_line(c)),
        (
            "final theta_c error",
            format!("{:.2} deg", c.final_theta_c_error_deg),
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
        (
            "deadlocked / efficacy",
            format!(
                "{:.1} s / {}",
                c.deadlock_s,
                c.efficacy
                    .map_or("no command".into(), |e| format!("{:.0} %", 100.0 * e))
            ),
        ),
        (
            "time to goal",
            c.time_to_goal_s
                .map_or("not reached (or no goal)".into(), |t| format!("{t:.1} s")),
        ),
    ];
    if let Some(length) = c.planned_length_m {
        rows.push((
            "planned path",
            format!(
                "{length:.2} m, {} plan(s), time to goal {}",
                c.plans,
                c.time_to_goal_ratio
                    .map_or("-".into(), |r| format!("{r:.2} x the path at cruise speed"))
            ),
        ));
    }
    if c.escapes > 0 {
        rows.push(("escapes from deadlock", c.escapes.to_string()));
    }
    if c.safety_interventions > 0 {
        rows.push((
            "safety layer interventions",
            c.safety_interventions.to_string(),
        ));
    }
    rows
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
