//! Serde for the glam vectors in saved simulation state (`replay::SimState`), written as
//! `[x, y]`, without Bevy's `serialize` feature.

use bevy::math::Vec2;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A `Vec2` as `[x, y]`.
pub fn serialize<S: Serializer>(v: &Vec2, serializer: S) -> Result<S::Ok, S::Error> {
    [v.x, v.y].serialize(serializer)
}

/// A `Vec2` from `[x, y]`.
pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec2, D::Error> {
    let [x, y] = <[f32; 2]>::deserialize(deserializer)?;
    Ok(Vec2::new(x, y))
}

/// An `Option<Vec2>` as `[x, y]` or `null`.
pub mod option {
    use super::*;

    /// An `Option<Vec2>` as `[x, y]` or `null`.
    pub fn serialize<S: Serializer>(v: &Option<Vec2>, serializer: S) -> Result<S::Ok, S::Error> {
        v.map(|v| [v.x, v.y]).serialize(serializer)
    }

    /// An `Option<Vec2>` from `[x, y]` or `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<Option<Vec2>, D::Error> {
        Ok(Option::<[f32; 2]>::deserialize(deserializer)?.map(|[x, y]| Vec2::new(x, y)))
    }
}
