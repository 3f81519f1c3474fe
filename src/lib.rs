//! clusterspace: a simulator for multi-robot cluster space control with cluster-level
//! collision avoidance, after Kitts, Stanhouse and Chindaphorn, "Cluster Space Collision
//! Avoidance for Mobile Two-Robot Systems".
//!
//! | module | responsibility |
//! |---|---|
//! | [`math`] | Bevy-free kinematics, Jacobians, avoidance law and control law |
#![warn(missing_docs)]

pub mod math;
