//! `clusterspace`: until the headless scene runner lands, this plays the paper's omniwheel
//! experiment (section IV.B) with ideal velocity-controlled point robots, to show the
//! cluster-space math at work: P control in cluster space, the avoidance law with its
//! angular term, and the inverse Jacobian, integrated at 100 Hz with a 2 Hz controller.

use std::process::ExitCode;

use clusterspace::math::{
    AvoidanceParams, ClusterController, ClusterSpacePose, ClusterSpaceVelocity, MathResult,
    ObstaclePoint, ProportionalGains, RateLimits, RobotObstacles, RobotSpacePose,
    cluster_repulsion, forward_kinematics, inverse_kinematics, robot_space_velocity,
};
use nalgebra::Point2;

const INCH_M: f64 = 0.0254;
const SPEED_M_S: f64 = 1.0 * INCH_M;
const HALF_SEPARATION_M: f64 = 0.5 * 14.5 * INCH_M;
const CONTROL_RATE_HZ: f64 = 2.0;
const INTEGRATION_RATE_HZ: f64 = 100.0;
const DURATION_S: f64 = 80.0;
/// Two round obstacles (centre x, centre y, radius), m, with a gap narrower than the
/// separation between them, so the cluster must turn to pass through the centre.
const OBSTACLES: [(f64, f64, f64); 2] = [(1.0, 0.17, 0.05), (1.08, -0.20, 0.05)];

/// Nearest point of each obstacle's surface to `robot`: what a tracker that knows the
/// obstacles' shapes hands the avoidance law.
fn nearest_surface_points(robot: Point2<f64>) -> Vec<ObstaclePoint> {
    OBSTACLES
        .iter()
        .map(|&(x, y, radius)| {
            let centre = Point2::new(x, y);
            let towards_robot = (robot - centre).normalize();
            let p = centre + towards_robot * radius;
            ObstaclePoint::new(p.x, p.y)
        })
        .collect()
}

fn clearance(robot: Point2<f64>) -> f64 {
    OBSTACLES
        .iter()
        .map(|&(x, y, radius)| (robot - Point2::new(x, y)).norm() - radius)
        .fold(f64::INFINITY, f64::min)
}

fn run() -> MathResult<()> {
    let controller = ClusterController {
        // theta_c is only set initially in the paper's run: a weak heading gain lets the
        // angular avoidance term turn the cluster.
        gains: ProportionalGains {
            theta_c: 0.01,
            ..ProportionalGains::uniform(0.3)
        },
        limits: RateLimits::none(),
    };
    let avoidance = AvoidanceParams::paper(5e-3, 2.0, true);
    let start = ClusterSpacePose {
        d: HALF_SEPARATION_M,
        ..Default::default()
    };
    let desired_rate = ClusterSpaceVelocity {
        xc_dot: SPEED_M_S,
        ..Default::default()
    };
    let mut robots: RobotSpacePose = inverse_kinematics(&start)?;
    let ticks_per_control = (INTEGRATION_RATE_HZ / CONTROL_RATE_HZ) as usize;
    let dt = 1.0 / INTEGRATION_RATE_HZ;
    let mut held_command = ClusterSpaceVelocity::default();
    let mut min_clearance = f64::INFINITY;
    let mut max_theta_c_deg: f64 = 0.0;

    println!("clusterspace: paper IV.B omni run, ideal point robots (kinematic demo)");
    println!(
        "separation {:.3} m, +x at {:.4} m/s, K = {} m^2/s, r = {}, angular term on",
        2.0 * HALF_SEPARATION_M,
        SPEED_M_S,
        avoidance.gain,
        avoidance.exponent
    );
    println!(
        "{:>6} {:>8} {:>8} {:>9} {:>10} {:>12}",
        "t_s", "xc_m", "yc_m", "2d_m", "theta_c_deg", "clearance_m"
    );
    let steps = (DURATION_S * INTEGRATION_RATE_HZ) as usize;
    for step in 0..=steps {
        let t = step as f64 * dt;
        let cluster = forward_kinematics(&robots)?;
        let p1 = Point2::new(robots.x1, robots.y1);
        let p2 = Point2::new(robots.x2, robots.y2);
        let step_clearance = clearance(p1).min(clearance(p2));
        min_clearance = min_clearance.min(step_clearance);
        max_theta_c_deg = max_theta_c_deg.max(cluster.theta_c.to_degrees().abs());
        if step % ticks_per_control == 0 {
            let desired = ClusterSpacePose {
                xc: start.xc + SPEED_M_S * t,
                ..start
            };
            let (seen1, seen2) = (nearest_surface_points(p1), nearest_surface_points(p2));
            let repulsion = cluster_repulsion(
                &avoidance,
                Point2::new(cluster.xc, cluster.yc),
                &[
                    RobotObstacles {
                        position: p1,
                        obstacles: &seen1,
                    },
                    RobotObstacles {
                        position: p2,
                        obstacles: &seen2,
                    },
                ],
            )?;
            held_command = controller.command(&desired, &desired_rate, &cluster)?
                + repulsion.to_cluster_velocity();
        }
        if step % (10 * INTEGRATION_RATE_HZ as usize) == 0 {
            println!(
                "{t:>6.1} {:>8.3} {:>8.3} {:>9.4} {:>10.2} {:>12.3}",
                cluster.xc,
                cluster.yc,
                2.0 * cluster.d,
                cluster.theta_c.to_degrees(),
                step_clearance
            );
        }
        let r_dot = robot_space_velocity(&cluster, &held_command)?;
        robots = RobotSpacePose::from_vector(&(robots.to_vector() + r_dot.to_vector() * dt));
    }
    println!("min clearance {min_clearance:.3} m, max |theta_c| {max_theta_c_deg:.1} deg");
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("clusterspace: {error}");
            ExitCode::FAILURE
        }
    }
}
