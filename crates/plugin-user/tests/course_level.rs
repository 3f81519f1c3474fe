//! Tests a game level the way a plugin user's CI would: the level's own plugin in a
//! headless simulation, the cluster past its post without a contact, the game's own
//! state kept by its own system in the tick, and the same level on the game's own Rapier
//! through the library's re-export of it.

use clusterspace::prelude::*;
use plugin_user::{CourseLevel, Score};

#[test]
fn the_pair_passes_the_levels_post_without_a_contact_and_the_score_follows_it() {
    let mut sim = HeadlessSim::builder(240.0).add_plugins(CourseLevel).build();
    // The level spawns in Startup, which the builder's first update has run.
    sim.run_for(30.0);
    let report = sim.report("course level");
    assert_eq!(report.collisions, 0, "{report:?}");
    let clearance_m = report.min_clearance_m.expect("an obstacle");
    assert!(clearance_m > 0.02, "clearance {clearance_m} m");
    let centroid_x_m = report.cluster.final_centroid[0];
    assert!(centroid_x_m > 2.5, "the pair ends at x = {centroid_x_m} m");
    let score = sim.world().resource::<Score>();
    assert!(
        (score.farthest_x_m - centroid_x_m).abs() < 0.1,
        "score {} m against the centroid's {centroid_x_m} m",
        score.farthest_x_m
    );
}

#[test]
fn a_game_with_its_own_rapier_needs_no_rapier_dependency_of_its_own() {
    use bevy::prelude::*;
    use clusterspace::bevy_rapier2d::prelude::*;
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
        ClusterSpacePlugins::default().with_app_rapier(),
        CourseLevel,
    ))
    .insert_resource(Time::<Fixed>::from_hz(240.0))
    .insert_resource(TimestepMode::Fixed {
        dt: 1.0 / 240.0,
        substeps: 1,
    });
    let mut sim = HeadlessSim::from_app(app);
    assert!((sim.tick_rate_hz() - 240.0).abs() < 1e-3);
    sim.run_for(30.0);
    let report = sim.report("course level, the game's Rapier");
    assert_eq!(report.collisions, 0, "{report:?}");
    assert!(report.cluster.final_centroid[0] > 2.5, "{report:?}");
    // The prelude's ClusterVector: the pair's six variables, xc first.
    let desired: &ClusterVector = &sim.series().clusters[0].rows.last().unwrap().desired;
    assert_eq!(desired.0.len(), 6);
    assert!(desired.xc() > 2.5, "{desired:?}");
}
