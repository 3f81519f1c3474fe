//! clusterspace: a simulator for multi-robot cluster space control with cluster-level
//! collision avoidance, after Kitts, Stanhouse and Chindaphorn, "Cluster Space Collision
//! Avoidance for Mobile Two-Robot Systems".
//!
//! | module | feature | responsibility |
//! |---|---|---|
//! | [`math`] | always | Bevy-free kinematics, Jacobians, avoidance law and control law |
//! | `sim` | `sim` | the fixed tick, its phases (`sim::TickSystems`) and the Rapier world |
#![warn(missing_docs)]

pub mod math;
#[cfg(feature = "sim")]
pub mod sim;
