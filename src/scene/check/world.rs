//! The world section: run length, physics rate, the world rectangle and its floor.

use nalgebra::Point2;

use super::{Checker, root};
use crate::chassis::Floor;
use crate::scene::schema::{SceneFile, WorldSpec};

/// Checks the run's length and rate and the world, and returns its floor.
pub(super) fn check_world(c: &mut Checker, file: &SceneFile) -> Floor {
    c.positive(&root().field("duration_s"), file.duration_s, false);
    c.positive(
        &root().field("physics_rate_hz"),
        file.physics_rate_hz,
        false,
    );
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

/// Whether `p` lies inside `world` with `margin` to spare on every side.
pub(super) fn inside_world(world: &WorldSpec, p: Point2<f64>, margin: f64) -> bool {
    p.x - margin >= world.min.0
        && p.x + margin <= world.max.0
        && p.y - margin >= world.min.1
        && p.y + margin <= world.max.1
}
