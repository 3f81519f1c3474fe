//! Meshes, gizmos and the camera of the viewer.

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use nalgebra::Point2;

use super::layout::{PANEL_WIDTH_PX, pointer_on_ui};
use super::{OBSTACLE_COLOR, Overlays, Playback, ROBOT_1_COLOR, ROBOT_2_COLOR, ViewedScene};
use clusterspace::chassis::{Chassis, WheelStates};
use clusterspace::control::{Cluster, ClusterAvoidance, ClusterMap, ClusterPlan};
use clusterspace::math::Shape;
use clusterspace::metrics::RunSeries;
use clusterspace::scene::{SceneEntities, WorldSpec};
use clusterspace::sensors::{SonarDebugRays, SonarReadings, VisionFix};
use clusterspace::shapes::Footprint;
use clusterspace::sim::heading_rad;

/// Avoidance and command vectors are drawn as where they would carry a robot in this
/// long, s.
const VECTOR_LOOKAHEAD_S: f32 = 20.0;
/// Wheel force arrows, m per N.
const FORCE_SCALE_M_PER_N: f32 = 0.03;

const GRID: Color = Color::srgba(1.0, 1.0, 1.0, 0.07);
const FRAME: Color = Color::srgb(0.85, 0.85, 0.85);
const AVOID: Color = Color::srgb(0.95, 0.35, 0.85);
const PLAN: Color = Color::srgb(0.25, 0.8, 0.4);
const MAP_OCCUPIED: Color = Color::srgba(1.0, 0.6, 0.2, 0.7);
const SONAR_ECHO: Color = Color::srgba(0.40, 0.95, 0.55, 0.8);
const SONAR_MISS: Color = Color::srgba(0.6, 0.6, 0.6, 0.15);
const VISION: Color = Color::srgb(1.0, 1.0, 1.0);

fn robot_color(index: usize) -> Color {
    match index {
        0 => ROBOT_1_COLOR,
        1 => ROBOT_2_COLOR,
        // Robots 3 and on of a triangle or a formation.
        _ => Color::srgb(0.35, 0.75, 0.35),
    }
}

/// The camera's scale (m per logical pixel) and position that fit `world` into the part
/// of a `width_px` x `height_px` window beside the panel, with an 8 % margin.
fn fit(world: &WorldSpec, width_px: f32, height_px: f32) -> (f32, Vec2) {
    let size = Vec2::new(
        (world.max.0 - world.min.0) as f32,
        (world.max.1 - world.min.1) as f32,
    );
    let centre = Vec2::new(
        (world.max.0 + world.min.0) as f32,
        (world.max.1 + world.min.1) as f32,
    ) / 2.0;
    let free_px = (width_px - PANEL_WIDTH_PX).max(200.0);
    let scale = (size.x / free_px).max(size.y / height_px) * 1.08;
    // Shift the view so that the world sits in the part of the window the panel leaves.
    (scale, centre + Vec2::new(PANEL_WIDTH_PX * 0.5 * scale, 0.0))
}

fn window_size(window: &Query<&Window, With<PrimaryWindow>>) -> (f32, f32) {
    window
        .iter()
        .next()
        .map_or((1280.0, 800.0), |w| (w.width(), w.height()))
}

/// The world the camera was last fitted to.
#[derive(Resource, Debug, Clone, PartialEq)]
pub struct FittedWorld(WorldSpec);

/// The camera, fitted to the world beside the panel.
pub fn setup_view(
    mut commands: Commands,
    scene: Res<ViewedScene>,
    window: Query<&Window, With<PrimaryWindow>>,
) {
    let (width_px, height_px) = window_size(&window);
    let world = &scene.0.file.world;
    let (scale, at) = fit(world, width_px, height_px);
    commands.insert_resource(FittedWorld(world.clone()));
    commands.spawn((
        Camera2d,
        Projection::Orthographic(OrthographicProjection {
            scale,
            ..OrthographicProjection::default_2d()
        }),
        Transform::from_translation(at.extend(100.0)),
    ));
}

/// Fits the camera again when the viewed scene's world changes (another scene opened or
/// reloaded, or the world edited).
pub fn refit_view(
    scene: Res<ViewedScene>,
    mut fitted: ResMut<FittedWorld>,
    window: Query<&Window, With<PrimaryWindow>>,
    mut camera: Query<(&mut Transform, &mut Projection), With<Camera2d>>,
) {
    let world = &scene.0.file.world;
    if fitted.0 == *world {
        return;
    }
    let Ok((mut transform, mut projection)) = camera.single_mut() else {
        return;
    };
    let (width_px, height_px) = window_size(&window);
    let (scale, at) = fit(world, width_px, height_px);
    if let Projection::Orthographic(ortho) = &mut *projection {
        ortho.scale = scale;
    }
    transform.translation = at.extend(transform.translation.z);
    fitted.0 = world.clone();
}

/// Filled meshes for the floor, the obstacles and the robots' bodies.
pub fn add_meshes(world: &mut World) {
    let Some(entities) = world.get_resource::<SceneEntities>().cloned() else {
        return;
    };
    let scene = world.resource::<ViewedScene>().0.clone();
    let w = &scene.file.world;
    let floor_size = Vec2::new((w.max.0 - w.min.0) as f32, (w.max.1 - w.min.1) as f32);
    let floor_centre = Vec2::new((w.max.0 + w.min.0) as f32, (w.max.1 + w.min.1) as f32) / 2.0;
    let floor_mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Rectangle::from_size(floor_size));
    let floor_material = world
        .resource_mut::<Assets<ColorMaterial>>()
        .add(super::FLOOR_COLOR);
    world.spawn((
        Mesh2d(floor_mesh),
        MeshMaterial2d(floor_material),
        Transform::from_translation(floor_centre.extend(-10.0)),
        FloorMarker,
    ));
    let obstacle_material = world
        .resource_mut::<Assets<ColorMaterial>>()
        .add(OBSTACLE_COLOR);
    for (entity, obstacle) in entities.obstacles.iter().zip(&scene.obstacles) {
        let Some(mesh) = obstacle_mesh(&obstacle.outline.shape) else {
            continue;
        };
        let handle = world.resource_mut::<Assets<Mesh>>().add(mesh);
        world
            .entity_mut(*entity)
            .insert((Mesh2d(handle), MeshMaterial2d(obstacle_material.clone())));
    }
    let cluster_robots: Vec<Vec<Entity>> = entities
        .clusters
        .iter()
        .filter_map(|c| world.get::<Cluster>(*c).map(|c| c.robots.clone()))
        .collect();
    for (entity, robot) in entities.robots.iter().zip(&scene.robots) {
        let mesh = footprint_mesh(&robot.model.footprint);
        // Robot 1 of every cluster blue, robot 2 (and parked robots) red, the rest green.
        let index = cluster_robots
            .iter()
            .find_map(|robots| robots.iter().position(|r| r == entity))
            .unwrap_or(1);
        let handle = world.resource_mut::<Assets<Mesh>>().add(mesh);
        let material = world
            .resource_mut::<Assets<ColorMaterial>>()
            .add(robot_color(index));
        world
            .entity_mut(*entity)
            .insert((Mesh2d(handle), MeshMaterial2d(material)));
    }
}

/// Marks the floor mesh.
#[derive(Component)]
pub struct FloorMarker;

/// Pans (right or middle drag), zooms (scroll) and follows the cluster (`Playback::follow`).
pub fn camera_controls(
    (buttons, motion, scroll): (
        Res<ButtonInput<MouseButton>>,
        Res<AccumulatedMouseMotion>,
        Res<AccumulatedMouseScroll>,
    ),
    playback: Res<Playback>,
    clusters: Query<&Cluster>,
    bodies: Query<&Transform, (With<Chassis>, Without<Camera2d>)>,
    mut camera: Query<(&mut Transform, &mut Projection), With<Camera2d>>,
    window: Query<&Window, With<PrimaryWindow>>,
    mut egui: bevy_egui::EguiContexts,
) {
    let Ok((mut transform, mut projection)) = camera.single_mut() else {
        return;
    };
    let Projection::Orthographic(ortho) = &mut *projection else {
        return;
    };
    let pointer_on_panel = window.single().is_ok_and(|w| pointer_on_ui(w, &mut egui));
    if !pointer_on_panel {
        if scroll.delta.y != 0.0 {
            ortho.scale *= 1.1f32.powf(-scroll.delta.y.clamp(-5.0, 5.0));
        }
        if buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle) {
            transform.translation.x -= motion.delta.x * ortho.scale;
            transform.translation.y += motion.delta.y * ortho.scale;
        }
    }
    if playback.follow
        && let Some(cluster) = clusters.iter().next()
        && let Some(centroid) = centroid_of(&cluster.robots, &bodies)
    {
        let target = centroid + Vec2::new(PANEL_WIDTH_PX * 0.5 * ortho.scale, 0.0);
        transform.translation = target.extend(transform.translation.z);
    }
}

/// The grid, scale bar, world bounds, robot headings and paths.
pub fn draw_world(
    mut gizmos: Gizmos,
    overlays: Res<Overlays>,
    scene: Res<ViewedScene>,
    series: Res<RunSeries>,
    robots: Query<(&Transform, &Chassis)>,
    camera: Query<(&Transform, &Projection), With<Camera2d>>,
) {
    let w = &scene.0.file.world;
    let (min, max) = (
        Vec2::new(w.min.0 as f32, w.min.1 as f32),
        Vec2::new(w.max.0 as f32, w.max.1 as f32),
    );
    gizmos.rect_2d(
        Isometry2d::from_translation((min + max) / 2.0),
        max - min,
        FRAME.with_alpha(0.5),
    );
    let scale = camera
        .iter()
        .next()
        .and_then(|(_, p)| match p {
            Projection::Orthographic(o) => Some(o.scale),
            _ => None,
        })
        .unwrap_or(0.01);
    if overlays.grid {
        // A grid of 1, 2 or 5 x 10^k m with about 60 px between lines.
        let target = 60.0 * scale;
        let magnitude = 10f32.powf(target.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|k| k * magnitude)
            .find(|s| *s >= target)
            .unwrap_or(magnitude * 10.0);
        let mut x = (min.x / step).ceil() * step;
        while x <= max.x {
            gizmos.line_2d(Vec2::new(x, min.y), Vec2::new(x, max.y), GRID);
            x += step;
        }
        let mut y = (min.y / step).ceil() * step;
        while y <= max.y {
            gizmos.line_2d(Vec2::new(min.x, y), Vec2::new(max.x, y), GRID);
            y += step;
        }
        // Scale bar: one grid step, under the world's lower-left corner.
        let bar_y = min.y - 20.0 * scale;
        gizmos.line_2d(
            Vec2::new(min.x, bar_y),
            Vec2::new(min.x + step, bar_y),
            FRAME,
        );
        for x in [min.x, min.x + step] {
            gizmos.line_2d(
                Vec2::new(x, bar_y - 5.0 * scale),
                Vec2::new(x, bar_y + 5.0 * scale),
                FRAME,
            );
        }
    }
    for (transform, chassis) in &robots {
        let heading = heading_rad(transform) as f32;
        let p = transform.translation.truncate();
        let reach = chassis.0.bounding_radius_m() as f32;
        gizmos.arrow_2d(p, p + Vec2::from_angle(heading) * reach * 1.3, Color::WHITE);
    }
    for rows in series.clusters.iter().map(|c| &c.rows) {
        if !overlays.paths || rows.len() < 2 {
            continue;
        }
        for i in 0..rows[0].true_robots.len() {
            let path = rows.iter().filter_map(|r| {
                let p = r.true_robots.get(i)?.position_m;
                Some(Vec2::new(p.x as f32, p.y as f32))
            });
            gizmos.linestrip_2d(path, robot_color(i).with_alpha(0.6));
        }
    }
}

/// The centroid of `robots`' bodies, when every one is found.
fn centroid_of(
    robots: &[Entity],
    bodies: &Query<&Transform, (With<Chassis>, Without<Camera2d>)>,
) -> Option<Vec2> {
    let points: Vec<Vec2> = robots
        .iter()
        .map(|r| bodies.get(*r).ok().map(|t| t.translation.truncate()))
        .collect::<Option<_>>()?;
    Some(points.iter().sum::<Vec2>() / points.len().max(1) as f32)
}

/// The cluster frame (centroid, the outline through its robots, theta_c from the
/// centroid toward robot 1) and the avoidance vectors, for clusters of any kind.
pub fn draw_cluster(
    mut gizmos: Gizmos,
    overlays: Res<Overlays>,
    clusters: Query<(&Cluster, &ClusterAvoidance)>,
    bodies: Query<&Transform, With<Chassis>>,
) {
    for (cluster, avoidance) in &clusters {
        let Some(points) = cluster
            .robots
            .iter()
            .map(|r| bodies.get(*r).ok().map(|t| t.translation.truncate()))
            .collect::<Option<Vec<Vec2>>>()
        else {
            continue;
        };
        let centroid = points.iter().sum::<Vec2>() / points.len().max(1) as f32;
        let arm = points
            .iter()
            .map(|p| p.distance(centroid))
            .fold(0.0, f32::max);
        if overlays.cluster_frame {
            // The separation line of a pair; the closed outline of three robots and more.
            let mut outline = points.clone();
            if outline.len() > 2 {
                outline.push(outline[0]);
            }
            gizmos.linestrip_2d(outline, FRAME.with_alpha(0.7));
            gizmos.circle_2d(
                Isometry2d::from_translation(centroid),
                0.04 * arm.max(0.25),
                FRAME,
            );
            // theta_c points from the centroid toward robot 1 (from +y, clockwise).
            let dir = (points[0] - centroid).normalize_or_zero();
            gizmos.arrow_2d(centroid, centroid + dir * arm * 0.5, FRAME);
        }
        if overlays.avoidance
            && let Some(avoid) = &avoidance.repulsion
        {
            for (p, v) in points.iter().copied().zip(&avoid.robot_repulsion_m_s) {
                let v = Vec2::new(v.x as f32, v.y as f32);
                if v.length() > 1e-6 {
                    gizmos.arrow_2d(p, p + v * VECTOR_LOOKAHEAD_S, AVOID);
                }
            }
            let t = Vec2::new(
                avoid.translation_m_s.x as f32,
                avoid.translation_m_s.y as f32,
            );
            if t.length() > 1e-6 {
                gizmos.arrow_2d(
                    centroid,
                    centroid + t * VECTOR_LOOKAHEAD_S,
                    AVOID.with_alpha(0.6),
                );
            }
        }
    }
}

/// A `Goal` mission's planned path: the centroid's line through its poses and each robot's
/// place at each pose (with the cluster frame overlay).
pub fn draw_plans(
    mut gizmos: Gizmos,
    overlays: Res<Overlays>,
    clusters: Query<(&Cluster, &ClusterPlan)>,
) {
    if !overlays.cluster_frame {
        return;
    }
    for (cluster, plan) in &clusters {
        let Some(path) = &plan.path else {
            continue;
        };
        let v = |x: f64, y: f64| Vec2::new(x as f32, y as f32);
        gizmos.linestrip_2d(path.poses.iter().map(|p| v(p.xc(), p.yc())), PLAN);
        for pose in &path.poses {
            let Ok(robots) = cluster.kind.inverse_kinematics(pose) else {
                continue;
            };
            for r in robots {
                gizmos.circle_2d(
                    Isometry2d::from_translation(v(r.position_m.x, r.position_m.y)),
                    0.03,
                    PLAN.with_alpha(0.6),
                );
            }
        }
    }
}

/// Each `Goal` mission's map: a square on every occupied cell.
pub fn draw_maps(
    mut gizmos: Gizmos,
    overlays: Res<Overlays>,
    time: Res<Time<Fixed>>,
    maps: Query<&ClusterMap>,
) {
    if !overlays.maps {
        return;
    }
    let now_s = time.elapsed_secs_f64();
    for grid in maps.iter().filter_map(|m| m.grid.as_ref()) {
        let side = grid.params().cell_m as f32 * 0.9;
        for cell in grid.occupied_cells(now_s) {
            let c = grid.cell_centre_m(cell);
            gizmos.rect_2d(
                Isometry2d::from_translation(Vec2::new(c.x as f32, c.y as f32)),
                Vec2::splat(side),
                MAP_OCCUPIED,
            );
        }
    }
}

/// Sonar rays and echoes, and the tracker's measurements.
pub fn draw_sensors(
    mut gizmos: Gizmos,
    overlays: Res<Overlays>,
    sonars: Query<(&SonarDebugRays, &SonarReadings)>,
    tracked: Query<&VisionFix>,
) {
    if overlays.sonar {
        for (rays, readings) in &sonars {
            for ray in &rays.0 {
                gizmos.line_2d(
                    ray.origin_m,
                    ray.end_m,
                    if ray.echoed { SONAR_ECHO } else { SONAR_MISS },
                );
            }
            for echo in readings
                .latest
                .iter()
                .flatten()
                .filter_map(|r| r.echo_world_m)
            {
                gizmos.circle_2d(Isometry2d::from_translation(echo), 0.05, SONAR_ECHO);
            }
        }
    }
    if overlays.vision {
        for fix in &tracked {
            if let Some(m) = fix.latest {
                let color = if fix.stale {
                    VISION.with_alpha(0.3)
                } else {
                    VISION
                };
                let s = 0.03;
                gizmos.line_2d(
                    m.position_m - Vec2::splat(s),
                    m.position_m + Vec2::splat(s),
                    color,
                );
                gizmos.line_2d(
                    m.position_m + Vec2::new(-s, s),
                    m.position_m + Vec2::new(s, -s),
                    color,
                );
            }
        }
    }
}

/// Each wheel's ground force, on demand.
pub fn draw_wheels(
    mut gizmos: Gizmos,
    overlays: Res<Overlays>,
    robots: Query<(&Transform, &Chassis, &WheelStates)>,
) {
    if !overlays.wheel_forces {
        return;
    }
    for (transform, chassis, wheels) in &robots {
        let rotation = Rot2::radians(heading_rad(transform) as f32);
        let origin = transform.translation.truncate();
        for (wheel, contact) in chassis.0.wheels.iter().zip(&wheels.ground.wheels) {
            let at =
                origin + rotation * Vec2::new(wheel.position_m.x as f32, wheel.position_m.y as f32);
            let e = Vec2::new(
                wheel.rolling_direction.x as f32,
                wheel.rolling_direction.y as f32,
            );
            let n = e.perp();
            let force =
                rotation * (e * contact.longitudinal_n as f32 + n * contact.lateral_n as f32);
            gizmos.circle_2d(Isometry2d::from_translation(at), 0.015, Color::WHITE);
            if force.length() > 1e-4 {
                gizmos.arrow_2d(
                    at,
                    at + force * FORCE_SCALE_M_PER_N,
                    Color::srgb(0.3, 0.9, 1.0),
                );
            }
        }
    }
}

/// A flat mesh of a robot's outline, about the body's origin.
fn footprint_mesh(footprint: &Footprint) -> Mesh {
    match *footprint {
        Footprint::Box { length_m, width_m } => {
            Rectangle::new(length_m as f32, width_m as f32).into()
        }
        Footprint::Circle { radius_m } => Circle::new(radius_m as f32).into(),
    }
}

fn v2(p: Point2<f64>) -> Vec2 {
    Vec2::new(p.x as f32, p.y as f32)
}

/// A flat mesh of an obstacle's outline in its own frame (a wall of no thickness is drawn
/// 2 cm thick along its line), or `None` for a degenerate polygon.
fn obstacle_mesh(shape: &Shape) -> Option<Mesh> {
    Some(match shape {
        Shape::Circle { radius_m } => Circle::new(*radius_m as f32).into(),
        Shape::Box { half_extents_m } => {
            Rectangle::new(2.0 * half_extents_m.x as f32, 2.0 * half_extents_m.y as f32).into()
        }
        Shape::ConvexPolygon { vertices_m } => {
            ConvexPolygon::new(vertices_m.iter().map(|p| v2(*p)))
                .ok()?
                .into()
        }
        Shape::Segment { a_m, b_m } => {
            let (a, b) = (v2(*a_m), v2(*b_m));
            let along = Vec2::from_angle((b - a).to_angle());
            let across = along.perp() * 0.01;
            ConvexPolygon::new([a - across, a + across, b + across, b - across])
                .ok()?
                .into()
        }
    })
}
