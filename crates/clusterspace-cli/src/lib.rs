//! The clusterspace tools, standing on the `clusterspace` library: what the
//! `clusterspace` command does (run, check, sweep, compare, generate, view) as functions,
//! for the command, its tests and benchmarks. A Bevy app that simulates clusters needs
//! the library alone.
//!
//! | module | feature | responsibility |
//! |---|---|---|
//! | [`output`] | | a run's files: the JSON report, the CSV time series, the PNG plots |
//! | [`record`] | | run records: MCAP files with Foxglove's schemas, state keyframes |
//! | [`replay`] | | run records read back: the saved state restored, replays and branches from any moment |
//! | [`parallel`] | | many runs at once on rayon's threads |
//! | [`sweep`] | | a scene over a grid or random samples of its fields, in parallel and in shards, into one table |
//! | [`compare`] | | one scene under each avoidance method: table and plots |
//! | [`generate`] | | new scenes: random obstacle fields |
//! | [`editor`] | | the scene editor's model (gestures, grips, undo), the edits and the file watcher |
//! | `render` | `render` | the interactive viewer: window, overlays, side panel, editing and replay |
#![warn(missing_docs)]

pub mod compare;
pub mod editor;
pub mod generate;
pub mod output;
pub mod parallel;
pub mod record;
#[cfg(feature = "render")]
pub mod render;
pub mod replay;
pub mod sweep;
