//! The map on the wire: deltas and snapshots (`uav/<id>/map`, `map/snapshot`) to and from the
//! autonomy library's [`MapDelta`], and the occupied voxels as a point cloud for viewers.
//!
//! What comes off the wire is validated before a map takes it: keys inside OctoMap's key space,
//! a bounded number of 8^3-voxel blocks (each costs a follower 1 KB, so a few kilobytes of keys
//! spread apart could otherwise allocate megabytes), versions that advance, and by a bounded step
//! (one delta to `u64::MAX` would make a follower ignore every later one).

use std::collections::HashSet;

use uav_autonomy::map::key::OCTOMAP_KEY_OFFSET;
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

/// Blocks one delta may touch: the drone's merged deltas touch a few hundred.
pub const MAX_DELTA_BLOCKS: usize = 4_096;
/// Blocks a snapshot may hold: 64 MB of a follower's memory, the plant's whole hall at 0.1 m is
/// under 2,000.
pub const MAX_SNAPSHOT_BLOCKS: usize = 65_536;
/// Versions one delta may advance: the drone's merge a publication period's frames, a handful.
pub const MAX_VERSION_STEP: u64 = 10_000;

fn changes(
    keys: &[i32],
    states: &[VoxelState],
    max_blocks: usize,
) -> Result<Vec<(VoxelKey, Occupancy)>, String> {
    if keys.len() != 3 * states.len() {
        return Err(format!("{} keys for {} states: need three per state", keys.len(), states.len()));
    }
    if let Some(k) = keys.iter().find(|k| k.unsigned_abs() >= OCTOMAP_KEY_OFFSET.unsigned_abs()) {
        return Err(format!(
            "voxel key {k} is outside the map's key space (below {OCTOMAP_KEY_OFFSET} a side)"
        ));
    }
    let mut blocks = HashSet::new();
    for k in keys.chunks_exact(3) {
        blocks.insert([k[0] >> 3, k[1] >> 3, k[2] >> 3]);
        if blocks.len() > max_blocks {
            return Err(format!("the voxels span more than {max_blocks} blocks"));
        }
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

/// A delta from the wire; malformed or unbounded ones (key arrays, keys, blocks, versions) are an
/// error, not a panic or a map taken over.
pub fn delta_from_msg(m: &msg::MapDelta) -> Result<MapDelta, String> {
    let step = m.to_version.checked_sub(m.from_version);
    if step.is_none_or(|s| s > MAX_VERSION_STEP) {
        return Err(format!(
            "delta from version {} to {}: versions must advance, by at most {MAX_VERSION_STEP}",
            m.from_version, m.to_version
        ));
    }
    Ok(MapDelta {
        from_version: m.from_version,
        to_version: m.to_version,
        resolution_m: m.resolution_m,
        changes: changes(&m.keys, &m.states, MAX_DELTA_BLOCKS)?,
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
        changes: changes(&m.keys, &m.states, MAX_SNAPSHOT_BLOCKS)?,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn delta(from: u64, to: u64, keys: Vec<i32>) -> msg::MapDelta {
        let states = vec![VoxelState::Occupied; keys.len() / 3];
        msg::MapDelta {
            from_version: from,
            to_version: to,
            resolution_m: 0.1,
            keys,
            states,
            ..msg::MapDelta::default()
        }
    }

    #[test]
    fn hostile_deltas_are_refused_with_the_reason() {
        assert!(delta_from_msg(&delta(4, 5, vec![1, 2, 3])).is_ok());
        assert!(delta_from_msg(&delta(4, 4, vec![])).is_ok(), "no change, no new version");
        let jump = delta_from_msg(&delta(4, u64::MAX, vec![1, 2, 3])).unwrap_err();
        assert!(jump.contains("at most"), "{jump}");
        assert!(delta_from_msg(&delta(5, 4, vec![1, 2, 3])).is_err(), "backwards");
        let far = delta_from_msg(&delta(4, 5, vec![1, 2, i32::MAX])).unwrap_err();
        assert!(far.contains("key space"), "{far}");
        // Keys 8 voxels apart: each in its own block.
        let spread: Vec<i32> =
            (0..=(MAX_DELTA_BLOCKS as i32)).flat_map(|k| [k * 8 % 4096, k / 512 * 8, 0]).collect();
        let wide = delta_from_msg(&delta(4, 5, spread)).unwrap_err();
        assert!(wide.contains("blocks"), "{wide}");
        assert!(delta_from_msg(&delta(4, 5, vec![1, 2])).is_err(), "keys not in threes");
    }
}
