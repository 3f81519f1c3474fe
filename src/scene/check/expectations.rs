//! The expectations section: limits that `run --check` turns into pass or fail.

use super::{Checker, root};
use crate::scene::schema::ExpectationsSpec;

/// Checks that every limit is a number of the right sign, and that a separation limit
/// has a pair to judge (`has_pair`).
pub(super) fn check_expectations(c: &mut Checker, e: &ExpectationsSpec, has_pair: bool) {
    let expectations_path = root().field("expectations");
    for (name, value) in [
        ("max_separation_error_m", e.max_separation_error_m),
        (
            "max_final_separation_error_m",
            e.max_final_separation_error_m,
        ),
    ] {
        if value.is_some() && !has_pair {
            c.fail(
                &expectations_path.field(name),
                "a separation limit, but no cluster is a pair",
                "limit the shape error of triangles and formations with max_shape_error_m",
            );
        }
    }
    for (name, value) in [
        ("min_clearance_m", e.min_clearance_m),
        ("min_robot_clearance_m", e.min_robot_clearance_m),
        ("max_theta_c_error_deg", e.max_theta_c_error_deg),
        ("max_separation_error_m", e.max_separation_error_m),
        ("min_peak_theta_c_error_deg", e.min_peak_theta_c_error_deg),
        ("max_final_theta_c_error_deg", e.max_final_theta_c_error_deg),
        (
            "max_final_separation_error_m",
            e.max_final_separation_error_m,
        ),
        ("max_shape_error_m", e.max_shape_error_m),
        ("max_final_shape_error_m", e.max_final_shape_error_m),
        ("max_time_to_goal_ratio", e.max_time_to_goal_ratio),
    ] {
        if let Some(v) = value {
            c.positive(&expectations_path.field(name), v, true);
        }
    }
    if e.min_final_centroid_x_m.is_some_and(|v| !v.is_finite()) {
        c.fail(
            &expectations_path.field("min_final_centroid_x_m"),
            "non-finite limit",
            "use a finite number, m",
        );
    }
}
