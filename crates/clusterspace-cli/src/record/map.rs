//! `/map/<cluster>`: each `Goal` mission's occupancy map as a `foxglove.Grid` once a
//! simulated second, one `occupancy` byte a cell (the probability that the cell is
//! occupied, in percent: 50 is unknown).

use std::sync::Arc;

use bevy::prelude::*;
use foxglove::Channel;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{Grid, PackedElementField, Vector2};

use super::publisher::{Outgoing, pose, stamp};
use super::{Recording, name_of};
use clusterspace::control::ClusterMap;
use clusterspace::math::OccupancyGrid;
use clusterspace::sim::SampleClock;

/// Maps sent a simulated second.
pub const MAP_RATE_HZ: f64 = 1.0;

/// `grid` at `now_s` as a Foxglove grid in `world`, stamped `nanos`.
pub fn grid_message(grid: &OccupancyGrid, now_s: f64, nanos: u64) -> Grid {
    let (columns, _) = grid.size();
    let cell_m = grid.params().cell_m;
    let origin = grid.origin_m();
    let data: Vec<u8> = grid
        .log_odds_rows(now_s)
        .into_iter()
        .map(|l| (100.0 / (1.0 + (-f64::from(l)).exp())).round() as u8)
        .collect();
    Grid {
        timestamp: Some(stamp(nanos)),
        frame_id: "world".into(),
        pose: Some(pose(origin.x, origin.y, 0.0)),
        column_count: columns as u32,
        cell_size: Some(Vector2 {
            x: cell_m,
            y: cell_m,
        }),
        row_stride: columns as u32,
        cell_stride: 1,
        fields: vec![PackedElementField {
            name: "occupancy".into(),
            offset: 0,
            r#type: NumericType::Uint8 as i32,
        }],
        data: data.into(),
    }
}

/// [`super::TickSystems::Record`], after the samples: once a simulated second, every
/// cluster's map that a sink takes, queued to the recording's publisher thread.
pub fn record_cluster_maps(
    time: Res<Time>,
    recording: Option<ResMut<Recording>>,
    clusters: Query<(Entity, Option<&Name>, &ClusterMap)>,
) {
    let Some(mut recording) = recording else {
        return;
    };
    let now_s = time.elapsed_secs_f64();
    if !recording
        .map_clock
        .get_or_insert_with(|| SampleClock::new(MAP_RATE_HZ, now_s))
        .due(now_s)
    {
        return;
    }
    let nanos = (now_s.max(0.0) * 1e9).round() as u64;
    for (entity, name, map) in &clusters {
        let Some(grid) = &map.grid else {
            continue;
        };
        let name = name_of(entity, name);
        let context = recording.context.clone();
        let channel = recording
            .maps
            .entry(name)
            .or_insert_with_key(|name| {
                Arc::new(context.channel_builder(format!("/map/{name}")).build())
            })
            .clone();
        if channel.has_sinks() {
            let grid = Box::new(grid_message(grid, now_s, nanos));
            recording.publish(Outgoing::Map {
                channel,
                grid,
                nanos,
            });
        }
    }
}

/// A cluster's map channel.
pub type MapChannel = Arc<Channel<Grid>>;
