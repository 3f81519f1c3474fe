//! Tests for the overhead vision tracker, GPS and compass: noise statistics over 10,000
//! samples, the camera footprint, latency (of all three), stale marking, the shared GPS
//! bias, and seeded, independent noise.
#![cfg(feature = "sim")]

mod common;

use bevy::prelude::*;
use clusterspace::chassis::amigobot;
use clusterspace::sensors::{
    Compass, CompassReading, GpsCommonError, GpsFix, GpsReceiver, OverheadTracker, SensorSeed,
    VisionFix, VisionTarget,
};
use clusterspace::sim::DEFAULT_PHYSICS_RATE_HZ;
use common::*;

const SAMPLES: usize = 10_000;

fn mean_and_sigma(samples: &[f64]) -> (f64, f64) {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Checks that `errors` have standard deviation within 5 % of `sigma` and a mean within
/// four standard errors of zero.
fn assert_gaussian(errors: &[f64], sigma: f64, what: &str) {
    assert!(
        errors.len() >= SAMPLES,
        "{what}: only {} samples",
        errors.len()
    );
    let (mean, measured) = mean_and_sigma(errors);
    assert!(
        (measured / sigma - 1.0).abs() < 0.05,
        "{what}: measured sigma {measured} vs configured {sigma}"
    );
    let bound = 4.0 * sigma / (errors.len() as f64).sqrt();
    assert!(
        mean.abs() < bound,
        "{what}: mean error {mean} (bound {bound})"
    );
}

/// A tracker sampling every tick, no dropouts, no latency, over a 10 m workspace.
fn fast_tracker() -> OverheadTracker {
    OverheadTracker {
        footprint_min_m: Vec2::splat(-5.0),
        footprint_max_m: Vec2::splat(5.0),
        frame_rate_hz: DEFAULT_PHYSICS_RATE_HZ,
        latency_s: 0.0,
        dropout_probability: 0.0,
        ..Default::default()
    }
}

/// Collects a new sample from `read` on every tick it changes, until `count` samples.
fn collect<T: Copy + PartialEq>(
    app: &mut App,
    count: usize,
    mut read: impl FnMut(&App) -> Option<(f64, T)>,
) -> Vec<T> {
    let mut out = Vec::with_capacity(count);
    let mut last = None;
    while out.len() < count {
        step(app, 1);
        if let Some((time, value)) = read(app)
            && Some(time) != last
        {
            last = Some(time);
            out.push(value);
        }
    }
    out
}

#[test]
fn vision_noise_matches_its_configured_sigma_over_10000_frames() {
    let mut app = sensor_app();
    let tracker = fast_tracker();
    let (sigma_xy, sigma_heading) = (tracker.position_sigma_m, tracker.heading_sigma_rad);
    app.insert_resource(tracker);
    let robot = spawn_robot(&mut app, amigobot(), 1.0, -2.0, 0.5);
    app.world_mut()
        .entity_mut(robot)
        .insert(VisionTarget::Robot);
    let samples = collect(&mut app, SAMPLES, |app| {
        let m = app.world().get::<VisionFix>(robot)?.latest?;
        Some((m.captured_at_s, m))
    });
    let ex: Vec<f64> = samples
        .iter()
        .map(|m| f64::from(m.position_m.x) - 1.0)
        .collect();
    let ey: Vec<f64> = samples
        .iter()
        .map(|m| f64::from(m.position_m.y) + 2.0)
        .collect();
    let eh: Vec<f64> = samples
        .iter()
        .map(|m| m.heading_rad.unwrap() - 0.5)
        .collect();
    // Positions are f32 in Bevy: allow for their rounding (6e-8 m at 1 m) in the check.
    assert_gaussian(&ex, sigma_xy, "vision x");
    assert_gaussian(&ey, sigma_xy, "vision y");
    assert_gaussian(&eh, sigma_heading, "vision heading");
}

#[test]
fn gps_and_compass_noise_match_their_configured_sigma_over_10000_samples() {
    let mut app = sensor_app();
    app.insert_resource(GpsCommonError {
        enabled: false,
        ..Default::default()
    });
    let gps = GpsReceiver {
        rate_hz: DEFAULT_PHYSICS_RATE_HZ,
        ..Default::default()
    };
    let compass = Compass {
        rate_hz: DEFAULT_PHYSICS_RATE_HZ,
        ..Default::default()
    };
    let robot = spawn_robot(&mut app, amigobot(), 3.0, 4.0, -1.0);
    app.world_mut().entity_mut(robot).insert((gps, compass));
    let mut compass_errors = Vec::new();
    let fixes = collect(&mut app, SAMPLES, |app| {
        if let Some(c) = app.world().get::<CompassReading>(robot).unwrap().latest {
            compass_errors.push(clusterspace::math::angle_difference(c.heading_rad, -1.0));
        }
        let fix = app.world().get::<GpsFix>(robot)?.latest?;
        Some((fix.time_s, fix.position_m))
    });
    let ex: Vec<f64> = fixes.iter().map(|p| f64::from(p.x) - 3.0).collect();
    let ey: Vec<f64> = fixes.iter().map(|p| f64::from(p.y) - 4.0).collect();
    assert_gaussian(&ex, gps.sigma_m, "GPS x");
    assert_gaussian(&ey, gps.sigma_m, "GPS y");
    assert_gaussian(&compass_errors, compass.sigma_rad, "compass");
}

#[test]
fn the_shared_gps_bias_cancels_in_the_difference_of_two_receivers() {
    let mut app = sensor_app();
    let gps = GpsReceiver {
        rate_hz: DEFAULT_PHYSICS_RATE_HZ,
        ..Default::default()
    };
    let a = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0);
    let b = spawn_robot(&mut app, amigobot(), 12.0, 0.0, 0.0);
    app.world_mut().entity_mut(a).insert((Name::new("a"), gps));
    app.world_mut().entity_mut(b).insert((Name::new("b"), gps));
    let pairs = collect(&mut app, SAMPLES, |app| {
        let fa = app.world().get::<GpsFix>(a)?.latest?;
        let fb = app.world().get::<GpsFix>(b)?.latest?;
        Some((fa.time_s, (fa.position_m, fb.position_m)))
    });
    let separation_error: Vec<f64> = pairs
        .iter()
        .map(|(pa, pb)| f64::from(pb.x - pa.x) - 12.0)
        .collect();
    assert_gaussian(
        &separation_error,
        std::f64::consts::SQRT_2 * gps.sigma_m,
        "difference of two receivers",
    );
    // Each receiver's own error includes the bias, which drifts slowly and so is nearly
    // constant over these 42 s: the absolute error is dominated by it.
    let bias = app
        .world()
        .resource::<clusterspace::sensors::GpsCommonBias>()
        .value_m;
    assert!(bias.length() > 0.0, "the shared bias is on by default");
}

#[test]
fn a_target_outside_the_footprint_gets_no_measurement_and_is_stale() {
    let mut app = sensor_app();
    app.insert_resource(fast_tracker());
    let inside = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0);
    let outside = spawn_robot(&mut app, amigobot(), 7.0, 0.0, 0.0);
    let pole = app
        .world_mut()
        .spawn((VisionTarget::Obstacle, Transform::from_xyz(-2.0, 1.0, 0.0)))
        .id();
    for robot in [inside, outside] {
        app.world_mut()
            .entity_mut(robot)
            .insert(VisionTarget::Robot);
    }
    step(&mut app, ticks(1.0));
    let fix = |e| *app.world().get::<VisionFix>(e).unwrap();
    assert!(
        fix(outside).latest.is_none() && fix(outside).stale,
        "{:?}",
        fix(outside)
    );
    assert!(fix(inside).latest.is_some() && !fix(inside).stale);
    let obstacle = fix(pole).latest.unwrap();
    assert!(obstacle.heading_rad.is_none(), "obstacles have no heading");
    assert!((obstacle.position_m - Vec2::new(-2.0, 1.0)).length() < 0.05);
}

#[test]
fn latency_delays_measurements_and_old_ones_are_marked_stale() {
    let mut app = sensor_app();
    let tracker = OverheadTracker {
        frame_rate_hz: 20.0,
        latency_s: 0.25,
        position_sigma_m: 0.0,
        heading_sigma_rad: 0.0,
        ..fast_tracker()
    };
    let stale_after_s = tracker.stale_after_s;
    app.insert_resource(tracker);
    let robot = spawn_robot(&mut app, amigobot(), -4.0, 0.0, 0.0);
    app.world_mut()
        .entity_mut(robot)
        .insert(VisionTarget::Robot);
    command(&mut app, robot, 0.8, 0.0, 0.0);
    let mut true_x: Vec<(f64, f64)> = Vec::new();
    let mut checked = 0;
    for _ in 0..ticks(12.0) {
        // The state the next tick's sensors see is at the fixed clock's current reading.
        let now = app.world().resource::<Time<Fixed>>().elapsed_secs_f64();
        true_x.push((now, pose(&app, robot).0));
        step(&mut app, 1);
        let fix = *app.world().get::<VisionFix>(robot).unwrap();
        if now < 0.25 - 1e-9 {
            assert!(
                fix.latest.is_none(),
                "a measurement arrived before the latency, at {now}"
            );
            continue;
        }
        let Some(m) = fix.latest else { continue };
        assert!((m.delivered_at_s - m.captured_at_s - 0.25).abs() < 1e-9);
        assert!(
            m.delivered_at_s <= now + 1e-9,
            "delivered in the future: {} at {now}",
            m.delivered_at_s
        );
        // The measured position is where the robot was at capture, not now.
        let at_capture = true_x
            .iter()
            .find(|(t, _)| (t - m.captured_at_s).abs() < 1e-9)
            .expect("capture time is a tick")
            .1;
        if f64::from(m.position_m.x) < 5.0 - 0.5 {
            assert!((f64::from(m.position_m.x) - at_capture).abs() < 1e-5);
            checked += 1;
        }
        if fix.stale {
            assert!(now - m.captured_at_s > stale_after_s - 1e-9);
        }
    }
    assert!(
        checked > 100,
        "too few delayed measurements checked: {checked}"
    );
    // By now the robot has left the footprint (x > 5 m): its last fix is stale.
    assert!(pose(&app, robot).0 > 5.0);
    assert!(app.world().get::<VisionFix>(robot).unwrap().stale);
}

#[test]
fn gps_fixes_and_compass_readings_arrive_after_their_latency() {
    let mut app = sensor_app();
    app.insert_resource(GpsCommonError {
        enabled: false,
        ..Default::default()
    });
    let gps = GpsReceiver {
        rate_hz: 4.0,
        sigma_m: 0.0,
        ..Default::default()
    };
    let compass = Compass {
        sigma_rad: 0.0,
        ..Default::default()
    };
    assert!(
        (gps.latency_s - 0.325).abs() < 1e-12 && compass.latency_s == 0.1,
        "the receivers' defaults: {} s, {} s",
        gps.latency_s,
        compass.latency_s
    );
    let robot = spawn_robot(&mut app, amigobot(), 0.0, 0.0, 0.0);
    app.world_mut().entity_mut(robot).insert((gps, compass));
    // Driving and turning, so that a stale reading differs from the truth.
    command(&mut app, robot, 0.5, 0.0, 0.4);
    let mut truth: Vec<(f64, (f64, f64, f64))> = Vec::new();
    let (mut gps_checked, mut compass_checked) = (0, 0);
    for _ in 0..ticks(6.0) {
        let now = app.world().resource::<Time<Fixed>>().elapsed_secs_f64();
        truth.push((now, pose(&app, robot)));
        step(&mut app, 1);
        let at = |t: f64| {
            truth
                .iter()
                .find(|(at, _)| (at - t).abs() < 1e-9)
                .expect("measurement times are ticks")
                .1
        };
        if let Some(fix) = app.world().get::<GpsFix>(robot).unwrap().latest {
            let age = now - fix.time_s;
            assert!(
                age >= gps.latency_s - 1e-9 && age < gps.latency_s + 1.0 / gps.rate_hz + 1e-9,
                "a GPS fix {age} s old at {now}"
            );
            let (x, y, _) = at(fix.time_s);
            assert!((f64::from(fix.position_m.x) - x).abs() < 1e-5);
            assert!((f64::from(fix.position_m.y) - y).abs() < 1e-5);
            gps_checked += 1;
        } else {
            assert!(now < gps.latency_s, "no GPS fix yet at {now}");
        }
        if let Some(reading) = app.world().get::<CompassReading>(robot).unwrap().latest {
            let age = now - reading.time_s;
            assert!(
                age >= compass.latency_s - 1e-9,
                "a reading {age} s old at {now}"
            );
            let (_, _, heading) = at(reading.time_s);
            assert!(
                clusterspace::math::angle_difference(reading.heading_rad, heading).abs() < 1e-6
            );
            compass_checked += 1;
        } else {
            assert!(
                now < compass.latency_s + 1e-9,
                "no compass reading yet at {now}"
            );
        }
    }
    assert!(gps_checked > 1000 && compass_checked > 1000);
}

/// GPS fixes of a named robot under `seed`, with the tracker's noise set to `vision_sigma_m`.
fn gps_fixes(seed: u64, vision_sigma_m: f64) -> Vec<Vec2> {
    let mut app = sensor_app();
    app.insert_resource(SensorSeed(seed));
    app.insert_resource(OverheadTracker {
        position_sigma_m: vision_sigma_m,
        ..fast_tracker()
    });
    let robot = spawn_robot(&mut app, amigobot(), 1.0, 1.0, 0.0);
    app.world_mut().entity_mut(robot).insert((
        Name::new("robot1"),
        VisionTarget::Robot,
        GpsReceiver {
            rate_hz: 10.0,
            ..Default::default()
        },
    ));
    collect(&mut app, 50, |app| {
        let fix = app.world().get::<GpsFix>(robot)?.latest?;
        Some((fix.time_s, fix.position_m))
    })
}

#[test]
fn same_seed_same_fixes_and_vision_settings_do_not_change_gps_noise() {
    let reference = gps_fixes(5, 0.01);
    assert_eq!(reference, gps_fixes(5, 0.01));
    assert_eq!(
        reference,
        gps_fixes(5, 0.2),
        "vision settings changed the GPS noise"
    );
    assert_ne!(reference, gps_fixes(6, 0.01));
}

#[test]
fn ground_truth_switches_give_exact_values_every_tick() {
    let mut app = sensor_app();
    app.insert_resource(OverheadTracker {
        ground_truth: true,
        ..Default::default()
    });
    let robot = spawn_robot(&mut app, amigobot(), 2.0, 2.0, 0.25);
    app.world_mut().entity_mut(robot).insert((
        VisionTarget::Robot,
        GpsReceiver {
            ground_truth: true,
            ..Default::default()
        },
        Compass {
            ground_truth: true,
            ..Default::default()
        },
    ));
    command(&mut app, robot, 0.5, 0.0, 0.5);
    for _ in 0..ticks(2.0) {
        let (x, y, h) = pose(&app, robot);
        step(&mut app, 1);
        let gps = app.world().get::<GpsFix>(robot).unwrap().latest.unwrap();
        let compass = app
            .world()
            .get::<CompassReading>(robot)
            .unwrap()
            .latest
            .unwrap();
        let vision = app.world().get::<VisionFix>(robot).unwrap().latest.unwrap();
        for p in [gps.position_m, vision.position_m] {
            assert!((f64::from(p.x) - x).abs() < 1e-6 && (f64::from(p.y) - y).abs() < 1e-6);
        }
        assert!((compass.heading_rad - h).abs() < 1e-9);
        assert!((vision.heading_rad.unwrap() - h).abs() < 1e-9);
    }
}
