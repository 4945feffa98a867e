//! A probabilistic 3D occupancy map with OctoMap's update semantics, built for speed.
//!
//! Semantics (OctoMap's `insertPointCloud`, `discretize = false`): log-odds per voxel, a hit adds
//! `logit(0.7)`, a miss `logit(0.4)`, clamped to `[logit(0.12), logit(0.97)]`; occupied at or above
//! `logit(0.5)`; unknown until observed. Each scan casts a ray from the sensor origin to every point
//! and marks the voxels it passes free; the voxel of each endpoint within the maximum range is a hit;
//! a ray beyond the range clears free space up to the range and inserts no hit. Every voxel changes
//! at most once per scan, and a voxel that is both a hit and on some ray counts as a hit. Keys and
//! ray walks use OctoMap's exact floating-point steps (`key.rs`): with `every_ray` both maps label
//! every voxel alike (measured: 100% of 647,018 voxels of the plant scans).
//!
//! By default only one ray is walked per endpoint sub-voxel (a quarter of the voxel's face across
//! the ray): a depth image puts dozens of points into each voxel near the camera, and rays from one
//! origin to points that close pass through the same voxels, so walking them all only repeats work.
//! Labels then agree with OctoMap's on 99.95% of voxels at 0.1 m and 99.99% at 0.05 m (map-bench),
//! the misses being voxels a neighbouring ray would have grazed at the end of its path. And each
//! ray is walked from its end back towards the origin, stopping once it has run
//! `merge_run_voxels` (16) voxels through space other rays of the scan freed: near the camera the
//! rays of a frame all cross the same few voxels, so the rest of the walk would repeat what is
//! done. What such a stop loses lies at the edges of the fan: the image's border, holes and
//! occluding silhouettes, where a joined ray is the only one through the voxels beside it. So a
//! depth frame is inserted as an image (`insert_image`, `image.rs`): a ray may not stop before it
//! is as near as the nearest of its eight neighbours in the image, and a border ray walks to the
//! origin. With that guard a run of 7 (`image_merge_run_voxels`) leaves labels 99.94% alike at
//! 0.1 m (a run of 16 without it: 99.933%; every walk to the origin: 99.955%) and walks about 30%
//! fewer voxels. Points without an image (`insert_scan`) get no guard and keep the run of 16: at 7
//! they lose 7x more voxels on the plant route, and sparse clouds (the OctoMap conformance test's
//! 4,000 random rays per scan) fall to 99.56-99.86% alike. An earlier try at the guard (per-pixel neighbour ranges beside a run of 16) cost more
//! than it saved; it pays here because the hit pass already has each point's squared range and
//! only the rays walked look at their neighbours.
//!
//! Structure, chosen by benchmark (`cargo run --release -p uav-e2e --bin map-bench`): dense 8^3
//! blocks of log-odds in a hash map (`blocks.rs`) instead of an octree. A ray's next voxel is
//! almost always in the same block, so the walk adds to an index per voxel and looks a block up
//! only when it crosses into one (`marks.rs`), where an octree descends 16 levels per voxel and
//! OctoMap adds two hash sets per scan. The per-scan "at most once" rule is kept with a 16-bit
//! mark per voxel in a scratch slab per touched block (reused from scan to scan), not with sets.
//! Log-odds are kept in 16-bit fixed point (`blocks::LogOdds`, steps of 1/2048, clamps and
//! threshold rounded to steps), not OctoMap's `f32`: memory is 2 bytes per voxel of a touched
//! block plus the block overhead, about half OctoMap's footprint, with the same labels.

mod blocks;
pub mod bt;
pub mod delta;
pub mod depth;
mod image;
pub mod key;
mod marks;
pub mod pcd;
pub mod query;
mod unseen;

use nalgebra::Point3;
use serde::Deserialize;

use blocks::{BLOCK_VOXELS, Blocks, LOG_ODDS_STEPS, LogOdds, UNKNOWN, join, split};
pub use delta::MapDelta;
use key::{BATCH_POINTS, BEYOND, HIT, NO_POINT, PointKeys};
pub use key::{Grid, VoxelKey};
use marks::{MARK_HIT, MARK_NONE, MARK_STATE, Mark, Marker, walk_back_merging};

/// Classification of a voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Occupancy {
    /// Never observed.
    Unknown,
    /// Observed, below the occupancy threshold.
    Free,
    /// Observed, at or above the occupancy threshold.
    Occupied,
}

/// The map's parameters (`[mapping]` in `drone.toml`); the defaults are OctoMap's semantics of the
/// issue: hit 0.7, miss 0.4, clamps 0.12 / 0.97, occupied above 0.5.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapParams {
    /// Voxel edge, m (0.05-0.2 in use).
    pub resolution_m: f64,
    /// Rays longer than this clear free space up to it and insert no hit, m; negative = no limit.
    pub max_range_m: f64,
    /// Probability a hit means occupied.
    pub prob_hit: f64,
    /// Probability a miss means occupied.
    pub prob_miss: f64,
    /// Lower clamp, probability.
    pub clamp_min: f64,
    /// Upper clamp, probability.
    pub clamp_max: f64,
    /// Occupied at or above this probability.
    pub occupied_threshold: f64,
    /// Walk the ray of every point to the origin, as OctoMap does, instead of one per endpoint
    /// sub-voxel.
    pub every_ray: bool,
    /// Without `every_ray`, for points without an image (`insert_scan`): walk each ray back from
    /// its end and stop after this many voxels in a row that other rays of the scan already freed;
    /// 0 walks it to the origin. (16: 1.7x faster than 0 at 0.1 m on the plant's frames, labels
    /// 99.93% alike with OctoMap's instead of 99.955%.)
    pub merge_run_voxels: u32,
    /// The same for depth images (`insert_image`), whose rays also may not stop before they are
    /// as near as their image neighbours (`image.rs`): the guard makes a shorter run as faithful.
    /// (7: about 3x faster than 0 at 0.1 m, labels 99.94% alike.)
    pub image_merge_run_voxels: u32,
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            resolution_m: 0.1,
            max_range_m: 5.0,
            prob_hit: 0.7,
            prob_miss: 0.4,
            clamp_min: 0.12,
            clamp_max: 0.97,
            occupied_threshold: 0.5,
            every_ray: false,
            merge_run_voxels: 16,
            image_merge_run_voxels: 7,
        }
    }
}

/// Parameters that make no map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("mapping: {0}")]
pub struct ParamsError(String);

impl MapParams {
    /// Checks the ranges the update rule needs.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let open = |name: &str, p: f64| {
            if p > 0.0 && p < 1.0 {
                Ok(())
            } else {
                Err(ParamsError(format!("{name} = {p} must be in (0, 1)")))
            }
        };
        if !(self.resolution_m >= 0.001 && self.resolution_m <= 10.0) {
            return Err(ParamsError(format!(
                "resolution_m = {} must be in [0.001, 10] m",
                self.resolution_m
            )));
        }
        for (name, p) in [
            ("prob_hit", self.prob_hit),
            ("prob_miss", self.prob_miss),
            ("clamp_min", self.clamp_min),
            ("clamp_max", self.clamp_max),
            ("occupied_threshold", self.occupied_threshold),
        ] {
            open(name, p)?;
        }
        if self.prob_hit <= 0.5 || self.prob_miss >= 0.5 {
            return Err(ParamsError("prob_hit must be above 0.5 and prob_miss below it".into()));
        }
        if !(self.clamp_min < self.occupied_threshold && self.occupied_threshold < self.clamp_max) {
            return Err(ParamsError("need clamp_min < occupied_threshold < clamp_max".into()));
        }
        for (name, run) in [
            ("merge_run_voxels", self.merge_run_voxels),
            ("image_merge_run_voxels", self.image_merge_run_voxels),
        ] {
            if run > 1000 {
                return Err(ParamsError(format!("{name} = {run} must be at most 1000")));
            }
        }
        if self.max_range_m.is_nan() {
            return Err(ParamsError("max_range_m is NaN".into()));
        }
        // The fixed-point log-odds span ±16 (a probability within 1e-7 of 0 or 1).
        for (name, p) in [
            ("prob_hit", self.prob_hit),
            ("prob_miss", self.prob_miss),
            ("clamp_min", self.clamp_min),
            ("clamp_max", self.clamp_max),
        ] {
            if f64::from(logit(p)).abs() >= 15.9 {
                return Err(ParamsError(format!(
                    "{name} = {p} is too close to 0 or 1 (|log-odds| must stay below 15.9)"
                )));
            }
        }
        Ok(())
    }
}

/// `log(p / (1 - p))` rounded to `f32`, as OctoMap stores it.
fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

/// `logit(p)` in fixed-point steps (`validate` keeps it in range).
fn steps(p: f64) -> LogOdds {
    (logit(p) * LOG_ODDS_STEPS).round() as LogOdds
}

/// Log-odds constants of the update rule, in fixed-point steps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rule {
    hit: LogOdds,
    miss: LogOdds,
    min: LogOdds,
    max: LogOdds,
    occupied: LogOdds,
}

impl Rule {
    fn classify(&self, log_odds: LogOdds) -> Occupancy {
        if log_odds == UNKNOWN {
            Occupancy::Unknown
        } else if log_odds >= self.occupied {
            Occupancy::Occupied
        } else {
            Occupancy::Free
        }
    }

    /// OctoMap's `updateNodeLogOdds` with its early abort at the clamps.
    fn update(&self, log_odds: LogOdds, hit: bool) -> LogOdds {
        let change = if hit { self.hit } else { self.miss };
        let lo = if log_odds == UNKNOWN { 0 } else { log_odds };
        if (change >= 0 && lo >= self.max) || (change <= 0 && lo <= self.min) {
            return lo;
        }
        // Every constant is within ±15.9 x 2048 (`validate`): the sum fits in i32, the clamp in i16.
        (i32::from(lo) + i32::from(change)).clamp(i32::from(self.min), i32::from(self.max)) as LogOdds
    }
}

/// The occupancy map.
#[derive(Debug, Clone)]
pub struct OccupancyMap {
    params: MapParams,
    grid: Grid,
    rule: Rule,
    blocks: Blocks,
    /// Bumped by every integration that changed a classification (and by every applied delta).
    version: u64,
    /// Scans inserted (marks bookkeeping; 0 = never).
    scan: u32,
    /// Per scan: the slots of the blocks touched, and a marks slab per touched block.
    touched: Vec<u32>,
    marks: Vec<Mark>,
    /// Per scan: the rays to walk (scratch kept between scans).
    rays: RayScratch,
    /// Key bounds of the known voxels (inclusive), if any.
    known_keys: Option<(VoxelKey, VoxelKey)>,
}

/// The rays of one scan: their ends, and for an image (`insert_image`) their pixels, their guards
/// and the squared ranges of all pixels.
#[derive(Debug, Clone, Default)]
struct RayScratch {
    ends: Vec<Point3<f32>>,
    pixels: Vec<u32>,
    guards: Vec<u32>,
    ranges_sq: Vec<f32>,
}

impl RayScratch {
    fn clear(&mut self) {
        self.ends.clear();
        self.pixels.clear();
        self.guards.clear();
        self.ranges_sq.clear();
    }
}

impl OccupancyMap {
    /// An empty map (every voxel unknown).
    pub fn new(params: MapParams) -> Result<Self, ParamsError> {
        params.validate()?;
        let rule = Rule {
            hit: steps(params.prob_hit),
            miss: steps(params.prob_miss),
            min: steps(params.clamp_min),
            max: steps(params.clamp_max),
            occupied: steps(params.occupied_threshold),
        };
        Ok(Self {
            grid: Grid::new(params.resolution_m),
            params,
            rule,
            blocks: Blocks::default(),
            version: 0,
            scan: 0,
            touched: Vec::new(),
            marks: Vec::new(),
            rays: RayScratch::default(),
            known_keys: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MapParams {
        &self.params
    }

    /// The key grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Voxel edge, m.
    pub fn resolution_m(&self) -> f64 {
        self.params.resolution_m
    }

    /// Version: the number of changing integrations (or the last applied delta's).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Classification of a voxel.
    pub fn state(&self, key: &VoxelKey) -> Occupancy {
        self.rule.classify(self.blocks.get(key))
    }

    /// Classification at a point (unknown outside the key range).
    pub fn state_at(&self, p: &Point3<f64>) -> Occupancy {
        self.grid.key_f64(p).map_or(Occupancy::Unknown, |k| self.state(&k))
    }

    /// Log-odds of a voxel, NaN when unknown.
    pub fn log_odds(&self, key: &VoxelKey) -> f32 {
        match self.blocks.get(key) {
            UNKNOWN => f32::NAN,
            lo => f32::from(lo) / LOG_ODDS_STEPS,
        }
    }

    /// Heap bytes held by the map (scratch of insertion included).
    pub fn memory_bytes(&self) -> usize {
        self.blocks.memory_bytes() + self.marks.capacity() * size_of::<Mark>() + self.touched.capacity() * 4
    }

    /// Every known voxel with its classification, in no particular order.
    pub fn known(&self) -> impl Iterator<Item = (VoxelKey, Occupancy)> + '_ {
        self.blocks.iter().flat_map(move |(coord, block)| {
            block
                .log_odds
                .iter()
                .enumerate()
                .filter(|(_, lo)| **lo != UNKNOWN)
                .map(move |(i, &lo)| (join(coord, i), self.rule.classify(lo)))
        })
    }

    /// Counts of (free, occupied) voxels.
    pub fn counts(&self) -> (usize, usize) {
        self.known()
            .fold((0, 0), |(f, o), (_, s)| if s == Occupancy::Occupied { (f, o + 1) } else { (f + 1, o) })
    }

    /// Inserts one scan: `points` in the world frame seen from the sensor at `origin`. Returns the
    /// voxels whose classification changed (empty, and the version unchanged, when none did).
    pub fn insert_scan(&mut self, origin: &Point3<f32>, points: &[Point3<f32>]) -> MapDelta {
        self.insert(origin, points, None)
    }

    /// Inserts one scan that keeps its depth image's layout: `points` row by row, `width` per row,
    /// NaN where a pixel has no reading (PCL's organized clouds). The same update as
    /// `insert_scan`, but each ray's image neighbours tell how far it must walk before it may stop
    /// on joining other rays (`image.rs`): as faithful to OctoMap on a shorter run
    /// (`image_merge_run_voxels`).
    /// A `width` that does not divide the points into rows inserts them as `insert_scan` does.
    ///
    /// A wall 2 m ahead seen as a 3 x 3 image from the origin:
    ///
    /// ```
    /// use nalgebra::Point3;
    /// use uav_autonomy::map::{MapParams, Occupancy, OccupancyMap};
    ///
    /// let mut map = OccupancyMap::new(MapParams::default()).unwrap();
    /// let wall: Vec<Point3<f32>> = (0..9)
    ///     .map(|i| Point3::new(2.0, 0.1 * (i % 3) as f32 - 0.1, 1.4 + 0.1 * (i / 3) as f32))
    ///     .collect();
    /// let delta = map.insert_image(&Point3::new(0.0, 0.0, 1.5), &wall, 3);
    /// assert!(!delta.changes.is_empty() && map.version() == delta.to_version);
    /// assert_eq!(map.state_at(&Point3::new(2.0, 0.0, 1.5)), Occupancy::Occupied);
    /// assert_eq!(map.state_at(&Point3::new(1.0, 0.0, 1.5)), Occupancy::Free, "the rays' way");
    /// ```
    pub fn insert_image(&mut self, origin: &Point3<f32>, points: &[Point3<f32>], width: usize) -> MapDelta {
        let rows = width > 0 && points.len().is_multiple_of(width);
        self.insert(origin, points, rows.then_some(width))
    }

    fn insert(&mut self, origin: &Point3<f32>, points: &[Point3<f32>], width: Option<usize>) -> MapDelta {
        self.scan = self.scan.wrapping_add(1).max(1);
        self.touched.clear();
        let max_range = self.params.max_range_m;
        let every_ray = self.params.every_ray;
        let merge = match width {
            Some(_) => self.params.image_merge_run_voxels,
            None => self.params.merge_run_voxels,
        };
        // OctoMap's `norm() <= maxrange`: the square summed in f32, its root taken in f64.
        let range_sq = max_range * max_range;
        let in_range = |d: &nalgebra::Vector3<f32>| {
            max_range < 0.0 || f64::from(d.x * d.x + d.y * d.y + d.z * d.z) <= range_sq
        };
        let mut scratch = std::mem::take(&mut self.rays);
        scratch.clear();
        let RayScratch { ends, pixels, guards, ranges_sq: ranges } = &mut scratch;
        // Pixels are followed only where a guard can matter: a walk that stops on a run.
        let width = width.filter(|_| !every_ray && merge > 0);
        let limit_sq = if max_range < 0.0 { f32::MAX } else { range_sq as f32 };
        let mut marker = Marker::new(self);
        // Hits first (a hit wins over free in the same scan), keeping the ray of the first point
        // in each endpoint sub-voxel: keys a batch at a time without branches (`NearKeys::batch`),
        // then the marks. (Rays beyond the range are all walked: deduplicated like hits, the free
        // space near the range, which few rays reach, loses voxels.)
        let beyond = |p: &Point3<f32>| origin + (p - origin).normalize() * max_range as f32;
        if let Some(near) = marker.grid.near(origin, max_range) {
            let mut keys = PointKeys::default();
            // The batch's rays to walk, written whether kept or not and counted only if kept:
            // whether a point's sub-voxel is new follows no pattern a branch could predict.
            let mut kept = [Point3::origin(); BATCH_POINTS];
            let mut kept_pixels = [0u32; BATCH_POINTS];
            for (b, batch) in points.chunks(BATCH_POINTS).enumerate() {
                near.batch(origin, range_sq, batch, &mut keys);
                let mut n = 0;
                for (i, p) in batch.iter().enumerate() {
                    kept_pixels[n] = (b * BATCH_POINTS + i) as u32;
                    match keys.kind[i] {
                        HIT => {
                            kept[n] = *p;
                            n += usize::from(marker.mark_hit(keys.packed[i], keys.sub[i]) || every_ray);
                        }
                        NO_POINT => {}
                        kind => {
                            kept[n] = if kind == BEYOND { beyond(p) } else { *p };
                            n += 1;
                        }
                    }
                }
                ends.extend_from_slice(&kept[..n]);
                if width.is_some() {
                    pixels.extend_from_slice(&kept_pixels[..n]);
                    let d_sq = keys.d_sq[..batch.len()].iter();
                    ranges.extend(d_sq.map(|&d_sq| image::pixel_range_sq(d_sq, limit_sq)));
                }
            }
        } else {
            for (i, p) in points.iter().enumerate() {
                let walk = if p.coords.iter().any(|c| c.is_nan()) {
                    false
                } else if !in_range(&(p - origin)) {
                    ends.push(beyond(p));
                    true
                } else if marker
                    .grid
                    .key_and_subvoxel(origin, p)
                    .is_none_or(|(key, sub)| marker.mark_hit(key, sub) || every_ray)
                {
                    ends.push(*p);
                    true
                } else {
                    false
                };
                if width.is_some() {
                    if walk {
                        pixels.push(i as u32);
                    }
                    ranges.push(image::pixel_range_sq((p - origin).norm_squared(), limit_sq));
                }
            }
        }
        // One ray per endpoint sub-voxel: rays from one origin to points in the same quarter of a
        // voxel across the ray pass through the same voxels but for rare ones at an edge, so the
        // rest add nothing but time (labels stay OctoMap's on 99.9% of voxels and more, measured
        // by map-bench; `every_ray` walks them all). With `merge_run_voxels`, a ray walked back
        // from its end stops once it has run that far through voxels other rays of the scan freed:
        // it has joined the fan of rays converging on the origin, which marks them.
        let grid = marker.grid;
        if every_ray || merge == 0 {
            for end in ends.iter() {
                grid.ray_walk(origin, end, |key| marker.mark_free(key));
            }
        } else if let Some(rays) = grid.rays_from(origin) {
            if let Some(width) = width {
                let resolution_m = grid.resolution_m;
                image::guards(origin, ends, pixels, ranges, width, resolution_m, guards);
            }
            walk_back_merging(&rays, ends, guards, &mut marker, merge);
        }
        self.rays = scratch;
        self.apply_marks()
    }

    /// Updates every marked voxel once and collects the changes.
    fn apply_marks(&mut self) -> MapDelta {
        let mut changes = Vec::new();
        let rule = self.rule;
        for (n, &slot) in self.touched.iter().enumerate() {
            let coord = *self.blocks.coord(slot);
            let marks = &self.marks[n * BLOCK_VOXELS..][..BLOCK_VOXELS];
            let block = self.blocks.block_mut(slot);
            for (i, &mark) in marks.iter().enumerate() {
                let mark = mark & MARK_STATE;
                if mark == MARK_NONE {
                    continue;
                }
                let before = block.log_odds[i];
                let after = rule.update(before, mark == MARK_HIT);
                block.log_odds[i] = after;
                let (was, is) = (rule.classify(before), rule.classify(after));
                if was != is {
                    changes.push((join(&coord, i), is));
                    block.occupied = block.occupied + u16::from(is == Occupancy::Occupied)
                        - u16::from(was == Occupancy::Occupied);
                }
            }
        }
        for (key, _) in &changes {
            self.extend_known(key);
        }
        self.finish_delta(changes)
    }

    fn finish_delta(&mut self, changes: Vec<(VoxelKey, Occupancy)>) -> MapDelta {
        let from_version = self.version;
        if !changes.is_empty() {
            self.version += 1;
        }
        MapDelta { from_version, to_version: self.version, resolution_m: self.params.resolution_m, changes }
    }

    fn extend_known(&mut self, key: &VoxelKey) {
        let (lo, hi) = self.known_keys.get_or_insert((*key, *key));
        for i in 0..3 {
            lo[i] = lo[i].min(key[i]);
            hi[i] = hi[i].max(key[i]);
        }
    }

    /// Sets every voxel of the cube of `side` voxels from `min` (a pruned `.bt` leaf); whole blocks
    /// at once where the cube covers them.
    fn fill_cube(&mut self, min: &VoxelKey, side: i32, state: Occupancy) {
        let edge = blocks::BLOCK_EDGE;
        if side < edge || min.iter().any(|k| k % edge != 0) {
            for z in 0..side {
                for y in 0..side {
                    for x in 0..side {
                        self.set_state(&[min[0] + x, min[1] + y, min[2] + z], state);
                    }
                }
            }
            return;
        }
        let value = self.value_of(state);
        for z in (0..side).step_by(edge as usize) {
            for y in (0..side).step_by(edge as usize) {
                for x in (0..side).step_by(edge as usize) {
                    let key = [min[0] + x, min[1] + y, min[2] + z];
                    let slot = self.blocks.find_or_insert(&split(&key).0);
                    let block = self.blocks.block_mut(slot);
                    block.log_odds = [value; BLOCK_VOXELS];
                    block.occupied = if state == Occupancy::Occupied { BLOCK_VOXELS as u16 } else { 0 };
                }
            }
        }
        if state != Occupancy::Unknown {
            self.extend_known(min);
            self.extend_known(&[min[0] + side - 1, min[1] + side - 1, min[2] + side - 1]);
        }
    }

    /// The log-odds a mirror stores for a classification: the clamp on its side, or unknown.
    fn value_of(&self, state: Occupancy) -> LogOdds {
        match state {
            Occupancy::Unknown => UNKNOWN,
            Occupancy::Free => self.rule.min,
            Occupancy::Occupied => self.rule.max,
        }
    }

    /// Sets a voxel's classification directly, as a mirror following deltas does: the log-odds
    /// become the clamp on that side (or unknown).
    fn set_state(&mut self, key: &VoxelKey, state: Occupancy) {
        let (b, i) = split(key);
        let slot = self.blocks.find_or_insert(&b);
        let value = self.value_of(state);
        let rule = self.rule;
        let block = self.blocks.block_mut(slot);
        let was = rule.classify(block.log_odds[i]) == Occupancy::Occupied;
        block.log_odds[i] = value;
        block.occupied = block.occupied + u16::from(state == Occupancy::Occupied) - u16::from(was);
        if state != Occupancy::Unknown {
            self.extend_known(key);
        }
    }
}

#[cfg(test)]
mod tests;
