//! A plugin user's crate: a game level that adds clusterspace's robots to a Bevy app, as
//! a game or a test crate outside the clusterspace repository would, depending on the
//! library alone.

use bevy::prelude::*;
use clusterspace::prelude::*;

/// A level: a post in the way of a pair of omnibots that drives +x and avoids it.
pub struct CourseLevel;

impl Plugin for CourseLevel {
    fn build(&self, app: &mut App) {
        app.init_resource::<Score>()
            .add_systems(Startup, spawn_course)
            .add_systems(FixedUpdate, keep_score.after(TickSystems::Record));
    }
}

/// The game's own state: the farthest the cluster's centroid has come along x, m.
#[derive(Resource, Debug, Default)]
pub struct Score {
    /// The largest xc seen so far, m.
    pub farthest_x_m: f64,
}

/// Spawns the post and the pair.
pub fn spawn_course(mut commands: Commands) {
    commands
        .spawn_obstacle(&ObstacleSpec::post((1.5, 0.05), 0.05))
        .expect("a valid post");
    let pair = ClusterBlueprint {
        mission: MissionSpec::pair_velocity((0.1, 0.0), 0.25),
        ..default()
    };
    commands.spawn_cluster(&pair).expect("a valid cluster");
}

/// Keeps [`Score`] from the cluster's estimate.
fn keep_score(clusters: Query<&ClusterEstimate>, mut score: ResMut<Score>) {
    for estimate in &clusters {
        if let Some(pose) = &estimate.pose {
            score.farthest_x_m = score.farthest_x_m.max(pose.xc());
        }
    }
}
