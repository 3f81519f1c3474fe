//! Contact starts between robots and obstacles, by kind.

use bevy::prelude::*;
use bevy_rapier2d::parry;
use bevy_rapier2d::prelude::*;

use crate::chassis::Chassis;
use crate::control::{ClusterMember, Obstacle};

use super::clearance::parry_pose;
use super::run::RunMetrics;

/// Bodies closer than this are in contact, m: Rapier's allowed penetration at a length
/// unit of one metre. Rapier starts a contact (and its `CollisionEvent`) at its prediction
/// distance, 2 cm, so that its solver sees the contact coming; those bodies have not met.
pub const CONTACT_DISTANCE_M: f64 = 1e-3;

/// Counts contact starts between a robot and an obstacle or another robot, by kind: a pair
/// Rapier reports within its prediction distance counts once, when its bodies come closer
/// than [`CONTACT_DISTANCE_M`], and again only after Rapier has reported them apart.
pub fn count_collisions(
    mut events: MessageReader<CollisionEvent>,
    robots: Query<(Option<&ClusterMember>, &Transform, &Collider), With<Chassis>>,
    obstacles: Query<(&Transform, &Collider), With<Obstacle>>,
    mut metrics: ResMut<RunMetrics>,
) {
    let metrics = &mut *metrics;
    for event in events.read() {
        match *event {
            CollisionEvent::Started(a, b, _) => metrics.near_contacts.push((a, b)),
            CollisionEvent::Stopped(a, b, _) => metrics
                .near_contacts
                .retain(|&pair| pair != (a, b) && pair != (b, a)),
        }
    }
    let (counts, by_kind, per_cluster) = (
        &mut metrics.collisions,
        &mut metrics.collisions_by_kind,
        &mut metrics.clusters,
    );
    metrics.near_contacts.retain(|&(a, b)| {
        let body = |e: Entity| {
            robots
                .get(e)
                .map(|(_, t, c)| (t, c))
                .or_else(|_| obstacles.get(e))
        };
        let kind = match (robots.get(a), robots.get(b)) {
            (Ok((Some(x), ..)), Ok((Some(y), ..))) if x == y => CollisionKind::WithinCluster,
            (Ok(_), Ok(_)) => CollisionKind::BetweenClusters,
            (Ok(_), Err(_)) if obstacles.contains(b) => CollisionKind::RobotObstacle,
            (Err(_), Ok(_)) if obstacles.contains(a) => CollisionKind::RobotObstacle,
            _ => return false,
        };
        let (Ok((pose_a, shape_a)), Ok((pose_b, shape_b))) = (body(a), body(b)) else {
            return false;
        };
        let touching = parry::query::distance(
            &parry_pose(pose_a),
            shape_a.raw.as_ref(),
            &parry_pose(pose_b),
            shape_b.raw.as_ref(),
        )
        .is_ok_and(|d| f64::from(d) < CONTACT_DISTANCE_M);
        if touching {
            *counts += 1;
            match kind {
                CollisionKind::RobotObstacle => by_kind.robot_obstacle += 1,
                CollisionKind::WithinCluster => by_kind.within_cluster += 1,
                CollisionKind::BetweenClusters => by_kind.between_clusters += 1,
            }
            let member = |e: Entity| robots.get(e).ok().and_then(|(m, ..)| m).map(|m| m.0);
            let (first, second) = (member(a), member(b));
            for cluster in [first, second.filter(|c| Some(*c) != first)]
                .into_iter()
                .flatten()
            {
                if let Some(m) = per_cluster.iter_mut().find(|m| m.cluster == cluster) {
                    m.collisions += 1;
                }
            }
        }
        !touching
    });
}

/// What a robot ran into.
enum CollisionKind {
    /// An obstacle.
    RobotObstacle,
    /// The other robot of its cluster.
    WithinCluster,
    /// A robot of another cluster, or one in no cluster.
    BetweenClusters,
}
