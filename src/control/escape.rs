//! The escape from a deadlock: started when the cluster stalls, ended when the law's
//! command makes progress again.

use bevy::prelude::*;
use nalgebra::{Point2, Vector2};

use super::Cluster;
use crate::math::{
    ClusterRepulsion, ClusterVector, DEFAULT_DEADLOCK_WINDOW_S, DEFAULT_STALL_FRACTION,
    EscapeField, EscapeMotion, EscapeParams, NoiseStream, ParamError, ProgressMonitor,
};

/// A cluster's local-minimum escape, for the cluster-level law: what it does once it finds
/// itself deadlocked, while it has this component ([`super::escape_deadlocks`]).
#[derive(
    Component, Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
#[serde(transparent)]
pub struct Escape(pub EscapeParams);

impl Default for Escape {
    /// The vortex field with k = 1, translating, judged over the default window and stall
    /// share.
    fn default() -> Self {
        Self(EscapeParams {
            field: EscapeField::Vortex { gain: 1.0 },
            motion: EscapeMotion::Translate,
            window_s: DEFAULT_DEADLOCK_WINDOW_S,
            stall_fraction: DEFAULT_STALL_FRACTION,
        })
    }
}

impl Escape {
    /// Every parameter out of range, at its field ([`EscapeParams::check`]).
    pub fn check(&self) -> Vec<ParamError> {
        self.0.check()
    }
}

/// A cluster's escape from a local minimum while it is on ([`EscapeParams`]).
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
pub struct EscapeState {
    /// When it started, state time, s.
    pub started_s: f64,
    /// Its sense, +1 or -1, fixed when it started.
    pub sense: f64,
    /// A dither's unit direction (x, y).
    pub dither: [f64; 2],
    /// When a dither draws its next direction, state time, s.
    pub next_draw_s: f64,
    /// The escape's cluster velocity at the last update: centroid (x, y), m/s, and
    /// theta_c rate, rad/s.
    pub velocity: [f64; 3],
}

/// A cluster's escapes: the one that is on, how many have started, and the controller's
/// own progress monitor, from its estimate, when the cluster has an escape
/// ([`ControlSystems::Avoidance`] writes it).
///
/// [`ControlSystems::Avoidance`]: super::ControlSystems::Avoidance
#[derive(
    Component, Debug, Clone, PartialEq, Default, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Component)]
pub struct ClusterEscape {
    /// The escape, while one is on.
    pub current: Option<EscapeState>,
    /// Escapes started so far.
    pub escapes: u64,
    /// The controller's progress monitor (`None` until the first update).
    #[reflect(ignore)]
    pub progress: Option<ProgressMonitor>,
}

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
/// monitor (the estimate `measured`, its robots at `positions`, and the centroid part of
/// the nominal law's command `nominal`): an escape starts when the monitor finds a stall
/// and ends when the cluster moves on again; while on, it gives the cluster velocity of
/// `escape` for the repulsion `avoidance` this update found.
#[allow(clippy::too_many_arguments)]
pub(super) fn update_escape(
    escape: &EscapeParams,
    cluster: &Cluster,
    positions: &[Point2<f64>],
    measured: &ClusterVector,
    seed: u64,
    now_s: f64,
    nominal: &ClusterVector,
    avoidance: Option<&ClusterRepulsion>,
    state: &mut ClusterEscape,
) {
    let commanded = Vector2::new(nominal[0], nominal[1]);
    let centroid = measured.centroid();
    let monitor = state.progress.get_or_insert_with(|| {
        ProgressMonitor::new(escape.window_s, escape.stall_fraction)
            .unwrap_or_default()
            .for_mission(cluster.reference.cruise_speed_m_s())
    });
    let stalled = monitor.add(now_s, centroid, commanded);
    let (arms, repulsion): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = match avoidance {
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
    match &mut state.current {
        None if stalled => {
            let dither = draw(now_s);
            state.current = Some(EscapeState {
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
            if free_share(commanded, avoidance) >= ESCAPE_END_SHARE
                && (escape.motion == EscapeMotion::Translate
                    || now_s - on.started_s >= escape.window_s) =>
        {
            state.current = None;
            monitor.restart();
        }
        _ => {}
    }
    let Some(on) = &mut state.current else {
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
