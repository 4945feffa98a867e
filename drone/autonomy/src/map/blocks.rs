//! Voxel storage: dense blocks of 8 x 8 x 8 log-odds in a hash map keyed by block coordinates.
//!
//! A ray walks neighbouring voxels, so it stays in one block for several steps and the hash lookup
//! is paid once per block crossed, not per voxel; inside a block a voxel is an array index.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use super::key::{PackedKey, VoxelKey, pack, unpack};

/// log2 of the block edge in voxels.
pub const BLOCK_BITS: i32 = 3;
/// Block edge, voxels.
pub const BLOCK_EDGE: i32 = 1 << BLOCK_BITS;
/// Voxels per block.
pub const BLOCK_VOXELS: usize = (BLOCK_EDGE * BLOCK_EDGE * BLOCK_EDGE) as usize;

/// A voxel's log-odds in fixed point, `LOG_ODDS_STEPS` steps per unit: half the memory of
/// OctoMap's `f32`. A step is 0.0005, a thousandth of the update rule's smallest change, so sums of
/// hits and misses stay on the same side of the threshold as OctoMap's (the labels agree, tested).
pub type LogOdds = i16;

/// Steps per unit of log-odds; `i16` then spans ±16, past any clamp `MapParams` accepts.
pub const LOG_ODDS_STEPS: f32 = 2048.0;

/// Log-odds of a voxel never observed.
pub const UNKNOWN: LogOdds = LogOdds::MIN;

/// A block's coordinates: its voxels' keys shifted right by `BLOCK_BITS`.
pub type BlockCoord = [i32; 3];

/// The block holding `key` and the voxel's index inside it.
#[inline]
pub fn split(key: &VoxelKey) -> (BlockCoord, usize) {
    let block = [key[0] >> BLOCK_BITS, key[1] >> BLOCK_BITS, key[2] >> BLOCK_BITS];
    let m = BLOCK_EDGE - 1;
    let index = ((key[2] & m) << (2 * BLOCK_BITS)) | ((key[1] & m) << BLOCK_BITS) | (key[0] & m);
    (block, index as usize)
}

/// The key of voxel `index` of `block`.
#[inline]
pub fn join(block: &BlockCoord, index: usize) -> VoxelKey {
    let i = index as i32;
    let m = BLOCK_EDGE - 1;
    [
        (block[0] << BLOCK_BITS) | (i & m),
        (block[1] << BLOCK_BITS) | ((i >> BLOCK_BITS) & m),
        (block[2] << BLOCK_BITS) | (i >> (2 * BLOCK_BITS)),
    ]
}

/// One block: log-odds per voxel (`UNKNOWN` until observed), and the scan that last touched it
/// with that scan's marks slot (insertion bookkeeping, see `OccupancyMap::insert_scan`).
#[derive(Debug, Clone)]
pub struct Block {
    pub log_odds: [LogOdds; BLOCK_VOXELS],
    pub scan: u32,
    pub marks: u32,
    /// Occupied voxels in the block: queries for occupied space skip blocks without any.
    pub occupied: u16,
}

/// A block's id: the packed key of its first voxel (the low three bits of every axis cleared).
pub type BlockId = u64;

/// The low `BLOCK_BITS` of one axis.
const LOW: u64 = (1 << BLOCK_BITS) - 1;
/// The low `BLOCK_BITS` of every axis of a packed key.
const LOW_BITS: u64 = LOW | (LOW << 21) | (LOW << 42);

/// The block of a packed key and the voxel's index inside it.
#[inline]
pub fn split_packed(p: PackedKey) -> (BlockId, usize) {
    let b = BLOCK_BITS as u32;
    let index = (p & LOW) | (((p >> 21) & LOW) << b) | (((p >> 42) & LOW) << (2 * b));
    (p & !LOW_BITS, index as usize)
}

fn block_id(b: &BlockCoord) -> BlockId {
    pack(&[b[0] << BLOCK_BITS, b[1] << BLOCK_BITS, b[2] << BLOCK_BITS])
}

/// A multiplicative hash for packed block coordinates: the std SipHash costs more than the walk.
#[derive(Debug, Default, Clone, Copy)]
pub struct BlockHasher(u64);

impl Hasher for BlockHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, x: u64) {
        let h = (self.0 ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }
}

/// All blocks.
#[derive(Debug, Clone, Default)]
pub struct Blocks {
    index: HashMap<u64, u32, BuildHasherDefault<BlockHasher>>,
    coords: Vec<BlockCoord>,
    slots: Vec<Block>,
}

impl Blocks {
    /// The block's slot, if it exists.
    #[inline]
    pub fn find(&self, b: &BlockCoord) -> Option<u32> {
        self.index.get(&block_id(b)).copied()
    }

    /// The block's slot, created all unknown if needed.
    #[inline]
    pub fn find_or_insert(&mut self, b: &BlockCoord) -> u32 {
        self.find_or_insert_id(block_id(b))
    }

    /// The slot of the block with this id, created all unknown if needed.
    #[inline]
    pub fn find_or_insert_id(&mut self, id: BlockId) -> u32 {
        let next = self.slots.len() as u32;
        let slot = *self.index.entry(id).or_insert(next);
        if slot == next {
            let first = unpack(id);
            self.coords.push([first[0] >> BLOCK_BITS, first[1] >> BLOCK_BITS, first[2] >> BLOCK_BITS]);
            self.slots.push(Block { log_odds: [UNKNOWN; BLOCK_VOXELS], scan: 0, marks: 0, occupied: 0 });
        }
        slot
    }

    /// Log-odds of a voxel (`UNKNOWN` when never observed).
    #[inline]
    pub fn get(&self, key: &VoxelKey) -> LogOdds {
        let (b, i) = split(key);
        self.find(&b).map_or(UNKNOWN, |slot| self.slots[slot as usize].log_odds[i])
    }

    pub fn block(&self, slot: u32) -> &Block {
        &self.slots[slot as usize]
    }

    pub fn block_mut(&mut self, slot: u32) -> &mut Block {
        &mut self.slots[slot as usize]
    }

    pub fn coord(&self, slot: u32) -> &BlockCoord {
        &self.coords[slot as usize]
    }

    /// Every block with its coordinates.
    pub fn iter(&self) -> impl Iterator<Item = (&BlockCoord, &Block)> {
        self.coords.iter().zip(&self.slots)
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.slots.capacity() * size_of::<Block>()
            + self.coords.capacity() * size_of::<BlockCoord>()
            // hashbrown: one control byte plus the entry per bucket.
            + self.index.capacity() * (size_of::<(u64, u32)>() + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_and_join_are_inverse_also_for_negative_keys() {
        for key in [[0, 0, 0], [-1, -1, -1], [7, 8, -9], [-32_768, 32_767, 123], [15, -16, 17]] {
            let (b, i) = split(&key);
            assert!(i < BLOCK_VOXELS);
            assert_eq!(join(&b, i), key);
        }
        assert_eq!(split(&[-1, 0, 0]).0, [-1, 0, 0]);
        for key in [[0, 0, 0], [-1, -1, -1], [7, 8, -9], [-32_768, 32_767, 123]] {
            let (b, i) = split(&key);
            assert_eq!(split_packed(pack(&key)), (block_id(&b), i));
        }
    }
}
