//! Real-time pacing (`run --live`): a headless run held to the wall clock.

use std::time::{Duration, Instant};

use bevy::prelude::*;

use clusterspace::sim::{TickSystems, tick_schedule};

/// Holds a headless run to the wall clock (`run --live`): a resource; each tick waits
/// until the wall time since the first tick reaches the simulated time since it, divided
/// by `speed`.
#[derive(Resource, Debug, Clone, Copy)]
pub struct RealTimePace {
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// The wall clock and simulated time at the first tick paced.
    start: Option<(Instant, f64)>,
}

/// The slowest and fastest `--live-speed`, simulated seconds per wall-clock second: at
/// the slowest a minute of simulated time takes 100 minutes; beyond the fastest a 2-core
/// machine cannot keep up with the pace anyway, so it would not be held to it.
pub const LIVE_SPEED_RANGE: std::ops::RangeInclusive<f64> = 0.01..=1000.0;

impl RealTimePace {
    /// A pace of `speed` simulated seconds per wall-clock second; an error unless it is in
    /// [`LIVE_SPEED_RANGE`] (a pace near 0 would hold the run for ever).
    pub fn new(speed: f64) -> Result<Self, String> {
        if !LIVE_SPEED_RANGE.contains(&speed) {
            return Err(format!(
                "a speed of {speed}: give simulated seconds per wall-clock second from {} to \
                 {} (1 is real time)",
                LIVE_SPEED_RANGE.start(),
                LIVE_SPEED_RANGE.end()
            ));
        }
        Ok(Self { speed, start: None })
    }
}

/// Paces the app's tick to `pace`, last in [`TickSystems::Record`].
pub fn install_real_time_pace(app: &mut App, pace: RealTimePace) {
    let schedule = tick_schedule(app);
    app.insert_resource(pace).add_systems(
        schedule,
        hold_to_real_time
            .in_set(TickSystems::Record)
            .after(super::sample::queue_sample)
            .after(super::keyframes::record_state_keyframes),
    );
}

/// [`TickSystems::Record`]: sleeps until the wall clock catches up with simulated time.
fn hold_to_real_time(time: Res<Time>, mut pace: ResMut<RealTimePace>) {
    let now_s = time.elapsed_secs_f64();
    let (wall_start, sim_start) = *pace.start.get_or_insert((Instant::now(), now_s));
    let due = Duration::from_secs_f64(((now_s - sim_start) / pace.speed).max(0.0));
    if let Some(wait) = due.checked_sub(wall_start.elapsed()) {
        std::thread::sleep(wait);
    }
}
