//! The crowd the benchmarks share: two-robot clusters in two groups crossing a room
//! towards each other (omnibots, the avoidance law with a 1 m detection radius), sensing
//! as asked.

use clusterspace::control::AvoidanceLaw;
use clusterspace::math::ClusterSpacePose;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::{ClusterBlueprint, ControllerSpec, MissionSpec, SensingSpec};

/// `clusters` pairs (half from the west moving east, half from the east moving west) in
/// lanes 1.5 m apart, 2 m between ranks, the two groups 4 m apart at the start, each
/// cluster sensing with `sensing`; 1 s simulated before it is handed back.
pub fn crowd(clusters: usize, sensing: &SensingSpec) -> HeadlessSim {
    let mut sim = HeadlessSim::new(240.0);
    let per_side = clusters / 2;
    let lanes = (per_side as f64).sqrt().ceil() as usize;
    for k in 0..clusters {
        let (side, i) = (k % 2, k / 2);
        let (lane, rank) = (i % lanes, i / lanes);
        let direction = if side == 0 { 1.0 } else { -1.0 };
        let x = -direction * (2.0 + 2.0 * rank as f64);
        // The groups' lanes are offset by half a lane, so that they meet staggered.
        let y = 1.5 * lane as f64 + 0.75 * side as f64;
        let blueprint = ClusterBlueprint {
            mission: MissionSpec::Velocity {
                centroid_velocity_m_s: (0.1 * direction, 0.0),
                d_m: Some(0.25),
                theta_c_deg: 0.0,
                phi1_deg: 0.0,
                phi2_deg: 0.0,
                scale: None,
                phi_deg: None,
            },
            avoidance: Some(AvoidanceLaw::normalised_r2(0.03, 1.0)),
            // The pair gains of a scene file (0.5/s on every variable), which the figures in
            // BENCHMARKS.md were measured with.
            controller: ControllerSpec::default(),
            sensing: sensing.clone(),
            ..ClusterBlueprint::pair(
                &format!("pair{k}"),
                "omnibot",
                ClusterSpacePose {
                    xc: x,
                    yc: y,
                    d: 0.25,
                    ..Default::default()
                },
            )
        };
        sim.spawn_cluster(&blueprint)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    sim.run_for(1.0);
    sim
}
