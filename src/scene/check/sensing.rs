//! The sensing sections: how a cluster measures its robots and sees the obstacles, with
//! the settings of its sonar, GPS and compass; and the world's overhead tracker and the
//! GPS error all receivers share.

use bevy::math::Vec2;

use super::Checker;
use crate::control::{ObstacleScan, ObstacleSensing, PoseEstimator, PoseSensing};
use crate::scene::schema::{GpsBiasSpec, SensingSpec, SonarSpec, VisionSpec};
use crate::scene::{ClusterSensing, FieldPath};
use crate::sensors::{Compass, GpsCommonError, GpsReceiver, OverheadTracker, SonarRing};

fn sonar_ring(spec: &SonarSpec) -> SonarRing {
    let mut ring = SonarRing::amigobot();
    ring.ground_truth = spec.ground_truth;
    ring.crosstalk = spec.crosstalk;
    if let Some(v) = spec.rays_per_beam {
        ring.rays_per_beam = v;
    }
    if let Some(v) = spec.firing_interval_s {
        ring.firing_interval_s = v;
    }
    for t in &mut ring.transducers {
        if let Some(v) = spec.aperture_deg {
            t.aperture_rad = v.to_radians();
        }
        if let Some(v) = spec.min_range_m {
            t.min_range_m = v;
        }
        if let Some(v) = spec.max_range_m {
            t.max_range_m = v;
        }
    }
    let e = &mut ring.effects;
    if let Some(v) = spec.range_sigma_m {
        e.range_sigma_m = v;
    }
    if let Some(v) = spec.range_sigma_per_m {
        e.range_sigma_per_m = v;
    }
    if let Some(v) = spec.dropout_probability {
        e.dropout_probability = v;
    }
    if let Some(v) = spec.outlier_probability {
        e.outlier_probability = v;
    }
    if let Some(v) = spec.max_incidence_deg {
        e.max_incidence_rad = v.to_radians();
    }
    ring
}

/// The overhead tracker of `spec` (at `path`), its footprint defaulting to
/// `default_footprint` ((min x, min y), (max x, max y)), m; checked when `used`.
pub(crate) fn check_tracker(
    c: &mut Checker,
    path: &FieldPath,
    spec: &VisionSpec,
    default_footprint: ((f64, f64), (f64, f64)),
    used: bool,
) -> OverheadTracker {
    let tracker = tracker(spec, default_footprint);
    if used {
        c.model(path, tracker.validate(), "see scenes/README.md, tracker");
    }
    tracker
}

/// The GPS error all receivers share, from `spec` (at `path`); checked when `used`.
pub(crate) fn check_gps_bias(
    c: &mut Checker,
    path: &FieldPath,
    spec: &GpsBiasSpec,
    used: bool,
) -> GpsCommonError {
    let defaults = GpsCommonError::default();
    let bias = GpsCommonError {
        enabled: spec.enabled.unwrap_or(defaults.enabled),
        sigma_m: spec.sigma_m.unwrap_or(defaults.sigma_m),
        correlation_time_s: spec
            .correlation_time_s
            .unwrap_or(defaults.correlation_time_s),
    };
    if used {
        c.model(path, bias.validate(), "see scenes/README.md, gps_bias");
    }
    bias
}

fn tracker(spec: &VisionSpec, default_footprint: ((f64, f64), (f64, f64))) -> OverheadTracker {
    let defaults = OverheadTracker::default();
    let frame_rate_hz = spec.frame_rate_hz.unwrap_or(defaults.frame_rate_hz);
    let latency_s = spec.latency_s.unwrap_or(defaults.latency_s);
    let (min, max) = (
        spec.footprint_min.unwrap_or(default_footprint.0),
        spec.footprint_max.unwrap_or(default_footprint.1),
    );
    OverheadTracker {
        footprint_min_m: Vec2::new(min.0 as f32, min.1 as f32),
        footprint_max_m: Vec2::new(max.0 as f32, max.1 as f32),
        frame_rate_hz,
        latency_s,
        position_sigma_m: spec.position_sigma_m.unwrap_or(defaults.position_sigma_m),
        heading_sigma_rad: spec
            .heading_sigma_deg
            .map_or(defaults.heading_sigma_rad, f64::to_radians),
        dropout_probability: spec
            .dropout_probability
            .unwrap_or(defaults.dropout_probability),
        stale_after_s: latency_s + 2.0 / frame_rate_hz,
        ground_truth: spec.ground_truth,
    }
}

/// Checks a cluster's sensing at `path` and returns it.
pub(crate) fn check_sensing(
    c: &mut Checker,
    path: &FieldPath,
    sensing: &SensingSpec,
) -> ClusterSensing {
    let sensing_path = path;
    let (obstacle_sensing, pose_sensing) = (sensing.obstacles, sensing.robots);
    let sonar = (obstacle_sensing == ObstacleSensing::Sonar).then(|| sonar_ring(&sensing.sonar));
    if let Some(ring) = &sonar {
        c.model(
            &sensing_path.field("sonar"),
            ring.validate(),
            "see scenes/README.md, sensing.sonar",
        );
    }
    let gps_defaults = GpsReceiver::default();
    let gps = GpsReceiver {
        rate_hz: sensing.gps.rate_hz.unwrap_or(gps_defaults.rate_hz),
        sigma_m: sensing.gps.sigma_m.unwrap_or(gps_defaults.sigma_m),
        latency_s: sensing.gps.latency_s.unwrap_or(gps_defaults.latency_s),
        ground_truth: sensing.gps.ground_truth,
    };
    let compass_defaults = Compass::default();
    let compass = Compass {
        rate_hz: sensing.compass.rate_hz.unwrap_or(compass_defaults.rate_hz),
        sigma_rad: sensing
            .compass
            .sigma_deg
            .map_or(compass_defaults.sigma_rad, f64::to_radians),
        latency_s: sensing
            .compass
            .latency_s
            .unwrap_or(compass_defaults.latency_s),
        ground_truth: sensing.compass.ground_truth,
    };
    let gps_compass = (pose_sensing == PoseSensing::GpsCompass).then_some((gps, compass));
    if gps_compass.is_some() {
        c.model(
            &sensing_path.field("gps"),
            gps.validate(),
            "see scenes/README.md, sensing.gps",
        );
        c.model(
            &sensing_path.field("compass"),
            compass.validate(),
            "see scenes/README.md, sensing.compass",
        );
    }
    if let PoseEstimator::Ekf(params) = sensing.estimator {
        let estimator_path = sensing_path.field("estimator");
        if pose_sensing == PoseSensing::GroundTruth {
            c.fail(
                &estimator_path,
                "an Ekf estimator needs measured poses, but robots are GroundTruth",
                "set robots: GpsCompass or Vision, or estimator: Raw",
            );
        }
        c.params(&estimator_path, params.check());
    }
    let odometry_path = sensing_path.field("odometry");
    if sensing.odometry.counts_per_rev == Some(0) {
        c.fail(
            &odometry_path.field("counts_per_rev"),
            "encoder counts per revolution is 0",
            "use a whole number of at least 1",
        );
    }
    if let Some(rate_hz) = sensing.odometry.rate_hz {
        c.positive(&odometry_path.field("rate_hz"), rate_hz, false);
    }
    ClusterSensing {
        robots: pose_sensing,
        obstacles: obstacle_sensing,
        sonar,
        sonar_schedule: sensing.sonar.schedule,
        gps_compass,
        estimator: sensing.estimator,
        odometry: sensing.odometry.clone(),
        scan: check_scan(c, sensing_path, sensing),
    }
}

/// The on-board reach of `sensing` (at `path`), checked: refused with sonar, which has
/// its own.
fn check_scan(c: &mut Checker, path: &FieldPath, sensing: &SensingSpec) -> Option<ObstacleScan> {
    let scan = sensing.scan?;
    let at = path.field("scan");
    if sensing.obstacles == ObstacleSensing::Sonar {
        c.fail(
            &at,
            "a scan is the reach of GroundTruth or Vision obstacle sensing; sonar has its own",
            "leave scan out: sonar sees along its cones to sensing.sonar.max_range_m",
        );
    }
    c.params(&at, scan.check());
    Some(scan)
}
