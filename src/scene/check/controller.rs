//! The controller's sections of a cluster: the cluster-space P law, its saturation, the
//! differential drives' mapping (`controller`), and the avoidance law, its method, the
//! escape and the safety layer (`avoidance`, `method`, `escape`, `safety`).

use super::Checker;
use crate::control::{
    AvoidanceLaw, AvoidanceMethod, ControllerRate, Escape, PointOffset, ProportionalLaw,
    SafetyLayer,
};
use crate::math::{ClusterController, ClusterKind};
use crate::scene::schema::ControllerSpec;
use crate::scene::{ControllerSettings, FieldPath};

/// A cluster's controller sections as a scene or a blueprint gives them.
pub(crate) struct ControlSections<'a> {
    /// `controller`: the rate, the P law and the point offset.
    pub(crate) controller: &'a ControllerSpec,
    /// `avoidance` (absent: off).
    pub(crate) avoidance: Option<&'a AvoidanceLaw>,
    /// `method`.
    pub(crate) method: &'a AvoidanceMethod,
    /// `escape` (absent: none).
    pub(crate) escape: Option<&'a Escape>,
    /// `safety` (absent: none).
    pub(crate) safety: Option<&'a SafetyLayer>,
}

/// Checks the controller sections of a `kind` cluster at `root` (the controller no faster
/// than `physics_rate_hz`, when known, with only the gains and limits of the kind's
/// variables; each other section by its own rules, at its field under `root`), and
/// returns the controller's settings.
pub(crate) fn check_controller(
    c: &mut Checker,
    root: &FieldPath,
    sections: &ControlSections,
    kind: &ClusterKind,
    physics_rate_hz: Option<f64>,
) -> ControllerSettings {
    let spec = sections.controller;
    let path = &root.field("controller");
    let rate = ControllerRate {
        rate_hz: spec.rate_hz,
    };
    c.params(path, rate.check());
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
    let point_offset = PointOffset {
        offset_m: spec.point_offset_m,
    };
    // The scene names the component's one field after the component.
    for e in point_offset.check() {
        c.fail(&path.field("point_offset_m"), e.error.to_string(), e.fix);
    }
    let g = &spec.gains;
    let gains_path = path.field("gains");
    let limits_path = path.field("limits");
    let fields = law_fields(kind, spec);
    refuse_other_kinds_fields(c, kind, spec, &fields, (&gains_path, &limits_path));
    let formation = matches!(kind, ClusterKind::Rigid(_));
    let mut gains_per_s = Vec::new();
    let mut rate_limits = Vec::new();
    for (i, &(gain_name, gain, limit_name, limit, unit)) in fields.iter().enumerate() {
        // A shared field (phi, phi_deg_s) is checked once.
        let first = fields[..i].iter().all(|f| f.0 != gain_name);
        if first {
            c.positive(&gains_path.field(gain_name), gain, true);
            if let Some(v) = limit {
                c.positive(&limits_path.field(limit_name), v, false);
            }
        }
        gains_per_s.push(gain);
        rate_limits.push(limit.map_or(f64::INFINITY, |v| v * unit));
    }
    if formation {
        c.positive(&gains_path.field("formation"), g.formation, true);
    }
    ControllerSettings {
        rate,
        law: ProportionalLaw {
            law: ClusterController {
                gains_per_s,
                rate_limits,
            },
            formation_gain_per_s: g.formation,
        },
        point_offset,
        avoidance: sections.avoidance.map(|law| {
            c.params(&root.field("avoidance"), law.check());
            *law
        }),
        method: {
            c.params(&root.field("method"), sections.method.check());
            *sections.method
        },
        escape: check_escape(c, root, sections),
        safety: sections.safety.map(|layer| {
            c.params(&root.field("safety"), layer.check());
            *layer
        }),
    }
}

/// A variable's gain field, its gain, its limit field, its limit and the limit's unit.
type Field = (&'static str, f64, &'static str, Option<f64>, f64);

/// Each variable's gain and limit field of a `kind` cluster (and the limit's unit), in the
/// kind's order.
fn law_fields(kind: &ClusterKind, spec: &ControllerSpec) -> Vec<Field> {
    let g = &spec.gains;
    let l = &spec.limits;
    let deg = 1f64.to_radians();
    let centroid: [Field; 2] = [
        ("xc", g.xc, "xc_m_s", l.xc_m_s, 1.0),
        ("yc", g.yc, "yc_m_s", l.yc_m_s, 1.0),
    ];
    let theta_c: Field = ("theta_c", g.theta_c, "theta_c_deg_s", l.theta_c_deg_s, deg);
    let phi: Field = ("phi", g.phi, "phi_deg_s", l.phi_deg_s, deg);
    let mut fields: Vec<Field> = centroid.to_vec();
    match kind {
        ClusterKind::Pair => fields.extend([
            ("d", g.d, "d_m_s", l.d_m_s, 1.0),
            theta_c,
            ("phi1", g.phi1, "phi1_deg_s", l.phi1_deg_s, deg),
            ("phi2", g.phi2, "phi2_deg_s", l.phi2_deg_s, deg),
        ]),
        ClusterKind::Triangle => {
            fields.push(theta_c);
            fields.extend([phi; 3]);
            fields.extend([
                ("p", g.p, "p_m_s", l.p_m_s, 1.0),
                ("q", g.q, "q_m_s", l.q_m_s, 1.0),
                ("beta", g.beta, "beta_deg_s", l.beta_deg_s, deg),
            ]);
        }
        ClusterKind::Rigid(_) => {
            fields.push(theta_c);
            fields.extend(std::iter::repeat_n(phi, kind.robot_count()));
            fields.push(("scale", g.scale, "scale_per_s", l.scale_per_s, 1.0));
        }
    }
    fields
}

/// Refuses the gains and limits `spec` sets that a `kind` cluster does not have (not
/// silently ignored), at their fields under `gains_path` and `limits_path`.
fn refuse_other_kinds_fields(
    c: &mut Checker,
    kind: &ClusterKind,
    spec: &ControllerSpec,
    fields: &[Field],
    (gains_path, limits_path): (&FieldPath, &FieldPath),
) {
    let (g, l) = (&spec.gains, &spec.limits);
    let formation = matches!(kind, ClusterKind::Rigid(_));
    let all_gains = [
        ("d", g.d),
        ("phi1", g.phi1),
        ("phi2", g.phi2),
        ("phi", g.phi),
        ("p", g.p),
        ("q", g.q),
        ("beta", g.beta),
        ("scale", g.scale),
        ("formation", g.formation),
    ];
    let all_limits = [
        ("d_m_s", l.d_m_s),
        ("phi1_deg_s", l.phi1_deg_s),
        ("phi2_deg_s", l.phi2_deg_s),
        ("phi_deg_s", l.phi_deg_s),
        ("p_m_s", l.p_m_s),
        ("q_m_s", l.q_m_s),
        ("beta_deg_s", l.beta_deg_s),
        ("scale_per_s", l.scale_per_s),
    ];
    // Each name once: the relative yaws share one `phi` gain and one `phi_deg_s` limit.
    let mut own_gains: Vec<&str> = fields.iter().map(|f| f.0).collect();
    own_gains.dedup();
    let mut own_limits: Vec<&str> = fields.iter().map(|f| f.2).collect();
    own_limits.dedup();
    for (name, value) in all_gains {
        let own = own_gains.contains(&name) || (formation && name == "formation");
        if !own && value != 0.0 {
            c.fail(
                &gains_path.field(name),
                format!("a {} cluster has no gain `{name}`", kind.name()),
                format!(
                    "its gains are {}",
                    own_gains.join(", ") + if formation { ", formation" } else { "" }
                ),
            );
        }
    }
    for (name, value) in all_limits {
        if !own_limits.contains(&name) && value.is_some() {
            c.fail(
                &limits_path.field(name),
                format!("a {} cluster has no limit `{name}`", kind.name()),
                format!("its limits are {}", own_limits.join(", ")),
            );
        }
    }
}

/// Checks the escape at `root.escape`: it needs the avoidance law on, and the
/// cluster-level method; its own rules are [`Escape::check`]'s.
fn check_escape(c: &mut Checker, root: &FieldPath, sections: &ControlSections) -> Option<Escape> {
    let escape = *sections.escape?;
    let at = root.field("escape");
    if sections.avoidance.is_none() {
        c.fail(
            &at,
            "an escape with the avoidance law off",
            "give the cluster an `avoidance` law, or remove the escape",
        );
    }
    if !sections.method.is_cluster_law() {
        c.fail(
            &at,
            "an escape with a robot-level method: it acts on the cluster-level law",
            "use `method: ClusterLaw` (or leave `method` out), or remove the escape",
        );
    }
    c.params(&at, escape.check());
    Some(escape)
}
