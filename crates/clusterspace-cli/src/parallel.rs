//! Many runs at once: scenes played in parallel on rayon's threads, each its own
//! single-threaded app.

use clusterspace::runner::{RunOutcome, run_scene};
use rayon::prelude::*;

/// Plays every scene of `scenes` for its duration, in parallel on rayon's current thread
/// pool (all cores unless the caller installs a smaller one), and returns their outcomes in
/// the order of `scenes`. Each run is its own single-threaded app on one thread (Rapier
/// without its parallel solver), so a run's report and series are those of
/// [`run_scene`] alone, whatever the threads.
pub fn run_scenes(scenes: &[clusterspace::scene::Scene]) -> Vec<RunOutcome> {
    scenes
        .par_iter()
        .map(|scene| run_scene(scene, |_| {}))
        .collect()
}
