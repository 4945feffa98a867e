//! Marking one scan's voxels before they are updated: each voxel changes at most once per scan,
//! a hit wins over free, and the walks of the rays stop where they join space other rays freed.

use nalgebra::Point3;

use super::OccupancyMap;
use super::blocks::{self, BLOCK_BITS, BLOCK_VOXELS, Blocks};
use super::key::{self, BackWalk, Grid, RaysFrom};

/// Marks of one scan, per voxel of a touched block: the state in the low bits, and which
/// sub-voxels (`key::Grid::key_and_subvoxel`) of the voxel already hold the end of a walked ray.
pub type Mark = u16;
pub const MARK_NONE: Mark = 0;
const MARK_FREE: Mark = 1;
pub const MARK_HIT: Mark = 2;
pub const MARK_STATE: Mark = 3;
const MARK_SUBVOXEL: Mark = 1 << 2;

/// Marks voxels of one scan, caching the block of the last voxel (a ray's next voxel is nearly
/// always in it).
pub struct Marker<'a> {
    pub grid: Grid,
    scan: u32,
    blocks: &'a mut Blocks,
    touched: &'a mut Vec<u32>,
    /// A slab of `BLOCK_VOXELS` marks per touched block, in `touched`'s order.
    marks: &'a mut Vec<Mark>,
    /// The last block's id and its marks slab (`u64::MAX`: none yet).
    cached: (blocks::BlockId, usize),
    /// A direct-mapped cache of recent blocks' slabs in front of the hash map: every ray of a
    /// scan starts at the same origin, so the blocks near it are crossed by nearly all of them.
    recent: Box<[(blocks::BlockId, u32); RECENT_BLOCKS]>,
}

/// Entries of `Marker::recent` (a power of two).
const RECENT_BLOCKS: usize = 1024;

impl<'a> Marker<'a> {
    pub fn new(map: &'a mut OccupancyMap) -> Self {
        Self {
            grid: map.grid,
            scan: map.scan,
            blocks: &mut map.blocks,
            touched: &mut map.touched,
            marks: &mut map.marks,
            cached: (u64::MAX, 0),
            recent: Box::new([(u64::MAX, 0); RECENT_BLOCKS]),
        }
    }

    /// This scan's marks slab of a block (cached: neighbouring pixels' endpoints are nearly always
    /// in one block).
    #[inline]
    fn slab_of(&mut self, block: blocks::BlockId) -> usize {
        if self.cached.0 == block {
            return self.cached.1;
        }
        let slab = self.slab_of_recent(block);
        self.cached = (block, slab);
        slab
    }

    /// This scan's marks slab of a block, from `recent` where it can (the blocks near the origin
    /// are crossed by nearly every ray).
    #[inline]
    fn slab_of_recent(&mut self, block: blocks::BlockId) -> usize {
        let h = (block.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 54) as usize & (RECENT_BLOCKS - 1);
        if self.recent[h].0 == block {
            return self.recent[h].1 as usize;
        }
        let slab = self.slab(block);
        self.recent[h] = (block, slab as u32);
        slab
    }

    /// Marks an endpoint; true if it is the first in its sub-voxel (`sub`, 0..12) this scan.
    #[inline]
    pub fn mark_hit(&mut self, key: key::PackedKey, sub: u8) -> bool {
        let (block, i) = blocks::split_packed(key);
        let slab = self.slab_of(block);
        let m = &mut self.marks[slab + i];
        let bit = MARK_SUBVOXEL << sub;
        let first = *m & bit == 0;
        *m = (*m & !MARK_STATE) | MARK_HIT | bit;
        first
    }

    /// Marks a voxel on a ray (a hit stays a hit).
    #[inline]
    pub fn mark_free(&mut self, key: key::PackedKey) {
        let (block, i) = blocks::split_packed(key);
        let slab = self.slab_of(block);
        let m = &mut self.marks[slab + i];
        if *m & MARK_STATE == MARK_NONE {
            *m |= MARK_FREE;
        }
    }

    /// The marks slab of a block for this scan, taken (and cleared) on its first touch.
    #[inline(never)]
    fn slab(&mut self, block: blocks::BlockId) -> usize {
        let slot = self.blocks.find_or_insert_id(block);
        let block = self.blocks.block_mut(slot);
        if block.scan != self.scan {
            block.scan = self.scan;
            block.marks = self.touched.len() as u32;
            self.touched.push(slot);
            let start = block.marks as usize * BLOCK_VOXELS;
            if start < self.marks.len() {
                self.marks[start..][..BLOCK_VOXELS].fill(MARK_NONE);
            } else {
                self.marks.resize(start + BLOCK_VOXELS, MARK_NONE);
            }
        }
        block.marks as usize * BLOCK_VOXELS
    }
}

/// Marks the voxels of backward walks free (`key::RaysFrom::walk_back_with`), stopping a walk once
/// it has run `merge_run_voxels` voxels through space other rays of the scan freed. It follows the
/// walk's place in the marks step by step and looks a block up only on crossing into it: the
/// insertion's hot loop.
struct MergingWalk<'m, 'a> {
    marker: &'m mut Marker<'a>,
    merge_run_voxels: u32,
    /// Voxels in a row the walk found freed by other rays.
    run: u32,
    /// Steps the walk takes before it may stop (`image::guards`).
    guard: u32,
    /// The walk's block, and its voxel in `Marker::marks`: the block's slab plus the voxel's index
    /// in the block (whose bits per axis, `AXIS_BITS`, the slab's start leaves alone).
    block: blocks::BlockId,
    at: usize,
    /// Per axis: the index bits of that axis where the next step along it leaves the block (the
    /// current bits at the start, so that the first step looks its block up), and what a step
    /// adds to `at`.
    exit: [usize; 3],
    delta: [usize; 3],
    /// `exit` once the walk is in a block.
    exit_inside: [usize; 3],
    /// Per axis: what a step to the next block adds to `block`.
    block_step: [u64; 3],
}

/// The index bits of each axis (`blocks::split_packed`).
const AXIS_BITS: [usize; 3] = [0o7, 0o70, 0o700];
const _: () = assert!(BLOCK_BITS == 3, "AXIS_BITS is written for 8^3 blocks");

impl<'m, 'a> MergingWalk<'m, 'a> {
    /// A walk marking with `marker`; `start` sets the rest for each ray.
    fn new(marker: &'m mut Marker<'a>, merge_run_voxels: u32) -> Self {
        Self {
            marker,
            merge_run_voxels,
            run: 0,
            guard: 0,
            block: 0,
            at: 0,
            exit: [0; 3],
            delta: [0; 3],
            exit_inside: [0; 3],
            block_step: [0; 3],
        }
    }

    /// Takes a step along `AXIS` that leaves the block, or the walk's first step (`start` left
    /// the end's block unlooked-up: a ray beyond the range does not touch its end).
    #[inline]
    fn enter<const AXIS: usize>(&mut self) {
        let index = self.at % BLOCK_VOXELS;
        let index = if index & AXIS_BITS[AXIS] == self.exit_inside[AXIS] {
            self.block = self.block.wrapping_add(self.block_step[AXIS]);
            // From one face of the block to the opposite one of the next.
            index ^ AXIS_BITS[AXIS]
        } else {
            index.wrapping_add(self.delta[AXIS])
        };
        self.at = self.marker.slab_of_recent(self.block) + index;
        self.exit = self.exit_inside;
    }
}

impl BackWalk for MergingWalk<'_, '_> {
    #[inline]
    fn start(&mut self, end: key::PackedKey, sign: [i32; 3]) {
        self.run = 0;
        (self.block, self.at) = blocks::split_packed(end);
        for axis in 0..3 {
            let unit = 1usize << (BLOCK_BITS as usize * axis);
            // The current bits: the first step looks its block up.
            self.exit[axis] = self.at & AXIS_BITS[axis];
            self.exit_inside[axis] = if sign[axis] > 0 { AXIS_BITS[axis] } else { 0 };
            self.delta[axis] = if sign[axis] > 0 { unit } else { unit.wrapping_neg() };
            self.block_step[axis] = key::packed_step(axis, sign[axis]) << BLOCK_BITS;
        }
    }

    #[inline]
    fn step<const AXIS: usize>(&mut self, _key: key::PackedKey) -> bool {
        if self.at & AXIS_BITS[AXIS] == self.exit[AXIS] {
            self.enter::<AXIS>();
        } else {
            self.at = self.at.wrapping_add(self.delta[AXIS]);
        }
        self.guard = self.guard.saturating_sub(1);
        let m = &mut self.marker.marks[self.at];
        match *m & MARK_STATE {
            MARK_NONE => {
                *m |= MARK_FREE;
                self.run = 0;
                false
            }
            MARK_FREE => {
                self.run += 1;
                self.run >= self.merge_run_voxels && self.guard == 0
            }
            _ => {
                self.run = 0;
                false
            }
        }
    }
}

/// Marks the rays to `ends` free, each walked back from its end until it has run
/// `merge_run_voxels` through space other rays freed (`MergingWalk`), and not before it has taken
/// the steps of its guard (`guards`, per ray; none if empty): a function of its own, so that the
/// hot loop has the registers to itself.
#[inline(never)]
pub fn walk_back_merging(
    rays: &RaysFrom,
    ends: &[Point3<f32>],
    guards: &[u32],
    marker: &mut Marker,
    merge_run_voxels: u32,
) {
    let mut walk = MergingWalk::new(marker, merge_run_voxels);
    for (i, end) in ends.iter().enumerate() {
        walk.guard = guards.get(i).copied().unwrap_or(0);
        rays.walk_back_with(end, &mut walk);
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::map::MapParams;

    /// Records where the merging walk is after each step.
    struct Recording<'w, 'm, 'a>(&'w mut MergingWalk<'m, 'a>, Vec<usize>);

    impl BackWalk for Recording<'_, '_, '_> {
        fn start(&mut self, end: key::PackedKey, sign: [i32; 3]) {
            self.0.start(end, sign);
        }

        fn step<const AXIS: usize>(&mut self, key: key::PackedKey) -> bool {
            self.0.step::<AXIS>(key);
            self.1.push(self.0.at);
            false
        }
    }

    #[test]
    fn the_merging_walk_is_where_the_keys_of_the_walk_are() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for resolution_m in [0.05, 0.1, 0.2] {
            let mut map = OccupancyMap::new(MapParams { resolution_m, ..MapParams::default() }).unwrap();
            map.scan = 1; // as `insert_scan` does: scan 0 is "never"
            let mut marker = Marker::new(&mut map);
            let grid = marker.grid;
            for _ in 0..300 {
                let mut point = || {
                    Point3::new(
                        rng.random_range(-6.0..6.0f32),
                        rng.random_range(-6.0..6.0),
                        rng.random_range(-2.0..4.0),
                    )
                };
                let (origin, end) = (point(), point());
                let rays = grid.rays_from(&origin).unwrap();
                let mut keys = Vec::new();
                rays.walk_back(&end, |k| {
                    keys.push(k);
                    false
                });
                let mut walk = MergingWalk::new(&mut marker, u32::MAX);
                let mut recording = Recording(&mut walk, Vec::new());
                rays.walk_back_with(&end, &mut recording);
                let places = recording.1;
                let expected: Vec<usize> = keys
                    .iter()
                    .map(|&k| {
                        let (block, index) = blocks::split_packed(k);
                        marker.slab_of(block) + index
                    })
                    .collect();
                assert_eq!(places, expected, "{resolution_m} m, {origin} -> {end}");
            }
        }
    }
}
