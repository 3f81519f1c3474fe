//! The world section: run length, physics rate, the world rectangle and its floor.

use nalgebra::Point2;

use super::{Checker, root};
use crate::chassis::Floor;
use crate::control::ClusterReference;
use crate::math::{MAX_GRID_CELLS, Mission};
use crate::scene::SceneCluster;
use crate::scene::schema::{SceneFile, WorldSpec};

/// The most cells the maps of all a scene's `Goal` missions may hold together (12 bytes
/// each: 768 MiB).
pub const MAX_SCENE_MAP_CELLS: usize = 4 * MAX_GRID_CELLS;

/// The longest run a scene may ask for, simulated s (about 11.6 days: at 240 Hz, 2.4e8
/// ticks and hours of wall time for two robots).
pub const MAX_DURATION_S: f64 = 1e6;

/// The highest physics rate a scene may ask for, Hz: a 0.1 ms step already resolves the
/// wheel loops and contacts, and shorter f32 steps lose the time's precision.
pub const MAX_PHYSICS_RATE_HZ: f64 = 10_000.0;

/// Checks the run's length and rate and the world, and returns its floor.
pub(super) fn check_world(c: &mut Checker, file: &SceneFile) -> Floor {
    let duration = root().field("duration_s");
    if c.positive(&duration, file.duration_s, false).is_some() && file.duration_s > MAX_DURATION_S {
        c.fail(
            &duration,
            format!("{} s is longer than a run may be", file.duration_s),
            format!("use at most {MAX_DURATION_S:e} s, or split the run"),
        );
    }
    let rate = root().field("physics_rate_hz");
    if c.positive(&rate, file.physics_rate_hz, false).is_some()
        && file.physics_rate_hz > MAX_PHYSICS_RATE_HZ
    {
        c.fail(
            &rate,
            format!(
                "{} Hz is faster than the physics may tick",
                file.physics_rate_hz
            ),
            format!("use at most {MAX_PHYSICS_RATE_HZ} Hz (240 Hz is the default)"),
        );
    }
    let world = &file.world;
    let world_path = root().field("world");
    let world_valid = [world.min.0, world.min.1, world.max.0, world.max.1]
        .iter()
        .all(|v| v.is_finite())
        && world.max.0 > world.min.0
        && world.max.1 > world.min.1;
    if !world_valid {
        c.fail(
            &world_path.field("max"),
            format!("world from {:?} to {:?} is empty", world.min, world.max),
            "max must lie right of and above min",
        );
    }
    c.positive(
        &world_path.field("floor_friction"),
        world.floor_friction,
        true,
    );
    Floor {
        friction_coefficient: world.floor_friction,
        ..Floor::default()
    }
}

/// Checks the world's map settings and that the maps its `Goal` missions keep (one each,
/// over the world) fit in memory.
pub(super) fn check_maps(c: &mut Checker, world: &WorldSpec, clusters: &[SceneCluster]) {
    let path = root().field("world").field("map");
    let errors = world.map.check();
    let valid = errors.is_empty();
    c.params(&path, errors);
    let maps = clusters
        .iter()
        .filter(|p| matches!(p.reference, ClusterReference::Mission(Mission::Goal { .. })))
        .count();
    if !valid || maps == 0 || !(world.max.0 > world.min.0 && world.max.1 > world.min.1) {
        return;
    }
    let (columns, rows) = world.map.grid_size(
        Point2::new(world.min.0, world.min.1),
        Point2::new(world.max.0, world.max.1),
    );
    let cells = columns.saturating_mul(rows);
    let total = cells.saturating_mul(maps);
    if cells > MAX_GRID_CELLS || total > MAX_SCENE_MAP_CELLS {
        let side_m = |limit: usize| {
            let area = (world.max.0 - world.min.0) * (world.max.1 - world.min.1);
            (area / limit as f64).sqrt()
        };
        let needed = side_m(MAX_GRID_CELLS).max(side_m(MAX_SCENE_MAP_CELLS / maps));
        c.fail(
            &path.field("cell_m"),
            format!(
                "{maps} map(s) of {columns} x {rows} cells of {} m ({} MiB) do not fit: a map                  holds at most {MAX_GRID_CELLS} cells, a scene's maps {MAX_SCENE_MAP_CELLS}",
                world.map.cell_m,
                total.saturating_mul(12) >> 20
            ),
            format!("use a cell_m of at least {:.3} m, or a smaller world", needed),
        );
    }
}

/// Whether `p` lies inside `world` with `margin` to spare on every side.
pub(super) fn inside_world(world: &WorldSpec, p: Point2<f64>, margin: f64) -> bool {
    p.x - margin >= world.min.0
        && p.x + margin <= world.max.0
        && p.y - margin >= world.min.1
        && p.y + margin <= world.max.1
}
