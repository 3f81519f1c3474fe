//! The escape from a deadlock: started when the cluster stalls, ended when the law's
//! command makes progress again.

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};

use super::{Cluster, ClusterControlState, EscapeState};
use crate::math::{
    ClusterRepulsion, ClusterVector, EscapeField, EscapeMotion, EscapeParams, NoiseStream,
    ProgressMonitor,
};

/// An escape ends once the cluster law's command, repulsion included, moves the centroid
/// along the nominal command at this share of the nominal speed.
pub(super) const ESCAPE_END_SHARE: f64 = 0.5;

/// The share of the nominal centroid command `commanded` that is left along it once the
/// repulsion `avoidance` is added (1 without repulsion, 0 or less when it cancels it).
pub(super) fn free_share(commanded: Vector2<f64>, avoidance: Option<&ClusterRepulsion>) -> f64 {
    let speed = commanded.norm();
    if speed == 0.0 {
        return 0.0;
    }
    let repulsion = avoidance.map_or(Vector2::zeros(), |a| a.translation_m_s);
    (commanded + repulsion).dot(&commanded) / (speed * speed)
}

/// Updates a cluster's escape at a controller update, from the controller's own progress
/// monitor (the estimate `measured`, its robots at `positions`, and the nominal law's
/// centroid command): an escape starts when the monitor finds a stall and ends when the
/// cluster moves on again; while on, it gives the cluster velocity of `escape` for the
/// repulsion this update found.
#[allow(clippy::too_many_arguments)]
pub(super) fn update_escape(
    escape: &EscapeParams,
    cluster: &Cluster,
    positions: &[Point2<f64>],
    measured: &ClusterVector,
    seed: u64,
    now_s: f64,
    state: &mut ClusterControlState,
) {
    let commanded = Vector2::new(state.proportional[0], state.proportional[1]);
    let centroid = measured.centroid();
    let monitor = state.progress.get_or_insert_with(|| {
        ProgressMonitor::new(escape.window_s, escape.stall_fraction).unwrap_or_default()
    });
    let stalled = monitor.add(now_s, centroid, commanded);
    let (arms, repulsion): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = match &state.avoidance {
        Some(a) => positions
            .iter()
            .map(|p| p - centroid)
            .zip(a.robot_repulsion_m_s.iter().copied())
            .unzip(),
        None => (Vec::new(), Vec::new()),
    };
    // A dither's direction: a fresh draw from the run's seed, the cluster and the time.
    let draw = |t: f64| {
        let index = cluster
            .robots
            .first()
            .map_or(0, |r| u64::from(r.index_u32()));
        let mut stream = NoiseStream::new(seed, "escape dither", index << 32 ^ (t * 1e3) as u64);
        let angle = stream.uniform() * std::f64::consts::TAU;
        [angle.cos(), angle.sin()]
    };
    match &mut state.escape {
        None if stalled => {
            let dither = draw(now_s);
            state.escape = Some(EscapeState {
                started_s: now_s,
                sense: escape.sense(&arms, &repulsion, commanded, Vector2::from(dither)),
                dither,
                next_draw_s: now_s,
                velocity: [0.0; 3],
            });
            state.escapes += 1;
        }
        // Free again: the law's own command, repulsion included, makes half the progress
        // the nominal law asks for. A rotation is held a window at least: the P law on
        // theta_c turns the cluster back the moment it stops.
        Some(on)
            if free_share(commanded, state.avoidance.as_ref()) >= ESCAPE_END_SHARE
                && (escape.motion == EscapeMotion::Translate
                    || now_s - on.started_s >= escape.window_s) =>
        {
            state.escape = None;
            monitor.restart();
        }
        _ => {}
    }
    let Some(on) = &mut state.escape else {
        return;
    };
    if let EscapeField::Dither { period_s, .. } = escape.field
        && now_s >= on.next_draw_s
    {
        on.dither = draw(now_s);
        on.next_draw_s = now_s + period_s;
        on.sense = escape.sense(&arms, &repulsion, commanded, Vector2::from(on.dither));
    }
    let (translation, theta_rate) = escape.cluster_velocity(
        &arms,
        &repulsion,
        commanded.norm(),
        on.sense,
        Vector2::from(on.dither),
    );
    on.velocity = [translation.x, translation.y, theta_rate];
}
