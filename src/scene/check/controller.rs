//! The controller section: the cluster-space P law, its saturation, the differential
//! drives' mapping, and the avoidance law.

use nalgebra::Vector6;

use super::Checker;
use crate::control::{ClusterControllerConfig, ObstacleSensing};
use crate::math::{
    AngularLaw, AvoidanceParams, ClusterController, ClusterSpaceVelocity, ProportionalGains,
    RateLimits,
};
use crate::scene::FieldPath;
use crate::scene::schema::{AngularSpec, AvoidanceSpec, ControllerSpec};

/// Checks the controller at `path` (no faster than `physics_rate_hz`, when known) and the
/// avoidance law at `avoidance_path`, and returns the controller's settings.
pub(crate) fn check_controller(
    c: &mut Checker,
    path: &FieldPath,
    spec: &ControllerSpec,
    physics_rate_hz: Option<f64>,
    avoidance_path: &FieldPath,
    avoidance: &AvoidanceSpec,
    obstacle_sensing: ObstacleSensing,
) -> ClusterControllerConfig {
    c.positive(&path.field("rate_hz"), spec.rate_hz, false);
    if let Some(physics) = physics_rate_hz
        && spec.rate_hz > physics
    {
        c.fail(
            &path.field("rate_hz"),
            format!(
                "controller at {} Hz is faster than the physics at {physics} Hz",
                spec.rate_hz
            ),
            "use a controller rate at most the physics rate",
        );
    }
    c.positive(&path.field("point_offset_m"), spec.point_offset_m, false);
    let g = &spec.gains;
    let gains_path = path.field("gains");
    for (name, value) in [
        ("xc", g.xc),
        ("yc", g.yc),
        ("d", g.d),
        ("theta_c", g.theta_c),
        ("phi1", g.phi1),
        ("phi2", g.phi2),
    ] {
        c.positive(&gains_path.field(name), value, true);
    }
    let l = &spec.limits;
    let limits_path = path.field("limits");
    let limit = |c: &mut Checker, name: &'static str, value: Option<f64>, scale: f64| match value {
        Some(v) => {
            c.positive(&limits_path.field(name), v, false);
            v * scale
        }
        None => f64::INFINITY,
    };
    let deg = 1f64.to_radians();
    let limits = RateLimits(ClusterSpaceVelocity::from_vector(&Vector6::new(
        limit(c, "xc_m_s", l.xc_m_s, 1.0),
        limit(c, "yc_m_s", l.yc_m_s, 1.0),
        limit(c, "d_m_s", l.d_m_s, 1.0),
        limit(c, "theta_c_deg_s", l.theta_c_deg_s, deg),
        limit(c, "phi1_deg_s", l.phi1_deg_s, deg),
        limit(c, "phi2_deg_s", l.phi2_deg_s, deg),
    )));
    ClusterControllerConfig {
        rate_hz: spec.rate_hz,
        law: ClusterController {
            gains: ProportionalGains {
                xc: g.xc,
                yc: g.yc,
                d: g.d,
                theta_c: g.theta_c,
                phi1: g.phi1,
                phi2: g.phi2,
            },
            limits,
        },
        avoidance: check_avoidance(c, avoidance_path, avoidance),
        obstacle_sensing,
        point_offset_m: spec.point_offset_m,
    }
}

/// Checks the avoidance law at `path` and returns its parameters, or `None` when it is off.
fn check_avoidance(
    c: &mut Checker,
    path: &FieldPath,
    a: &AvoidanceSpec,
) -> Option<AvoidanceParams> {
    if !a.enabled {
        return None;
    }
    c.positive(&path.field("gain"), a.gain, true);
    let angular = match a.angular {
        AngularSpec::Off => AngularLaw::Off,
        AngularSpec::Normalised { gain } => {
            c.positive(&path.field("angular").field("gain"), gain, true);
            AngularLaw::Normalised { gain }
        }
        AngularSpec::PaperMoment { gain_per_m2 } => {
            c.positive(
                &path.field("angular").field("gain_per_m2"),
                gain_per_m2,
                true,
            );
            AngularLaw::PaperMoment { gain_per_m2 }
        }
    };
    if a.exponent.is_nan() || a.exponent < 1.0 {
        c.fail(
            &path.field("exponent"),
            format!(
                "avoidance exponent r = {} must be >= 1 (paper eq. 3)",
                a.exponent
            ),
            "use r >= 1: 1 for a constant magnitude, 2 for K/|P|",
        );
    }
    if let Some(radius) = a.detection_radius_m {
        c.positive(&path.field("detection_radius_m"), radius, false);
    }
    if let Some(cap) = a.max_speed_m_s {
        c.positive(&path.field("max_speed_m_s"), cap, false);
    }
    c.positive(&path.field("min_distance_m"), a.min_distance_m, false);
    Some(AvoidanceParams {
        gain: a.gain,
        exponent: a.exponent,
        angular,
        detection_radius_m: a.detection_radius_m,
        max_robot_repulsion_m_s: a.max_speed_m_s,
        min_distance_m: a.min_distance_m,
    })
}
