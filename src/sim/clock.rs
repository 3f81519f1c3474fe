//! Time inside the fixed tick, and clocks for things that run at their own rate.

use bevy::prelude::*;

/// Slack, s, when comparing times, so that float rounding of accumulated ticks does not
/// skip or double a sample.
const CLOCK_SLACK_S: f64 = 1e-9;

/// The simulated time, s, of the world state that systems before Rapier's step see.
///
/// Inside `FixedUpdate` Bevy's clock already reads the end of the tick being computed;
/// the bodies are still where the previous step left them, one tick earlier.
pub fn state_time_s(time: &Time) -> f64 {
    time.elapsed_secs_f64() - time.delta_secs_f64()
}

/// When something periodic (a sensor, a control loop) is next due.
#[derive(Debug, Clone, Copy, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
pub struct SampleClock {
    /// Time between samples, s.
    pub period_s: f64,
    next_due_s: f64,
    /// When the last sample was taken, s; `None` before the first.
    pub last_sample_s: Option<f64>,
}

impl SampleClock {
    /// A clock at `rate_hz`, first due at `first_due_s`.
    pub fn new(rate_hz: f64, first_due_s: f64) -> Self {
        Self {
            period_s: 1.0 / rate_hz,
            next_due_s: first_due_s,
            last_sample_s: None,
        }
    }

    /// Whether a sample is due at `now_s`; if so, it is taken and the next one scheduled a
    /// period later. At most one sample per call: a clock faster than the tick runs once
    /// per tick and then resynchronises.
    pub fn due(&mut self, now_s: f64) -> bool {
        if now_s + CLOCK_SLACK_S < self.next_due_s {
            return false;
        }
        self.next_due_s += self.period_s;
        if self.next_due_s + CLOCK_SLACK_S <= now_s {
            self.next_due_s = now_s + self.period_s;
        }
        self.last_sample_s = Some(now_s);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_at_its_rate_on_a_finer_tick() {
        let mut clock = SampleClock::new(30.0, 0.0);
        let dt = 1.0 / 240.0;
        let samples: Vec<usize> = (0..480).filter(|i| clock.due(*i as f64 * dt)).collect();
        assert_eq!(samples.len(), 60);
        assert!(samples.windows(2).all(|w| w[1] - w[0] == 8), "{samples:?}");
    }

    #[test]
    fn a_clock_faster_than_the_tick_runs_once_per_tick() {
        let mut clock = SampleClock::new(1000.0, 0.0);
        let dt = 1.0 / 240.0;
        assert_eq!((0..240).filter(|i| clock.due(*i as f64 * dt)).count(), 240);
    }
}
