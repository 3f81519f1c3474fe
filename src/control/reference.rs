//! The reference and the P law ([`super::ControlSystems::Reference`],
//! [`super::ControlSystems::Law`]): when each controller runs, C_des and C_dot_des from the
//! mission or the pilot at each controller update, and C_dot_des + Kp (C_des - C).

use bevy::ecs::query::QueryData;
use bevy::prelude::*;

use super::{
    Cluster, ClusterEstimate, ClusterReference, ControllerLost, CustomControlLaw, PilotInput,
};
use crate::math::{
    ClusterController, ClusterKind, ClusterVector, MathError, Mission, MissionSchedule, ParamCheck,
    ParamError,
};
use crate::sim::{SampleClock, state_time_s};

/// How often a cluster's controller runs (about 3 Hz in IV.A, 2 Hz in IV.B): every
/// [`Cluster`] has one, 2 Hz unless set.
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ControllerRate {
    /// Controller updates per second, Hz.
    pub rate_hz: f64,
}

impl Default for ControllerRate {
    /// 2 Hz, the paper's omniwheel controller (IV.B).
    fn default() -> Self {
        Self { rate_hz: 2.0 }
    }
}

impl ControllerRate {
    /// Every parameter out of range, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive("rate_hz", "controller rate (Hz)", self.rate_hz, false);
        c.done()
    }
}

/// A cluster's nominal law, the cluster-space P law `C_dot_des + Kp (C_des - C)`
/// saturated ([`apply_proportional_law`]), and for a rigid formation the pull of each
/// robot to its slot. Every [`Cluster`] has one; the default has no gains, which
/// [`ProportionalLaw::check`] refuses for any kind: give a cluster its kind's law
/// ([`ProportionalLaw::uniform`], or a scene's `controller`).
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ProportionalLaw {
    /// Proportional gains and saturation, in the kind's variable order.
    pub law: ClusterController,
    /// For a rigid formation, the rate, 1/s, at which each robot is pulled to its slot in
    /// the formation fitted to the robots (the part of robot space the cluster variables
    /// do not reach); unused by the other kinds.
    pub formation_gain_per_s: f64,
}

impl ProportionalLaw {
    /// The same gain, 1/s, on every variable of `kind` and on a formation's pull, with
    /// no saturation.
    pub fn uniform(kind: &ClusterKind, gain_per_s: f64) -> Self {
        Self {
            law: ClusterController::uniform(kind, gain_per_s),
            formation_gain_per_s: gain_per_s,
        }
    }

    /// Every parameter out of range for a `kind` cluster, at its field: a gain and a
    /// limit per variable, gains >= 0, limits > 0.
    pub fn check(&self, kind: &ClusterKind) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        if let Err(error) = self.law.validate(kind) {
            let fix = match error {
                MathError::WrongSize { .. } => format!(
                    "give one gain and one limit per variable: {}",
                    kind.variables()
                        .iter()
                        .map(|v| v.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                _ => "use gains >= 0 and limits > 0 (infinity for none)".to_string(),
            };
            c.fail("law", error, fix);
        }
        c.positive(
            "formation_gain_per_s",
            "formation gain (1/s)",
            self.formation_gain_per_s,
            true,
        );
        c.done()
    }
}

/// When a cluster's controller runs: its clock at the controller's rate and its updates so
/// far ([`ControlSystems::Reference`] writes it each tick).
///
/// [`ControlSystems::Reference`]: super::ControlSystems::Reference
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ControllerClock {
    clock: Option<SampleClock>,
    /// When the controller first ran, the mission's t = 0 (state time), s.
    pub started_at_s: Option<f64>,
    /// When the controller last ran (state time), s.
    pub updated_at_s: Option<f64>,
    /// Controller updates so far.
    pub updates: u64,
    /// Whether the controller updates in this tick (read by the later control sets).
    pub due: bool,
}

/// The reference the controller tracks, as of its last update.
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ClusterDesired {
    /// The desired state C_des.
    pub pose: ClusterVector,
    /// The desired rate C_dot_des.
    pub rate: ClusterVector,
    /// The mission timed for the cluster's kind, kept while its mission is unchanged
    /// (`None` for a pilot's reference); not saved with the state, it is timed again.
    #[serde(skip)]
    pub schedule: Option<MissionSchedule>,
}

/// The nominal law's output, cluster-space velocity: `C_dot_des + Kp (C_des - C)`
/// saturated ([`apply_proportional_law`]), or what the app's own law wrote
/// ([`CustomControlLaw`]).
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct NominalCommand(pub ClusterVector);

/// What [`update_cluster_references`] reads and writes of each cluster.
type ReferenceItem = (
    Ref<'static, Cluster>,
    &'static ControllerRate,
    &'static PilotInput,
    &'static mut ControllerClock,
    &'static mut ClusterDesired,
    Has<ControllerLost>,
);

/// [`ControlSystems::Reference`]: decides which clusters' controllers run this tick (at
/// each controller's rate, none while [`ControllerLost`]) and updates their reference
/// C_des, C_dot_des from the mission or the pilot.
///
/// [`ControlSystems::Reference`]: super::ControlSystems::Reference
pub fn update_cluster_references(time: Res<Time>, mut clusters: Query<ReferenceItem>) {
    let now_s = state_time_s(&time);
    for (cluster, rate, pilot, mut clock, mut desired, lost) in &mut clusters {
        // The mission's legs, timed again only when the cluster (its mission) changes, or
        // when a restored state came without them; a `Goal` mission's planner times its
        // own ([`super::plan_goal_paths`]).
        let is_mission = matches!(cluster.reference, ClusterReference::Mission(_));
        let planned = matches!(
            cluster.reference,
            ClusterReference::Mission(Mission::Goal { .. })
        );
        if (cluster.is_changed() && !planned) || (is_mission && desired.schedule.is_none()) {
            desired.schedule = match &cluster.reference {
                ClusterReference::Mission(mission) => Some(mission.schedule(&cluster.kind)),
                ClusterReference::Pilot { .. } => None,
            };
        }
        let clock = &mut *clock;
        let previous_s = clock.updated_at_s;
        let rate_hz = rate.rate_hz;
        let sample = clock
            .clock
            .get_or_insert_with(|| SampleClock::new(rate_hz, now_s));
        // A lost controller keeps its clock but sends nothing.
        clock.due = sample.due(now_s) && !lost;
        if !clock.due {
            continue;
        }
        let desired = &mut *desired;
        let start_s = *clock.started_at_s.get_or_insert(now_s);
        let control_dt = previous_s.map_or(0.0, |p| now_s - p);
        clock.updated_at_s = Some(now_s);
        clock.updates += 1;
        let n = cluster.kind.dimension();
        match &cluster.reference {
            ClusterReference::Mission(mission) => {
                (desired.pose, desired.rate) = match &desired.schedule {
                    Some(schedule) => schedule.reference(now_s - start_s),
                    None => mission.reference(&cluster.kind, now_s - start_s),
                };
            }
            ClusterReference::Pilot { start } => {
                if previous_s.is_none() || desired.pose.0.len() != n {
                    desired.pose = start.clone();
                    desired.rate = ClusterVector::zeros(n);
                }
                desired.pose = desired.pose.plus(&desired.rate.scaled(control_dt));
                desired.rate = if pilot.0.0.len() == n {
                    pilot.0.clone()
                } else {
                    ClusterVector::zeros(n)
                };
            }
        }
    }
}

/// What [`apply_proportional_law`] reads and writes of each cluster.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct ProportionalLawItem {
    cluster: &'static Cluster,
    law: &'static ProportionalLaw,
    estimate: &'static ClusterEstimate,
    clock: &'static ControllerClock,
    desired: &'static ClusterDesired,
    nominal: &'static mut NominalCommand,
}

/// [`ControlSystems::Law`]: the proportional law `C_dot_des + Kp (C_des - C)`, saturated,
/// into the [`NominalCommand`] of every due cluster with an estimate, except those marked
/// [`CustomControlLaw`], whose law is the app's own system in this set.
///
/// [`ControlSystems::Law`]: super::ControlSystems::Law
pub fn apply_proportional_law(mut clusters: Query<ProportionalLawItem, Without<CustomControlLaw>>) {
    for item in &mut clusters {
        let ProportionalLawItemItem {
            cluster,
            law,
            estimate,
            clock,
            desired,
            mut nominal,
        } = item;
        let (true, Some(measured)) = (clock.due, &estimate.pose) else {
            continue;
        };
        let kind = &cluster.kind;
        nominal.0 = law
            .law
            .command(kind, &desired.pose, &desired.rate, measured)
            .unwrap_or_else(|_| ClusterVector::zeros(kind.dimension()));
    }
}
