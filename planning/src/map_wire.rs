//! The map on the wire: deltas and snapshots (`uav/<id>/map`, `map/snapshot`) to and from the
//! autonomy library's [`MapDelta`], and the occupied voxels as a point cloud for viewers.

use uav_autonomy::map::{MapDelta, Occupancy, OccupancyMap, VoxelKey};
use uav_protocol::StampNs;
use uav_protocol::msg::{self, Header, PointCloud2, PointField, VoxelState};

fn wire_state(s: Occupancy) -> VoxelState {
    match s {
        Occupancy::Unknown => VoxelState::Unknown,
        Occupancy::Free => VoxelState::Free,
        Occupancy::Occupied => VoxelState::Occupied,
    }
}

fn map_state(s: VoxelState) -> Occupancy {
    match s {
        VoxelState::Unknown => Occupancy::Unknown,
        VoxelState::Free => Occupancy::Free,
        VoxelState::Occupied => Occupancy::Occupied,
    }
}

fn flat_keys(delta: &MapDelta) -> (Vec<i32>, Vec<VoxelState>) {
    (
        delta.changes.iter().flat_map(|(k, _)| *k).collect(),
        delta.changes.iter().map(|(_, s)| wire_state(*s)).collect(),
    )
}

fn changes(keys: &[i32], states: &[VoxelState]) -> Result<Vec<(VoxelKey, Occupancy)>, String> {
    if keys.len() != 3 * states.len() {
        return Err(format!("{} keys for {} states: need three per state", keys.len(), states.len()));
    }
    Ok(keys.chunks_exact(3).zip(states).map(|(k, s)| ([k[0], k[1], k[2]], map_state(*s))).collect())
}

/// A delta on the wire.
pub fn delta_to_msg(delta: &MapDelta, stamp_ns: StampNs) -> msg::MapDelta {
    let (keys, states) = flat_keys(delta);
    msg::MapDelta {
        header: Header::new(stamp_ns, "world"),
        from_version: delta.from_version,
        to_version: delta.to_version,
        resolution_m: delta.resolution_m,
        keys,
        states,
    }
}

/// A delta from the wire (malformed key arrays are an error, not a panic).
pub fn delta_from_msg(m: &msg::MapDelta) -> Result<MapDelta, String> {
    Ok(MapDelta {
        from_version: m.from_version,
        to_version: m.to_version,
        resolution_m: m.resolution_m,
        changes: changes(&m.keys, &m.states)?,
    })
}

/// A snapshot on the wire.
pub fn snapshot_to_msg(snapshot: &MapDelta, stamp_ns: StampNs) -> msg::MapSnapshot {
    let (keys, states) = flat_keys(snapshot);
    msg::MapSnapshot {
        header: Header::new(stamp_ns, "world"),
        version: snapshot.to_version,
        resolution_m: snapshot.resolution_m,
        keys,
        states,
    }
}

/// A snapshot from the wire, as the delta from version 0 it is.
pub fn snapshot_from_msg(m: &msg::MapSnapshot) -> Result<MapDelta, String> {
    Ok(MapDelta {
        from_version: 0,
        to_version: m.version,
        resolution_m: m.resolution_m,
        changes: changes(&m.keys, &m.states)?,
    })
}

/// The occupied voxel centres as an unordered `x y z` float32 cloud in the world frame.
pub fn occupied_cloud(map: &OccupancyMap, stamp_ns: StampNs) -> PointCloud2 {
    let mut data = Vec::new();
    let mut n = 0u32;
    for (key, state) in map.known() {
        if state == Occupancy::Occupied {
            let c = map.grid().centre(&key);
            for v in [c.x, c.y, c.z] {
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
            n += 1;
        }
    }
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    PointCloud2 {
        header: Header::new(stamp_ns, "world"),
        height: 1,
        width: n,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        is_bigendian: false,
        point_step: 12,
        row_step: 12 * n,
        data,
        is_dense: true,
    }
}
