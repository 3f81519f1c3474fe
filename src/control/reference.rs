//! The reference and the P law ([`super::ControlSystems::Reference`],
//! [`super::ControlSystems::Law`]): C_des and C_dot_des from the mission or the pilot at
//! each controller update, and C_dot_des + Kp (C_des - C).

use bevy::prelude::*;

use super::{
    Cluster, ClusterControlState, ClusterEstimate, ClusterReference, ControllerLost,
    CustomControlLaw, PilotInput,
};
use crate::math::ClusterVector;
use crate::sim::{SampleClock, state_time_s};

/// [`ControlSystems::Reference`]: decides which clusters' controllers run this tick (at
/// each controller's rate, none while [`ControllerLost`]) and updates their reference C_des, C_dot_des from the mission
/// or the pilot.
///
/// [`ControlSystems::Reference`]: super::ControlSystems::Reference
pub fn update_cluster_references(
    time: Res<Time>,
    mut clusters: Query<(
        Ref<Cluster>,
        &PilotInput,
        &mut ClusterControlState,
        Has<ControllerLost>,
    )>,
) {
    let now_s = state_time_s(&time);
    for (cluster, pilot, mut state, lost) in &mut clusters {
        let state = &mut *state;
        // The mission's legs, timed again only when the cluster (its mission) changes.
        if cluster.is_changed() || state.schedule.is_none() {
            state.schedule = match &cluster.reference {
                ClusterReference::Mission(mission) => Some(mission.schedule(&cluster.kind)),
                ClusterReference::Pilot { .. } => None,
            };
        }
        let previous_s = state.updated_at_s;
        let rate_hz = cluster.controller.rate_hz;
        let clock = state
            .clock
            .get_or_insert_with(|| SampleClock::new(rate_hz, now_s));
        // A lost controller keeps its clock but sends nothing.
        state.due = clock.due(now_s) && !lost;
        if !state.due {
            continue;
        }
        let start_s = *state.started_at_s.get_or_insert(now_s);
        let control_dt = previous_s.map_or(0.0, |p| now_s - p);
        state.updated_at_s = Some(now_s);
        state.updates += 1;
        let n = cluster.kind.dimension();
        match &cluster.reference {
            ClusterReference::Mission(mission) => {
                (state.desired, state.desired_rate) = match &state.schedule {
                    Some(schedule) => schedule.reference(now_s - start_s),
                    None => mission.reference(&cluster.kind, now_s - start_s),
                };
            }
            ClusterReference::Pilot { start } => {
                if previous_s.is_none() || state.desired.0.len() != n {
                    state.desired = start.clone();
                    state.desired_rate = ClusterVector::zeros(n);
                }
                state.desired = state.desired.plus(&state.desired_rate.scaled(control_dt));
                state.desired_rate = if pilot.0.0.len() == n {
                    pilot.0.clone()
                } else {
                    ClusterVector::zeros(n)
                };
            }
        }
    }
}

/// [`ControlSystems::Law`]: the proportional law `C_dot_des + Kp (C_des - C)`, saturated,
/// into [`ClusterControlState::proportional`] of every due cluster with an estimate, except
/// those marked [`CustomControlLaw`], whose law is the app's own system in this set.
///
/// [`ControlSystems::Law`]: super::ControlSystems::Law
pub fn apply_proportional_law(
    mut clusters: Query<
        (&Cluster, &ClusterEstimate, &mut ClusterControlState),
        Without<CustomControlLaw>,
    >,
) {
    for (cluster, estimate, mut state) in &mut clusters {
        let (true, Some(measured)) = (state.due, &estimate.pose) else {
            continue;
        };
        let state = &mut *state;
        let kind = &cluster.kind;
        state.proportional = cluster
            .controller
            .law
            .command(kind, &state.desired, &state.desired_rate, measured)
            .unwrap_or_else(|_| ClusterVector::zeros(kind.dimension()));
    }
}
