//! Versioned deltas: how a mirror (the ground station, a viewer) follows the drone's map.
//!
//! Every changing integration bumps the version and yields the voxels whose classification changed;
//! a snapshot is the delta from version 0 holding every known voxel. Applying a snapshot and then
//! the later deltas in order to an empty map gives the source's classification exactly, which
//! `checksum` proves.

use super::{Occupancy, OccupancyMap, VoxelKey};

/// The changes from one map version to the next (or, from version 0, a whole snapshot).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapDelta {
    /// Version the delta applies to (0 for a snapshot).
    pub from_version: u64,
    /// Version after it.
    pub to_version: u64,
    /// Voxel edge, m.
    pub resolution_m: f64,
    /// New classification per voxel.
    pub changes: Vec<(VoxelKey, Occupancy)>,
}

/// A delta that does not follow the mirror's state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeltaError {
    /// A version was missed (ask for a snapshot).
    #[error("map delta {from} -> {to} does not follow version {have}: a delta was missed")]
    Gap {
        /// The mirror's version.
        have: u64,
        /// The delta's base.
        from: u64,
        /// The delta's result.
        to: u64,
    },
    /// Another resolution.
    #[error("map delta at {delta} m does not fit a map at {map} m")]
    Resolution {
        /// The delta's.
        delta: f64,
        /// The map's.
        map: f64,
    },
}

impl OccupancyMap {
    /// Applies a delta (or a snapshot, which replaces everything) to a mirror. A delta older than
    /// the mirror's version is ignored (a duplicate); one from the future is a `Gap`.
    pub fn apply_delta(&mut self, delta: &MapDelta) -> Result<(), DeltaError> {
        if (delta.resolution_m - self.resolution_m()).abs() > 1e-9 {
            return Err(DeltaError::Resolution { delta: delta.resolution_m, map: self.resolution_m() });
        }
        if delta.from_version == 0 {
            *self = Self::new(self.params().clone()).expect("parameters were valid");
        } else if delta.to_version <= self.version {
            return Ok(());
        } else if delta.from_version != self.version {
            return Err(DeltaError::Gap {
                have: self.version,
                from: delta.from_version,
                to: delta.to_version,
            });
        }
        for (key, state) in &delta.changes {
            self.set_state(key, *state);
        }
        self.version = delta.to_version;
        Ok(())
    }

    /// Every known voxel as a delta from version 0.
    pub fn snapshot(&self) -> MapDelta {
        MapDelta {
            from_version: 0,
            to_version: self.version(),
            resolution_m: self.resolution_m(),
            changes: self.known().collect(),
        }
    }

    /// An order-independent checksum of the classification of every known voxel.
    pub fn checksum(&self) -> u64 {
        self.known().fold(0u64, |sum, (key, state)| sum.wrapping_add(voxel_hash(&key, state)))
    }
}

fn voxel_hash(key: &VoxelKey, state: Occupancy) -> u64 {
    let mut h = (key[0] as u32 as u64) | ((key[1] as u32 as u64) << 32);
    h = h.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (key[2] as u32 as u64) ^ ((state as u64) << 40);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^ (h >> 29)
}
