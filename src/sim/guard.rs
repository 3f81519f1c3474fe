//! The guard against numbers that are not finite, its mechanism: after each physics step
//! ([`super::TickSystems::Guard`]) each concept checks its own numbers (the chassis its
//! robots, the controller its clusters) with these helpers, and the first NaN or infinity
//! halts the run ([`SimulationHalt`]) with where it was found.

use bevy::prelude::*;

use super::{NonFiniteValue, SimulationHalt};

/// Whether every value is finite, without a branch per value: `x * 0` is 0 for a finite
/// `x` and NaN for an infinity or a NaN, and a NaN stays in the sum.
pub fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().fold(0.0, |sum, x| sum + x * 0.0) == 0.0
}

/// Halts the run at the first quantity of `quantities` (each named with its unit, in the
/// order they are reported) that is not finite, held by `entity`: a `kind` (`robot`,
/// `cluster`) called `name`. The tick is the one `time` ends.
pub fn halt_at_non_finite(
    halt: &mut SimulationHalt,
    time: &Time,
    (kind, entity, name): (&str, Entity, Option<&Name>),
    quantities: Vec<(String, f64)>,
) {
    let time_s = time.elapsed_secs_f64();
    let dt_s = time.delta_secs_f64();
    let tick = if dt_s > 0.0 {
        (time_s / dt_s).round() as u64
    } else {
        0
    };
    let holder = name.map_or_else(
        || format!("{kind} {entity}"),
        |n| format!("{kind} {:?}", n.as_str()),
    );
    halt.0 = quantities
        .into_iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(quantity, value)| NonFiniteValue {
            tick,
            time_s,
            entity,
            holder,
            quantity,
            value,
        });
}
